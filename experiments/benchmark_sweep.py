"""Benchmark: a stiffness sweep of a stiffness-dependent criterion, every point optimized, timed in
one run three ways at matched accuracy:

1. jboom vmapped: `jboom.solve_batch`, one compiled call for the whole batch (compile time
   reported separately: first call minus a warm call);
2. jboom looping over the jitted single-point solve (`jboom.solve_point`), same settings;
3. CasADi + IPOPT (`experiments/casadi_sweep.py`): the same B-spline parametrisation and
   criterion, the NLP built once with the stiffness as a parameter, each point warm-started
   from the previous optimum; with CasADi's virtual machine and with its C code generation
   (`jit`, compiled by gcc -O2; build time reported separately).

The criterion is `WeightedCriterion({"torque": 1, "residual": w})` in boom mode: the RMS torque
plus the residual vibration after the move, so the optimum depends on the stiffness. Its frame
simulation takes equal steps, 20 per period of the stiffest point, in both codes (jboom:
Dormand-Prince 8(7) through diffrax, `jboom.UnrolledDopri8`; CasADi: scipy's DOP853
tableau). Then a scaling curve: jboom's throughput against
the batch size.

    python experiments/benchmark_sweep.py [--points 64] [--sizes 1,4,16,64,256,1024] \\
        [--c-min 1e5] [--c-max 1e6] [--residual-weight 1] [--out DIR] [--docs]

`--docs` writes the figure `docs/figures/sweep_scaling.png`. SMOKE=1 shrinks every size (and
skips CasADi's code generation) for the tests.
"""

from __future__ import annotations

import argparse
import importlib.metadata as md
import json
import os
import platform
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import numpy as np  # noqa: E402

