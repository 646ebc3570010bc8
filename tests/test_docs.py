"""The documentation describes the product as it is: no narration of its making.

Every page of `docs/`, the README and every module of `jboom/` is searched for phrases that
narrate history (work sessions, numbered issues or rounds, ideas tried and dropped, one-off
measurements by hand). References to an upstream project's issue tracker ("diffrax issue
#765") are allowed.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: Phrases that narrate how the code came to be rather than what it is (case-insensitive).
NARRATION = [
    r"\bsessions?\b",
    r"(?<!diffrax )(?<!equinox )\bissues? #?\d",
    r"\bthe issue's\b",
    r"\brounds? \d",
    r"\bmeasured once\b",
    r"\b(measured|timed|checked|computed|run) (once )?by hand\b",
    r"\bwe (tried|measured|found|chose|decided|have|had|did|used)\b",
    r"\btried and\b",
    r"\b(was|were|has been|have been) tried\b",
    r"\bnot kept\b",
    r"\b(was|were) (removed|dropped|reverted)\b",
    r"\bearlier (run|runs|version|versions|attempt|attempts)\b",
    r"\bfirst version\b",
    r"\bnot done:",
]
PATTERN = re.compile("|".join(f"(?:{p})" for p in NARRATION), re.IGNORECASE)


def _files() -> list[str]:
    paths = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    paths += sorted((ROOT / "jboom").rglob("*.py"))
    return [path.relative_to(ROOT).as_posix() for path in paths]


def _narration(text: str) -> list[str]:
    """Each line of `text` holding a narrating phrase, as `line number: line`."""
    return [
        f"{number}: {line.strip()}"
        for number, line in enumerate(text.splitlines(), start=1)
        if PATTERN.search(line)
    ]


@pytest.mark.parametrize("name", _files())
def test_no_narration(name):
    found = _narration((ROOT / name).read_text(encoding="utf-8"))
    assert not found, f"{name} narrates its history; describe the product instead:\n" + "\n".join(
        found
    )


@pytest.mark.parametrize(
    "line",
    [
        "Session 2 measured 0.99 solves/s.",
        "what changed this session",
        "the issue's target is met",
        "issue 3 adds criteria",
        "as in issue #4",
        "round 2 of the work",
        "measured once by hand",
        "timed by hand, not a benchmark",
        "Tried and not kept:",
        "we tried softmax increments",
        "an earlier run of the same code",
        "the first version of this table",
        "Not done: a robust criterion in cylinder mode",
    ],
)
def test_narration_is_found(line):
    assert _narration(line)


@pytest.mark.parametrize(
    "line",
    [
        "It is diffrax issue [#765](https://github.com/patrick-kidger/diffrax/issues/765)",
        "(diffrax issue 765; equinox pull request 1261 proposes to ignore that metadata)",
        "a second-order correction is tried first, which avoids the Maratos effect",
        "the line search can no longer decrease the loss",
        "relative errors at round-off, rounded to 3 digits",
        "Measured by `python experiments/benchmark_solver.py --docs` on 2 CPU cores",
    ],
)
def test_product_descriptions_pass(line):
    assert not _narration(line)
