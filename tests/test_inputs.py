"""The input rules of the schema, the same in every command: a criterion with a positive
weight, no option or key given twice, `--weight` merged with a `--config` file term by term,
configuration files read as UTF-8 in the format of their extension; and error messages that
show plain, rounded numbers."""

import numpy as np
import pytest
from click.testing import CliRunner

import jboom
from jboom._errors import ParameterError, format_value
from jboom._problems.schema import load_config_file
from jboom.cli import main

COMMANDS = ["optimize", "sweep"]
#: what each command needs besides: a sweep, an axis
AXIS = {"optimize": [], "sweep": ["--stiffness", "1e5,2e5"]}


def _run(command, *args, tmp_path):
    out = tmp_path / "never"
    result = CliRunner().invoke(main, [command, *AXIS[command], *args, "--out", str(out)])
    assert not out.exists(), result.output
    return result


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize(
    "weights",
    [["--weight", "torque=0"], ["--weight", "torque=0", "--weight", "residual=0"]],
)
def test_a_criterion_without_a_positive_weight_is_refused(command, weights, tmp_path):
    result = _run(command, *weights, tmp_path=tmp_path)
    assert result.exit_code == 1, result.output
    assert "every weight of the criterion is 0" in result.output
    assert "--weight torque=1" in result.output


def test_the_library_problem_refuses_it_too():
    with pytest.raises(ParameterError, match="every weight of the criterion is 0"):
        jboom.Problem(weights={"torque": 0.0})
    assert jboom.Problem(weights={"torque": 0.0, "residual": 1.0}).weights["residual"] == 1.0


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize(
    "args,needle",
    [
        (
            ["--weight", "residual=1", "--weight", "residual=2"],
            "the weight of 'residual' is given twice (residual=1 and residual=2)",
        ),
        (
            ["--payload-mass", "100", "--payload-mass=200"],
            "option --payload-mass is given twice (--payload-mass 100, then --payload-mass=200)",
        ),
        (["--monotone", "--no-monotone"], "option --monotone/--no-monotone is given twice"),
    ],
)
def test_an_option_given_twice_is_an_error_naming_it(command, args, needle, tmp_path):
    result = _run(command, *args, tmp_path=tmp_path)
    assert result.exit_code == 2, result.output
    assert needle in " ".join(result.output.split())


@pytest.mark.parametrize("command", COMMANDS)
def test_weight_overrides_a_config_file_term_by_term_in_every_command(command, tmp_path):
    """The file's torque=0 stays beside the command line's deflection=0: every weight is 0
    (were the file's weights dropped, torque would weigh 1 and the run would go ahead)."""
    config = tmp_path / "case.json"
    config.write_text('{"weights": {"torque": 0}}')
    result = _run(command, "--config", str(config), "--weight", "deflection=0", tmp_path=tmp_path)
    assert result.exit_code == 1, result.output
    assert "every weight of the criterion is 0 (torque=0, deflection=0)" in result.output


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize(
    "name,content,needle",
    [
        ("case.yaml", b"stiffness: 1e5\n", "unknown format .yaml; use one of .toml, .json"),
        ("case", b'{"stiffness": 1e5}', "unknown format (no extension)"),
        ("case.toml", b"payload_mass = 900 # \xff\n", "is not UTF-8 text (byte 21 is 0xff)"),
        ("case.json", b'{"stiffness": 1e5, "stiffness": 2e5}', "'stiffness' is given twice"),
        ("case.toml", b"stiffness = [1e5", "malformed TOML configuration file"),
        ("case.json", b'{"stiffness": 1e5', "malformed JSON configuration file"),
    ],
)
def test_config_files_are_utf8_in_the_format_of_their_extension(
    command, name, content, needle, tmp_path
):
    path = tmp_path / name
    path.write_bytes(content)
    result = _run(command, "--config", str(path), tmp_path=tmp_path)
    assert result.exit_code == 1, result.output
    assert needle in result.output and "Traceback" not in result.output


def test_a_utf8_config_file_with_any_extension_case_reads(tmp_path):
    path = tmp_path / "case.TOML"
    path.write_text('# α: boom angle\nalpha_end = 80.0\nends = "smooth"\n', encoding="utf-8")
    assert load_config_file(path) == {"alpha_end": 80.0, "ends": "smooth"}


@pytest.mark.parametrize(
    "value,unit,text",
    [
        (59.99999999999999, "deg", "60 deg"),
        (-300.0, "N/m", "-300 N/m"),
        (1.23456789e-7, "s", "1.23457e-07 s"),
        (float("nan"), "", "nan"),
        (3, "", "3"),
        (True, "", "True"),
        ("smooth", "", "'smooth'"),
        ([1.0, 2.5], "kg", "[1, 2.5] kg"),
    ],
)
def test_format_value_shows_plain_rounded_numbers(value, unit, text):
    assert format_value(value, unit) == text
    if isinstance(value, float):
        assert format_value(np.float64(value), unit) == text
        assert format_value(np.asarray(value), unit) == text


@pytest.mark.parametrize(
    "build,needle",
    [
        (lambda: jboom.BoomParameters(stiffness=-300.0), "got -300"),
        (
            lambda: jboom.Manoeuvre(alpha_start=1.0471975511965976, alpha_end=np.pi / 3),
            "are equal (60 deg)",
        ),
    ],
)
def test_messages_show_no_numpy_reprs(build, needle):
    with pytest.raises(ParameterError) as error:
        build()
    message = str(error.value)
    assert needle in message
    assert "array(" not in message and "np.float64" not in message
