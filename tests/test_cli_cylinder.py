"""`jboom optimize --mode cylinder`: the commanded psi(t) in the arrays, the summary's keys and
terminal violation, the criterion against the converged CasADi reference, and bad input
(clear error, exit != 0, nothing written)."""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.interpolate import BSpline

import jboom
from jboom._motion.bspline import clamped_knots
from jboom.cli import main

#: Converged CasADi optimum of the cylinder-mode problem, T = 1 s, paper values
#: (docs/cylinder-mode.md).
CONVERGED_T1 = 50442.1220823


@pytest.fixture(scope="module")
def cylinder_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "cylinder"
    result = CliRunner().invoke(
        main, ["optimize", "--mode", "cylinder", "--json", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout), out


@pytest.mark.slow
def test_cylinder_summary(cylinder_run):
    summary, _ = cylinder_run
    assert summary["mode"] == "cylinder"
    assert summary["frame_start"] == "equilibrium"
    assert summary["converged"] is True
    assert summary["criterion_name"] == "rms_torque"
    np.testing.assert_allclose(summary["criterion"], CONVERGED_T1, rtol=1e-5)
    np.testing.assert_allclose(summary["rms_torque"], CONVERGED_T1, rtol=1e-5)
    assert summary["terminal_violation"] <= 1e-9
    # The command, run open-loop through the coupled simulation, ends at rest on target.
    assert summary["residual_amplitude"] < 1e-6
    assert abs(summary["alpha_end_error"]) < 1e-6
    assert summary["alpha_min"] == pytest.approx(45.0, abs=1e-6)
    assert summary["alpha_max"] == pytest.approx(85.0, abs=1e-6)


@pytest.mark.slow
def test_cylinder_arrays_hold_the_command(cylinder_run):
    summary, out = cylinder_run
    names = {p.name for p in out.iterdir()}
    assert {"summary.json", "config.json", "provenance.json", "arrays.npz", "overview.png"} <= names
    config = json.loads((out / "config.json").read_text())
    assert config["mode"] == "cylinder"
    arrays = np.load(out / "arrays.npz")
    # psi is what the cylinder is commanded: the command spline (evaluated by scipy) on the
    # saved times; alpha and the frame are what results from it.
    command = arrays["command_control_points"]
    spline = BSpline(clamped_knots(command.size, 5), command, 5)
    np.testing.assert_allclose(arrays["psi"], spline(arrays["t"] / arrays["t"][-1]), atol=1e-7)
    np.testing.assert_allclose(arrays["psi"], arrays["alpha"] - arrays["phi"], atol=1e-12)
    t, torque = arrays["t"], arrays["torque"]
    rms = np.sqrt(np.trapezoid(torque**2, t) / t[-1])
    assert rms == pytest.approx(summary["rms_torque"], rel=1e-5)
    assert arrays["command_control_points"].size > arrays["control_points"].size


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--mode", "sideways"], "sideways"),
        (["--mode", "cylinder", "--frame-start", "zero"], "frame_start"),
        (["--mode", "cylinder", "--stiffness", "5e3"], "c=5000 N/m"),
    ],
)
def test_cylinder_bad_input(tmp_path, args, message):
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["optimize", *args, "--out", str(out)])
    assert result.exit_code != 0
    assert message in result.output
    assert not out.exists()


def test_cylinder_mode_from_config_file(tmp_path):
    config = tmp_path / "run.toml"
    config.write_text('mode = "cylinder"\nframe_start = "zero"\n')
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["optimize", "--config", str(config), "--out", str(out)])
    assert result.exit_code != 0
    assert "frame_start" in result.output
    assert not out.exists()


@pytest.mark.slow
def test_cylinder_monotone_long_move(tmp_path):
    """--monotone in cylinder mode: the boom's angle never passes 85 deg on the 5 s move (it
    overshoots by 2.4 deg without, tests/test_cylinder.py), while the summary shows the
    cylinder reversing against the frame's oscillation."""
    out = tmp_path / "mono"
    args = ["optimize", "--mode", "cylinder", "--monotone", "--duration", "5", "--no-plots"]
    result = CliRunner().invoke(main, [*args, "--json", "--out", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["monotone"] is True and summary["mode"] == "cylinder"
    assert summary["overshoot"] <= 1e-10  # degrees: round-off of the sampled motion
    assert summary["alpha_max"] <= 85.0 + 1e-10
    assert summary["terminal_residual_amplitude"] <= 1e-7
    assert summary["psi_reversal"] > 0.1
    assert json.loads((out / "config.json").read_text())["monotone"] is True


@pytest.mark.parametrize("ends", ["rest", "smooth"])
@pytest.mark.parametrize("monotone", [False, True])
def test_cylinder_default_space_keeps_ends_and_monotone(ends, monotone):
    """Without --n-control cylinder mode resolves the frame's frequency (79 control points for
    T = 1 s at the paper's stiffness: 3 knot intervals per period plus 15) with the ends and
    monotone asked for."""
    config = jboom.Problem(
        mode="cylinder", n_control=None, frame_start="equilibrium", ends=ends, monotone=monotone
    )
    space = config.space()
    assert (space.n_control, space.ends, space.monotone) == (79, ends, monotone)
