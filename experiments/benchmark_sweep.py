"""Benchmark: a stiffness sweep optimised and simulated by `jboom.solve_batch` (one vmapped,
compiled call per batch) against a Python loop over the jitted single-point solve
(`jboom.solve_point`), same numerical settings, timed in one run. Compile time is reported
separately (first call minus a warm call).

    python experiments/benchmark_sweep.py [--points 64] [--sizes 1,4,16,64,256] [--out DIR]

The criterion is the RMS torque (boom mode); each point also simulates the frame's response
with equal steps (16 per natural period). SMOKE=1 shrinks the sizes for the tests.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import numpy as np  # noqa: E402

import jboom  # noqa: E402
from jboom._io import json_bytes, write_directory  # noqa: E402
from jboom._provenance import provenance  # noqa: E402

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")


def _batch(n, c_range, duration):
    params = jboom.broadcast_batch(jboom.BoomParameters(stiffness=np.geomspace(*c_range, n)))
    return params, jboom.broadcast_batch(jboom.Manoeuvre(duration=np.full(n, duration)))


def _timed(fn):
    start = time.perf_counter()
    jax.block_until_ready(fn())
    return time.perf_counter() - start


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=8 if SMOKE else 64)
    parser.add_argument("--sizes", default="1,4" if SMOKE else "1,4,16,64,256")
    parser.add_argument("--c-min", type=float, default=1e5)
    parser.add_argument("--c-max", type=float, default=1e7)
    parser.add_argument("--duration", type=float, default=1.0)
    parser.add_argument("--out", type=Path, default=Path("results/benchmark_sweep"))
    args = parser.parse_args(argv)

    c_range = (args.c_min, args.c_max)
    params, manoeuvre = _batch(args.points, c_range, args.duration)
    steps = np.asarray(jboom.frame_steps(params, manoeuvre.duration))
    frame = jboom.FrameSettings(max_steps=int(steps.max()))
    space = jboom.SplineSpace()

    def batched():
        return jboom.solve_batch(params, manoeuvre, space=space, frame=frame)

    first = _timed(batched)
    warm = min(_timed(batched) for _ in range(3))
    result = batched()

    single = eqx.filter_jit(jboom.solve_point)

    def lane(i):
        p = jax.tree.map(lambda x: x[i], params)
        m = jax.tree.map(lambda x: x[i], manoeuvre)
        return single(p, m, jboom.RMSTorque(), space, frame=frame)

    first_single = _timed(lambda: lane(0))
    start = time.perf_counter()
    singles = [lane(i) for i in range(args.points)]
    jax.block_until_ready(singles)
    loop = time.perf_counter() - start
    agreement = {
        name: float(
            np.max(
                np.abs(
                    np.array([float(getattr(s, name)) for s in singles])
                    / np.asarray(getattr(result, name))
                    - 1
                )
            )
        )
        for name in ("criterion", "residual_amplitude", "phi_deviation_rms", "phi_max")
    }

    scaling = []
    for size in [int(s) for s in args.sizes.split(",")]:
        p, m = _batch(size, c_range, args.duration)

        def call(p=p, m=m):
            return jboom.solve_batch(p, m, space=space, frame=frame)

        compile_and_run = _timed(call)
        run = min(_timed(call) for _ in range(2))
        scaling.append(
            {
                "batch": size,
                "seconds": run,
                "compile_seconds": compile_and_run - run,
                "solves_per_second": size / run,
            }
        )

    report = {
        "points": args.points,
        "stiffness_range": list(c_range),
        "duration": args.duration,
        "max_frame_steps": int(steps.max()),
        "batched_seconds": warm,
        "batched_compile_seconds": first - warm,
        "batched_solves_per_second": args.points / warm,
        "loop_seconds": loop,
        "loop_compile_seconds": first_single,
        "loop_solves_per_second": args.points / loop,
        "speedup": loop / warm,
        "max_relative_difference_batched_vs_single": agreement,
        "scaling": scaling,
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform()},
        "devices": [str(d) for d in jax.devices()],
    }
    print(json.dumps(report, indent=2))
    write_directory(
        args.out,
        {"benchmark.json": json_bytes(report), "provenance.json": json_bytes(provenance())},
    )
    return report


if __name__ == "__main__":
    main()
