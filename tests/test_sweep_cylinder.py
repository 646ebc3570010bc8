"""Cylinder mode in a sweep (`mode` as a group axis, or fixed) and the boolean group options
as lists on the command line (`--monotone false,true`).

A cylinder-mode point is solved as `jboom optimize --mode cylinder` solves it (the boom-mode
problem with the frame's terminal condition, the frame starting in equilibrium); each point
of a sweep equals that independent, unbatched run in its criterion to 1e-9 relative."""

import dataclasses
import math

import numpy as np
import pytest
from click.testing import CliRunner
from test_sweep_options import _assert_equals_single

import jboom
from jboom._io.dataset import build_dataset, load_sweep
from jboom._io.sweep_plot import categorical_dims, sweep_figure
from jboom._studies.batch import PointResult
from jboom._studies.status import PointStatus
from jboom._studies.sweep import SweepConfig
from jboom.cli import main
from jboom.cli._common import command_values

# -- the grid and its groups (no compilation) ------------------------------------------------


def _default_cylinder_n_control(stiffness: float, duration: float) -> int:
    """The cylinder mode's default control points of alpha, from the paper's values: 3 knot
    intervals per period of the frame's boom-held oscillation sqrt(c l2^2 / J2), J2 = m2 l2^2 / 3,
    at least 15, plus 15 intervals, plus the quintic's 5 (docs/cylinder-mode.md)."""
    m2, l2 = 100.0, 2.0
    omega = math.sqrt(stiffness * l2**2 / (m2 * l2**2 / 3))
    periods = duration * omega / (2 * math.pi)
    return max(15, math.ceil(3 * periods)) + 15 + 5


def test_mode_is_a_group_axis_with_the_cylinder_modes_defaults():
    config = SweepConfig.from_mapping({"stiffness": "2e5,5e5", "mode": "boom,cylinder"})
    assert [a.name for a in config.axes] == ["stiffness", "mode"]
    assert config.axes[1].values.tolist() == ["boom", "cylinder"]
    boom, cylinder = config.groups
    assert boom.values == {"mode": "boom"} and cylinder.values == {"mode": "cylinder"}
    assert boom.index.tolist() == [0, 2] and cylinder.index.tolist() == [1, 3]
    # boom mode: the sweep's defaults, no constraints
    assert boom.problem.frame_start == "zero" and config.constraints(boom) is None
    assert config.space(boom).n_control == 20
    # cylinder mode: the frame from equilibrium, its terminal condition, and the default
    # resolution of the group's stiffest point (one compiled program for both stiffnesses)
    assert cylinder.problem.frame_start == "equilibrium"
    constraints = config.constraints(cylinder)
    assert constraints.zero_residual and not constraints.bounds
    assert constraints.resolved_method(config.criterion(cylinder)) == "sqp"
    assert config.space(cylinder).n_control == _default_cylinder_n_control(5e5, 1.0) == 79
    assert config.constrained["zero_residual"]
    # the duration counts too: the longest one of the group
    longer = SweepConfig.from_mapping({"duration": "1,3", "mode": "cylinder"})
    assert longer.space().n_control == _default_cylinder_n_control(5e5, 3.0) == 196


def test_a_fixed_cylinder_mode_keeps_a_given_n_control_and_its_options():
    config = SweepConfig.from_mapping(
        {"stiffness": "2e5,5e5", "mode": "cylinder", "n_control": 24, "ends": "rest,smooth"}
    )
    assert len(config.groups) == 2
    space = config.space(config.groups[1])
    assert (space.n_control, space.ends) == (24, "smooth")
    assert config.to_dict()["fixed"]["mode"] == "cylinder"


def test_the_constraint_method_reaches_the_cylinder_modes_terminal_condition():
    problem = jboom.Problem(mode="cylinder", constraint_method="augmented_lagrangian")
    constraints = problem.constraints()
    assert constraints.zero_residual and constraints.method == "augmented_lagrangian"
    assert jboom.Problem().constraints() is None


