"""Dormand-Prince 8(7) with its stages unrolled: the same method as `diffrax.Dopri8`, a cheaper
program for small states.

`diffrax.Dopri8` runs its 14 stages in an inner `while` loop (equinox's checkpointed loop,
chosen in diffrax for compile time), writing each stage into a `(14, ...)` buffer. For the
frame's two to four scalar states that loop, not the vector field, is the cost of a step,
far above that of a hand-unrolled Runge-Kutta step (`experiments/benchmark_solver.py`,
`docs/performance.md`). This solver
is the same tableau (Prince & Dormand 1981, `diffrax.Dopri8.tableau`) with the stages written
out as straight-line code, the same first-same-as-last reuse of the last stage, the same
embedded 7th-order error estimate (so the same adaptive steps under `diffrax.PIDController`)
and the same 8th-order dense output (`diffrax.Dopri8.interpolation_cls`, Bogacki & Shampine
1990). Each stage is

$$k_i = h\\, f\\Big(t_0 + c_i h,\\; y_0 + \\sum_{j<i} a_{ij} k_j\\Big), \\qquad
y_1 = y_0 + \\sum_i b_i k_i, \\qquad e = \\sum_i \\hat b_i k_i .$$

Everything else (the step loop, step-size control, saving, adjoints, forward mode) is
diffrax's `diffeqsolve`. It agrees with `diffrax.Dopri8` to round-off (tests/test_solver.py).
It suits ODEs with few, small states, where straight-line stages are cheap to compile.
"""

from __future__ import annotations

from typing import ClassVar

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["UnrolledDopri8"]

_TABLEAU = diffrax.Dopri8.tableau


def _combine(y0, ks, weights):
    """$y_0 + \\sum_j w_j k_j$ over the nonzero weights (leafwise); `y0=None` starts at 0."""
    used = [(float(w), k) for w, k in zip(weights, ks, strict=False) if w != 0]
    total = y0
    for w, k in used:
        scaled = jax.tree.map(lambda leaf, w=w: w * leaf, k)
        total = scaled if total is None else jax.tree.map(jnp.add, total, scaled)
    return jax.tree.map(jnp.zeros_like, ks[0]) if total is None else total


class UnrolledDopri8(diffrax.AbstractAdaptiveSolver):
    """`diffrax.Dopri8` (8th order, embedded 7th-order error estimate, 8th-order dense output)
    with its 14 stages unrolled. For an `ODETerm`; use it wherever `diffrax.Dopri8()` would
    go."""

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.Dopri8.interpolation_cls

    def order(self, terms):
        del terms
        return 8

    def error_order(self, terms):
        del terms
        return 8  # as diffrax's Runge-Kutta solvers: the order of the step it controls

    def strong_order(self, terms):
        del terms
        return None

    def init(self, terms, t0, t1, y0, args):
        del t1
        return terms.vf(t0, y0, args)  # first same as last: f(t0, y0)

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        dt = t1 - t0
        f0 = jax.lax.cond(made_jump, lambda: terms.vf(t0, y0, args), lambda: solver_state)
        ks = [terms.prod(f0, dt)]
        c = np.concatenate([[_TABLEAU.c1], _TABLEAU.c])
        f_last = f0
        for i, row in enumerate(_TABLEAU.a_lower, start=1):
            y_stage = _combine(y0, ks, row)
            f_last = terms.vf(t0 + float(c[i]) * dt, y_stage, args)
            ks.append(terms.prod(f_last, dt))
        # SSAL: the last stage is evaluated at (t1, y1), so y1 is that stage's input and
        # its f is the next step's first stage (FSAL).
        y1 = y_stage if _TABLEAU.ssal else _combine(y0, ks, _TABLEAU.b_sol)
        y_error = _combine(None, ks, _TABLEAU.b_error)
        k = jax.tree.map(lambda *leaves: jnp.stack(leaves), *ks)
        dense_info = dict(y0=y0, y1=y1, k=k)
        return y1, y_error, dense_info, f_last, diffrax.RESULTS.successful
