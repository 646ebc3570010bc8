"""Constrained problems in `jboom sweep`: `zero_residual` and `constraint_method` split the grid
into groups, the bounds (`max_speed`, `max_torque`, `max_rod_force`) are numeric axes whose
values differ between the lanes of one compiled program (`jboom.solve_batch` with a
`MotionConstraints` of per-lane bounds). Each point equals `jboom.optimize` of the same problem
(an independent, unbatched solve) to 1e-9 relative in its criterion; a lane whose constraints
cannot be met is recorded `infeasible` with its reason, and the other lanes are untouched."""

import numpy as np
import pytest
from click.testing import CliRunner

import jboom
from jboom._io.dataset import load_sweep
from jboom._studies.status import (
    PointStatus,
    constrained_status,
    infeasible_reasons,
    mask_failed,
)
from jboom._studies.sweep import SweepConfig, run_sweep
from jboom.cli import main

SMALL = {"n_control": 12, "duration": 1.0}

# -- the grid, its groups and the constraints of each (no compilation) ----------------------


def test_zero_residual_is_a_group_and_the_bounds_are_lanes():
    config = SweepConfig.from_mapping(
        {
            "zero_residual": [False, True],
            "max_speed": "60,90",
            "max_torque": 9e4,
            "stiffness": "1e6,4e6",
            **SMALL,
        }
    )
    assert [a.name for a in config.axes] == ["zero_residual", "max_speed", "stiffness"]
    assert len(config.groups) == 2
    assert [g.values for g in config.groups] == [{"zero_residual": False}, {"zero_residual": True}]
    assert config.constrained == {
        "zero_residual": True,
        "max_speed": True,
        "max_torque": True,
        "max_rod_force": False,
    }
    for group in config.groups:
        constraints = config.constraints(group)
        assert constraints.zero_residual == group.values["zero_residual"]
        lanes = config.lane_values(group.index)
        # per-lane bounds in SI units: a swept one per point, a fixed one shared
        np.testing.assert_allclose(constraints.max_speed, np.deg2rad(lanes["max_speed"]))
        assert float(constraints.max_torque) == 9e4 and np.ndim(constraints.max_torque) == 0
        assert constraints.max_rod_force is None
        # one static simulation for the group: 40 steps per period of its stiffest point,
        # a whole number per knot interval (as jboom optimize sizes it for that point)
        stiffest = config.groups[0].problem.replace(stiffness=4e6)
        single = jboom.constraint_simulation(
            stiffest.parameters(), 1.0, stiffest.space()
        ).fixed_steps
        assert constraints.simulation.fixed_steps == single
        assert single % stiffest.space().n_intervals == 0


def test_a_sweep_without_constraints_has_none():
    config = SweepConfig.from_mapping({"stiffness": "1e6,4e6", **SMALL})
    assert config.constraints() is None
    assert not any(config.constrained.values())


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--zero-residual", "--constraint-method", "sqp", "--weight", "residual=0,1"],
            "method='sqp' need a criterion without a simulated term",
        ),
        (["--max-torque", "0,9e4"], "max_torque: value 0"),
        (["--zero-residual", "--constraint-method", "sqp", "--max-speed", "60"], "sqp"),
    ],
)
def test_bad_constraints_are_refused_before_anything_runs(tmp_path, args, message):
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["sweep", "--stiffness", "1e6,4e6", *args, "--out", str(out)])
    assert result.exit_code == 1, result.output
    assert message in result.output
    assert not out.exists()


# -- status and reasons of constrained points (NumPy) ----------------------------------------


def _constrained_fields(n):
    fields = {
        "status": np.zeros(n, dtype=int),
        "frame_ok": np.ones(n, dtype=bool),
        "geometry_ok": np.ones(n, dtype=bool),
        "feasible": np.ones(n, dtype=bool),
        "criterion": np.linspace(1.0, 2.0, n),
        "peak_torque": np.linspace(3.0, 4.0, n),
        "constraint_violation": np.zeros(n),
        "constraint_residual": np.full(n, np.nan),
        "speed_excess": np.full(n, np.nan),
        "torque_excess": np.zeros(n),
        "rod_force_excess": np.full(n, np.nan),
    }
    return fields


