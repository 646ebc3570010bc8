"""The `jboom validate` command.

`jboom validate [--quick] [--json] [--check NAME ...]` runs jboom's checks against its
independent references (`jboom.validate`: scipy's `solve_bvp` and `solve_ivp`, central finite
differences, CasADi's transcription where the `compare` extra is installed) and prints a
fixed-width table of quantity, case, jboom's value, the reference's, the error, the tolerance
and pass or fail; `--json` prints the report as data instead. A line per check goes to stderr
as each finishes. The exit status is 1 if any row failed.
"""

from __future__ import annotations

import json
import sys

import click

from .._errors import JboomError
from ._common import configure_jax, fail

#: the exit status of `jboom validate` when a check failed
FAILED_EXIT = 1


@click.command()
@click.option("--quick", is_flag=True, help="Only the quick subset (under a minute).")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON on stdout.")
@click.option(
    "--check",
    "names",
    multiple=True,
    metavar="NAME",
    help="Run only this check (repeatable; overrides --quick). --list names them.",
)
@click.option("--list", "list_checks", is_flag=True, help="List the checks and exit.")
def validate(quick, as_json, names, list_checks):
    """Check jboom's optima, simulations, measures and gradients against independent
    references (scipy's solve_bvp and solve_ivp, finite differences, CasADi if installed)
    and print a table; exit with status 1 if any check fails (docs/validation.md)."""
    try:
        configure_jax(quick_compile=True)  # its programs run a few times each
        from .._studies.validation import VALIDATION_CHECKS
        from .._studies.validation import validate as run_validation

        if list_checks:
            for check in VALIDATION_CHECKS:
                tags = ["quick"] if check.quick else []
                tags += [f"needs {name}" for name in check.requires]
                suffix = f" ({', '.join(tags)})" if tags else ""
                click.echo(f"{check.name}: {check.description}{suffix}")
            return

        def progress(outcome, index, total):
            state = (
                f"skipped ({outcome.skipped})"
                if outcome.skipped
                else f"{sum(r.passed for r in outcome.rows)} of {len(outcome.rows)} rows passed"
            )
            click.echo(
                f"[{index}/{total}] {outcome.check.name}: {state} in {outcome.seconds:.1f} s",
                err=True,
            )

        report = run_validation(quick=quick, names=list(names) or None, progress=progress)
    except JboomError as error:
        fail(error)
    if as_json:
        click.echo(json.dumps(report.to_dict()))
    else:
        click.echo(report.table())
    if not report.passed:
        sys.exit(FAILED_EXIT)
