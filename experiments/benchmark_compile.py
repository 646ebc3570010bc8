"""Benchmark: compile time beside run time of the criteria with frame terms, each measured in a
fresh process (no compiled program or traced function carried over).

For the torque alone (the reference) and for each frame term (`deflection`, `residual`,
`peak_rod_force`, `rms_rod_force`, each with weight 1 beside the torque's), as `jboom optimize`
sets them up (paper values, T = 1 s, 20 control points, the frame simulation with equal steps,
20 per period, gtol 1e-6 where a term is simulated):

- `value_and_grad`: `jax.jit(jax.value_and_grad(loss))` over the free control points;
- `solve_motion`: the whole jitted optimization (`jboom.solve_motion`);
- `batch`: the 64-lane batched sweep program of `experiments/benchmark_sweep.py` (stiffness
  1e5 to 1e6 N/m, the criterion's simulation sized for the stiffest lane, the frame response
  of every optimum), for the torque alone and `residual` by default (`--batch-terms`).

Compile time is the wall time of tracing, lowering and compiling (`jit(...).lower(...)
.compile()`); run time the median of `--repeats` calls of the compiled program. The script
uses only names that exist in jboom before and after its simulation's reorganisation, so the
same file times an older checkout:

    python experiments/benchmark_compile.py [--repeats 5] [--out FILE] [--against CHECKOUT]
    PYTHONPATH=/path/to/other/checkout python experiments/benchmark_compile.py --out FILE

`--against CHECKOUT` runs every measurement in that checkout too, right after this one's (the
two side by side under the same load), and reports the ratios.

SMOKE=1 shrinks it (two terms, 4 lanes, one repeat) for the tests.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import subprocess
import sys
import time
from pathlib import Path

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
TERMS = ("torque", "deflection", "residual", "peak_rod_force", "rms_rod_force")
PARTS = ("value_and_grad", "solve_motion", "batch")


def _setup(term: str, stiffness=5e5):
    import jboom

    params = jboom.BoomParameters(stiffness=stiffness)
    manoeuvre = jboom.Manoeuvre()
    space = jboom.SplineSpace(n_control=8 if SMOKE else 20)
    weights = {"torque": 1.0} if term == "torque" else {"torque": 1.0, term: 1.0}
    steps = jboom.fixed_steps_for(jboom.BoomParameters(stiffness=1e6), 1.0)
    criterion = jboom.WeightedCriterion(
        weights, simulation=jboom.SimulationSettings(fixed_steps=steps)
    )
    # `MinimiseSettings` in a checkout older than the one spelling
    settings_type = getattr(jboom, "MinimizeSettings", None) or jboom.MinimiseSettings
    settings = settings_type(gtol=1e-8 if term == "torque" else 1e-6)
    return params, manoeuvre, space, criterion, settings


def _program(term: str, part: str, lanes: int):
    """(jitted function, its arguments, a summary of its output) for one measurement."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import numpy as np

    import jboom

    params, manoeuvre, space, criterion, settings = _setup(term)
    x0 = space.free_part(space.initial_coefficients(manoeuvre.alpha_start, manoeuvre.alpha_end))
    if part == "value_and_grad":

        def loss(x):
            return criterion.loss(params, space.motion(x, manoeuvre))

        def summary(out):
            return {"value": float(out[0]), "gradient_norm": float(jnp.linalg.norm(out[1]))}

        return jax.jit(jax.value_and_grad(loss)), (x0,), summary
    if part == "solve_motion":

        def summary(out):
            return {
                "criterion": float(out.criterion),
                "iterations": int(out.iterations),
                "status": int(out.status),
            }

        args = (params, manoeuvre, space, criterion, settings)
        return eqx.filter_jit(jboom.solve_motion), args, summary
    import inspect

    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    stiffness = np.geomspace(1e5, 1e6, lanes)
    batch_params = jboom.broadcast_batch(jboom.BoomParameters(stiffness=stiffness))
    batch_manoeuvre = jboom.broadcast_batch(manoeuvre, lanes)
    stiffest = jboom.BoomParameters(stiffness=stiffness.max())
    frame = jboom.FrameSettings(
        max_steps=int(jboom.frame_steps(stiffest, manoeuvre.duration, jboom.FrameSettings()))
    )
    devices = jax.devices()
    sharding = NamedSharding(Mesh(np.asarray(devices), ("points",)), PartitionSpec("points"))
    batch = (batch_params, batch_manoeuvre, jboom.broadcast_batch(criterion, lanes))
    batch = jax.tree.map(lambda x: jax.device_put(x, sharding) if eqx.is_array(x) else x, batch)

    def summary(out):
        return {
            "converged": int(np.sum(np.asarray(out.converged))),
            "criterion": np.asarray(out.criterion).tolist(),
        }

    # the argument order of `solve_point` (an older checkout takes the criterion before the space)
    space_first = list(inspect.signature(jboom.solve_point).parameters)[2] == "space"

    @eqx.filter_jit
    def program(batch):
        def lane(params, manoeuvre, criterion):
            if space_first:
                return jboom.solve_point(params, manoeuvre, space, criterion, settings, frame)
            return jboom.solve_point(params, manoeuvre, criterion, space, settings, frame)

        return jax.vmap(lane)(*batch)

    return program, (batch,), summary