import jboom  # noqa: E402
from jboom.io import (  # noqa: E402
    json_bytes,
    provenance,
    write_directory,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from jboom.reference import CasadiSweep  # noqa: E402

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
ROOT = Path(__file__).resolve().parent.parent


def machine():
    return {
        "cpu_count": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        **{name: md.version(name) for name in ("jax", "diffrax", "equinox", "optax", "casadi")},
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
    }


class Problem:
    """The sweep's shared settings: space, optimizer, criterion (its simulation sized for the
    stiffest point) and the frame response's equal steps."""

    def __init__(self, c_min, c_max, n_control, residual_weight, duration=1.0):
        self.c_range = (c_min, c_max)
        self._compiled = {}
        self.duration = duration
        self.space = jboom.SplineSpace(n_control=n_control)
        self.settings = jboom.MinimizeSettings(gtol=1e-6)  # as `jboom optimize`
        self.n_steps = jboom.fixed_steps_for(jboom.BoomParameters(stiffness=c_max), duration)
        self.residual_weight = residual_weight
        self.criterion = jboom.WeightedCriterion(
            {"torque": 1.0, "residual": residual_weight},
            simulation=jboom.SimulationSettings(fixed_steps=self.n_steps),
        )
        stiffest = jboom.BoomParameters(stiffness=c_max)
        self.frame = jboom.FrameSettings(
            max_steps=int(jboom.frame_steps(stiffest, duration, jboom.FrameSettings()))
        )

    def stiffness(self, n):
        return np.geomspace(*self.c_range, n)

    def batch(self, n):
        params = jboom.broadcast_batch(jboom.BoomParameters(stiffness=self.stiffness(n)))
        return params, jboom.broadcast_batch(jboom.Manoeuvre(duration=self.duration), n)

    def compiled_batch(self, n):
        """`solve_batch`'s program for `n` points, compiled ahead of time: `jax.vmap` of
        `solve_point` over the batch placed on the devices with `solve_batch`'s sharding (one
        axis split over them); the compile time and a call that runs it. Memoised: a second
        call for `n` reports the first one's compile time."""
        if n in self._compiled:
            return self._compiled[n]
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        devices = jax.devices()
        assert n % len(devices) == 0, "choose batch sizes that are multiples of the devices"
        sharding = NamedSharding(Mesh(np.asarray(devices), ("points",)), PartitionSpec("points"))
        batch = (*self.batch(n), jboom.broadcast_batch(self.criterion, n))
        batch = jax.tree.map(lambda x: jax.device_put(x, sharding) if eqx.is_array(x) else x, batch)
        space, settings, frame = self.space, self.settings, self.frame

        @eqx.filter_jit
        def program(batch):
            def lane(params, manoeuvre, criterion):
                return jboom.solve_point(params, manoeuvre, space, criterion, settings, frame)

            return jax.vmap(lane)(*batch)

        start = time.perf_counter()
        compiled = program.lower(batch).compile()
        self._compiled[n] = time.perf_counter() - start, lambda: compiled(batch)
        return self._compiled[n]


def _timed(fn):
    start = time.perf_counter()
    out = jax.block_until_ready(fn())
    return time.perf_counter() - start, out


def _relative(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.abs(a / b - 1)


def bench_jboom(problem: Problem, points: int, runs: int):
    compile_seconds, call = problem.compiled_batch(points)
    timed = [_timed(call) for _ in range(runs)]
    seconds = min(t for t, _ in timed)
    result = timed[-1][1]

    params, manoeuvre = problem.batch(points)

    def lane(i):
        p, m = jax.tree.map(lambda x: x[i], (params, manoeuvre))
        return (p, m, problem.space, problem.criterion, problem.settings, problem.frame)

    start = time.perf_counter()
    single = eqx.filter_jit(jboom.solve_point).lower(*lane(0)).compile()
    single_compile = time.perf_counter() - start
    start = time.perf_counter()
    singles = [jax.block_until_ready(single(*lane(i))) for i in range(points)]
    loop = time.perf_counter() - start
    loop_criterion = np.array([float(s.criterion) for s in singles])
    report = {
        "batched": {
            "seconds": seconds,
            "compile_seconds": compile_seconds,
            "solves_per_second": points / seconds,
            "converged": int(np.sum(np.asarray(result.converged))),
            "iterations": np.asarray(result.iterations).tolist(),
        },
        "loop": {
            "seconds": loop,
            "compile_seconds": single_compile,
            "solves_per_second": points / loop,
            "converged": int(sum(bool(s.converged) for s in singles)),
        },
        "max_relative_difference_batched_vs_loop": float(
            np.max(_relative(result.criterion, loop_criterion))
        ),
    }
    return report, result


def bench_casadi(problem: Problem, points: int, jit: bool, reference):
    manoeuvre = jboom.Manoeuvre(duration=problem.duration)
    start = time.perf_counter()
    nlp = CasadiSweep(
        jboom.BoomParameters(),
        manoeuvre,
        n_control=problem.space.n_control,
        degree=problem.space.degree,
        ends=problem.space.ends,
        quadrature_order=problem.space.quadrature_order,
        residual_weight=problem.residual_weight,
        n_steps=problem.n_steps,
        jit=jit,
    )
    build = time.perf_counter() - start
    start = time.perf_counter()
    solved = nlp.sweep(problem.stiffness(points))
    seconds = time.perf_counter() - start
    criterion = np.array([p.criterion for p in solved])
    difference = _relative(criterion, reference.criterion)
    coefficients = np.array([p.coefficients for p in solved])
    return {
        "jit": jit,
        "build_seconds": build,
        "seconds": seconds,
        "solves_per_second": points / seconds,
        "success": int(sum(p.success for p in solved)),
        "statuses": sorted({p.status for p in solved}),
        "iterations": [p.iterations for p in solved],
        "relative_difference_vs_jboom": difference.tolist(),
        "max_relative_difference_vs_jboom": float(np.max(difference)),
        "max_abs_coefficient_difference_rad": float(
            np.max(np.abs(coefficients - np.asarray(reference.coefficients)))
        ),
        "max_relative_residual_difference_vs_jboom": float(
            np.max(_relative([p.residual_amplitude for p in solved], reference.residual_amplitude))
        ),
    }


def bench_scaling(problem: Problem, sizes):
    rows = []
    for size in sizes:
        compile_seconds, call = problem.compiled_batch(size)
        seconds, result = _timed(call)
        rows.append(
            {
                "batch": size,
                "seconds": seconds,
                "compile_seconds": compile_seconds,
                "solves_per_second": size / seconds,
                "converged": int(np.sum(np.asarray(result.converged))),
                "mean_iterations": float(np.mean(np.asarray(result.iterations))),
                "max_iterations": int(np.max(np.asarray(result.iterations))),
            }
        )
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    return rows


def scaling_figure(report):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = report["scaling"]
    fig, ax = plt.subplots(figsize=(6.0, 4.0), constrained_layout=True)
    sizes = [r["batch"] for r in rows]
    ax.loglog(sizes, [r["solves_per_second"] for r in rows], "o-", label="jboom solve_batch")
    for row, style in zip(report["casadi"], ("--", ":"), strict=False):
        label = "CasADi + IPOPT" + (" (C code)" if row["jit"] else " (virtual machine)")
        ax.axhline(row["solves_per_second"], color="k", linestyle=style, label=label)
    loop = report["jboom"]["loop"]["solves_per_second"]
    ax.axhline(loop, color="C1", linestyle="-.", label="jboom loop of single solves")
    ax.set_xlabel("batch size (points in one call)")
    ax.set_ylabel("optimizations per second")
    c0, c1 = report["stiffness_range"]
    ax.set_title(f"stiffness sweep c = {c0:g} to {c1:g} N/m, RMS torque + residual", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    return fig


def casadi_build(row) -> str:
    """The CasADi build of a row of `bench_casadi`, in words."""
    return "C code (gcc -O2)" if row["jit"] else "virtual machine"


def markdown(report) -> str:
    """The tables of `docs/sweeps.md` from a report."""
    m, j = report["machine"], report["jboom"]
    batched, loop = j["batched"], j["loop"]
    c0, c1 = report["stiffness_range"]
    lines = [
        f"{report['points']} stiffness values {c0:.0e} to {c1:.0e} N/m (log), T = "
        f"{report['duration']:g} s, {report['n_control']} control points, criterion "
        f"`{report['criterion']}` (frame simulation: {report['criterion_fixed_steps']} equal "
        f"steps), gtol {report['gtol']:g}. {m['cpu_count']} CPU cores ({m['processor']}), "
        f"backend {m['backend']}, {len(m['devices'])} device; jax {m['jax']}, diffrax "
        f"{m['diffrax']}, equinox {m['equinox']}, optax {m['optax']}, casadi {m['casadi']}.",
        "",
        "| method | time for all points | compile / build | solves/s | converged |",
        "|---|---|---|---|---|",
        f"| jboom `solve_batch`, one call | {batched['seconds']:.1f} s | "
        f"{batched['compile_seconds']:.0f} s | {batched['solves_per_second']:.2f} | "
        f"{batched['converged']}/{report['points']} |",
        f"| jboom, loop of jitted `solve_point` | {loop['seconds']:.1f} s | "
        f"{loop['compile_seconds']:.0f} s | {loop['solves_per_second']:.2f} | "
        f"{loop['converged']}/{report['points']} |",
    ]
    for row in report["casadi"]:
        lines.append(
            f"| CasADi + IPOPT, {casadi_build(row)}, warm-started | {row['seconds']:.1f} s | "
            f"{row['build_seconds']:.1f} s | {row['solves_per_second']:.2f} | "
            f"{row['success']}/{report['points']} |"
        )
    lines += [
        "",
        "| batch size | time | compile | solves/s | mean iterations |",
        "|---|---|---|---|---|",
    ]
    for row in report["scaling"]:
        lines.append(
            f"| {row['batch']} | {row['seconds']:.1f} s | {row['compile_seconds']:.0f} s | "
            f"{row['solves_per_second']:.2f} | {row['mean_iterations']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=2 if SMOKE else 64)
    parser.add_argument("--sizes", default="2" if SMOKE else "1,4,16,64,256,1024")
    parser.add_argument("--c-min", type=float, default=1e5)
    parser.add_argument("--c-max", type=float, default=2e5 if SMOKE else 1e6)
    parser.add_argument("--n-control", type=int, default=8 if SMOKE else 20)
    parser.add_argument("--residual-weight", type=float, default=1.0)
    parser.add_argument("--runs", type=int, default=1, help="Timed runs of the batch (best).")
    parser.add_argument("--no-jit", action="store_true", help="Skip CasADi's C code.")
    parser.add_argument("--out", type=Path, default=Path("results/benchmark_sweep"))
    parser.add_argument("--docs", action="store_true", help="Write docs/figures/sweep_*.png.")
    args = parser.parse_args(argv)

    problem = Problem(args.c_min, args.c_max, args.n_control, args.residual_weight)
    timings, reference = bench_jboom(problem, args.points, args.runs)
    print(json.dumps(timings["batched"]), file=sys.stderr, flush=True)
    casadi = [bench_casadi(problem, args.points, False, reference)]
    if not (SMOKE or args.no_jit):
        casadi.append(bench_casadi(problem, args.points, True, reference))
    best = max(casadi, key=lambda row: row["solves_per_second"])
    report = {
        "points": args.points,
        "stiffness_range": [args.c_min, args.c_max],
        "duration": problem.duration,
        "n_control": args.n_control,
        "criterion": {"torque": 1.0, "residual": args.residual_weight},
        "criterion_fixed_steps": problem.n_steps,
        "gtol": problem.settings.gtol,
        "jboom": timings,
        "casadi": casadi,
        "throughput_ratio_batched_over_casadi": {
            ("jit" if row["jit"] else "vm"): timings["batched"]["solves_per_second"]
            / row["solves_per_second"]
            for row in casadi
        },
        "throughput_ratio_batched_over_best_casadi": timings["batched"]["solves_per_second"]
        / best["solves_per_second"],
        "throughput_ratio_batched_over_loop": timings["batched"]["solves_per_second"]
        / timings["loop"]["solves_per_second"],
        "scaling": bench_scaling(problem, [int(s) for s in args.sizes.split(",")]),
        "machine": machine(),
        "smoke": SMOKE,
    }
    print(json.dumps(report, indent=2))
    figure = scaling_figure(report)
    from jboom.io import figure_png

    png = figure_png(figure)
    write_directory(
        args.out,
        {
            "benchmark.json": json_bytes(report),
            "provenance.json": json_bytes(provenance()),
            "sweep_scaling.png": png,
            "table.md": markdown(report).encode(),
        },
    )
    if args.docs:
        (ROOT / "docs" / "figures" / "sweep_scaling.png").write_bytes(png)
    return report


if __name__ == "__main__":
    main()
