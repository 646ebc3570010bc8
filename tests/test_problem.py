"""The schema and the problem description: both commands' options come from the schema, config
keys are checked against it (did you mean, range with its unit), `jboom optimize` and
`jboom sweep` merge a config file with the command line the same way, a one-point sweep solves
the problem `jboom optimize` solves, and docs/problem.md holds the schema's table."""

import inspect
import json
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

import jboom
from jboom._io.dataset import load_sweep
from jboom._problems.schema import (
    CONSTRAINT_METHODS,
    END_CONDITIONS,
    FRAME_SOLVERS,
    FRAME_STARTS,
    OPTIONS,
    TERM_NAMES,
    merge_values,
    options_for,
    options_table,
)
from jboom._studies.sweep import SweepConfig
from jboom.cli import main

DOCS = Path(__file__).resolve().parents[1] / "docs" / "problem.md"


def _help(command: str) -> str:
    result = CliRunner().invoke(main, [command, "--help"], terminal_width=100)
    assert result.exit_code == 0, result.output
    return " ".join(result.output.split())  # unwrapped


@pytest.mark.parametrize("command", ["optimize", "sweep"])
def test_every_schema_entry_is_an_option_of_the_commands_that_take_it(command):
    text = _help(command)
    for option in OPTIONS.values():
        if command not in option.commands:
            assert option.flag + " " not in text, option.name
            continue
        assert option.flag + " " in text, option.name
        assert option.help in text, option.name
        if option.unit:
            assert f"({option.unit}" in text, option.name
        assert f"[default: {option.default_note(command)}]" in text, option.name
        if command == "sweep" and option.sweep == "axis" and option.kind is not dict:
            assert f"{option.flag} TEXT" in text  # a value or an axis
        if command == "sweep" and option.sweep == "group" and option.kind is not bool:
            assert f"{option.flag} TEXT" in text  # a value or a list of groups


def test_runner_options_are_the_sweeps_only():
    assert {o.name for o in options_for("sweep")} - {o.name for o in options_for("optimize")} == {
        o.name for o in OPTIONS.values() if o.section == "runner"
    }


def test_schema_choices_and_names_are_the_librarys():
    from jboom._criteria.constraints import CONSTRAINED_METHODS
    from jboom._simulation.frame import SOLVERS

    assert set(END_CONDITIONS) == set(jboom.END_CONDITIONS)
    assert FRAME_STARTS == jboom.FRAME_STARTS
    assert CONSTRAINT_METHODS == CONSTRAINED_METHODS
    assert set(TERM_NAMES) == set(jboom.TERMS)
    assert set(FRAME_SOLVERS) <= set(SOLVERS)
    # the model and manoeuvre sections are the keywords of their objects
    model = {o.name for o in options_for(section="model")}
    assert model == set(inspect.signature(jboom.BoomParameters).parameters)
    manoeuvre = {o.name for o in options_for(section="manoeuvre")}
    assert manoeuvre == set(inspect.signature(jboom.Manoeuvre).parameters)


def test_cli_parsing_imports_no_jax():
    code = (
        "import sys; from click.testing import CliRunner; from jboom.cli import main; "
        "[CliRunner().invoke(main, [c, '--help']) for c in ('optimize', 'sweep')]; "
        "print([m for m in sys.modules if m.split('.')[0] in ('jax', 'jaxlib', 'equinox')])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_problem_writes_itself_back():
    for problem in (
        jboom.Problem(stiffness=1e6, weights={"residual": 2.0}, max_speed=50.0),
        jboom.Problem({"mode": "cylinder", "duration": 3.0}),
    ):
        again = jboom.Problem(json.loads(json.dumps(problem.to_dict())))
        assert again == problem and again.to_dict() == problem.to_dict()
    cylinder = jboom.Problem(mode="cylinder")
    assert (cylinder.frame_start, cylinder.n_control) == ("equilibrium", None)
    assert cylinder.replace(mode="boom").frame_start == "zero"  # defaults follow the mode


@pytest.mark.parametrize("command", ["optimize", "sweep"])
def test_unknown_config_key_gets_did_you_mean(tmp_path, command):
    config = tmp_path / "case.json"
    config.write_text(json.dumps({"stifness": 1e6, "duration": "1,2"}))
    out = tmp_path / "out"
    result = CliRunner().invoke(main, [command, "--config", str(config), "--out", str(out)])
    assert result.exit_code == 1
    assert "unknown configuration key 'stifness'. Did you mean 'stiffness'?" in result.output
    assert not out.exists()


@pytest.mark.parametrize(
    ("command", "values", "message"),
    [
        ("optimize", {"stiffness": -1.0}, "stiffness must be a positive number in N/m (> 0)"),
        ("optimize", {"max_torque": 0}, "max_torque must be a positive bound in N m (> 0)"),
        ("optimize", {"payload_mass": "heavy"}, "payload_mass must be a number in kg"),
        ("optimize", {"n_save": 1}, "n_save must be >= 2 for jboom optimize"),
        ("optimize", {"ends": "smoth"}, "ends must be one of ('rest', 'smooth'), got 'smoth'"),
        ("sweep", {"rate_weight": -0.5}, "rate_weight must be a non-negative number in s (>= 0)"),
        ("sweep", {"chunk_size": 0}, "chunk_size must be an integer >= 1, got 0"),
        ("sweep", {"weights": {"residal": 1}}, "Did you mean 'residual'?"),
        ("sweep", {"duration": [1.0, -1.0]}, "duration: value -1 s (point 2 of 2) is not positive"),
    ],
)
def test_a_wrong_value_names_the_key_the_range_and_the_unit(tmp_path, command, values, message):
    config = tmp_path / "case.json"
    axis = {"stiffness": "1e5,2e5"} if command == "sweep" and "duration" not in values else {}
    config.write_text(json.dumps({**axis, **values}))
    out = tmp_path / "out"
    result = CliRunner().invoke(main, [command, "--config", str(config), "--out", str(out)])
    assert result.exit_code == 1
    assert message in result.output
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--rtol", "1e-6"], "rtol = 1e-06 cannot run in a sweep yet"),
        (["--gtol", "1e-8,1e-9"], "Invalid value for '--gtol'"),  # one number
        (["--max-iterations", "50,100"], "Invalid value for '--max-iterations'"),
    ],
)
def test_sweep_names_the_options_it_cannot_run_yet(tmp_path, args, message):
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["sweep", "--stiffness", "1e5,2e5", *args, "--out", str(out)])
    assert result.exit_code != 0
    assert message in result.output
    assert not out.exists()


