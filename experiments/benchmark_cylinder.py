"""Benchmark: jboom's compiled cylinder-mode solve against CasADi + IPOPT on the same
optimal-control problem (the paper's values, 45 deg -> 85 deg, RMS torque, frame at rest in
equilibrium at both ends), side by side in one run.

    python experiments/benchmark_cylinder.py [--repeats 3] [--out results/benchmark_cylinder] [--docs]

jboom: `jboom.optimize_cylinder_motion` (the zero-residual boom-mode solve in alpha, the
command psi = alpha - phi fitted and run through the coupled simulation), timed after one
call that compiles it: the median of `--repeats` calls, both the whole call and the boom
solve inside it (`optimize_motion`, the compiled augmented Lagrangian). CasADi: the
Hermite-Simpson transcription in psi (`jboom.reference.transcription`) solved from the quintic on
grids of N intervals; the time is IPOPT's solve (building the NLP is not counted), median of
`--repeats`. Accuracy: both criteria against the converged reference (N = 3200 with a
Richardson check, docs/cylinder-mode.md); "matched" is the coarsest CasADi grid at least as
accurate as jboom. `--docs` rewrites the generated block of docs/cylinder-mode.md.
SMOKE=1: T = 1 s only, 40 control points, two coarse grids, one repeat (for the tests).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jboom  # noqa: E402
from jboom.io import (  # noqa: E402
    json_bytes,
    provenance,
    replace_marked_section,
    write_directory,
)
from jboom.reference import solve_transcription  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchmark_optimize import machine  # noqa: E402

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
#: (duration T in s, control points of alpha) of each case.
CASES = ((1.0, 40),) if SMOKE else ((1.0, 60), (3.0, 200))
GRIDS = (50, 100) if SMOKE else (100, 200, 400, 800, 1600)
#: Converged optima (N m), docs/cylinder-mode.md: refinement to N = 3200 in float64.
REFERENCE = {1.0: 50442.1220823, 3.0: 19675.3909160}
BEGIN, END = "<!-- benchmark_cylinder:begin -->", "<!-- benchmark_cylinder:end -->"


def _timed(fn):
    start = time.perf_counter()
    value = fn()
    return time.perf_counter() - start, value


def bench_jboom(duration, n_control, repeats):
    params = jboom.BoomParameters()
    manoeuvre = jboom.Manoeuvre(np.deg2rad(45.0), np.deg2rad(85.0), duration)
    space = jboom.SplineSpace(n_control=n_control)

    def whole():
        return jboom.optimize_cylinder_motion(params, manoeuvre, space)

    first, result = _timed(whole)
    calls = [_timed(whole)[0] for _ in range(repeats)]
    constraints = jboom.MotionConstraints(zero_residual=True)

    def boom():
        out = jboom.optimize_motion(
            params, manoeuvre, space, constraints=constraints, frame_start="equilibrium"
        )
        return jax.block_until_ready(out)

    solves = [_timed(boom)[0] for _ in range(repeats)]
    reference = REFERENCE[duration]
    return {
        "n_control": n_control,
        "first_call_s": first,
        "call_s": statistics.median(calls),
        "solve_s": statistics.median(solves),
        "criterion": float(result.criterion),
        "rel_error": abs(float(result.criterion) - reference) / reference,
        "violation": float(result.violation),
        "command_control_points": int(result.psi.n_control),
        "alpha_error_rad": float(result.alpha_error),
        "torque_error": float(result.torque_error),
        "outer_iterations": int(result.boom.outer_iterations),
        "inner_iterations": int(result.boom.iterations),
    }


def bench_casadi(duration, repeats):
    params = jboom.BoomParameters()
    rows = []
    for n in GRIDS:
        runs = [
            solve_transcription(params, np.deg2rad(45.0), np.deg2rad(85.0), duration, n)
            for _ in range(repeats)
        ]
        value = runs[-1].criterion
        rows.append(
            {
                "n_intervals": n,
                "solve_s": statistics.median(r.solve_seconds for r in runs),
                "criterion": value,
                "rel_error": abs(value - REFERENCE[duration]) / REFERENCE[duration],
                "status": runs[-1].status,
                "iterations": runs[-1].iterations,
            }
        )
    return rows


def bench_case(duration, n_control, repeats):
    ours = bench_jboom(duration, n_control, repeats)
    grids = bench_casadi(duration, repeats)
    # Matched accuracy: the coarsest grid at least as accurate as jboom (None if none is).
    matched = next((g for g in grids if g["rel_error"] <= ours["rel_error"]), None)
    return {
        "duration_s": duration,
        "reference": REFERENCE[duration],
        "jboom": ours,
        "casadi": grids,
        "matched_n_intervals": None if matched is None else matched["n_intervals"],
        "jboom_over_casadi": None if matched is None else ours["call_s"] / matched["solve_s"],
    }


def markdown(report) -> str:
    m = report["machine"]
    lines = [
        BEGIN,
        f"Measured by `python experiments/benchmark_cylinder.py --docs` on {m['cpu_count']} "
        f"CPU cores ({m['processor']}), Python {m['python']}, jax {m['jax']}, "
        f"diffrax {m['diffrax']}, optax {m['optax']}, scipy {m['scipy']}, casadi "
        f"{report['casadi_version']}, backend {m['backend']}; git "
        f"{report['provenance']['git_revision']}"
        + (" (SMOKE run: coarse, not for quoting)." if report["smoke"] else "."),
        "",
        "| case | jboom call (boom solve) | jboom rel. error | CasADi N | IPOPT solve | CasADi "
        "rel. error | time jboom/CasADi |",
        "|---|---|---|---|---|---|---|",
    ]
    for case in report["cases"]:
        j = case["jboom"]
        for g in case["casadi"]:
            mark = " (matched)" if g["n_intervals"] == case["matched_n_intervals"] else ""
            lines.append(
                f"| T = {case['duration_s']:g} s, n = {j['n_control']} | "
                f"{j['call_s']:.2f} s ({j['solve_s']:.2f} s) | {j['rel_error']:.1e} | "
                f"{g['n_intervals']}{mark} | {g['solve_s'] * 1e3:.0f} ms | "
                f"{g['rel_error']:.1e} | {j['call_s'] / g['solve_s']:.0f} |"
            )
    first = report["cases"][0]["jboom"]
    lines += [
        "",
        "Errors are relative to the converged references "
        + ", ".join(f"{c['reference']} N m (T = {c['duration_s']:g} s)" for c in report["cases"])
        + f". jboom's first call (compilation included) took {first['first_call_s']:.0f} s for "
        f"T = {report['cases'][0]['duration_s']:g} s.",
        END,
    ]
    return "\n".join(lines)


def main(argv=None):
    import importlib.metadata as md

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1 if SMOKE else 3)
    parser.add_argument("--out", type=Path, default=Path("results/benchmark_cylinder"))
    parser.add_argument("--docs", action="store_true")
    args = parser.parse_args(argv)
    report = {
        "machine": machine(),
        "casadi_version": md.version("casadi"),
        "provenance": provenance(),
        "smoke": SMOKE,
        "cases": [bench_case(T, n, args.repeats) for T, n in CASES],
    }
    table = markdown(report)
    write_directory(args.out, {"benchmark.json": json_bytes(report), "table.md": table.encode()})
    if args.docs:
        docs = Path(__file__).resolve().parent.parent / "docs"
        replace_marked_section(docs / "cylinder-mode.md", BEGIN, END, table)
    print(table)
    return report


if __name__ == "__main__":
    main()
