"""Benchmark: the sweeps of the criterion options, jboom batched against a loop of CasADi +
IPOPT solves of the same NLP, in one run, at matched accuracy.

Two cases (`--case`, default both):

- `rate`: a grid over the torque-rate weight delta x the stiffness c (`--rate-weight` of
  `jboom sweep`, smooth ends, plus a residual-vibration term of weight `--residual-weight`
  so that the optimum depends on c): `WeightedCriterion({"torque": 1, "residual": w},
  rate_weight=delta)`;
- `zero_residual`: a sweep over c of the RMS torque subject to zero residual vibration
  (`--zero-residual`: SQP in every lane).

jboom runs each case as `jboom sweep` runs a group: the group's batch, criterion, constraints
and frame settings from `SweepConfig` (its equal steps sized for the stiffest point), one
`jboom.solve_batch` call for every point. Its first call compiles; the compile time is that
call minus the best warm call. CasADi + IPOPT (`jboom.reference.CasadiSweep`) solves the same
B-spline NLP (the same quadrature, the frame by the same number of equal 8th-order steps:
DOP853's tableau unrolled in CasADi's graph; delta and c parameters of one NLP; zero residual as
two equality constraints) point after point in the grid's order, each warm-started from the
previous optimum, with its virtual machine and with C code compiled by gcc -O2.

Reported per case: the throughput ratio (jboom's warm batch against IPOPT's solves alone) and
the end-to-end ratio (jboom's first call, compilation included, against CasADi's NLP building
plus its solves), for both CasADi builds; then jboom's solves per second against the batch
size (the case's lanes repeated), with the mean and the largest iteration count per batch:
a vmapped while loop runs every lane until its slowest lane stops, so the batch's work is
its size times its largest iteration count (the table's lane-iterations per second).

    python experiments/benchmark_sweep_cases.py [--case rate,zero_residual] [--points 64]
        [--sizes 1,4,16,64,256,1024] [--runs 3] [--out DIR] [--docs]

`--docs` writes the tables into docs/performance.md. SMOKE=1 runs 4 points of each case with
8 control points, one run, no C code, and one batch size.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import numpy as np  # noqa: E402

import jboom  # noqa: E402
from jboom.io import provenance, write_benchmark  # noqa: E402
from jboom.reference import CasadiSweep  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchmark_sweep import _relative, casadi_build, machine  # noqa: E402

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
ROOT = Path(__file__).resolve().parent.parent
CASES = ("rate", "zero_residual")


def _take_points(tree, index):
    return jax.tree.map(lambda x: x[index] if eqx.is_array(x) else x, tree)


def sweep_mapping(case: str, args) -> dict:
    """The `jboom sweep` configuration of `case` with `args.points` points."""
    common = {"n_control": args.n_control, "duration": 1.0, "chunk_size": args.points}
    c_range = f"{args.c_min:g}:{args.c_max:g}"
    if case == "rate":
        side = math.isqrt(args.points)
        if side * side != args.points:
            raise SystemExit(f"--points must be a square for the rate case, got {args.points}")
        return {
            **common,
            "rate_weight": f"{args.delta_min:g}:{args.delta_max:g}:{side}",
            "stiffness": f"{c_range}:{side}:log",
            "ends": "smooth",
            "weights": {"residual": args.residual_weight},
        }
    return {**common, "stiffness": f"{c_range}:{args.points}:log", "zero_residual": True}


class Case:
    """One case's sweep group, as `jboom sweep` computes it, and its `solve(index)`: one
    `solve_batch` call for the points `index` of the group (repeated points allowed)."""

    def __init__(self, name: str, args):
        self.name = name
        self.config = jboom.SweepConfig.from_mapping(sweep_mapping(name, args))
        (group,) = self.config.groups
        self.batch, self.frame = self.config.group_batch(group), self.config.frame_settings(group)
        self.space = self.config.space(group)
        self.settings = self.config.minimize_settings(group)
        self.criterion = self.config.criterion(group)
        self.constraints = self.batch[3]
        self.lanes = self.config.lane_values(group.index)
        self.points = group.index.size

    def solve(self, index):
        params, manoeuvre, criterion, constraints = _take_points(self.batch, np.asarray(index))
        return jboom.solve_batch(
            params,
            manoeuvre,
            self.space,
            criterion,
            self.settings,
            self.frame,
            constraints=constraints,
        )

    def memory(self, size: int) -> dict:
        """XLA's memory analysis of the program of `solve_batch` for `size` lanes on one
        device, `jax.vmap` of `solve_point` (compiled ahead of time: the compile time again)."""
        batch = _take_points(self.batch, np.arange(size) % self.points)
        space, settings, frame = self.space, self.settings, self.frame

        def lanes(batch):
            def lane(params, manoeuvre, criterion, constraints):
                return jboom.solve_point(
                    params, manoeuvre, space, criterion, settings, frame, constraints
                )

            return jax.vmap(lane)(*batch)

        analysis = eqx.filter_jit(lanes).lower(batch).lowered.compile().memory_analysis()
        names = ("temp_size_in_bytes", "argument_size_in_bytes", "output_size_in_bytes")
        return {name: int(getattr(analysis, name)) for name in names}

    @property
    def n_steps(self) -> int:
        """The equal steps of the frame simulation in the optimized problem."""
        if self.constraints is not None:
            return int(self.constraints.simulation.fixed_steps)
        return int(self.criterion.simulation.fixed_steps)

    def casadi(self, jit: bool) -> CasadiSweep:
        params, manoeuvre = _take_points(self.batch[:2], 0)
        zero = self.name == "zero_residual"
        return CasadiSweep(
            params,
            manoeuvre,
            n_control=self.space.n_control,
            degree=self.space.degree,
            ends=self.space.ends,
            quadrature_order=self.space.quadrature_order,
            residual_weight=0.0 if zero else float(self.criterion.weights["residual"][0]),
            rate_weight=0.0 if zero else None,
            zero_residual=zero,
            n_steps=self.n_steps,
            jit=jit,
        )


def _timed(fn):
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


def bench_jboom(case: Case, runs: int) -> tuple[dict, object]:
    index = np.arange(case.points)
    first, result = _timed(lambda: case.solve(index))
    warm = [_timed(lambda: case.solve(index))[0] for _ in range(runs)]
    seconds = min(warm)
    return {
        "first_call_seconds": first,
        "seconds": seconds,
        "compile_seconds": first - seconds,
        "solves_per_second": case.points / seconds,
        "converged": int(np.sum(np.asarray(result.converged))),
        "iterations": np.asarray(result.iterations).tolist(),
        "max_residual_amplitude_rad": float(np.max(np.asarray(result.residual_amplitude))),
    }, result


def bench_casadi(case: Case, jit: bool, reference) -> dict:
    nlp = case.casadi(jit)
    start = time.perf_counter()
    rates = case.lanes.get("rate_weight")
    solved = nlp.sweep(case.lanes["stiffness"], rates)
    seconds = time.perf_counter() - start
    difference = _relative([p.criterion for p in solved], reference.criterion)
    return {
        "jit": jit,
        "build_seconds": nlp.build_seconds,
        "seconds": seconds,
        "end_to_end_seconds": nlp.build_seconds + seconds,
        "solves_per_second": case.points / seconds,
        "success": int(sum(p.success for p in solved)),
        "statuses": sorted({p.status for p in solved}),
        "iterations": [p.iterations for p in solved],
        "max_relative_difference_vs_jboom": float(np.max(difference)),
        "max_abs_coefficient_difference_rad": float(
            np.max(
                np.abs(
                    np.array([p.coefficients for p in solved]) - np.asarray(reference.coefficients)
                )
            )
        ),
        "max_residual_amplitude_rad": float(max(p.residual_amplitude for p in solved)),
    }


def bench_scaling(case: Case, sizes) -> list[dict]:
    rows = []
    for size in sizes:
        index = np.arange(size) % case.points
        first, _ = _timed(lambda: case.solve(index))  # noqa: B023
        seconds, result = _timed(lambda: case.solve(index))  # noqa: B023
        iterations = np.asarray(result.iterations)
        rows.append(
            {
                "batch": size,
                "seconds": seconds,
                "compile_seconds": first - seconds,
                "solves_per_second": size / seconds,
                "converged": int(np.sum(np.asarray(result.converged))),
                "mean_iterations": float(np.mean(iterations)),
                "max_iterations": int(np.max(iterations)),
                "lane_iterations_per_second": size * int(np.max(iterations)) / seconds,
            }
        )
        print(json.dumps({"case": case.name, **rows[-1]}), file=sys.stderr, flush=True)
    return rows


def diagnose(case: Case, size: int) -> dict:
    """Where a batch of `size` lanes loses throughput against the case's `points`-lane
    batch: one call of `size` lanes against `size / points` calls of `points` lanes (the same
    lanes, the smaller program), and both programs' memory (XLA's temporaries per lane)."""
    calls = size // case.points
    index = np.arange(size) % case.points
    case.solve(index)  # compiled (and timed) by the scaling rows when `size` is among them
    one = min(_timed(lambda: case.solve(index))[0] for _ in range(2))
    chunked = min(
        _timed(lambda: [case.solve(np.arange(case.points)) for _ in range(calls)])[0]
        for _ in range(2)
    )
    memory = {n: case.memory(n) for n in (case.points, size)}
    return {
        "batch": size,
        "one_call_seconds": one,
        "chunked_seconds": chunked,
        "chunk": case.points,
        "memory": {str(n): m for n, m in memory.items()},
        "temp_bytes_per_lane": {str(n): m["temp_size_in_bytes"] / n for n, m in memory.items()},
    }


def run_case(name: str, args, sizes) -> dict:
    case = Case(name, args)
    jboom_row, reference = bench_jboom(case, args.runs)
    print(json.dumps({"case": name, **jboom_row}), file=sys.stderr, flush=True)
    builds = [False] if (SMOKE or args.no_jit) else [False, True]
    casadi = [bench_casadi(case, jit, reference) for jit in builds]
    jboom_total = jboom_row["first_call_seconds"]
    return {
        "case": name,
        "sweep": sweep_mapping(name, args),
        "criterion": case.config.criterion_name,
        "points": case.points,
        "n_control": case.space.n_control,
        "ends": case.space.ends,
        "frame_steps": case.n_steps,
        "gtol": case.settings.gtol,
        "jboom": jboom_row,
        "casadi": casadi,
        "throughput_ratio": {
            ("jit" if r["jit"] else "vm"): jboom_row["solves_per_second"] / r["solves_per_second"]
            for r in casadi
        },
        "end_to_end_ratio": {
            ("jit" if r["jit"] else "vm"): r["end_to_end_seconds"] / jboom_total for r in casadi
        },
        "end_to_end_ratio_vs_faster_casadi": min(r["end_to_end_seconds"] for r in casadi)
        / jboom_total,
        "scaling": bench_scaling(case, sizes),
        "diagnosis": [diagnose(case, size) for size in args.diagnose],
    }


def markdown(report) -> str:
    """The tables of docs/performance.md from a report."""
    m = report["machine"]
    lines = [
        f"Measured by `python experiments/benchmark_sweep_cases.py{report['command']}` on "
        f"{m['cpu_count']} CPU cores ({m['processor']}), backend {m['backend']}, "
        f"{len(m['devices'])} device; jax {m['jax']}, diffrax {m['diffrax']}, equinox "
        f"{m['equinox']}, casadi {m['casadi']}; git {report['provenance']['git_revision']}; "
        f"load average {report['load_average']:.1f} at the start; jboom's batch time the best "
        f"of {report['runs']} warm calls.",
        "",
        "| case | points | method | compile / build | time for all points | solves/s | "
        "throughput ratio | end to end | end-to-end ratio | converged | criterion difference |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in report["cases"]:
        j, n = row["jboom"], row["points"]
        label = (
            f"{row['case']}: {row['criterion']}, {row['ends']} ends, n = {row['n_control']}, "
            f"{row['frame_steps']} frame steps"
        )
        lines.append(
            f"| {label} | {n} | jboom `solve_batch`, one call | {j['compile_seconds']:.1f} s | "
            f"{j['seconds']:.2f} s | {j['solves_per_second']:.1f} | | "
            f"{j['first_call_seconds']:.1f} s | | {j['converged']}/{n} | |"
        )
        for c in row["casadi"]:
            key = "jit" if c["jit"] else "vm"
            lines.append(
                f"| | | CasADi + IPOPT, {casadi_build(c)}, warm-started | {c['build_seconds']:.1f} s | "
                f"{c['seconds']:.2f} s | {c['solves_per_second']:.1f} | "
                f"**{row['throughput_ratio'][key]:.1f}x** | {c['end_to_end_seconds']:.1f} s | "
                f"**{row['end_to_end_ratio'][key]:.2f}x** | {c['success']}/{n} | "
                f"{c['max_relative_difference_vs_jboom']:.1e} |"
            )
    lines += [
        "",
        "| case | batch size | time | compile | solves/s | mean / largest iterations | "
        "lane-iterations/s |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in report["cases"]:
        for s in row["scaling"]:
            lines.append(
                f"| {row['case']} | {s['batch']} | {s['seconds']:.2f} s | "
                f"{s['compile_seconds']:.0f} s | {s['solves_per_second']:.1f} | "
                f"{s['mean_iterations']:.1f} / {s['max_iterations']} | "
                f"{s['lane_iterations_per_second']:.0f} |"
            )
    diagnoses = [(row["case"], d) for row in report["cases"] for d in row["diagnosis"]]
    if diagnoses:
        lines += [
            "",
            "| case | batch | one call | chunks of the small batch | XLA temporaries per lane "
            "(small batch; this batch) |",
            "|---|---|---|---|---|",
        ]
    for name, d in diagnoses:
        per_lane = d["temp_bytes_per_lane"]
        lines.append(
            f"| {name} | {d['batch']} | {d['one_call_seconds']:.2f} s | "
            f"{d['chunked_seconds']:.2f} s ({d['batch'] // d['chunk']} x {d['chunk']}) | "
            f"{per_lane[str(d['chunk'])] / 1024:.0f} KiB; {per_lane[str(d['batch'])] / 1024:.0f} KiB |"
        )
    lines += [
        "",
        "Ratios above 1: jboom is faster. Throughput: jboom's warm batch against IPOPT's solves "
        "alone; end to end: jboom's first call (tracing and compilation included) against "
        "CasADi's NLP building plus its solves. The criterion difference is the largest "
        "relative difference of the optimum's criterion from jboom's over the points.",
    ]
    return "\n".join(lines) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", default=",".join(CASES), help="rate, zero_residual or both.")
    parser.add_argument("--points", type=int, default=4 if SMOKE else 64)
    parser.add_argument("--sizes", default="4" if SMOKE else "1,4,16,64,256,1024")
    parser.add_argument("--c-min", type=float, default=1e5)
    parser.add_argument("--c-max", type=float, default=2e5 if SMOKE else 1e6)
    parser.add_argument("--delta-min", type=float, default=0.01)
    parser.add_argument("--delta-max", type=float, default=0.1)
    parser.add_argument("--residual-weight", type=float, default=1.0)
    parser.add_argument("--n-control", type=int, default=8 if SMOKE else 20)
    parser.add_argument("--runs", type=int, default=1 if SMOKE else 3)
    parser.add_argument("--no-jit", action="store_true", help="Skip CasADi's C code.")
    parser.add_argument(
        "--diagnose",
        type=lambda text: [int(s) for s in text.split(",") if s],
        default=[],
        help="Batch sizes (multiples of --points) to compare with chunks of --points lanes.",
    )
    parser.add_argument("--out", type=Path, default=Path("results/benchmark_sweep_cases"))
    parser.add_argument("--docs", action="store_true", help="Write the tables into docs.")
    args = parser.parse_args(argv)
    cases = args.case.split(",")
    if not set(cases) <= set(CASES):
        raise SystemExit(f"--case takes {', '.join(CASES)}, got {args.case!r}")
    sizes = [int(s) for s in args.sizes.split(",")]

    load = os.getloadavg()[0]
    report = {
        "command": "".join(f" {a}" for a in (sys.argv[1:] if argv is None else argv)),
        "cases": [run_case(name, args, sizes) for name in cases],
        "runs": args.runs,
        "load_average": load,
        "machine": machine(),
        "provenance": provenance(),
        "smoke": SMOKE,
    }
    print(json.dumps(report, indent=2))
    docs = ROOT / "docs" / "performance.md" if args.docs else None
    write_benchmark(args.out, report, markdown(report), docs, "benchmark_sweep_cases")
    return report


if __name__ == "__main__":
    main()
