r"""jboom's numbers against independent references, on demand: a registry of checks and the
`validate` runner behind `jboom validate`.

A **check** is a function of no arguments that computes something with jboom and with an
independent reference (`jboom.reference`: scipy's `solve_bvp` on the Euler-Poisson equations
(8) and (EP6), `solve_ivp`'s DOP853 on the frame's equation (2b), CasADi's Hermite-Simpson
transcription of cylinder mode; or central finite differences for a derivative) and returns
**rows**: one compared quantity each, with jboom's value, the reference's, the error and its
tolerance. The error is measured in one of four ways (`ValidationRow.measure`):

- `relative`: $|a - b| / |b|$;
- `absolute`: $|a - b|$ in the row's unit;
- `scaled`: $|a - b| / s$ with the scale $s$ that the check names (the peak of a history over
  time, the largest component of a gradient);
- `excess`: $(a - b) / |b|$, signed, which must lie in $[\text{floor}, \text{tolerance}]$: a
  spline optimum lies above the true optimum (its motions are a subset of the admissible
  ones) by at most the tolerance, and below it by no more than round-off.

The settings and tolerances are those of the test suite's comparisons of the same quantities.
`quick` checks form a subset that runs in under a minute on two cores; the others run in the
full validation. A check that needs an optional package (`requires`) is skipped with a note
when it is missing. The registry `VALIDATION_CHECKS` takes further checks (`register`).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import time
from collections.abc import Callable, Iterator, Sequence

from .._errors import ParameterError

__all__ = [
    "VALIDATION_CHECKS",
    "Check",
    "CheckRegistry",
    "ValidationReport",
    "ValidationRow",
    "validate",
]

#: how a row's error is measured (see the module's docstring)
MEASURES = ("relative", "absolute", "scaled", "excess")


@dataclasses.dataclass(frozen=True)
class ValidationRow:
    r"""One compared quantity of a validation check.

    **Fields:** `quantity` (what is compared), `case` (the problem and settings), `unit`,
    `jboom` and `reference` (the two values; for a history over time, those at the time of
    the largest difference), `error` (measured as `measure` says, one of `"relative"`,
    `"absolute"`, `"scaled"`, `"excess"`), `tolerance`, `floor` (the lower bound of an
    `"excess"`, else None), `check` (the name of the check that made the row).
    """

    quantity: str
    case: str
    unit: str
    jboom: float
    reference: float
    error: float
    tolerance: float
    measure: str = "relative"
    floor: float | None = None
    check: str = ""

    def __post_init__(self):
        if self.measure not in MEASURES:
            raise ValueError(f"measure must be one of {MEASURES}, got {self.measure!r}")

    @property
    def passed(self) -> bool:
        """Whether the error is finite and within the tolerance (and above the floor)."""
        low = -math.inf if self.floor is None else self.floor
        return math.isfinite(self.error) and low <= self.error <= self.tolerance

    def to_dict(self) -> dict:
        """The row as JSON-ready data, with `passed` (a value that is not finite is None)."""
        data = dataclasses.asdict(self)
        for key in ("jboom", "reference", "error"):
            if not math.isfinite(data[key]):
                data[key] = None
        return dict(data, passed=self.passed)


def compare(
    quantity: str,
    case: str,
    jboom: float,
    reference: float,
    tolerance: float,
    *,
    unit: str = "",
    measure: str = "relative",
    scale: float | None = None,
    floor: float | None = None,
) -> ValidationRow:
    """A row comparing `jboom` with `reference`: the error measured as `measure` says
    (`"scaled"` divides by `scale`)."""
    jboom, reference = float(jboom), float(reference)
    difference = jboom - reference
    if measure == "relative":
        error = abs(difference) / abs(reference)
    elif measure == "absolute":
        error = abs(difference)
    elif measure == "scaled":
        error = abs(difference) / float(scale)
    else:
        error = difference / abs(reference)
    return ValidationRow(
        quantity, case, unit, jboom, reference, float(error), tolerance, measure, floor
    )


@dataclasses.dataclass(frozen=True)
class Check:
    """A registered check: its `name`, a one-line `description`, the function `run` (no
    arguments, returns a sequence of `ValidationRow`), whether it belongs to the `quick`
    subset, and the optional packages it `requires` (import names)."""

    name: str
    description: str
    run: Callable[[], Sequence[ValidationRow]]
    quick: bool = False
    requires: tuple[str, ...] = ()

    def missing(self) -> list[str]:
        """The required packages that cannot be imported here."""
        return [name for name in self.requires if importlib.util.find_spec(name) is None]


class CheckRegistry:
    """Validation checks by name, in the order they were registered."""

    def __init__(self):
        self._checks: dict[str, Check] = {}

    def add(self, check: Check) -> Check:
        """Add `check`; a name already taken is a `ParameterError`."""
        if check.name in self._checks:
            raise ParameterError(f"a validation check named {check.name!r} exists already.")
        self._checks[check.name] = check
        return check

    def register(self, name: str, description: str, *, quick: bool = False, requires=()):
        """A decorator registering the decorated function as the check `name`."""

        def decorate(function):
            self.add(Check(name, description, function, quick, tuple(requires)))
            return function

        return decorate

    def remove(self, name: str) -> Check:
        """Remove the check `name` and return it."""
        return self._checks.pop(self[name].name)

    def __getitem__(self, name: str) -> Check:
        try:
            return self._checks[name]
        except KeyError:
            raise ParameterError(
                f"no validation check named {name!r}; the checks are {', '.join(self._checks)}."
            ) from None

    def __contains__(self, name) -> bool:
        return name in self._checks

    def __iter__(self) -> Iterator[Check]:
        return iter(list(self._checks.values()))

    def __len__(self) -> int:
        return len(self._checks)

    def __repr__(self) -> str:
        return f"CheckRegistry({', '.join(self._checks)})"

    def select(self, *, quick: bool = False, names: Sequence[str] | None = None) -> list[Check]:
        """The checks `names` (in that order), else all of them, or the quick ones."""
        if names:
            return [self[name] for name in names]
        return [check for check in self if check.quick or not quick]


#: the registry of jboom's validation checks (`jboom validate` runs them)
VALIDATION_CHECKS = CheckRegistry()


@dataclasses.dataclass(frozen=True)
class CheckOutcome:
    """What one check gave: its rows, its run time (s), and why it was skipped (or None)."""

    check: Check
    rows: tuple[ValidationRow, ...]
    seconds: float
    skipped: str | None = None

    @property
    def passed(self) -> bool:
        """No row failed (a skipped check passes)."""
        return all(row.passed for row in self.rows)

    def to_dict(self) -> dict:
        return {
            "name": self.check.name,
            "description": self.check.description,
            "quick": self.check.quick,
            "seconds": self.seconds,
            "skipped": self.skipped,
            "passed": self.passed,
            "rows": len(self.rows),
        }


def _failure_row(check: Check, error: Exception) -> ValidationRow:
    """The row of a check that raised: it fails, and says what was raised."""
    text = f"{type(error).__name__}: {error}".splitlines()[0][:200]
    return ValidationRow(
        "the check raised", text, "", math.nan, math.nan, math.inf, 0.0, "absolute", None,
        check.name,
    )  # fmt: skip


def run_check(check: Check) -> CheckOutcome:
    """Run `check` (or skip it, naming the missing packages); a check that raises gives one
    failing row that says what it raised."""
    missing = check.missing()
    if missing:
        return CheckOutcome(check, (), 0.0, f"needs {', '.join(missing)} (not installed)")
    start = time.perf_counter()
    try:
        rows = tuple(dataclasses.replace(row, check=check.name) for row in check.run())
    except Exception as error:  # a broken check is reported as a failure, not a crash
        rows = (_failure_row(check, error),)
    return CheckOutcome(check, rows, time.perf_counter() - start)


@dataclasses.dataclass(frozen=True)
class ValidationReport:
    """The outcome of `validate`: each check's rows, time and skip note, in order."""

    outcomes: tuple[CheckOutcome, ...]
    quick: bool = False

    @property
    def rows(self) -> tuple[ValidationRow, ...]:
        """Every row of every check, in order."""
        return tuple(row for outcome in self.outcomes for row in outcome.rows)

    @property
    def failures(self) -> tuple[ValidationRow, ...]:
        """The rows that failed."""
        return tuple(row for row in self.rows if not row.passed)

    @property
    def passed(self) -> bool:
        """Every row passed."""
        return not self.failures

    def to_dict(self) -> dict:
        """The report as JSON-ready data: `passed`, `quick`, `checks` and `rows`."""
        return {
            "passed": self.passed,
            "quick": self.quick,
            "checks": [outcome.to_dict() for outcome in self.outcomes],
            "rows": [row.to_dict() for row in self.rows],
        }

    def table(self) -> str:
        """The report as a fixed-width text table (`text_table`)."""
        return text_table(self)

    def markdown(self) -> str:
        """The report as a markdown table (`markdown_table`)."""
        return markdown_table(self)


