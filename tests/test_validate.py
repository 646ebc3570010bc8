"""`jboom validate`: the quick checks pass and print their rows as JSON; a check with a wrong
reference, added through the registry, fails the command; the rows' pass rules and the
table."""

import json
import math
import os
import subprocess
import sys

import pytest
from click.testing import CliRunner

import jboom
from jboom.cli import main
from jboom.cli.validate import FAILED_EXIT

#: the holding torque S cos(alpha) at 45 deg with the paper's S = 41202 N m, written out
HOLDING = 41202.0 * math.cos(math.radians(45.0))


def _holding_check(reference):
    def run():
        got = float(jboom.holding_torque(jboom.BoomParameters(), math.radians(45.0)))
        return [jboom.ValidationRow("holding torque", "45 deg", "N m", got, reference,
                                    abs(got - reference) / reference, 1e-12)]  # fmt: skip

    return run


@pytest.fixture
def register():
    """Registers checks in `jboom.VALIDATION_CHECKS` for one test and removes them after."""
    added = []

    def add(name, run, **options):
        jboom.VALIDATION_CHECKS.register(name, f"test check {name}", **options)(run)
        added.append(name)

    yield add
    for name in added:
        jboom.VALIDATION_CHECKS.remove(name)


def _invoke(*args):
    return CliRunner().invoke(main, ["validate", *args])


def test_a_check_with_a_wrong_reference_fails_the_command(register):
    register("test-holding", _holding_check(HOLDING))
    register("test-holding-wrong", _holding_check(1.01 * HOLDING))
    passed = _invoke("--check", "test-holding", "--json")
    assert passed.exit_code == 0, passed.output
    report = json.loads(passed.stdout)
    assert report["passed"] and [row["passed"] for row in report["rows"]] == [True]

    failed = _invoke("--check", "test-holding", "--check", "test-holding-wrong", "--json")
    assert failed.exit_code == FAILED_EXIT != 0
    report = json.loads(failed.stdout)
    assert not report["passed"]
    assert [(row["check"], row["passed"]) for row in report["rows"]] == [
        ("test-holding", True),
        ("test-holding-wrong", False),
    ]
    assert report["rows"][1]["error"] == pytest.approx(1 / 101, rel=1e-9)
    text = _invoke("--check", "test-holding-wrong")
    assert text.exit_code == FAILED_EXIT
    assert "FAIL" in text.stdout and "0 of 1 rows passed, 1 FAILED" in text.stdout
    assert "[1/1] test-holding-wrong: 0 of 1 rows passed" in text.stderr


def test_a_check_that_raises_fails_and_a_missing_extra_is_skipped(register):
    def broken():
        raise RuntimeError("solve_bvp failed")

    register("test-broken", broken)
    register("test-needs", _holding_check(HOLDING), requires=("no_such_package_here",))
    result = _invoke("--check", "test-broken", "--check", "test-needs", "--json")
    assert result.exit_code == FAILED_EXIT
    report = json.loads(result.stdout)
    (row,) = report["rows"]
    assert row["check"] == "test-broken" and not row["passed"]
    assert "RuntimeError: solve_bvp failed" in row["case"]
    assert row["jboom"] is None and row["error"] is None  # strict JSON: no NaN or Infinity
    skipped = {c["name"]: c["skipped"] for c in report["checks"]}
    assert skipped["test-broken"] is None
    assert "no_such_package_here" in skipped["test-needs"]


def test_unknown_check_and_taken_name_are_refused(register):
    result = _invoke("--check", "no-such-check")
    assert result.exit_code != 0 and "no validation check named 'no-such-check'" in result.output
    register("test-holding", _holding_check(HOLDING))
    with pytest.raises(jboom.ParameterError, match="exists already"):
        register("test-holding", _holding_check(HOLDING))


def test_rows_pass_within_their_tolerance_and_floor():
    def row(error, floor=None):
        return jboom.ValidationRow("q", "c", "", 1.0, 1.0, error, 1e-6, "excess", floor)

    assert row(1e-6).passed and not row(2e-6).passed
    assert row(-1e-10, floor=-1e-9).passed and not row(-2e-9, floor=-1e-9).passed
    assert not row(math.nan).passed
    with pytest.raises(ValueError, match="measure"):
        jboom.ValidationRow("q", "c", "", 1.0, 1.0, 0.0, 1e-6, "percent")


def test_list_names_every_check():
    result = _invoke("--list")
    assert result.exit_code == 0
    names = [line.split(":")[0] for line in result.stdout.splitlines()]
    assert names == [check.name for check in jboom.VALIDATION_CHECKS]
    assert "rms-bvp: " in result.stdout and "(quick)" in result.stdout


@pytest.mark.slow  # about 40 s on two cores: each check compiles its programs
def test_quick_validation_passes_and_reports_json():
    result = _invoke("--quick", "--json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    quick = [check.name for check in jboom.VALIDATION_CHECKS if check.quick]
    assert report["passed"] and report["quick"]
    assert [c["name"] for c in report["checks"]] == quick
    assert {row["check"] for row in report["rows"]} == set(quick)
    keys = {"quantity", "case", "unit", "jboom", "reference", "error", "tolerance", "measure",
            "floor", "check", "passed"}  # fmt: skip
    for row in report["rows"]:
        assert set(row) == keys
        assert row["passed"] and 0 <= abs(row["error"]) <= row["tolerance"]
        assert math.isfinite(row["jboom"]) and math.isfinite(row["reference"])
    assert len(report["rows"]) >= 30
    for name in quick:
        assert f"] {name}: " in result.stderr  # a progress line per check


def test_float32_is_refused():
    """`jboom.validate` needs float64 and says how to get it (the command line sets it)."""
    code = (
        "import jboom\n"
        "try:\n"
        "    jboom.validate(names=['rms-bvp'])\n"
        "except jboom.ParameterError as error:\n"
        "    print(error)\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert "jax_enable_x64" in done.stdout and "float64" in done.stdout
