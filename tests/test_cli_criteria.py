"""`jboom optimize` with the torque-rate criterion, end conditions and term weights: JSON keys
and values against the independent sixth-order BVP reference, and bad input."""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from jboom.cli import main
from jboom.reference.bvp import solve_torque_rate_bvp


def _run(tmp_path, *args):
    out = tmp_path / "out"
    result = CliRunner().invoke(
        main, ["optimize", *args, "--json", "--no-plots", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


@pytest.mark.slow
def test_rate_weight_and_smooth_ends_match_the_reference(tmp_path):
    summary = _run(tmp_path, "--rate-weight", "0.1", "--ends", "smooth", "--degree", "6")
    reference = solve_torque_rate_bvp(
        inertia=16000.0,
        static_moment=41202.0,
        duration=1.0,
        alpha_start=math.radians(45.0),
        alpha_end=math.radians(85.0),
        rate_weight=0.1,
        ends="smooth",
        tol=1e-9,
    )
    assert summary["criterion_name"] == "torque_rate"
    assert summary["ends"] == "smooth" and summary["rate_weight"] == 0.1
    assert summary["criterion"] == pytest.approx(reference.criterion, rel=1e-6)
    assert summary["rms_torque"] == pytest.approx(reference.rms_torque, rel=1e-5)
    assert summary["rms_torque_rate"] == pytest.approx(reference.rms_torque_rate, rel=1e-4)
    assert summary["units"]["rms_torque_rate"] == "N m/s"
    assert summary["units"]["residual_amplitude"] == "deg"
    # The residual amplitude from the written end state, with phi_eq(aT) solved here by Newton.
    with np.load(tmp_path / "out" / "arrays.npz") as arrays:
        phi_t, phi_dot_t = float(arrays["phi"][-1]), float(arrays["phi_dot"][-1])
    k, w, j2, s = 5e5 * 4.0, 100 * 9.81 * 2.0, 100 * 4.0 / 3, 41202.0 * math.cos(math.radians(85))
    phi_eq = -s / k
    for _ in range(20):
        phi_eq -= (-s - w * math.cos(phi_eq) - k * phi_eq) / (w * math.sin(phi_eq) - k)
    expected = math.hypot(phi_t - phi_eq, phi_dot_t / math.sqrt(k / j2))
    assert summary["residual_amplitude"] == pytest.approx(math.degrees(expected), rel=1e-9)


@pytest.mark.slow
def test_default_run_reports_the_new_keys(tmp_path):
    summary = _run(tmp_path, "--n-control", "12")
    assert summary["criterion_name"] == "rms_torque"
    assert summary["criterion"] == pytest.approx(summary["rms_torque"], rel=1e-9)
    assert summary["rms_torque_rate"] > 0 and summary["residual_amplitude"] > 0
    assert summary["weights"] == {"torque": 1.0}


@pytest.mark.slow  # about 60 s: L-BFGS compiled with the simulation in its loss
def test_residual_weight_removes_the_residual_vibration(tmp_path):
    plain = _run(tmp_path, "--frame-start", "equilibrium", "--n-control", "12")
    weighted = _run(
        tmp_path, "--frame-start", "equilibrium", "--n-control", "12", "--weight", "residual=100"
    )
    assert weighted["criterion_name"] == "weighted"
    assert weighted["weights"] == {"torque": 1.0, "residual": 100.0}
    assert weighted["residual_amplitude"] < 1e-2 * plain["residual_amplitude"]
    assert weighted["rms_torque"] < 1.001 * plain["rms_torque"]


@pytest.mark.slow
def test_residual_weight_with_the_duhamel_frame_solver(tmp_path):
    """`--frame-solver duhamel`: the optimum's criterion, $S\\sqrt{(M_{rms}/S)^2 +
    w (A_{res}/d)^2}$, agrees with its RMS torque and the residual amplitude of the summary's
    own (adaptive diffrax) simulation to 1e-8, and the residual falls as with Dopri8 steps."""
    plain = _run(tmp_path, "--frame-start", "equilibrium", "--n-control", "12")
    summary = _run(
        tmp_path,
        *("--frame-start", "equilibrium", "--n-control", "12"),
        *("--weight", "residual=100", "--frame-solver", "duhamel"),
    )
    s, d = 41202.0, 41202.0 / (5e5 * 4.0)
    residual = math.radians(summary["residual_amplitude"]) / d
    expected = s * math.sqrt((summary["rms_torque"] / s) ** 2 + 100.0 * residual**2)
    assert summary["criterion"] == pytest.approx(expected, rel=1e-8)
    assert summary["residual_amplitude"] < 1e-2 * plain["residual_amplitude"]
    assert summary["rms_torque"] < 1.001 * plain["rms_torque"]


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--frame-solver", "duhamel", "--weight", "deflection=1"], "duhamel"),
        (["--frame-solver", "rk4"], "rk4"),
        (["--rate-weight", "-0.1"], "rate_weight"),
        (["--rate-weight", "nan"], "rate_weight"),
        (["--weight", "vibration=1"], "vibration"),
        (["--weight", "residual"], "TERM=WEIGHT"),
        (["--weight", "residual=lots"], "TERM=WEIGHT"),
        (["--weight", "torque=-2"], "weight of 'torque'"),
        (["--ends", "free"], "free"),
        (["--ends", "smooth", "--degree", "3"], "degree"),
    ],
)
def test_bad_criterion_input_fails_clearly_and_writes_nothing(tmp_path, args, needle):
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["optimize", *args, "--out", str(out), "--no-plots"])
    assert result.exit_code != 0
    assert needle in result.output
    assert not out.exists()


def test_weights_from_a_config_file(tmp_path):
    config = tmp_path / "case.toml"
    config.write_text("[weights]\nvibration = 2.0\n")
    result = CliRunner().invoke(main, ["optimize", "--config", str(config), "--out", "x"])
    assert result.exit_code != 0 and "vibration" in result.output
