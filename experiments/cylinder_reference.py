"""The converged CasADi/IPOPT references of cylinder mode: grid refinement of the
Hermite-Simpson transcription (`jboom.reference.transcription.refine_transcription`, each grid started
from the previous solution) for the paper's values, 45 deg -> 85 deg, with the observed order
and the Richardson extrapolation of the last two grids.

    python experiments/cylinder_reference.py [--out results/cylinder_reference]

Prints the refinement table of docs/cylinder-mode.md and writes it with the raw values
(`reference.json`). SMOKE=1: two coarse grids of one case (for the tests).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jboom  # noqa: E402
from jboom.io import (  # noqa: E402
    json_bytes,
    provenance,
    write_directory,
)
from jboom.reference import refine_transcription  # noqa: E402

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
#: (duration T in s, stiffness c in N/m, rate weight delta in s, grids).
CASES = (
    ((1.0, 5e5, 0.0, (50, 100)),)
    if SMOKE
    else (
        (1.0, 5e5, 0.0, (200, 400, 800, 1600, 3200)),
        (3.0, 5e5, 0.0, (400, 800, 1600, 3200)),
        (1.0, 1e5, 0.0, (200, 400, 800, 1600, 3200)),
        (3.0, 1e5, 0.0, (400, 800, 1600, 3200)),
        (1.0, 5e5, 0.01, (200, 400, 800)),
    )
)


def refine(duration, stiffness, rate_weight, grids):
    params = jboom.BoomParameters(stiffness=stiffness)
    study = refine_transcription(
        params, np.deg2rad(45.0), np.deg2rad(85.0), duration, grids, rate_weight=rate_weight
    )
    return {
        "duration_s": duration,
        "stiffness": stiffness,
        "rate_weight_s": rate_weight,
        "n_intervals": list(study.n_intervals),
        "values": list(study.values),
        "orders": list(study.orders),
        "status": [r.status for r in study.results],
        "solve_s": [r.solve_seconds for r in study.results],
        "extrapolated": study.extrapolated,
        "order": study.order,
        "last_change_relative": abs(study.differences[-1]) / study.values[-1],
        "succeeded": study.succeeded,
    }


def markdown(rows) -> str:
    lines = [
        "| T (s) | c (N/m) | δ (s) | N | criterion (N m) | observed order | IPOPT |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        for n, value, order, status in zip(
            row["n_intervals"], row["values"], row["orders"], row["status"], strict=True
        ):
            order_text = "" if np.isnan(order) else f"{order:.1f}"
            lines.append(
                f"| {row['duration_s']:g} | {row['stiffness']:g} | {row['rate_weight_s']:g} | "
                f"{n} | {value:.8f} | {order_text} | {status} |"
            )
        lines.append(
            f"| {row['duration_s']:g} | {row['stiffness']:g} | {row['rate_weight_s']:g} | "
            f"Richardson | {row['extrapolated']:.8f} | (last change "
            f"{row['last_change_relative']:.1e} relative) | |"
        )
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/cylinder_reference"))
    args = parser.parse_args(argv)
    rows = [refine(*case) for case in CASES]
    table = markdown(rows)
    report = {"smoke": SMOKE, "cases": rows, "provenance": provenance()}
    write_directory(args.out, {"reference.json": json_bytes(report), "table.md": table.encode()})
    print(table)
    return report


if __name__ == "__main__":
    main()