def measure(term: str, part: str, repeats: int, lanes: int) -> dict:
    """One measurement in this process (call it in a fresh one)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    fn, args, summary = _program(term, part, lanes)
    start = time.perf_counter()
    lowered = fn.lower(*args)
    lower_seconds = time.perf_counter() - start
    compiled = lowered.compile()
    compile_seconds = time.perf_counter() - start
    out = jax.block_until_ready(compiled(*args))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - start)
    times.sort()
    return {
        "term": term,
        "part": part,
        "compile_seconds": compile_seconds,
        "trace_and_lower_seconds": lower_seconds,
        "run_seconds": times[len(times) // 2],
        **summary(out),
    }


def _in_fresh_process(term, part, repeats, lanes, pythonpath=None) -> dict:
    env = dict(os.environ, JBOOM_NO_CACHE="1")
    if pythonpath is not None:
        env["PYTHONPATH"] = pythonpath
    command = [sys.executable, __file__, "--one", term, part, "--repeats", str(repeats)]
    command += ["--lanes", str(lanes)]
    done = subprocess.run(command, capture_output=True, text=True, env=env, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{term} {part} failed:\n{done.stderr[-4000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--one", nargs=2, metavar=("TERM", "PART"), help=argparse.SUPPRESS)
    parser.add_argument("--repeats", type=int, default=1 if SMOKE else 5)
    parser.add_argument("--lanes", type=int, default=4 if SMOKE else 64)
    parser.add_argument("--terms", default="torque,residual" if SMOKE else ",".join(TERMS))
    parser.add_argument("--parts", default=",".join(PARTS))
    parser.add_argument(
        "--batch-terms", default="torque,residual", help="Terms of the batched program."
    )
    parser.add_argument(
        "--against",
        help="Another checkout (its root): every measurement also runs there, right after "
        "this one, and the report gives the ratios.",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("experiments/results/benchmark_compile.json")
    )
    parser.add_argument(
        "--docs", action="store_true", help="Write the table into docs/performance.md."
    )
    args = parser.parse_args(argv)
    if args.one:
        print(json.dumps(measure(*args.one, args.repeats, args.lanes)))
        return None
    rows = []
    for term in args.terms.split(","):
        for part in args.parts.split(","):
            if part == "batch" and term not in args.batch_terms.split(","):
                continue
            row = _in_fresh_process(term, part, args.repeats, args.lanes)
            if args.against:
                other = _in_fresh_process(term, part, args.repeats, args.lanes, args.against)
                row["against"] = other
                row["compile_ratio"] = row["compile_seconds"] / other["compile_seconds"]
                row["run_ratio"] = row["run_seconds"] / other["run_seconds"]
            rows.append(row)
            print(
                f"{term:15s} {part:15s} compile {row['compile_seconds']:7.2f} s "
                f"(trace and lower {row['trace_and_lower_seconds']:6.2f} s)  "
                f"run {1e3 * row['run_seconds']:9.2f} ms"
                + (
                    f"   against: compile {row['against']['compile_seconds']:7.2f} s, run "
                    f"{1e3 * row['against']['run_seconds']:9.2f} ms"
                    if args.against
                    else ""
                ),
                file=sys.stderr,
                flush=True,
            )
    import jax

    import jboom

    report = {
        "checkout": str(Path(inspect.getfile(jboom)).resolve().parents[1]),
        "jax": jax.__version__,
        "cpu_count": os.cpu_count(),
        "lanes": args.lanes,
        "repeats": args.repeats,
        "smoke": SMOKE,
        "against": args.against,
        "rows": rows,
    }
    from jboom.io import provenance, replace_marked_section

    report["provenance"] = provenance()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    if args.docs:
        page = Path(__file__).resolve().parents[1] / "docs" / "performance.md"
        replace_marked_section(page, BEGIN, END, f"{BEGIN}\n{table(report)}{END}")
    return report


BEGIN, END = "<!-- benchmark_compile:begin -->", "<!-- benchmark_compile:end -->"


def table(report: dict) -> str:
    """The Markdown table of a report: compile and run time of each term and part, with the
    ratios to `--against`'s checkout where it was given."""
    p = report["provenance"]
    versions = ", ".join(
        f"{k} {v}" for k, v in p.get("packages", {}).items() if k in ("jax", "diffrax")
    )
    against = report["against"]
    lines = [
        "Measured by `python experiments/benchmark_compile.py --docs"
        + (f" --against {against}" if against else "")
        + f"` on {report['cpu_count']} CPU cores, {versions}; git {p.get('git_revision')}"
        + (f"; ratios against the checkout {against}" if against else "")
        + f"; {report['lanes']} lanes in the batch, median of {report['repeats']} runs.",
        "",
    ]
    if against:
        lines += [
            "| term | program | compile (s) | against (s) | compile ratio | run (ms) | against (ms) | run ratio |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in report["rows"]:
            a = r["against"]
            lines.append(
                f"| {r['term']} | {r['part']} | {r['compile_seconds']:.1f} | {a['compile_seconds']:.1f} "
                f"| {r['compile_ratio']:.2f} | {1e3 * r['run_seconds']:.3g} | {1e3 * a['run_seconds']:.3g} "
                f"| {r['run_ratio']:.2f} |"
            )
    else:
        lines += ["| term | program | compile (s) | run (ms) |", "|---|---|---|---|"]
        for r in report["rows"]:
            lines.append(
                f"| {r['term']} | {r['part']} | {r['compile_seconds']:.1f} | {1e3 * r['run_seconds']:.3g} |"
            )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
