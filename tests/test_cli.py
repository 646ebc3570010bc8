"""The command line: JSON summary, written files, bad input (clear error, exit != 0, nothing
written)."""

import json
import types

import numpy as np
import pytest
from click.testing import CliRunner

import jboom
from jboom.cli import main

REQUIRED_KEYS = {
    "rms_torque",
    "peak_torque",
    "duration",
    "converged",
    "iterations",
    "alpha_min",
    "alpha_max",
    "phi_min",
    "phi_max",
}


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "paper"
    result = CliRunner().invoke(main, ["optimize", "--json", "--out", str(out)])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout), out


def test_json_summary_has_the_documented_keys(paper_run):
    summary, _ = paper_run
    assert REQUIRED_KEYS <= set(summary)
    assert summary["converged"] is True
    assert summary["duration"] == 1.0
    assert summary["alpha_min"] == pytest.approx(45.0, abs=1e-9)
    assert summary["alpha_max"] == pytest.approx(85.0, abs=1e-9)
    # The design notes' reference value (solve_bvp at tol 1e-10): 50442.08 N m.
    assert summary["rms_torque"] == pytest.approx(50442.08, abs=0.01)
    assert summary["peak_torque"] >= summary["rms_torque"]
    assert summary["phi_min"] < 0 < summary["phi_max"]


def test_output_folder_holds_arrays_config_provenance_figure(paper_run):
    summary, out = paper_run
    names = {p.name for p in out.iterdir()}
    assert {"summary.json", "config.json", "provenance.json", "arrays.npz", "overview.png"} <= names
    config = json.loads((out / "config.json").read_text())
    assert config["stiffness"] == 5e5 and config["frame_start"] == "zero"
    provenance = json.loads((out / "provenance.json").read_text())
    assert provenance["packages"]["jax"] and "git_revision" in provenance
    arrays = np.load(out / "arrays.npz")
    t, torque = arrays["t"], arrays["torque"]
    rms = np.sqrt(np.trapezoid(torque**2, t) / t[-1])
    assert rms == pytest.approx(summary["rms_torque"], rel=1e-5)
    np.testing.assert_allclose(arrays["psi"], arrays["alpha"] - arrays["phi"], atol=1e-15)
    assert (out / "overview.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_options_and_config_file(tmp_path):
    config = tmp_path / "case.toml"
    config.write_text("duration = 3.0\nn_control = 16\nframe_start = 'equilibrium'\n")
    out = tmp_path / "out"
    args = ["optimize", "--config", str(config), "--alpha-end", "80", "--no-plots"]
    result = CliRunner().invoke(main, [*args, "--json", "--out", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["duration"] == 3.0 and summary["frame_start"] == "equilibrium"
    # A slow move overshoots the target a little (the paper's remark); it ends exactly there.
    assert summary["alpha_max"] >= 80.0
    alpha = np.load(out / "arrays.npz")["alpha"]
    assert np.rad2deg(alpha[-1]) == pytest.approx(80.0, abs=1e-12)
    assert json.loads((out / "config.json").read_text())["n_control"] == 16
    assert not (out / "overview.png").exists()


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--payload-mass", "-5"], "payload_mass"),
        (["--boom-mass", "0"], "boom_mass"),
        (["--boom-length", "-4"], "boom_length"),
        (["--stiffness", "0"], "stiffness"),
        (["--duration", "0"], "duration"),
        (["--alpha-start", "60", "--alpha-end", "60"], "equal"),
        (["--n-control", "4"], "n_control"),
        (["--stiffness", "nan"], "finite"),
        (["--boom-mount", "0"], "boom_mount"),
        (["--alpha-start", "-10", "--alpha-end", "190"], "singular"),
        (["--alpha-end=-30"], "psi reaches -27.98"),
        (["--max-iterations", "0"], "max_iterations"),
    ],
)
def test_bad_input_fails_clearly_and_writes_nothing(tmp_path, args, needle):
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["optimize", *args, "--out", str(out), "--no-plots"])
    assert result.exit_code != 0
    assert needle in result.output
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # no partial staging folder either


def test_the_step_limit_of_a_run_is_sized_from_the_problem():
    """A stiff base needs more adaptive steps than the default limit: the limit of a run's
    simulation allows twice the equal steps per period that the criterion's simulation takes
    (and four times the 16 per period of `jboom sweep`, which solves such a point)."""
    from jboom._studies.optimize_run import step_limit

    default = jboom.SimulationSettings().max_steps
    assert step_limit(jboom.BoomParameters(), 1.0) == default
    stiff = jboom.BoomParameters(stiffness=1e12)
    periods = float(jboom.frame_natural_frequency(stiff)) * 30.0 / (2 * np.pi)
    assert step_limit(stiff, 30.0) >= 40 * periods > 20 * default


def test_malformed_config_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    result = CliRunner().invoke(main, ["optimize", "--config", str(bad), "--out", "x"])
    assert result.exit_code != 0 and "malformed" in result.output
    unknown = tmp_path / "unknown.json"
    unknown.write_text('{"stifness": 1e6}')
    result = CliRunner().invoke(main, ["optimize", "--config", str(unknown), "--out", "x"])
    assert result.exit_code != 0 and "stifness" in result.output


