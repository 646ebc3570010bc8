"""Write the table of every option of a problem into docs/problem.md, from the schema.

    python experiments/problem_table.py

`tests/test_problem.py` checks that the page holds the schema's table, so the page never
drifts from `jboom.OPTIONS`.
"""

from __future__ import annotations

from pathlib import Path

from jboom import options_table
from jboom.io import replace_marked_section

BEGIN, END = "<!-- options:begin -->", "<!-- options:end -->"
PAGE = Path(__file__).resolve().parents[1] / "docs" / "problem.md"


def main() -> None:
    replace_marked_section(PAGE, BEGIN, END, f"{BEGIN}\n{options_table()}{END}")
    print(f"wrote the options table of {PAGE}")


if __name__ == "__main__":
    main()