def test_an_exhausted_augmented_lagrangian_that_violates_is_infeasible():
    fields = _constrained_fields(4)
    # 0 ok; 1 outer iterations ran out, violation above ctol; 2 met on the constraint grid,
    # exceeding between its points; 3 out of inner iterations but feasible
    fields["status"][:] = [0, 1, 0, 1]
    fields["feasible"][:] = [True, False, False, True]
    fields["constraint_violation"][:] = [0.0, 0.57, 1e-10, 1e-10]
    fields["torque_excess"][:] = [0.0, 2.5e4, 200.0, 0.0]
    codes = constrained_status(fields)
    assert codes.tolist() == [
        PointStatus.OK,
        PointStatus.INFEASIBLE,
        PointStatus.INFEASIBLE,
        PointStatus.MAX_ITERATIONS,
    ]
    reasons = infeasible_reasons(fields, codes, 1e-9)
    assert reasons[0] == "" and reasons[3] == ""
    assert (
        reasons[1] == "scaled violation 0.57 > ctol 1e-09; torque exceeds its bound by 2.5e+04 N m"
    )
    assert reasons[2] == "torque exceeds its bound by 200 N m"
    masked = mask_failed(fields, codes)
    # NaN only in the infeasible points' criterion: their other values are the motion's
    assert np.isnan(masked["criterion"]).tolist() == [False, True, True, False]
    np.testing.assert_array_equal(masked["peak_torque"], fields["peak_torque"])


def test_a_violated_zero_residual_names_its_amplitude_in_degrees():
    fields = _constrained_fields(1)
    fields.update(
        status=np.ones(1, dtype=int),
        feasible=np.zeros(1, dtype=bool),
        constraint_violation=np.array([1e-3]),
        constraint_residual=np.array([np.deg2rad(2e-3)]),
        torque_excess=np.full(1, np.nan),
    )
    codes = constrained_status(fields)
    assert codes.tolist() == [PointStatus.INFEASIBLE]
    reason = infeasible_reasons(fields, codes, 1e-9)[0]
    assert reason == "scaled violation 0.001 > ctol 1e-09; residual amplitude 0.002 deg"


# -- sweeps against jboom.optimize (compiled programs: slow) ---------------------------------


def _single(**values):
    return jboom.optimize(jboom.Problem(**{**SMALL, **values}))


def _assert_equals_single(ds, point, run):
    """The sweep's point equals `jboom.optimize`'s run: criterion to 1e-9 relative, control
    points to 1e-7 deg."""
    sweep = ds.sel(point)
    assert float(sweep["criterion"]) == pytest.approx(run.summary["criterion"], rel=1e-9)
    np.testing.assert_allclose(
        sweep["control_points"].values,
        np.rad2deg(np.asarray(run.result.motion.coefficients)),
        rtol=0,
        atol=1e-7,
    )


@pytest.fixture(scope="module")
def zero_residual(tmp_path_factory):
    """With and without the zero-residual condition (SQP) over two stiffnesses: two groups
    of two lanes."""
    out = tmp_path_factory.mktemp("sweep") / "zero_residual"
    config = SweepConfig.from_mapping(
        {"zero_residual": [False, True], "stiffness": "1e6,4e6", "chunk_size": 2, **SMALL}
    )
    summary = run_sweep(config, out, progress=False)
    return config, summary, load_sweep(out)


@pytest.mark.slow
@pytest.mark.parametrize("stiffness", [1e6, 4e6])
def test_zero_residual_points_equal_jboom_optimize(zero_residual, stiffness):
    config, summary, ds = zero_residual
    assert summary["ok"] == 4 and len(config.groups) == 2
    point = {"zero_residual": "true", "stiffness": stiffness}
    _assert_equals_single(ds, point, _single(stiffness=stiffness, zero_residual=True))