@pytest.mark.parametrize(
    ("values", "message"),
    [
        (
            {"stiffness": "2e5,5e5", "mode": "boom,cylinder", "frame_start": "zero"},
            "in the group {'mode': 'cylinder'}: cylinder mode starts the frame at rest",
        ),
        (
            {"stiffness": "5e5,1.05e4", "mode": "boom,cylinder"},
            "in the group {'mode': 'cylinder'}: at grid point {'stiffness': 10500.0}: "
            "stiffness c=10500 N/m is too soft for cylinder mode",
        ),
        (
            {"stiffness": "2e5,5e5", "mode": "boom,cylinder", "zero_residual": True},
            "zero_residual is a boom-mode constraint",
        ),
        (
            {"stiffness": "2e5,5e5", "mode": "boom,cylinder", "max_torque": 1e5},
            "max_torque is a boom-mode constraint",
        ),
        ({"stiffness": "2e5,5e5", "mode": "boom,crane"}, "mode: 'crane' is not one of"),
    ],
)
def test_an_axis_invalid_for_the_cylinder_group_is_refused(values, message):
    with pytest.raises(jboom.ParameterError) as error:
        SweepConfig.from_mapping(values)
    assert message in str(error.value)


def test_a_soft_base_is_refused_by_the_cylinder_problem_itself():
    with pytest.raises(jboom.ParameterError, match="too soft for cylinder mode"):
        jboom.Problem(mode="cylinder", stiffness=1.05e4)
    jboom.Problem(stiffness=1.05e4)  # boom mode has no such condition


# -- booleans as lists on the command line ---------------------------------------------------


def _sweep_values(*args):
    """The values `jboom sweep` reads from `args` (or the error it prints)."""
    captured = {}

    def record(config_file, out, overwrite, as_json, no_progress, strict, **options):
        captured["values"] = command_values(None, options, "sweep")

    from jboom.cli import sweep as sweep_module

    command = sweep_module.sweep
    callback, command.callback = command.callback, record
    try:
        result = CliRunner().invoke(main, ["sweep", *args])
    finally:
        command.callback = callback
    return captured.get("values"), result


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--monotone"], True),
        (["--monotone", "--stiffness", "1e5,2e5"], True),
        (["--no-monotone"], False),
        (["--monotone", "false"], False),
        (["--monotone", "TRUE"], True),
        (["--monotone", "false,true"], "false,true"),
    ],
)
def test_monotone_is_a_flag_or_a_list(args, expected):
    values, result = _sweep_values(*args)
    assert result.exit_code == 0, result.output
    assert values["monotone"] == expected


def test_a_boolean_list_on_the_command_line_gives_one_group_each():
    values, _ = _sweep_values("--monotone", "false,true", "--zero-residual", "true,false")
    values["stiffness"] = "2e5,5e5"
    config = SweepConfig.from_mapping(values)
    assert [a.name for a in config.axes] == ["monotone", "zero_residual", "stiffness"]
    assert config.axes[1].values.tolist() == [True, False]
    assert len(config.groups) == 4
    assert config.groups[1].values == {"monotone": False, "zero_residual": False}
    assert config.space(config.groups[2]).monotone


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--monotone", "false,true", "--no-monotone"],
            "option --monotone/--no-monotone is given twice (--monotone false,true, then "
            "--no-monotone)",
        ),
        (["--monotone", "maybe"], "expected true, false or a list false,true, got 'maybe'"),
        (["--monotone", "true,true"], "monotone: repeated value(s)"),
    ],
)
def test_a_bad_boolean_is_refused_before_anything_runs(tmp_path, args, message):
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["sweep", "--stiffness", "1e5,2e5", *args, "--out", str(out)])
    assert result.exit_code != 0
    assert message in result.output
    assert not out.exists()


# -- the dataset and the figure of a mode axis (synthetic fields) ----------------------------


def _synthetic_dataset():
    config = SweepConfig.from_mapping({"stiffness": "2e5,5e5,1e6", "mode": "boom,cylinder"})
    n = config.n_points
    fields = {f.name: np.linspace(1.0, 2.0, n) for f in dataclasses.fields(PointResult)}
    fields.update(
        status=np.zeros(n, dtype=int),
        frame_ok=np.ones(n, dtype=bool),
        geometry_ok=np.ones(n, dtype=bool),
        feasible=np.ones(n, dtype=bool),
        infeasible_reason=np.full(n, ""),
        coefficients=np.zeros((n, 20)),
    )
    codes = np.zeros(n, dtype=int)
    return config, build_dataset(config, fields, codes, PointStatus, {"command": ["jboom"]})


