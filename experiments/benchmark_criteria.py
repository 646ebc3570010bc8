"""Benchmark (issue 3): one compiled solve of the comprehensive (torque-rate) criterion and of a
frame-dependent criterion with the simulation in the loss, jboom against CasADi + IPOPT on the
same problem, timed side by side in one run.

Cases (paper's values, boom mode, 20 control points of degree 5, both codes from the quintic
rest-to-rest motion's control points):

- **torque rate**: `jboom.TorqueRate(delta)`, $C_\\delta = [\\frac1T\\int(M^2 + \\delta^2\\dot M^2)dt]^{1/2}$,
  simulation-free; jboom's modified Newton method against IPOPT with CasADi's exact Hessian
  on the same B-spline NLP and quadrature (`experiments/casadi_sweep.py`, `residual_weight=0`);
- **torque + residual**: `WeightedCriterion({"torque": 1, "residual": 1})` at the paper's
  stiffness: the frame simulated in the loss, 20 equal 8th-order steps per period in both
  codes (jboom: Dormand-Prince 8(7) through diffrax, Newton with a Gauss-Newton curvature;
  CasADi: the DOP853 tableau unrolled in the NLP's graph, exact Hessian), and jboom again
  with the frame's end state by variation of constants (`SimulationSettings(solver=
  "duhamel")`: no time stepping; the same Newton method, the residual's
  Jacobian by reverse mode).

jboom: `jax.jit(solve_motion)` compiled ahead of time (`.lower().compile()`), then the
median of 10 x `--repeats` calls of the executable; compiled twice, with the stiffness as its
only argument (as CasADi's NLP takes it) and with every parameter and the manoeuvre as
arguments. CasADi:
IPOPT's solve time (the NLP built once, not counted), median of `--repeats` solves, with
CasADi's virtual machine and with its C code compiled by gcc -O2 (`jit`). The two optima
are compared in the criterion (matched accuracy: both discretisations are converged to far
below the difference that would matter). The process runs on one core unless
`--all-cores` (see `PINNED`).

    python experiments/benchmark_criteria.py [--repeats 5] [--out DIR] [--docs] [--all-cores]

`--docs` writes the table into docs/performance.md. SMOKE=1 runs one small case, no C code.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

#: Both codes on one core unless `--all-cores`, set before JAX starts its threads (they inherit
#: it): XLA's CPU runtime hands a small program's operations between threads, which costs a
#: sub-millisecond solve up to a third of its time on this 2-core machine (docs/performance.md);
#: IPOPT runs on one thread either way.
PINNED = "--all-cores" not in sys.argv and hasattr(os, "sched_setaffinity")
if PINNED:
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jboom  # noqa: E402
from jboom import equal_step_settings  # noqa: E402
from jboom.io import (  # noqa: E402
    provenance,
    write_benchmark,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchmark_sweep import machine  # noqa: E402

from jboom.reference import CasadiSweep  # noqa: E402

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
ROOT = Path(__file__).resolve().parent.parent
STIFFNESS = 5e5
#: jboom's calls per CasADi solve timed (its sub-millisecond solves need more for a stable
#: median on this machine)
JBOOM_REPEATS = 10

#: (label, duration T (s), ends, delta (s) or None, residual weight)
CASES = [
    ("torque rate, T = 1 s, delta = 0.01 s, rest ends", 1.0, "rest", 0.01, 0.0),
    ("torque rate, T = 3 s, delta = 0.1 s, smooth ends", 3.0, "smooth", 0.1, 0.0),
    ("torque + residual, T = 1 s", 1.0, "rest", None, 1.0),
    ("torque + residual, T = 3 s", 3.0, "rest", None, 1.0),
]


def _median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = jax.block_until_ready(fn())
        times.append(time.perf_counter() - start)
    return float(np.median(times)), out


def _jboom_solve(params, manoeuvre, space, criterion, repeats):
    """Compile `solve_motion` ahead of time twice, then the median time of `repeats` calls of
    each: with the stiffness as the executable's only argument (the rest constants, as in
    CasADi's NLP, whose only parameters are the stiffness and the end equilibrium it gives),
    and with every parameter and the manoeuvre as arguments (one executable for any case)."""
    settings = jboom.MinimizeSettings()
    # Compiled ahead of time: the call runs the executable without jit's dispatch (the
    # tracing-cache lookup and pytree flattening cost 0.1-0.3 ms, as much as a whole
    # simulation-free solve), as IPOPT's time excludes building the NLP.
    start = time.perf_counter()

    def at_stiffness(stiffness):
        case = eqx.tree_at(lambda p: p.stiffness, params, stiffness)
        return jboom.solve_motion(case, manoeuvre, space, criterion, settings)

    solve = jax.jit(at_stiffness).lower(params.stiffness).compile()
    jax.block_until_ready(solve(params.stiffness))
    compile_seconds = time.perf_counter() - start
    seconds, result = _median_time(lambda: solve(params.stiffness), repeats)
    general = (
        jax.jit(lambda p, m: jboom.solve_motion(p, m, space, criterion, settings))
        .lower(params, manoeuvre)
        .compile()
    )
    jax.block_until_ready(general(params, manoeuvre))
    general_seconds, general_result = _median_time(lambda: general(params, manoeuvre), repeats)
    assert abs(float(general_result.criterion) / float(result.criterion) - 1) < 1e-12
    return seconds, general_seconds, compile_seconds, result


def bench_case(label, duration, ends, delta, weight, repeats, n_control, jit_c):
    params = jboom.BoomParameters(stiffness=STIFFNESS)
    manoeuvre = jboom.Manoeuvre(duration=duration)
    space = jboom.SplineSpace(n_control=n_control, ends=ends)
    steps = jboom.fixed_steps_for(params, duration)
    # jboom's frame solvers: diffrax's Dopri8 steps (the prefix "jboom"), and for the
    # simulated criterion also the Duhamel end state ("jboom_duhamel", no time stepping).
    variants = (
        {"jboom": None} if delta is not None else {"jboom": "dopri8", "jboom_duhamel": "duhamel"}
    )
    row = {"case": label, "frame_steps": steps if delta is None else 0}
    for prefix, solver in variants.items():
        if solver is None:
            criterion = jboom.TorqueRate(delta)
        else:
            # As `jboom optimize` sets it (for Duhamel: its Picard iterations from the case).
            criterion = jboom.WeightedCriterion(
                {"torque": 1.0, "residual": weight},
                simulation=equal_step_settings(params, duration, steps, solver),
            )
        seconds, general_seconds, compile_seconds, result = _jboom_solve(
            params, manoeuvre, space, criterion, JBOOM_REPEATS * repeats
        )
        row[f"{prefix}_seconds"] = seconds
        row[f"{prefix}_all_arguments_seconds"] = general_seconds
        row[f"{prefix}_compile_seconds"] = compile_seconds
        row[f"{prefix}_criterion"] = float(result.criterion)
        row[f"{prefix}_iterations"] = int(result.iterations)
        row[f"{prefix}_converged"] = bool(result.converged)
    for name, jit in (("casadi_vm", False), ("casadi_c", True)):
        if jit and not jit_c:
            continue
        nlp = CasadiSweep(
            params,
            manoeuvre,
            n_control=n_control,
            ends=ends,
            residual_weight=weight,
            rate_weight=delta or 0.0,
            n_steps=steps,
            jit=jit,
        )
        points = [nlp.solve(STIFFNESS) for _ in range(repeats)]
        row[f"{name}_build_seconds"] = nlp.build_seconds
        row[f"{name}_seconds"] = float(np.median([p.seconds for p in points]))
        row[f"{name}_criterion"] = points[0].criterion
        row[f"{name}_iterations"] = points[0].iterations
        row[f"{name}_success"] = all(p.success for p in points)
        for prefix in variants:
            row[f"ratio_{name}_over_{prefix}"] = row[f"{name}_seconds"] / row[f"{prefix}_seconds"]
    for prefix in variants:
        suffix = prefix.removeprefix("jboom")
        difference = abs(row[f"{prefix}_criterion"] / row["casadi_vm_criterion"] - 1)
        row[f"relative_difference{suffix}"] = difference
    print(json.dumps(row), flush=True)
    return row


def newton_anatomy(n_control, calls=400):
    """Where a simulation-free solve's time goes (torque rate, T = 1 s): the whole compiled
    `minimize`, the same number of bare Newton iterations (gradient, Hessian,
    Newton step; no line search, no bookkeeping), and each part alone, 100 times in a
    `fori_loop` (no dispatch). Best of `calls` calls, in microseconds."""
    from jboom import minimize, newton_direction

    params = jboom.BoomParameters(stiffness=STIFFNESS)
    manoeuvre = jboom.Manoeuvre(duration=1.0)
    space = jboom.SplineSpace(n_control=n_control)
    criterion = jboom.TorqueRate(0.01)
    x0 = space.free_part(space.initial_coefficients(manoeuvre.alpha_start, manoeuvre.alpha_end))

    def loss(x):
        return criterion.loss(params, space.motion(x, manoeuvre))

    iterations = int(minimize(loss, x0).iterations)

    def bare_newton(x):
        def body(_, y):
            return y + newton_direction(jax.hessian(loss)(y), jax.grad(loss)(y), 1e-12)

        return jax.lax.fori_loop(0, iterations + 1, body, x)  # one more, for the last test

    def hundred(part):
        def run(x):
            return jax.lax.fori_loop(0, 100, lambda _, y: y + 1e-30 * part(y), x)

        return run

    hessian = jax.hessian(loss)(x0)
    gradient = jax.grad(loss)(x0)
    programs = {
        "minimize": (lambda x: minimize(loss, x).x, x0, 1),
        "bare_newton": (bare_newton, x0, 1),
        "gradient": (hundred(jax.grad(loss)), x0, 100),
        # H @ y consumes the whole Hessian (a slice of it could let XLA drop tangents)
        "hessian": (hundred(lambda y: jax.hessian(loss)(y) @ y), x0, 100),
        "newton_step": (hundred(lambda g: newton_direction(hessian, g, 1e-12)), gradient, 100),
        "eigh": (hundred(lambda h: jnp.linalg.eigh(h)[1]), hessian, 100),
    }
    out = {"iterations": iterations}
    for name, (fn, arg, count) in programs.items():
        compiled = jax.jit(fn).lower(arg).compile()
        jax.block_until_ready(compiled(arg))
        times = []
        for _ in range(calls):
            start = time.perf_counter()
            jax.block_until_ready(compiled(arg))
            times.append(time.perf_counter() - start)
        out[f"{name}_us"] = float(np.min(times)) * 1e6 / count
    print(json.dumps(out), flush=True)
    return out


def markdown(report) -> str:
    m = report["machine"]
    lines = [
        f"Measured by `python experiments/benchmark_criteria.py --docs` on {m['cpu_count']} CPU "
        f"cores ({m['processor']}), Python {m['python']}, jax {m['jax']}, diffrax "
        f"{m['diffrax']}, casadi {m['casadi']}; git {report['provenance']['git_revision']}; "
        f"load average {report['load_average']:.1f} at the start; median of "
        f"{report['repeats']} solves each (jboom: {JBOOM_REPEATS} x as many calls); "
        + (
            "the process pinned to one core (both codes)."
            if report["pinned"]
            else "all cores (`--all-cores`)."
        ),
        "",
        "| case | jboom's frame solver | jboom | IPOPT, CasADi VM | IPOPT, CasADi C | "
        "C / jboom | jboom, all arguments (C / it) | jboom iterations (IPOPT) | "
        "criterion difference |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    solvers = {"jboom": "none (simulation-free)", "jboom_duhamel": "Duhamel end state"}
    for r in report["cases"]:
        for prefix in ("jboom", "jboom_duhamel"):
            if f"{prefix}_seconds" not in r:
                continue
            solver = solvers[prefix]
            if prefix == "jboom" and r["frame_steps"]:
                solver = f"Dopri8, {r['frame_steps']} steps (diffrax)"
            has_c = "casadi_c_seconds" in r
            c_time = f"{r['casadi_c_seconds'] * 1e3:.1f} ms" if has_c else "-"
            ratio = f"**{r[f'ratio_casadi_c_over_{prefix}']:.1f}x**" if has_c else "-"
            general = r[f"{prefix}_all_arguments_seconds"]
            general_ratio = f" ({r['casadi_c_seconds'] / general:.1f}x)" if has_c else ""
            suffix = prefix.removeprefix("jboom")
            lines.append(
                f"| {r['case']} | {solver} | {r[f'{prefix}_seconds'] * 1e3:.2f} ms | "
                f"{r['casadi_vm_seconds'] * 1e3:.1f} ms | {c_time} | {ratio} | "
                f"{general * 1e3:.2f} ms{general_ratio} | "
                f"{r[f'{prefix}_iterations']} ({r['casadi_vm_iterations']}) | "
                f"{r[f'relative_difference{suffix}']:.1e} |"
            )
    compiles = [
        f"{r[f'{prefix}_compile_seconds']:.1f} s"
        for r in report["cases"]
        for prefix in ("jboom", "jboom_duhamel")
        if f"{prefix}_compile_seconds" in r
    ]
    lines += [
        "",
        "C / jboom is IPOPT's solve time with CasADi's compiled C code over jboom's compiled "
        "solve (above 1: jboom is faster); CasADi integrates the frame by the same number of "
        'DOP853 steps in every simulated row. "jboom" is the executable whose only argument '
        "is the stiffness, as CasADi's NLP has the stiffness (and the end equilibrium it "
        "gives) as its only parameters and every other value as a constant of its graph; "
        '"all arguments" takes every parameter and the manoeuvre (one executable for any '
        "case). jboom's one-off compilations (the first) took "
        + ", ".join(compiles)
        + " (in the table's order).",
    ]
    a = report["newton_anatomy"]
    lines += [
        "",
        f"Anatomy of the first row's solve (best of 400 calls): the whole `minimize` "
        f"({a['iterations']} Newton iterations) {a['minimize_us']:.0f} us; the same iterations "
        f"plus the last convergence test as bare Newton steps (gradient, Hessian, "
        f"Newton step; no line search) {a['bare_newton_us']:.0f} us; alone, inside a "
        f"loop: gradient {a['gradient_us']:.1f} us, Hessian {a['hessian_us']:.1f} us, "
        f"Newton step from the 16 x 16 Hessian (Cholesky) {a['newton_step_us']:.1f} us "
        f"(an eigendecomposition alone: {a['eigh_us']:.1f} us).",
    ]
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2 if SMOKE else 5)
    parser.add_argument("--out", type=Path, default=Path("results/benchmark_criteria"))
    parser.add_argument("--docs", action="store_true", help="Write the table into docs.")
    parser.add_argument(
        "--all-cores",
        action="store_true",
        help="Do not pin the process to one core (read before JAX starts, from sys.argv).",
    )
    args = parser.parse_args(argv)
    load = os.getloadavg()[0]
    cases = CASES[:1] + CASES[2:3] if SMOKE else CASES
    n_control = 8 if SMOKE else 20
    rows = [bench_case(*case, args.repeats, n_control, not SMOKE) for case in cases]
    report = {
        "cases": rows,
        "repeats": args.repeats,
        "load_average": load,
        "pinned": PINNED,
        "newton_anatomy": newton_anatomy(n_control),
        "machine": machine(),
        "provenance": provenance(),
        "smoke": SMOKE,
    }
    table = markdown(report)
    docs = ROOT / "docs" / "performance.md" if args.docs else None
    write_benchmark(args.out, report, table, docs, "benchmark_criteria")
    return report


if __name__ == "__main__":
    main()
