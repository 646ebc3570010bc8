"""Multi-host example: one batched stiffness sweep (`jboom.solve_batch`) over the devices of
several processes joined by `jax.distributed`.

Every process runs this same script with its own `--process-id`; `jax.devices()` then lists the
devices of all of them, `solve_batch` shards the batch over those, each process computes its
own devices' lanes and every process receives the whole result. On one machine, with CPU
devices (`--local-devices` of them per process, Gloo for the collectives):

    python experiments/multihost_sweep.py --num-processes 2 --process-id 0 --out a.json &
    python experiments/multihost_sweep.py --num-processes 2 --process-id 1 --out b.json

On a cluster, start one process per host with `--coordinator HOST0:PORT` (any free port on the
first host) and the accelerators each host has (`--local-devices 0` keeps them). With
`--num-processes 1` the same sweep runs in one process: the results are the same.
"""

from __future__ import annotations

import argparse
import json
import os
import time


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--coordinator", default="localhost:12355")
    parser.add_argument("--num-processes", type=int, default=2)
    parser.add_argument("--process-id", type=int, default=0)
    parser.add_argument("--local-devices", type=int, default=2, help="CPU devices a process.")
    parser.add_argument("--points", type=int, default=6)
    parser.add_argument("--n-control", type=int, default=10)
    parser.add_argument("--residual-weight", type=float, default=1.0)
    parser.add_argument("--out", help="Write the criteria as JSON here.")
    args = parser.parse_args(argv)

    if args.local_devices:  # before JAX starts: this process's CPU devices
        os.environ["XLA_FLAGS"] = (
            f"--xla_force_host_platform_device_count={args.local_devices} "
            + os.environ.get("XLA_FLAGS", "")
        )
    import jax

    jax.config.update("jax_enable_x64", True)
    if args.num_processes > 1:
        jax.distributed.initialize(
            coordinator_address=args.coordinator,
            num_processes=args.num_processes,
            process_id=args.process_id,
        )
    import numpy as np

    import jboom

    stiffness = np.geomspace(1e5, 1e6, args.points)
    params = jboom.broadcast_batch(jboom.BoomParameters(stiffness=stiffness))
    manoeuvre = jboom.broadcast_batch(jboom.Manoeuvre(), args.points)
    steps = jboom.fixed_steps_for(jboom.BoomParameters(stiffness=stiffness.max()), 1.0)
    criterion = jboom.WeightedCriterion(
        {"torque": 1.0, "residual": args.residual_weight},
        simulation=jboom.SimulationSettings(fixed_steps=steps),
    )
    start = time.perf_counter()
    result = jboom.solve_batch(
        params,
        manoeuvre,
        jboom.SplineSpace(n_control=args.n_control),
        criterion,
        jboom.MinimizeSettings(gtol=1e-6),
        jboom.FrameSettings(max_steps=1024),
    )
    record = {
        "process_id": jax.process_index(),
        "processes": jax.process_count(),
        "devices": jax.device_count(),
        "local_devices": jax.local_device_count(),
        "seconds": time.perf_counter() - start,
        "stiffness": stiffness.tolist(),
        "criterion": np.asarray(result.criterion).tolist(),
        "status": np.asarray(result.status).tolist(),
    }
    print(json.dumps(record))
    if args.out:
        with open(args.out, "w") as file:
            json.dump(record, file)


if __name__ == "__main__":
    main()
