"""Every option of `jboom optimize` in `jboom sweep`: criterion weights and `rate_weight` as
axes whose values differ between the lanes of one compiled program, the structural options
(`n_control`, `degree`, `ends`, `monotone`, `frame_start`) as axes that split the grid into
groups, the dataset's coordinates and attributes, `jboom plot` with categorical axes, the
refusals, and resume across groups. Each sampled point equals `jboom.optimize` of the same
problem (an independent, unbatched solve) to 1e-9 relative in its criterion."""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import jboom
from jboom._io.dataset import build_dataset, load_sweep
from jboom._io.sweep_plot import categorical_dims, sweep_figure
from jboom._problems.schema import load_config_file
from jboom._studies.batch import PointResult
from jboom._studies.grid import parse_values
from jboom._studies.status import PointStatus
from jboom._studies.sweep import MAX_POINTS, SweepConfig, run_sweep
from jboom.cli import main
from jboom.cli._common import command_values

# -- the grid and its groups (no compilation) ------------------------------------------------


def test_weights_rate_weight_and_structural_options_are_axes():
    config = SweepConfig.from_mapping(
        {
            "weights": {"residual": "0,1,10", "deflection": 2.0},
            "rate_weight": [0.0, 0.05],
            "ends": "rest,smooth",
            "n_control": "8,10",
            "monotone": [False, True],
        }
    )
    names = [a.name for a in config.axes]
    assert names == ["weight_residual", "rate_weight", "ends", "n_control", "monotone"]
    assert config.shape == (3, 2, 2, 2, 2)
    assert config.axes[2].values.tolist() == ["rest", "smooth"]
    assert config.axes[3].values.tolist() == [8, 10] and config.axes[3].values.dtype == np.int64
    assert config.axes[4].values.tolist() == [False, True]
    # the structural options split the grid into 2 x 2 x 2 groups, in C order
    assert len(config.groups) == 8
    first, last = config.groups[0], config.groups[-1]
    assert first.values == {"ends": "rest", "n_control": 8, "monotone": False}
    assert last.values == {"ends": "smooth", "n_control": 10, "monotone": True}
    covered = np.sort(np.concatenate([g.index for g in config.groups]))
    assert covered.tolist() == list(range(config.n_points))
    space = config.space(last)
    assert (space.ends, space.n_control, space.monotone) == ("smooth", 10, True)
    # the swept weights and delta are per-lane leaves of one criterion; the fixed term stays
    criterion = config.criterion(first)
    lanes = config.lane_values(first.index)
    np.testing.assert_array_equal(criterion.weights["residual"], lanes["weight_residual"])
    np.testing.assert_array_equal(criterion.rate_weight, lanes["rate_weight"])
    np.testing.assert_array_equal(criterion.weights["deflection"], 2.0)
    assert criterion.weights["residual"].shape == (first.index.size,)
    assert config.to_dict()["fixed"]["weights"] == {"deflection": 2.0}
    assert config.criterion_name == (
        "weighted: torque=1, deflection=2, residual=weight_residual; "
        "rate_weight=rate_weight (swept) s"
    )


def test_a_zero_weight_on_some_lanes_keeps_the_term_in_the_program():
    config = SweepConfig.from_mapping({"weights": {"residual": "0,1"}})
    criterion = config.criterion()
    assert criterion.simulated_terms == ("residual",)
    np.testing.assert_array_equal(criterion.weights["residual"], [0.0, 1.0])
    # as jboom optimize --weight residual=0: the term is in its program with weight 0
    single = jboom.Problem(weights={"residual": 0.0}).criterion()
    assert single.simulated_terms == ("residual",)
    assert (
        config.minimize_settings().gtol == jboom.Problem(weights={"residual": 0.0}).effective_gtol()
    )