@pytest.mark.slow
def test_the_zero_residual_dataset_holds_the_remaining_amplitude(zero_residual):
    config, summary, ds = zero_residual
    assert ds["constraint_residual"].attrs["units"] == "degree"
    # A_res <= ctol d (d = S / (c l2^2), the static deflection), in degrees
    params = config.batch(config.groups[1].index)[0]
    d = np.rad2deg(np.asarray(params.static_moment / params.frame_spring_stiffness))
    constrained = ds.sel(zero_residual="true")
    assert np.all(constrained["constraint_residual"].values <= 1e-9 * d)
    assert np.all(constrained["constraint_violation"].values <= 1e-9)
    # the frame's response to each optimum (its own integration) is at rest too
    assert np.all(constrained["residual_amplitude"].values < 1e-6 * d)
    # the group without the condition: nothing to measure, nothing violated
    free = ds.sel(zero_residual="false")
    assert np.all(np.isnan(free["constraint_residual"].values))
    assert np.all(np.isnan(free["constraint_violation"].values))
    assert np.all(free["residual_amplitude"].values > 1e-3 * d)
    assert ds["feasible"].values.ravel().tolist() == [1, 1, 1, 1]
    assert ds["infeasible_reason"].values.ravel().tolist() == ["", "", "", ""]
    for name in ("speed_excess", "torque_excess", "rod_force_excess"):
        assert name not in ds  # bounds the sweep does not set
    # the price of zero residual: a higher RMS torque at every stiffness
    assert np.all(constrained["criterion"].values > free["criterion"].values)


@pytest.fixture(scope="module")
def torque_bound(tmp_path_factory):
    """A torque bound over two values (augmented Lagrangian, lanes of one program) x two
    durations: 45 kN m is below the RMS torque of every 1 s motion (50.4 kN m, the unbounded
    optimum's), so that lane is infeasible; the others are met."""
    out = tmp_path_factory.mktemp("sweep") / "torque"
    config = SweepConfig.from_mapping(
        {"duration": "1,2", "max_torque": "4.5e4,9e4", "n_control": 12, "chunk_size": 4}
    )
    summary = run_sweep(config, out, progress=False)
    return config, summary, load_sweep(out)


@pytest.mark.slow
@pytest.mark.parametrize(
    "point", [{"duration": 1.0, "max_torque": 9e4}, {"duration": 2.0, "max_torque": 4.5e4}]
)
def test_bounded_points_equal_jboom_optimize(torque_bound, point):
    _, summary, ds = torque_bound
    assert summary["groups"] == 1
    run = _single(**point)
    _assert_equals_single(ds, point, run)
    excess = float(ds["torque_excess"].sel(point))
    assert excess == pytest.approx(run.summary["violation"]["torque"], rel=1e-6, abs=1e-6)


@pytest.mark.slow
def test_an_infeasible_lane_is_recorded_and_leaves_the_others_alone(torque_bound):
    _, summary, ds = torque_bound
    assert summary["ok"] == 3 and summary["failures"] == {"infeasible": 1}
    infeasible = {"duration": 1.0, "max_torque": 4.5e4}
    assert ds["status"].sel(infeasible) == PointStatus.INFEASIBLE
    assert ds["feasible"].sel(infeasible) == 0
    assert np.isnan(ds["criterion"].sel(infeasible))
    reason = str(ds["infeasible_reason"].sel(infeasible).values)
    assert "scaled violation" in reason and "torque exceeds its bound by" in reason
    assert float(ds["torque_excess"].sel(infeasible)) > 1e4
    others = ds["status"].values.ravel().tolist()
    assert sorted(others) == [0, 0, 0, PointStatus.INFEASIBLE]
    assert np.isfinite(ds["criterion"].values).sum() == 3
    assert ds["torque_excess"].attrs["units"] == "N m"
    assert "constraint_residual" not in ds and "speed_excess" not in ds
    # the other lanes meet their bound to its fine tolerance
    ok = ds["status"].values == 0
    bound = ds["max_torque"].broadcast_like(ds["status"]).values
    assert np.all(ds["torque_excess"].values[ok] <= 1e-3 * bound[ok])
