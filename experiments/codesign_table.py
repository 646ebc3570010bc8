"""The gain of co-design (docs/mounting-design.md, "Co-design"): for the paper's case
(45 deg -> 85 deg in 1 s, rest ends, 20 control points), the sequential design (the RMS-torque
optimum, then its best mounting) against the motion and the mounting optimised together
(`jboom.codesign_mounting`), for the RMS and the peak rod force, with and without limits on
the cylinder's length (the stroke ratio at most 2 in every case).

    python experiments/codesign_table.py [--out results/codesign_table] [--docs]

`--docs` puts the table between the `codesign` markers of docs/mounting-design.md. SMOKE=1:
8 control points and one case (for the tests).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jboom  # noqa: E402
from jboom.io import provenance, write_benchmark  # noqa: E402

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
N_CONTROL = 8 if SMOKE else 20
LENGTHS = {"min_length": 0.7, "max_length": 1.2}
CASES = [
    ("rms", LENGTHS),
    ("peak", LENGTHS),
    ("rms", {}),
    ("peak", {}),
]
if SMOKE:
    CASES = CASES[:1]


def _limits(limits: dict) -> str:
    if not limits:
        return "none"
    return f"{limits['min_length']:g} m ≤ L ≤ {limits['max_length']:g} m"


def run_case(objective: str, limits: dict) -> dict:
    result = jboom.codesign_mounting(
        jboom.Problem(n_control=N_CONTROL), objective=objective, **limits
    )
    seq, co = result.sequential, result.design
    return {
        "objective": objective,
        "limits": _limits(limits),
        "sequential": result.sequential_value,
        "codesign": result.objective_value,
        "gain": result.gain,
        "a_sequential": (seq.a1, seq.a2),
        "a_codesign": (co.a1, co.a2),
        "torque_sequential": result.sequential_torque_criterion,
        "torque_codesign": result.torque_criterion,
        "active": list(co.active_constraints),
        "converged": result.converged,
        "improved": result.improved,
    }


def table(rows) -> str:
    lines = [
        "| objective | length limits | sequential (N) | co-design (N) | gain | a1, a2 sequential "
        "(m) | a1, a2 co-design (m) | RMS torque sequential → co-design (N m) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        name = {"rms": "RMS F1", "peak": "peak \\|F1\\|"}[r["objective"]]
        lines.append(
            f"| {name} | {r['limits']} | {r['sequential']:.0f} | {r['codesign']:.0f} | "
            f"{100 * r['gain']:.2f} % | {r['a_sequential'][0]:.4f}, {r['a_sequential'][1]:.4f} "
            f"| {r['a_codesign'][0]:.4f}, {r['a_codesign'][1]:.4f} | "
            f"{r['torque_sequential']:.0f} → {r['torque_codesign']:.0f} |"
        )
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/codesign_table"))
    parser.add_argument("--docs", action="store_true")
    parser.add_argument(
        "--cases", type=int, default=len(CASES), help="the first N cases only (as listed)"
    )
    args = parser.parse_args(argv)
    rows = [run_case(objective, limits) for objective, limits in CASES[: args.cases]]
    text = table(rows)
    docs = Path(__file__).resolve().parent.parent / "docs" / "mounting-design.md"
    report = {"smoke": SMOKE, "n_control": N_CONTROL, "rows": rows, "provenance": provenance()}
    write_benchmark(args.out, report, text, docs if args.docs else None, "codesign")
    print(text)


if __name__ == "__main__":
    main()
