"""Benchmark: the zero-residual boom-mode solve (paper values, 45 deg -> 85 deg, RMS torque,
frame from equilibrium, at rest in equilibrium at T) by SQP (`jboom.solve_zero_residual`, with the
transition-matrix constraint Jacobian, and at T = 1 s also with the forward-mode one; and with
the frame's end state by variation of constants, `SimulationSettings(solver="duhamel")`) and by
the augmented Lagrangian (`jboom.optimize_motion` with
`MotionConstraints(zero_residual=True, method="augmented_lagrangian")`: "auto" would take the SQP),
against CasADi + IPOPT on the same optimal-control problem, side by side in one run.

    python experiments/benchmark_zero_residual.py [--repeats 3] [--out results/benchmark_zero_residual]

Both jboom solves are compiled first (one call each, timed separately as the compile time),
then timed as the median of `--repeats` calls; both use the same equal-step Dopri8 frame
simulation (40 steps per frame period, aligned with the knots), so they solve the same
discrete problem. CasADi: the Hermite-Simpson transcription in psi
(`jboom.reference.transcription.solve_transcription`, as `experiments/benchmark_cylinder.py`) on the
grids of N intervals (`benchmark_cylinder.bench_casadi`), IPOPT's solve time (building the NLP not counted), median of `--repeats`.
Accuracy: each criterion against the converged reference of the continuous problem (N = 3200
with a Richardson check, docs/cylinder-mode.md); "matched" is the coarsest CasADi grid at
least as accurate as the SQP solve.
SMOKE=1: T = 1 s only, 20 control points, two coarse grids, one repeat (for the tests).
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
from jboom import (  # noqa: E402
    equal_step_settings,
    solve_zero_residual,
)
from jboom.io import (  # noqa: E402
    json_bytes,
    provenance,
    write_directory,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchmark_cylinder import REFERENCE, bench_casadi  # noqa: E402
from benchmark_optimize import machine  # noqa: E402

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
#: (duration T in s, control points of alpha) of each case.
CASES = ((1.0, 20),) if SMOKE else ((1.0, 60), (3.0, 200))
#: Durations at which the SQP with the forward-mode Jacobian is timed too (its compilation
#: and its T = 3 s solve are slow on this machine).
FORWARD_TOO = (1.0,)


def _timed(fn):
    start = time.perf_counter()
    value = jax.block_until_ready(fn())
    return time.perf_counter() - start, value


def _simulation(params, duration, space):
    steps = jboom.fixed_steps_for(params, duration, steps_per_period=40)
    return jboom.SimulationSettings(fixed_steps=space.n_intervals * -(-steps // space.n_intervals))


def bench_jboom(duration, n_control, repeats):
    params = jboom.BoomParameters()
    manoeuvre = jboom.Manoeuvre(np.deg2rad(45.0), np.deg2rad(85.0), duration)
    space = jboom.SplineSpace(n_control=n_control)
    criterion = jboom.RMSTorque()
    simulation = _simulation(params, duration, space)
    reference = REFERENCE[duration]

    def sqp_solver(jacobian, simulation=simulation):
        @jax.jit
        def solve(params, manoeuvre):
            _, out = solve_zero_residual(
                params, manoeuvre, space, criterion, "equilibrium", simulation, jacobian=jacobian
            )
            return out, criterion.from_loss(params, out.value)

        return lambda: solve(params, manoeuvre)

    # The Duhamel end state (no time stepping), sized as `jboom optimize` sizes it.
    duhamel = equal_step_settings(
        params, duration, jboom.fixed_steps_for(params, duration), "duhamel"
    )

    constraints = jboom.MotionConstraints(
        zero_residual=True, simulation=simulation, method="augmented_lagrangian"
    )

    def al_solve():
        return jboom.optimize_motion(
            params, manoeuvre, space, constraints=constraints, frame_start="equilibrium"
        )

    solvers = {"sqp": sqp_solver("transition"), "sqp_duhamel": sqp_solver("transition", duhamel)}
    if duration in FORWARD_TOO:
        solvers["sqp_forward"] = sqp_solver("forward")
    solvers["al"] = al_solve
    rows = {}
    for name, fn in solvers.items():
        first, out = _timed(fn)
        times = [_timed(fn)[0] for _ in range(repeats)]
        if name != "al":
            result, value = out
            row = {
                "criterion": float(value),
                "violation": float(result.violation),
                "status": int(result.status),
                "iterations": int(result.iterations),
                "constraint_evaluations": int(result.constraint_evaluations),
            }
        else:
            row = {
                "criterion": float(out.criterion),
                "violation": float(out.violation.scaled),
                "status": int(out.status),
                "iterations": int(out.iterations),
                "outer_iterations": int(out.outer_iterations),
            }
        row.update(
            first_call_s=first,
            solve_s=statistics.median(times),
            rel_error=abs(row["criterion"] - reference) / reference,
        )
        rows[name] = row
    rows["sqp_minus_al_relative"] = (rows["sqp"]["criterion"] - rows["al"]["criterion"]) / reference
    return rows


def bench_case(duration, n_control, repeats):
    ours = bench_jboom(duration, n_control, repeats)
    grids = bench_casadi(duration, repeats)
    matched = next((g for g in grids if g["rel_error"] <= ours["sqp"]["rel_error"]), None)
    sqp_s = ours["sqp"]["solve_s"]
    return {
        "duration_s": duration,
        "n_control": n_control,
        "reference": REFERENCE[duration],
        "jboom": ours,
        "casadi": grids,
        "matched_n_intervals": None if matched is None else matched["n_intervals"],
        "sqp_over_casadi": None if matched is None else sqp_s / matched["solve_s"],
        "casadi_over_sqp_duhamel": (
            None if matched is None else matched["solve_s"] / ours["sqp_duhamel"]["solve_s"]
        ),
        "al_over_sqp": ours["al"]["solve_s"] / sqp_s,
    }


def markdown(report) -> str:
    m = report["machine"]
    lines = [
        f"Measured by `python experiments/benchmark_zero_residual.py` on {m['cpu_count']} CPU "
        f"cores ({m['processor']}), Python {m['python']}, jax {m['jax']}, diffrax "
        f"{m['diffrax']}, optax {m['optax']}, casadi {report['casadi_version']}, backend "
        f"{m['backend']}; git {report['provenance']['git_revision']}"
        + (" (SMOKE run: coarse, not for quoting)." if report["smoke"] else "."),
        "",
        "| case | SQP solve (its. / sims) | SQP, forward-mode Jacobian | AL solve (outer / "
        "inner its.) | SQP rel. error | SQP - AL | CasADi matched N: IPOPT solve, rel. error "
        "| AL/SQP | SQP/CasADi | SQP, Duhamel end state: solve, rel. error | "
        "CasADi / SQP Duhamel |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for case in report["cases"]:
        s, a = case["jboom"]["sqp"], case["jboom"]["al"]
        matched = next(
            (g for g in case["casadi"] if g["n_intervals"] == case["matched_n_intervals"]), None
        )
        casadi = (
            "none as accurate"
            if matched is None
            else f"{matched['n_intervals']}: {matched['solve_s'] * 1e3:.0f} ms, "
            f"{matched['rel_error']:.1e}"
        )
        ratio = "-" if case["sqp_over_casadi"] is None else f"{case['sqp_over_casadi']:.1f}"
        d = case["jboom"]["sqp_duhamel"]
        duhamel_ratio = (
            "-"
            if case["casadi_over_sqp_duhamel"] is None
            else f"**{case['casadi_over_sqp_duhamel']:.1f}x**"
        )
        forward = case["jboom"].get("sqp_forward")
        forward = "not timed" if forward is None else f"{forward['solve_s']:.3f} s"
        lines.append(
            f"| T = {case['duration_s']:g} s, n = {case['n_control']} | "
            f"{s['solve_s']:.3f} s ({s['iterations']} / {s['constraint_evaluations']}) | "
            f"{forward} | "
            f"{a['solve_s']:.2f} s ({a['outer_iterations']} / {a['iterations']}) | "
            f"{s['rel_error']:.1e} | {case['jboom']['sqp_minus_al_relative']:.1e} | {casadi} | "
            f"{case['al_over_sqp']:.1f} | {ratio} | "
            f"{d['solve_s'] * 1e3:.1f} ms, {d['rel_error']:.1e} | {duhamel_ratio} |"
        )
    lines += [
        "",
        "Compilation (first call): "
        + "; ".join(
            f"T = {c['duration_s']:g} s: SQP {c['jboom']['sqp']['first_call_s']:.0f} s, "
            f"AL {c['jboom']['al']['first_call_s']:.0f} s"
            for c in report["cases"]
        )
        + ".",
    ]
    return "\n".join(lines)


def main(argv=None):
    import importlib.metadata as md

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1 if SMOKE else 3)
    parser.add_argument("--out", type=Path, default=Path("results/benchmark_zero_residual"))
    args = parser.parse_args(argv)
    report = {
        "machine": machine(),
        "load_average": os.getloadavg(),
        "casadi_version": md.version("casadi"),
        "provenance": provenance(),
        "smoke": SMOKE,
        "cases": [bench_case(T, n, args.repeats) for T, n in CASES],
    }
    report["load_average_after"] = os.getloadavg()
    table = markdown(report)
    write_directory(args.out, {"benchmark.json": json_bytes(report), "table.md": table.encode()})
    print(table)
    return report


if __name__ == "__main__":
    main()
