"""`jboom optimize` with constraints (--zero-residual, --max-speed, --max-torque,
--max-rod-force, and the same keys in a configuration file): the JSON's violations, the written
arrays against the bounds, infeasible and bad input (non-zero exit, no output)."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from jboom.cli import main


def _invoke(tmp_path, *args):
    out = tmp_path / "out"
    result = CliRunner().invoke(
        main, ["optimize", *args, "--json", "--no-plots", "--out", str(out)]
    )
    return result, out


@pytest.mark.heavy
def test_zero_residual_run_matches_the_slsqp_reference(tmp_path):
    result, out = _invoke(
        tmp_path, "--zero-residual", "--stiffness", "1e5", "--frame-start", "equilibrium"
    )
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    # tests/test_constraints.py's Reference (scipy B-spline, DOP853 with the variational
    # equations at rtol 1e-13, SLSQP) for this case, c = 1e5, T = 1 s: 50746.76575814846 N m.
    assert summary["criterion"] == pytest.approx(50746.76575814846, rel=1e-7)
    assert summary["constraints"]["zero_residual"] is True
    assert summary["constraints_satisfied"] is True
    assert summary["violation"]["residual_amplitude"] <= np.rad2deg(1e-9)
    # The written simulation (adaptive Dopri8, rtol 1e-10) ends at rest in equilibrium too.
    assert summary["residual_amplitude"] <= np.rad2deg(1e-8)


@pytest.mark.slow
def test_speed_bound_run_respects_the_bound(tmp_path):
    config = tmp_path / "run.toml"
    config.write_text("max_speed = 50.0\nn_control = 16\n")
    result, out = _invoke(tmp_path, "--config", str(config))
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["constraints"]["max_speed"] == 50.0
    assert summary["violation"]["speed"] <= 50.0 * 1e-3
    with np.load(out / "arrays.npz") as arrays:
        peak = np.rad2deg(np.max(np.abs(arrays["alpha_dot"])))
    assert 50.0 * (1 - 1e-6) <= peak <= 50.0 * (1 + 1e-3)  # the bound binds


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--max-speed", "30"), "mean speed"),
        (("--max-torque", "1000"), "holds the boom"),
        (("--max-rod-force", "100"), "holds the boom"),
        (("--max-speed", "-5"), "max_speed must be a positive bound in deg/s"),
        (("--max-torque", "0"), "max_torque must be a positive bound"),
        (("--zero-residual", "--mode", "cylinder"), "boom-mode constraint"),
        (("--constraint-method", "sqp", "--max-speed", "50"), "zero-residual condition alone"),
        (("--constraint-method", "newton", "--zero-residual"), "Invalid value"),
    ],
)
def test_infeasible_or_bad_constraints_fail_without_output(tmp_path, args, message):
    result, out = _invoke(tmp_path, *args)
    assert result.exit_code != 0
    assert message in result.output
    assert not out.exists()


def test_bad_zero_residual_in_config_file(tmp_path):
    config = tmp_path / "run.json"
    config.write_text(json.dumps({"zero_residual": "yes"}))
    result, out = _invoke(tmp_path, "--config", str(config))
    assert result.exit_code != 0
    assert "zero_residual must be true or false" in result.output
    assert not out.exists()


@pytest.mark.slow
def test_zero_residual_auto_takes_sqp_and_agrees_with_the_augmented_lagrangian(tmp_path):
    common = ("--zero-residual", "--stiffness", "1e5", "--frame-start", "equilibrium")
    summaries = {}
    for method in ("auto", "augmented_lagrangian"):
        result, _ = _invoke(
            tmp_path / method, *common, "--n-control", "12", "--constraint-method", method
        )
        assert result.exit_code == 0, result.output
        summaries[method] = json.loads(result.stdout)
    assert summaries["auto"]["constraint_method"] == "sqp"
    assert summaries["augmented_lagrangian"]["constraint_method"] == "augmented_lagrangian"
    for summary in summaries.values():
        assert summary["constraints_satisfied"] is True
        assert summary["violation"]["residual_amplitude"] <= np.rad2deg(1e-9)
    assert summaries["auto"]["criterion"] == pytest.approx(
        summaries["augmented_lagrangian"]["criterion"], rel=1e-9
    )


def test_bad_constraint_method_in_config_file(tmp_path):
    config = tmp_path / "run.json"
    config.write_text(json.dumps({"zero_residual": True, "constraint_method": "ipopt"}))
    result, out = _invoke(tmp_path, "--config", str(config))
    assert result.exit_code != 0
    assert "constraint_method must be one of" in result.output
    assert not out.exists()