def validate(
    *,
    quick: bool = False,
    names: Sequence[str] | None = None,
    checks: CheckRegistry | None = None,
    progress: Callable[[CheckOutcome, int, int], None] | None = None,
) -> ValidationReport:
    """Run jboom's validation checks against their independent references.

    **Arguments:**

    - `quick`: only the quick subset (under a minute on two cores); default: every check.
    - `names`: the checks to run, by name (overrides `quick`).
    - `checks`: the `CheckRegistry` to draw them from (default `VALIDATION_CHECKS`).
    - `progress`: called after each check with its outcome, its index (from 1) and the number
      of checks.

    **Returns:** a `ValidationReport` (`.passed`, `.rows`, `.failures`, `.to_dict()`).

    Needs float64 (`jax.config.update("jax_enable_x64", True)` first; the command line does).
    """
    import jax

    if not jax.config.jax_enable_x64:
        raise ParameterError(
            "validate needs float64, and jax_enable_x64 is off: call "
            "jax.config.update('jax_enable_x64', True) first."
        )
    registry = VALIDATION_CHECKS if checks is None else checks
    selected = registry.select(quick=quick, names=names)
    outcomes = []
    for index, check in enumerate(selected, 1):
        outcome = run_check(check)
        outcomes.append(outcome)
        if progress is not None:
            progress(outcome, index, len(selected))
    return ValidationReport(tuple(outcomes), quick=quick and not names)


