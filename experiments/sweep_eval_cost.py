"""Cost of one evaluation of the residual-vibration criterion's loss (and its gradient) for a
batch of 64 lanes, against the same Dopri8 integration of the two frame states alone: where the
time of `experiments/benchmark_sweep.py`'s jboom runs goes (see docs/sweeps.md, Throughput).

    python experiments/sweep_eval_cost.py
"""

import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jboom  # noqa: E402
from jboom import (  # noqa: E402
    boom_torque,
    frame_acceleration,
    integrate,
)

B = 64
c = np.geomspace(1e5, 1e6, B)
params = jboom.broadcast_batch(jboom.BoomParameters(stiffness=c))
man = jboom.Manoeuvre()
space = jboom.SplineSpace()
n = jboom.fixed_steps_for(jboom.BoomParameters(stiffness=1e6), 1.0)
crit = jboom.WeightedCriterion(
    {"torque": 1.0, "residual": 1.0}, simulation=jboom.SimulationSettings(fixed_steps=n)
)
free0 = space.free_part(space.initial_coefficients(man.alpha_start, man.alpha_end))
free = jnp.broadcast_to(free0, (B, free0.size))


def loss(f, p):
    return crit.loss(p, space.motion(f, man))


def bare(f, p):  # the residual's simulation alone: 2 states, no running integrals
    motion = space.motion(f, man)

    def field(t, y, args):
        return y[1], frame_acceleration(p, y[0], boom_torque(p, motion(t, 0), motion(t, 2)))

    y0 = (jnp.zeros(()), jnp.zeros(()))
    sol = integrate(field, y0, 0.0, 1.0, jboom.SimulationSettings(fixed_steps=n))
    return sol.ys[0][-1] ** 2 + sol.ys[1][-1] ** 2


for name, fn in (("WeightedCriterion.loss", loss), ("bare 2-state Dopri8", bare)):
    for label, g in (
        ("value", jax.jit(jax.vmap(fn))),
        ("value+grad", jax.jit(jax.vmap(jax.value_and_grad(fn)))),
    ):
        jax.block_until_ready(g(free, params))
        ts = []
        for _ in range(3):
            t = time.perf_counter()
            jax.block_until_ready(g(free, params))
            ts.append(time.perf_counter() - t)
        print(f"{name:24s} {label:10s} batch {B}: {min(ts) * 1e3:.1f} ms ({n} steps)", flush=True)
