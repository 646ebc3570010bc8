"""Benchmark: jboom's compiled optimization, the cold `jboom optimize --json` command, and the
paper's method (solve_bvp on the Euler-Poisson equation 8), for the same cases, side by side in
one run.

    python experiments/benchmark_optimize.py [--repeats 20] [--out results/benchmark] [--docs]
        [--before PATH]

Accuracy is matched: each method's RMS torque is compared with a tight-tolerance BVP solve
(tol 1e-10 with a refined mesh), and the table reports both errors next to the timings.
`--docs` rewrites the generated section of docs/performance.md from this run. `--before PATH`
(another checkout of jboom) also times cold `jboom optimize --json` processes of that checkout
and of this one, interleaved, without a compilation cache: wall time and CPU time (user +
system of the process and its threads), whose ratio a busy machine disturbs less.
SMOKE=1 shrinks the repeats for the tests.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jboom  # noqa: E402
from jboom import solve_motion  # noqa: E402
from jboom.io import (  # noqa: E402
    json_bytes,
    provenance,
    replace_marked_section,
    write_directory,
)
from jboom.reference import solve_rms_torque_bvp  # noqa: E402

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
CASES = (1.0, 3.0)
N_CONTROL = 20
BVP_TOL = 1e-8  # matched accuracy: RMS error ~1e-11, no worse than jboom's (see the table)
REFERENCE_TOL = 1e-10
BEGIN, END = "<!-- benchmark_optimize:begin -->", "<!-- benchmark_optimize:end -->"


def _median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def bench_case(duration, repeats):
    params = jboom.BoomParameters()
    manoeuvre = jboom.Manoeuvre(np.deg2rad(45.0), np.deg2rad(85.0), duration)
    space = jboom.SplineSpace(n_control=N_CONTROL)
    solve = jax.jit(lambda p, m: solve_motion(p, m, space))
    start = time.perf_counter()
    result = jax.block_until_ready(solve(params, manoeuvre))
    compile_s = time.perf_counter() - start
    jboom_s = _median_time(lambda: jax.block_until_ready(solve(params, manoeuvre)), repeats)
    bvp_kwargs = dict(
        inertia=float(params.driven_inertia),
        static_moment=float(params.static_moment),
        duration=duration,
        alpha_start=float(manoeuvre.alpha_start),
        alpha_end=float(manoeuvre.alpha_end),
    )
    reference = solve_rms_torque_bvp(**bvp_kwargs, tol=REFERENCE_TOL).rms_torque
    bvp = solve_rms_torque_bvp(**bvp_kwargs, tol=BVP_TOL)
    bvp_s = _median_time(
        lambda: solve_rms_torque_bvp(**bvp_kwargs, tol=BVP_TOL), max(3, repeats // 4)
    )
    return {
        "duration_s": duration,
        "n_control": N_CONTROL,
        "jboom_compiled_s": jboom_s,
        "jboom_compile_s": compile_s,
        "jboom_iterations": int(result.iterations),
        "jboom_rel_error": abs(float(result.criterion) - reference) / reference,
        "bvp_tol": BVP_TOL,
        "bvp_s": bvp_s,
        "bvp_rel_error": abs(bvp.rms_torque - reference) / reference,
        "bvp_over_jboom": bvp_s / jboom_s,
    }


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _cli_once(env, *extra, cpu=False):
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "jboom.cli", "optimize", "--json"]
        cmd += ["--out", str(Path(tmp) / "out"), *extra]
        start, start_cpu = time.perf_counter(), _children_cpu()
        done = subprocess.run(cmd, capture_output=True, text=True, env=env)
        elapsed, used = time.perf_counter() - start, _children_cpu() - start_cpu
    if done.returncode != 0:
        raise RuntimeError(f"jboom optimize failed: {done.stderr}")
    summary = json.loads(done.stdout)
    if cpu:
        return elapsed, used, summary
    return elapsed, summary["rms_torque"]


def bench_before_after(before: Path, repeats):
    """Cold `jboom optimize --json` (no compilation cache) of the checkout `before` and of
    this one, interleaved: median wall and CPU times and their ratios."""
    here = Path(__file__).resolve().parent.parent
    base = dict(os.environ, JBOOM_NO_CACHE="1")
    runs = {"before": [], "after": []}
    for _ in range(repeats):
        for label, root in (("before", before), ("after", here)):
            env = dict(base, PYTHONPATH=str(Path(root).resolve()))
            runs[label].append(_cli_once(env, cpu=True))
    rows = {}
    for label, done in runs.items():
        rows[label] = {
            "wall_s": statistics.median(r[0] for r in done),
            "cpu_s": statistics.median(r[1] for r in done),
            "runs_wall_s": [r[0] for r in done],
            "runs_cpu_s": [r[1] for r in done],
            "n_control": done[-1][2].get("n_control", 20),
            "rms_torque": done[-1][2]["rms_torque"],
        }
    return rows


def bench_cli(repeats):
    """Wall time of fresh `jboom optimize --json` processes (imports, compilation, figures):
    with no compilation cache, with an empty cache (the first run ever on a machine: a new
    cache folder for each repetition), and with the cache such a run left (every later run)."""

    def summary(runs):
        return {
            "median_s": statistics.median(r[0] for r in runs),
            "runs_s": [r[0] for r in runs],
            "rms_torque": runs[-1][1],
        }

    def timed(env, extra, n):
        return summary([_cli_once(env, *extra) for _ in range(n)])

    base = dict(os.environ)
    base.pop("JBOOM_NO_CACHE", None)
    rows = {"no compilation cache": timed(dict(base, JBOOM_NO_CACHE="1"), [], repeats)}
    first = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as cache:
            first.append(_cli_once(dict(base, JBOOM_CACHE_DIR=cache)))
    rows["first run, empty cache"] = summary(first)
    with tempfile.TemporaryDirectory() as cache:
        warm = dict(base, JBOOM_CACHE_DIR=cache)
        _cli_once(warm)  # fills the cache
        rows["repeated run, warm cache"] = timed(warm, [], repeats)
        rows["repeated run, warm cache, --no-plots"] = timed(warm, ["--no-plots"], repeats)
    return rows


def machine():
    import importlib.metadata as md

    return {
        "cpu_count": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "jax": md.version("jax"),
        "diffrax": md.version("diffrax"),
        "optax": md.version("optax"),
        "scipy": md.version("scipy"),
        "backend": jax.default_backend(),
        "load_average_1min": os.getloadavg()[0],
    }


def markdown(report) -> str:
    m = report["machine"]
    lines = [
        BEGIN,
        f"Measured by `python experiments/benchmark_optimize.py --docs` on {m['cpu_count']} "
        f"CPU cores ({m['processor']}), Python {m['python']}, jax {m['jax']}, "
        f"diffrax {m['diffrax']}, optax {m['optax']}, scipy {m['scipy']}, backend "
        f"{m['backend']}; git {report['provenance']['git_revision']}; load average "
        f"{m['load_average_1min']:.1f} at the start (other jobs on the machine inflate times).",
        "",
        "| case | jboom compiled | paper's method (solve_bvp, tol "
        f"{BVP_TOL:g}) | ratio bvp/jboom | jboom rel. error | bvp rel. error | iterations |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in report["cases"]:
        lines.append(
            f"| T = {r['duration_s']:g} s, n = {r['n_control']} | {r['jboom_compiled_s'] * 1e3:.2f} ms"
            f" | {r['bvp_s'] * 1e3:.1f} ms | **{r['bvp_over_jboom']:.0f}x** | "
            f"{r['jboom_rel_error']:.1e} | {r['bvp_rel_error']:.1e} | {r['jboom_iterations']} |"
        )
    cli = report["cli"]
    first = report["cases"][0]
    lines += [
        "",
        "Errors are relative to a solve_bvp reference at tol "
        f"{REFERENCE_TOL:g}. jboom's one-off compilation of the optimizer took "
        f"{first['jboom_compile_s']:.2f} s.",
        "",
        "| cold `jboom optimize --json` (fresh process) | median wall time | ratio to the "
        "no-cache run |",
        "|---|---|---|",
    ]
    baseline = cli["no compilation cache"]["median_s"]
    for label, row in cli.items():
        lines.append(f"| {label} | {row['median_s']:.2f} s | {row['median_s'] / baseline:.2f} |")
    if "before_after" in report:
        rows = report["before_after"]
        lines += [
            "",
            f"Cold `jboom optimize --json` without a cache, {len(rows['after']['runs_wall_s'])} "
            "interleaved runs each: before (a checkout without the accuracy contract, 20 "
            "control points and no check) and after (the check solve, the error estimates).",
            "",
            "| cold `jboom optimize --json` | n_control | median wall time | median CPU time |",
            "|---|---|---|---|",
        ]
        for label, row in rows.items():
            lines.append(
                f"| {label} | {row['n_control']} | {row['wall_s']:.2f} s | {row['cpu_s']:.2f} s |"
            )
        wall = rows["after"]["wall_s"] / rows["before"]["wall_s"]
        cpu = rows["after"]["cpu_s"] / rows["before"]["cpu_s"]
        lines.append(f"| ratio after/before | | {wall:.2f} | {cpu:.2f} |")
    lines.append(END)
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3 if SMOKE else 20)
    parser.add_argument("--cli-repeats", type=int, default=1 if SMOKE else 3)
    parser.add_argument("--out", type=Path, default=Path("results/benchmark"))
    parser.add_argument("--docs", action="store_true")
    parser.add_argument("--before", type=Path, default=None)
    args = parser.parse_args(argv)
    report = {
        "machine": machine(),
        "provenance": provenance(),
        "cases": [bench_case(T, args.repeats) for T in CASES],
        "cli": bench_cli(args.cli_repeats),
    }
    if args.before is not None:
        report["before_after"] = bench_before_after(args.before, max(args.cli_repeats, 1))
    table = markdown(report)
    write_directory(args.out, {"benchmark.json": json_bytes(report), "table.md": table.encode()})
    if args.docs:
        docs = Path(__file__).resolve().parent.parent / "docs"
        replace_marked_section(docs / "performance.md", BEGIN, END, table)
    print(table)
    return report


if __name__ == "__main__":
    main()