# --- the text table ----------------------------------------------------------------------------

_COLUMNS = ("check", "quantity", "case", "jboom", "reference", "error", "tolerance", "")


def _number(value: float) -> str:
    if not math.isfinite(value):
        return str(value)
    return f"{value:.10g}" if abs(value) >= 1e-3 or value == 0 else f"{value:.4e}"


def _tolerance(row: ValidationRow) -> str:
    if row.floor is not None:
        return f"[{row.floor:.0e}, {row.tolerance:.0e}]"
    return f"{row.tolerance:.0e}"


def _error(row: ValidationRow) -> str:
    short = {"relative": "rel", "absolute": "abs", "scaled": "scaled", "excess": "excess"}
    return f"{row.error:.2e} {short[row.measure]}"


def row_cells(row: ValidationRow) -> tuple[str, ...]:
    """The table cells of `row`, in the order of the table's columns."""
    unit = f" {row.unit}" if row.unit else ""
    return (
        row.check,
        row.quantity + (f" ({row.unit})" if row.unit else ""),
        row.case,
        _number(row.jboom),
        _number(row.reference),
        _error(row).replace(" abs", f" abs{unit}") if row.measure == "absolute" else _error(row),
        _tolerance(row),
        "pass" if row.passed else "FAIL",
    )


def text_table(report: ValidationReport) -> str:
    """The report as a fixed-width text table, with the skipped checks and a last line that
    counts the rows passed."""
    cells = [row_cells(row) for row in report.rows]
    widths = [max(len(c[i]) for c in [_COLUMNS, *cells]) for i in range(len(_COLUMNS))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(_COLUMNS, widths, strict=True)).rstrip()]
    lines.append("  ".join("-" * w for w in widths))
    for c in cells:
        lines.append("  ".join(x.ljust(w) for x, w in zip(c, widths, strict=True)).rstrip())
    for outcome in report.outcomes:
        if outcome.skipped:
            lines.append(
                f"skipped {outcome.check.name}: {outcome.check.description}; {outcome.skipped}"
            )
    failed = len(report.failures)
    lines.append(
        f"{len(report.rows) - failed} of {len(report.rows)} rows passed"
        + (f", {failed} FAILED" if failed else "")
    )
    return "\n".join(lines)


def markdown_table(report: ValidationReport) -> str:
    """The report as a markdown table (the docs' validation page), with the skipped checks."""
    lines = [
        "| check | quantity | case | jboom | reference | error | tolerance | |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in report.rows:
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in row_cells(row)) + " |")
    for outcome in report.outcomes:
        if outcome.skipped:
            lines.append(f"\nSkipped `{outcome.check.name}`: {outcome.skipped}.")
    return "\n".join(lines)


from . import checks as _checks  # noqa: E402, F401  (registers jboom's checks)