def test_the_command_line_reads_axes_of_weights_and_choices():
    options = {
        "weights": {"residual": "0:10:3"},
        "ends": "rest,smooth",
        "n_control": "12",
        "degree": "5,6",
        "frame_start": "equilibrium",
        "monotone": True,
    }
    config = SweepConfig.from_mapping(command_values(None, options, "sweep"))
    assert [a.name for a in config.axes] == ["weight_residual", "ends", "degree"]
    assert config.axes[0].values.tolist() == [0.0, 5.0, 10.0]
    problem = config.problem
    assert (problem.n_control, problem.frame_start, problem.monotone) == (12, "equilibrium", True)
    assert len(config.groups) == 4


def test_the_hash_covers_every_axis_and_not_force():
    base = {"stiffness": "1e5,2e5", "ends": "rest,smooth"}
    hashes = {
        SweepConfig.from_mapping(values).hash
        for values in (
            base,
            {**base, "ends": "smooth,rest"},
            {**base, "n_control": "8,10"},
            {**base, "weights": {"residual": "0,1"}},
            {**base, "rate_weight": "0,0.1"},
        )
    }
    assert len(hashes) == 5
    assert (
        SweepConfig.from_mapping({**base, "force": True}).hash
        == SweepConfig.from_mapping(base).hash
    )


# -- refusals, before anything runs ----------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--n-control", "4,10", "--ends", "smooth"],
            "in the group {'n_control': 4}: n_control=4 is too few control points",
        ),
        (
            ["--weight", "deflection=0,1", "--frame-solver", "duhamel", "--ends", "rest,smooth"],
            "in the group {'ends': 'rest'}: frame_solver 'duhamel' gives the frame's end state",
        ),
        (["--weight", "torque=0,1"], "every weight of the criterion is 0"),
        (["--n-control", "10.5,12"], "n_control: value 10.5 is not an integer"),
        (["--ends", "rest,smoth"], "ends: 'smoth' is not one of rest, smooth"),
        (["--weight", "residual=-1,1"], "weight_residual: value -1 (point 1 of 2)"),
        (["--weight", "residul=0,1"], "unknown configuration key 'weight_residul'"),
        (
            ["--stiffness", "1e5:1e6:1001", "--payload-mass", "0:900:1000"],
            "the grid has 1,001,000 points (1001 x 1000), more than 1,000,000",
        ),
        (
            ["--stiffness", "1e5,2e5", "--n-save", str(10**9)],
            "the sweep needs an estimated",
        ),
        (
            ["--stiffness", "1e5,2e5", "--mode", "boom,cylinder", "--frame-start", "zero"],
            "in the group {'mode': 'cylinder'}: cylinder mode starts the frame at rest",
        ),
        (
            ["--stiffness", "1e5,2e5", "--zero-residual", "--constraint-method", "sqp"]
            + ["--weight", "residual=1"],
            "constraints with method='sqp' need a criterion without a simulated term",
        ),
    ],
)
def test_bad_input_is_refused_before_anything_runs(tmp_path, args, message):
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["sweep", *args, "--out", str(out)])
    assert result.exit_code == 1, result.output
    assert message in result.output
    if "1,000,000" in message or "estimated" in message:
        assert "pass --force" in result.output  # the way past a size refusal
    assert not out.exists()


def test_force_lets_a_large_estimate_through():
    values = {"stiffness": "1e5,2e5", "n_save": 10**9}
    with pytest.raises(jboom.ParameterError, match="estimated"):
        SweepConfig.from_mapping(values)
    config = SweepConfig.from_mapping({**values, "force": True})
    assert config.memory_estimate() > 10**11
    assert MAX_POINTS == 10**6


def test_a_weight_both_fixed_and_swept_is_refused():
    with pytest.raises(jboom.ParameterError, match="weight_residual is given both"):
        SweepConfig((parse_values("0,1", "weight_residual"),), {"weights": {"residual": 1}})


# -- the dataset and the figure of a grid with categorical axes (synthetic fields) ----------