def test_unconverged_run_is_an_error(tmp_path):
    out = tmp_path / "out"
    args = ["optimize", "--max-iterations", "1", "--gtol", "1e-30", "--out", str(out)]
    result = CliRunner().invoke(main, args)
    assert result.exit_code != 0 and "converge" in result.output
    assert not out.exists()


@pytest.mark.slow
def test_library_optimize_takes_the_problem_the_cli_takes(tmp_path):
    """`jboom.optimize(jboom.Problem(...))` is `jboom optimize` with the same options: the same
    summary, and the RMS torque of the Euler-Poisson optimum (design notes, solve_bvp)."""
    import jboom

    run = jboom.optimize(jboom.Problem(duration=3.0))
    assert run.result.converged
    np.testing.assert_allclose(run.summary["rms_torque"], 19675.11, rtol=1e-6)
    out = tmp_path / "out"
    done = CliRunner().invoke(
        main, ["optimize", "--duration", "3", "--json", "--no-plots", "--out", str(out)]
    )
    assert done.exit_code == 0, done.output
    cli = json.loads(done.output)
    for key in ("criterion", "rms_torque", "phi_min", "phi_max", "residual_amplitude"):
        np.testing.assert_allclose(run.summary[key], cli[key], rtol=1e-12)


def _lane(psi_deg):
    """A stand-in simulation: psi (rad) on equal times over 30 s."""
    psi = np.deg2rad(np.asarray(psi_deg, dtype=float))
    return types.SimpleNamespace(psi=psi, t=np.linspace(0.0, 30.0, psi.size))


def test_a_level_whose_optimum_and_check_leave_the_range_ends_the_run():
    """The automatic choice of n_control stops at a level whose optimum and that of its
    check both drive psi past 180 deg (finer levels converge to them): the error names psi's
    extreme, where it is, the two levels and the options that keep the motion in range. A
    level that leaves the range while its check does not (or the reverse) goes on."""
    from jboom._studies.optimize_run import _check_level_geometry
    from jboom._studies.refine import Check

    check = Check(20, 35, 0.4, {"alpha": 0.1}, 1e-10)
    out = _lane([45, 120, 269.973, 150, 85])
    back = _lane([45, 120, 200, 150, 85])
    inside = _lane([45, 120, 170, 150, 85])
    with pytest.raises(jboom.GeometryError) as error:
        _check_level_geometry(check, (out, back, out))
    message = str(error.value)
    assert "psi reaches 269.973 deg at t = 15 s" in message
    assert "with 20 control points (and that of its check with 35)" in message
    for option in ("--duration", "--monotone", "--max-speed", "--max-torque"):
        assert option in message
    _check_level_geometry(check, (out, inside, out))
    _check_level_geometry(check, (inside, out, inside))
    _check_level_geometry(check, (inside, inside, inside))


@pytest.mark.slow
def test_a_long_residual_weighted_move_that_leaves_psi_s_range_fails_at_its_first_level(tmp_path):
    """`--duration 30 --weight residual=1`: the optimum swings the boom past 180 deg at the
    first level and at its check; the run fails there (the error names those two levels),
    exits non-zero and writes nothing."""
    out = tmp_path / "out"
    args = ["optimize", "--duration", "30", "--weight", "residual=1", "--out", str(out)]
    result = CliRunner().invoke(main, [*args, "--no-plots"])
    assert result.exit_code == 1
    assert "eq. (3) is singular: the relative angle psi reaches" in result.output
    assert "with 20 control points (and that of its check with 35)" in result.output
    assert "Shorten the move (--duration)" in result.output and "--monotone" in result.output
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_a_residual_term_that_the_control_points_cannot_resolve_names_a_shorter_move():
    """Where the criterion has a residual term and the finest level allowed cannot place a
    knot interval per period of the frame, the accuracy error says so and names a shorter
    move; otherwise the generic advice alone."""
    from jboom._studies.optimize_run import _residual_advice
    from jboom._studies.refine import Check, refinement_failed

    long = jboom.Problem(duration=30.0, weights={"residual": 1.0}, monotone=True)
    advice = _residual_advice(long, long.parameters())
    period = 2 * np.pi / float(jboom.frame_natural_frequency(long.parameters()))
    assert f"frame's period ({period:.3g} s)" in advice
    assert f"about {int(np.ceil(30.0 / period))} over T = 30 s" in advice
    assert "more than the 97 that max_n_control = 200 allows" in advice
    assert "Shorten the move (--duration" in advice
    message = str(refinement_failed(Check(102, 199, 1.9, {}, 0.0), 1e-8, 200, advice))
    assert advice in message and message.endswith("nothing was written.")
    assert "Raise --max-n-control or loosen --rtol" in message
    for quiet in (
        long.replace(weights={"residual": 0.0, "torque": 1.0}),
        long.replace(duration=1.0),
    ):
        assert _residual_advice(quiet, quiet.parameters()) == ""