def test_the_mode_coordinate_is_labelled_by_value():
    config, ds = _synthetic_dataset()
    assert ds["criterion"].dims == ("stiffness", "mode")
    assert ds["mode"].values.tolist() == ["boom", "cylinder"]
    assert ds["mode"].attrs["categorical"] == "true" and "units" not in ds["mode"].attrs
    assert ds.attrs["mode"] == "swept (coordinate mode)"
    assert ds.attrs["frame_start"] == "mode=boom: zero; mode=cylinder: equilibrium"
    assert ds.attrs["groups"] == 2 and "mode" in ds.attrs["groups_comment"]
    # each point's control points: the boom group's 20, the cylinder group's for 1e6 N/m
    cylinder = _default_cylinder_n_control(1e6, 1.0)
    assert ds["n_control"].sel(mode="boom").values.tolist() == [20] * 3
    assert ds["n_control"].sel(mode="cylinder").values.tolist() == [cylinder] * 3
    assert "constraint_residual" in ds and "feasible" in ds  # the terminal condition's


def test_plot_draws_one_curve_per_mode():
    _, ds = _synthetic_dataset()
    assert categorical_dims(ds) == ["mode"]
    figure = sweep_figure(ds, ["criterion"])
    labels = [line.get_label() for line in figure.axes[0].get_lines()]
    assert labels == ["mode = boom", "mode = cylinder"]


# -- a mixed sweep against jboom optimize (compiled programs: slow) --------------------------

STIFFNESSES = (2e5, 5e5)
N_CONTROL = 20


@pytest.mark.slow
def test_a_mixed_sweep_equals_jboom_optimize_in_both_modes(tmp_path):
    """`jboom sweep --mode boom,cylinder` over two stiffnesses: two groups, every point `ok`;
    each cylinder-mode point equals `jboom optimize --mode cylinder` with the same options
    (criterion to 1e-9 relative, control points of alpha to 1e-7 deg) and ends with the frame
    at rest; a boom-mode point equals `jboom optimize`; `jboom plot` draws both modes."""
    out = tmp_path / "mixed"
    args = ["sweep", "--mode", "boom,cylinder", "--stiffness", ",".join(map(str, STIFFNESSES))]
    args += ["--n-control", str(N_CONTROL), "--chunk-size", "2", "--no-progress"]
    result = CliRunner().invoke(main, [*args, "--out", str(out)])
    assert result.exit_code == 0, result.output
    ds = load_sweep(out)
    assert ds.attrs["groups"] == 2 and ds["mode"].values.tolist() == ["boom", "cylinder"]
    assert np.all(ds["status"].values == PointStatus.OK)
    runs = [("cylinder", c) for c in STIFFNESSES] + [("boom", STIFFNESSES[1])]
    for mode, stiffness in runs:
        run = jboom.optimize(jboom.Problem(mode=mode, stiffness=stiffness, n_control=N_CONTROL))
        _assert_equals_single(ds, {"mode": mode, "stiffness": stiffness}, run)
    cylinder = ds.sel(mode="cylinder")
    # the frame's terminal condition, within the solver's tolerance (1e-9 static deflections)
    assert np.all(cylinder["constraint_violation"].values <= 1e-9)
    assert np.all(np.abs(cylinder["residual_amplitude"].values) < 1e-5)  # deg
    assert np.all(np.isnan(ds["constraint_residual"].sel(mode="boom").values))
    # the terminal condition has a price: the cylinder-mode optimum is above the boom mode's
    assert np.all(cylinder["criterion"].values > ds["criterion"].sel(mode="boom").values)
    target = tmp_path / "mixed.png"
    result = CliRunner().invoke(main, ["plot", str(out), "--out", str(target)])
    assert result.exit_code == 0, result.output
    assert target.stat().st_size > 1000