def _synthetic_dataset():
    config = SweepConfig.from_mapping(
        {"rate_weight": "0,0.05,0.1", "ends": "rest,smooth", "monotone": [False, True]}
    )
    n = config.n_points
    fields = {f.name: np.zeros(n) for f in dataclasses.fields(PointResult)}
    for name in (
        "criterion",
        "peak_torque",
        "peak_rod_force",
        "rms_rod_force",
        "phi_min",
        "phi_max",
        "phi_deviation_rms",
        "residual_amplitude",
        "psi_min",
        "psi_max",
        "decrement",
    ):
        fields[name] = np.linspace(1.0, 2.0, n)
    fields.update(
        status=np.zeros(n, dtype=int),
        iterations=np.ones(n, dtype=int),
        frame_steps=np.full(n, 64),
        frame_ok=np.ones(n, dtype=bool),
        geometry_ok=np.ones(n, dtype=bool),
        coefficients=np.zeros((n, 20)),
    )
    codes = np.zeros(n, dtype=int)
    return config, build_dataset(config, fields, codes, PointStatus, {"command": ["jboom"]})


def test_dataset_coordinates_are_labelled_by_value_with_units():
    config, ds = _synthetic_dataset()
    assert ds["criterion"].dims == ("rate_weight", "ends", "monotone")
    assert ds["ends"].values.tolist() == ["rest", "smooth"]
    assert ds["monotone"].values.tolist() == ["false", "true"]
    assert ds["rate_weight"].attrs["units"] == "s"
    assert ds["ends"].attrs["categorical"] == "true" and "units" not in ds["ends"].attrs
    assert "categorical" not in ds["rate_weight"].attrs
    assert ds.attrs["groups"] == 4
    assert "ends, monotone" in ds.attrs["groups_comment"]
    assert "delta = rate_weight" in ds.attrs["criterion_definition"]
    assert ds.attrs["criterion_name"] == "weighted: torque=1; rate_weight=rate_weight (swept) s"
    assert ds.attrs["config_axis_ends"] == "list: rest, smooth"
    assert ds.attrs["config_axis_monotone"] == "list: false, true"
    assert json.loads(ds.attrs["config"])["axes"][1]["values"] == ["rest", "smooth"]
    assert float(ds["criterion"].sel(rate_weight=0.05, ends="smooth", monotone="true")) == (
        pytest.approx(np.linspace(1.0, 2.0, config.n_points)[7])
    )


def test_plot_draws_categorical_axes_as_curves_by_value():
    _, ds = _synthetic_dataset()
    assert categorical_dims(ds) == ["ends", "monotone"]
    figure = sweep_figure(ds, ["criterion"])
    labels = [line.get_label() for line in figure.axes[0].get_lines()]
    assert labels == [
        "ends = rest, monotone = false",
        "ends = rest, monotone = true",
        "ends = smooth, monotone = false",
        "ends = smooth, monotone = true",
    ]


# -- sweeps against jboom.optimize (compiled programs: slow) ---------------------------------

GRID = {"rate_weight": "0,0.05", "ends": "rest,smooth", "n_control": "8,10"}
COMMON = {"chunk_size": 2}


@pytest.fixture(scope="module")
def structural(tmp_path_factory):
    """rate_weight (lanes) x ends x n_control (four groups), two points per chunk."""
    out = tmp_path_factory.mktemp("sweep") / "structural"
    config = SweepConfig.from_mapping({**GRID, **COMMON})
    summary = run_sweep(config, out, progress=False)
    return config, summary, out


def _single(**values):
    return jboom.optimize(jboom.Problem(**values))


def _assert_equals_single(ds, point, run):
    """The sweep's point equals `jboom.optimize`'s run: criterion to 1e-9 relative, control
    points to 1e-9 of their scale (degrees)."""
    sweep = ds.sel(point)
    assert float(sweep["criterion"]) == pytest.approx(run.summary["criterion"], rel=1e-9)
    n = run.result.motion.coefficients.size
    control = sweep["control_points"].values
    np.testing.assert_allclose(
        control[:n], np.rad2deg(np.asarray(run.result.motion.coefficients)), rtol=0, atol=1e-7
    )
    assert np.all(np.isnan(control[n:]))  # a narrower group's padding


