"""`jboom.codesign_mounting` against an independent evaluation: the frame of each motion by
scipy's DOP853 (`jboom.reference.frame`), the RMS of eq. (3) by Gauss-Legendre in NumPy, the
cylinder's lengths at the continuous extremes of psi; derivatives by central differences of
that evaluation."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

import jboom
from jboom.cli import main
from jboom.reference.frame import _mean as mean
from jboom.reference.frame import continuous_extremes as extremes
from jboom.reference.frame import solve_frame_ivp as dense

N_CONTROL = 10
LIMITS = {"max_length": 1.2}
PROBLEM = jboom.Problem(n_control=N_CONTROL)
SPACE, MANOEUVRE = PROBLEM.space(), PROBLEM.manoeuvre()


def evaluate(free, a):
    """(RMS F1 (N), L_min, L_max (m), min sin psi) of the motion of the free control points
    `free` with mounts `a`, independently of jboom's simulation."""
    d = dense(SPACE.motion(np.asarray(free), MANOEUVRE), 5e5, "zero")
    a1, a2 = a

    def length(psi):
        return np.sqrt(a1**2 + a2**2 - 2 * a1 * a2 * np.cos(psi))

    def force(t):
        psi = d.psi(t)
        return d.torque(t) * length(psi) / (a1 * a2 * np.sin(psi))

    rms = np.sqrt(mean(lambda t: force(t) ** 2, d.T))
    low, high = extremes(d.psi, lambda s: d.alpha(s, 1) - d.phi_dot(s), d.T)
    return rms, length(low), length(high), min(np.sin(low), np.sin(high))


@pytest.fixture(scope="module")
def codesign():
    return jboom.codesign_mounting(PROBLEM, objective="rms", **LIMITS)


def _variables(result):
    free = np.asarray(SPACE.free_part(result.motion.coefficients))
    return np.concatenate([free, np.log([result.a1, result.a2])])


def _at(z):
    return evaluate(z[: SPACE.n_free], np.exp(z[SPACE.n_free :]))


def _gradient(z, h=1e-5):
    """Central differences of the RMS force of the independent evaluation over
    z = (free, log a)."""
    rows = []
    for k in range(z.size):
        step = np.zeros_like(z)
        step[k] = h
        rows.append((_at(z + step)[0] - _at(z - step)[0]) / (2 * h))
    return np.array(rows)


@pytest.mark.slow
def test_the_codesign_is_a_stationary_point():
    """Within the bounds alone (the stroke ratio inactive), the mounts run to their upper
    bounds and the motion is stationary: the independent RMS force's gradient in the free
    control points vanishes (against its size at the sequential design's motion), and in
    the mounts it points outward (non-negative multipliers of the upper bounds)."""
    result = jboom.codesign_mounting(PROBLEM, objective="rms")
    assert result.converged and result.improved
    assert set(result.design.active_constraints) == {"a1_max", "a2_max"}
    n = SPACE.n_free
    gradient = _gradient(_variables(result))
    start = _gradient(_variables(result.sequential))
    assert np.linalg.norm(start[:n]) > 1e-2 * np.linalg.norm(start)
    assert np.linalg.norm(gradient[:n]) <= 1e-5 * np.linalg.norm(start[:n])
    assert np.all(gradient[n:] < 0)


@pytest.mark.slow
def test_the_codesign_is_never_worse_and_meets_the_limits(codesign):
    seq = codesign.sequential
    got = evaluate(SPACE.free_part(codesign.motion.coefficients), (codesign.a1, codesign.a2))
    before = evaluate(SPACE.free_part(seq.motion.coefficients), (seq.a1, seq.a2))
    assert got[0] <= before[0]
    assert codesign.objective_value == pytest.approx(got[0], rel=1e-6)
    assert codesign.sequential_value == pytest.approx(before[0], rel=1e-6)
    assert codesign.gain == pytest.approx(1 - got[0] / before[0], abs=1e-6)
    # the limits, independently: length, stroke ratio, sin psi, the bounds
    assert got[2] <= LIMITS["max_length"] * (1 + 1e-9)
    assert got[2] / got[1] <= 2.0 * (1 + 1e-9)
    assert got[3] >= 0.05
    assert 0.2 <= codesign.a1 <= 2.0 and 0.2 <= codesign.a2 <= 2.0
    # the motion keeps the problem's ends (rest to rest, 45 -> 85 deg)
    motion = codesign.motion
    np.testing.assert_allclose(motion(np.array([0.0, 1.0])), np.deg2rad([45.0, 85.0]))
    np.testing.assert_allclose(motion(np.array([0.0, 1.0]), 1), 0.0, atol=1e-12)
    summary = codesign.summary()
    assert summary["codesign"] is True and summary["sequential"]["a1"] == seq.a1
    assert summary["torque_criterion"] >= summary["sequential"]["torque_criterion"]


@pytest.mark.slow
def test_jboom_design_codesign_writes_the_folder(tmp_path):
    out = tmp_path / "out"
    args = ["design", "--codesign", "--objective", "rms", "--max-length", "1.2"]
    args += ["--n-control", "8", "--json", "--out", str(out), "--no-plots"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    for key in ("a1", "a2", "peak_force", "rms_force", "peak_power", "stroke_ratio"):
        assert key in summary and key in summary["sequential"]
    for key in ("torque_criterion", "criterion", "rms_torque", "gain"):
        assert key in summary
    assert summary["objective_value"] <= summary["sequential"]["objective_value"]
    assert json.loads((out / "config.json").read_text())["codesign"] is True
    with np.load(out / "arrays.npz") as arrays:
        names = set(arrays.files)
    assert {"alpha", "alpha_sequential", "rod_force", "rod_force_sequential"} <= names


BAD = [
    ({"objective": "speed"}, "the co-design's objective must be one of"),
    ({"torque_weight": -1.0}, "torque_weight must be a finite number >= 0"),
    ({"a1_bounds": (1.0, 0.5)}, "a1_bounds: LO=1 m must be below HI=0.5 m"),
    ({"max_stroke_ratio": 1.0}, "max_stroke_ratio must exceed 1"),
]


@pytest.mark.parametrize("options,message", BAD)
def test_bad_input_is_a_parameter_error(options, message):
    with pytest.raises(jboom.ParameterError, match=message):
        jboom.codesign_mounting(PROBLEM, **options)


CLI_BAD = [
    (["--codesign", "--objective", "speed"], "the co-design's objective must be one of"),
    (["--codesign", "--stiffness-range", "1e5", "1e6"], "drop --stiffness-range"),
    (["--torque-weight", "1"], "give --codesign"),
    (["--codesign", "--a1-bounds", "1", "0.5"], "a1_bounds: LO=1 m must be below HI=0.5 m"),
]


@pytest.mark.parametrize("args,message", CLI_BAD)
def test_bad_cli_input_writes_nothing(tmp_path, args, message):
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["design", *args, "--out", str(out)])
    assert result.exit_code != 0
    assert message in result.output
    assert not out.exists()