def test_a_config_file_axis_of_a_fixed_option_is_refused():
    with pytest.raises(jboom.ParameterError, match="gtol cannot vary between the points"):
        SweepConfig.from_mapping({"stiffness": "1e5,2e5", "gtol": [1e-8, 1e-9]})


def test_sweep_takes_the_options_of_optimize_as_fixed_values():
    config = SweepConfig.from_mapping(
        {
            "stiffness": "1e5,2e5",
            "ends": "smooth",
            "degree": 6,
            "monotone": True,
            "n_control": 14,
            "frame_start": "equilibrium",
            "rate_weight": 0.1,
            "gtol": 1e-9,
            "max_iterations": 50,
            "boom_inertia": 1700.0,
        }
    )
    space = config.space()
    assert (space.ends, space.degree, space.monotone, space.n_control) == ("smooth", 6, True, 14)
    assert float(config.criterion().rate_weight) == 0.1
    settings = config.minimize_settings()
    assert (settings.gtol, settings.max_iterations) == (1e-9, 50)
    params, _ = config.batch()
    assert params.boom_inertia.tolist() == [1700.0, 1700.0]
    assert config.problem.frame_start == "equilibrium"


def test_merge_values_overrides_key_by_key_and_weights_term_by_term():
    file = {"duration": 3.0, "stiffness": 1e6, "weights": {"residual": 1.0, "deflection": 2.0}}
    command_line = {"stiffness": 2e6, "weights": {"residual": 5.0}}
    assert merge_values(file, command_line) == {
        "duration": 3.0,
        "stiffness": 2e6,
        "weights": {"residual": 5.0, "deflection": 2.0},
    }


@pytest.mark.parametrize("command", ["optimize", "sweep"])
def test_both_commands_merge_config_and_command_line_weights_the_same_way(tmp_path, command):
    """The file's `deflection` weight stays beside the command line's `residual`: the Duhamel
    frame solver then refuses the criterion, naming both simulated terms (before any solve)."""
    config = tmp_path / "case.toml"
    config.write_text('frame_solver = "duhamel"\n[weights]\ndeflection = 1.0\nresidual = 3.0\n')
    out = tmp_path / "out"
    args = [command, "--config", str(config), "--weight", "residual=2", "--out", str(out)]
    args += ["--stiffness", "1e5,2e5"] if command == "sweep" else []
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 1
    assert "simulated terms ['deflection', 'residual']" in result.output
    assert not out.exists()


@pytest.mark.slow
def test_a_one_point_sweep_equals_jboom_optimize(tmp_path):
    options = ["--n-control", "12", "--rate-weight", "0.1", "--ends", "smooth", "--degree", "6"]
    options += ["--payload-mass", "450", "--frame-start", "equilibrium", "--alpha-end", "80"]
    out = tmp_path / "optimize"
    result = CliRunner().invoke(
        main, ["optimize", *options, "--json", "--no-plots", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    single = json.loads(result.stdout)
    swept = tmp_path / "sweep"
    args = ["sweep", *options, "--stiffness", "5e5:5e5:1", "--no-progress", "--out", str(swept)]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    ds = load_sweep(swept)
    assert ds["criterion"].shape == (1,)
    assert float(ds["criterion"][0]) == pytest.approx(single["criterion"], rel=1e-9)
    assert ds.attrs["frame_start"] == "equilibrium"
    fixed = json.loads(ds.attrs["config"])["fixed"]
    written = json.loads((out / "config.json").read_text())
    assert {k: v for k, v in written.items() if k not in ("stiffness", "n_save")} == {
        k: v for k, v in fixed.items() if k != "n_save"
    }


def test_docs_table_is_the_schemas():
    text = DOCS.read_text()
    begin, end = "<!-- options:begin -->\n", "<!-- options:end -->"
    assert text.count(begin) == 1 and text.count(end) == 1
    table = text.split(begin)[1].split(end)[0]
    assert table == options_table(), "run: python experiments/problem_table.py"
    for option in OPTIONS.values():
        assert f"| `{option.name}` |" in table