@pytest.mark.slow
@pytest.mark.parametrize(
    "point",
    [
        {"rate_weight": 0.05, "ends": "rest", "n_control": 8},
        {"rate_weight": 0.0, "ends": "smooth", "n_control": 10},
        {"rate_weight": 0.05, "ends": "smooth", "n_control": 8},
    ],
)
def test_points_of_each_group_equal_jboom_optimize(structural, point):
    config, summary, out = structural
    assert summary["groups"] == 4 and summary["ok"] == 8
    ds = load_sweep(out)
    _assert_equals_single(ds, point, _single(**point))


@pytest.mark.slow
def test_structural_dataset_and_plot(structural, tmp_path):
    config, summary, out = structural
    ds = load_sweep(out)
    assert ds["criterion"].dims == ("rate_weight", "ends", "n_control")
    assert ds["n_control"].values.tolist() == [8, 10]
    assert ds["ends"].values.tolist() == ["rest", "smooth"]
    assert ds["control"].size == 10
    assert ds.attrs["groups"] == 4
    # smooth ends cost torque; delta > 0 adds the rate to the criterion
    assert np.all(ds["criterion"].sel(ends="smooth") > ds["criterion"].sel(ends="rest"))
    assert np.all(ds["criterion"].sel(rate_weight=0.05) > ds["criterion"].sel(rate_weight=0.0))
    target = tmp_path / "structural.png"
    result = CliRunner().invoke(main, ["plot", str(out), "--out", str(target)])
    assert result.exit_code == 0, result.output
    assert target.stat().st_size > 1000


@pytest.mark.slow
def test_resume_across_groups_recomputes_only_the_missing_chunks(structural):
    config, summary, out = structural
    before = load_sweep(out)
    chunks = sorted((out / "chunks").glob("chunk-*.npz"))
    assert len(chunks) == summary["chunks"] == 4
    for path in (chunks[1], chunks[3]):  # one chunk of the second and of the last group
        path.unlink()
    (out / "sweep.nc").unlink()
    resumed = run_sweep(config, out, progress=False)
    assert resumed["resumed"] and resumed["chunks_computed"] == 2
    after = load_sweep(out)
    for name in ("criterion", "control_points", "residual_amplitude", "status"):
        np.testing.assert_array_equal(after[name].values, before[name].values)


@pytest.mark.slow
def test_a_residual_weight_axis_equals_jboom_optimize(tmp_path):
    """`--weight residual=0,1` over one compiled program (the residual term in every lane):
    each lane equals `jboom optimize --weight residual=W`, and the residual falls with W."""
    values = {"weights": {"residual": "0,1"}, "n_control": 8, "chunk_size": 2}
    config = SweepConfig.from_mapping(values)
    assert len(config.groups) == 1
    run_sweep(config, tmp_path / "residual", progress=False)
    ds = load_sweep(tmp_path / "residual")
    assert ds["weight_residual"].values.tolist() == [0.0, 1.0]
    assert "units" not in ds["weight_residual"].attrs
    for weight in (0.0, 1.0):
        run = _single(weights={"residual": weight}, n_control=8)
        _assert_equals_single(ds, {"weight_residual": weight}, run)
    residual = ds["residual_amplitude"].values
    assert residual[1] < residual[0] and math.isfinite(residual[1])


def test_the_comprehensive_study_config_is_one_group_over_delta_c_and_the_residual_weight():
    path = Path(__file__).resolve().parents[1] / "experiments" / "configs" / "comprehensive.toml"
    config = SweepConfig.from_mapping(load_config_file(path))
    assert [a.name for a in config.axes] == ["rate_weight", "stiffness", "weight_residual"]
    assert config.shape == (6, 5, 2) and len(config.groups) == 1
    assert (config.problem.ends, config.problem.frame_start) == ("smooth", "equilibrium")
    assert config.criterion().simulated_terms == ("residual",)
