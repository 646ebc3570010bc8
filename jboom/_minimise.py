"""A jitted, preconditioned L-BFGS loop (optax) with a real convergence test.

The criteria jboom minimises are nearly quadratic in the spline coefficients, with a Hessian
whose condition number grows like $n^4$ (the criterion weighs $\\ddot\\alpha$): plain gradient
steps stall. `minimise` therefore changes variables once, $x = x_0 + P z$ with
$P = H_0^{-1/2}$ from the Hessian $H_0$ at the starting point (eigenvalues floored so $P$ is
symmetric positive definite), and runs `optax.lbfgs` with its zoom line search on $z$. In $z$
the Hessian is close to the identity, so L-BFGS converges in a few tens of iterations whatever
the number of control points.

Convergence: $\\|\\nabla_z f\\|_2 \\le$ `gtol`. Since $\\|\\nabla_z f\\|^2 \\approx
\\nabla f^\\top H^{-1} \\nabla f$ is the squared Newton decrement, this bounds
$f - f^* \\approx \\tfrac12 \\|\\nabla_z f\\|^2$ independently of the scaling of $x$.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import optax

__all__ = ["MinimiseResult", "MinimiseSettings", "Status", "minimise"]


class Status(enum.IntEnum):
    """Why the optimiser stopped."""

    CONVERGED = 0
    MAX_ITERATIONS = 1
    DIVERGED = 2  # the criterion or its gradient became non-finite
    STALLED = 3  # the line search can no longer decrease the criterion


class MinimiseSettings(eqx.Module):
    """Settings of `minimise` (all static: changing them recompiles).

    - `max_iterations`: iteration cap.
    - `gtol`: convergence when the preconditioned gradient norm is at most this.
    - `memory_size`: L-BFGS history length.
    - `max_linesearch_steps`: zoom line search budget per iteration.
    - `stall_iterations`: stop as stalled after this many iterations without decrease.
    - `eigenvalue_floor`: relative floor on the preconditioner's eigenvalues.
    """

    max_iterations: int = eqx.field(static=True, default=200)
    gtol: float = eqx.field(static=True, default=1e-10)
    memory_size: int = eqx.field(static=True, default=20)
    max_linesearch_steps: int = eqx.field(static=True, default=30)
    stall_iterations: int = eqx.field(static=True, default=5)
    eigenvalue_floor: float = eqx.field(static=True, default=1e-12)


class MinimiseResult(NamedTuple):
    """Outcome of `minimise`.

    `history_value[i]` and `history_grad_norm[i]` are the criterion and the preconditioned
    gradient norm after `i` iterations (NaN beyond `iterations`).
    """

    x: jax.Array
    value: jax.Array
    grad_norm: jax.Array
    iterations: jax.Array
    status: jax.Array
    history_value: jax.Array
    history_grad_norm: jax.Array

    @property
    def converged(self):
        return self.status == Status.CONVERGED


def _preconditioner(hessian, floor):
    hessian = 0.5 * (hessian + hessian.T)
    eigenvalues, vectors = jnp.linalg.eigh(hessian)
    magnitude = jnp.abs(eigenvalues)
    magnitude = jnp.maximum(magnitude, floor * jnp.max(magnitude))
    magnitude = jnp.where(jnp.isfinite(magnitude) & (magnitude > 0), magnitude, 1.0)
    return (vectors / jnp.sqrt(magnitude)) @ vectors.T


def minimise(fun, x0, settings: MinimiseSettings = MinimiseSettings(), hessian=None):
    """Minimise the scalar `fun(x)` over a 1-D array `x` from `x0`.

    **Arguments:**
    - `fun`: a JAX-traceable function of `x` (closures over arrays are fine).
    - `x0`: starting point, shape `(n,)`.
    - `settings`: a `MinimiseSettings`.
    - `hessian`: optional matrix used for the preconditioner instead of the exact Hessian at
      `x0` (useful when the exact one is expensive, e.g. through a simulation).

    **Returns:** a `MinimiseResult`. Works under `jit` and `vmap` (each lane has its own
    status; finished lanes stop changing).
    """
    x0 = jnp.asarray(x0)
    h0 = jax.hessian(fun)(x0) if hessian is None else hessian
    precond = _preconditioner(h0, settings.eigenvalue_floor)

    def f_z(z):
        return fun(x0 + precond @ z)

    optimiser = optax.lbfgs(
        memory_size=settings.memory_size,
        linesearch=optax.scale_by_zoom_linesearch(
            max_linesearch_steps=settings.max_linesearch_steps
        ),
    )
    value_and_grad = optax.value_and_grad_from_state(f_z)
    z0 = jnp.zeros_like(x0)
    state0 = optimiser.init(z0)
    v0, g0 = jax.value_and_grad(f_z)(z0)
    n_hist = settings.max_iterations + 1
    hist_v = jnp.full((n_hist,), jnp.nan, dtype=v0.dtype).at[0].set(v0)
    hist_g = jnp.full((n_hist,), jnp.nan, dtype=v0.dtype).at[0].set(jnp.linalg.norm(g0))

    def status_of(value, gnorm, it, since_best):
        finite = jnp.isfinite(value) & jnp.isfinite(gnorm)
        return jnp.where(
            ~finite,
            Status.DIVERGED,
            jnp.where(
                gnorm <= settings.gtol,
                Status.CONVERGED,
                jnp.where(
                    since_best >= settings.stall_iterations,
                    Status.STALLED,
                    jnp.where(it >= settings.max_iterations, Status.MAX_ITERATIONS, -1),
                ),
            ),
        )

    class Carry(NamedTuple):
        z: jax.Array
        state: optax.OptState
        value: jax.Array
        gnorm: jax.Array
        best: jax.Array
        since_best: jax.Array
        it: jax.Array
        status: jax.Array
        hist_v: jax.Array
        hist_g: jax.Array

    def cond(c):
        return c.status < 0

    def body(c):
        value, grad = value_and_grad(c.z, state=c.state)
        updates, state = optimiser.update(grad, c.state, c.z, value=value, grad=grad, value_fn=f_z)
        z = optax.apply_updates(c.z, updates)
        new_value = optax.tree.get(state, "value")
        new_grad = optax.tree.get(state, "grad")
        gnorm = jnp.linalg.norm(new_grad)
        it = c.it + 1
        improved = new_value < c.best
        best = jnp.where(improved, new_value, c.best)
        since_best = jnp.where(improved, 0, c.since_best + 1)
        status = status_of(new_value, gnorm, it, since_best)
        return Carry(
            z,
            state,
            new_value,
            gnorm,
            best,
            since_best,
            it,
            status,
            c.hist_v.at[it].set(new_value),
            c.hist_g.at[it].set(gnorm),
        )

    g0norm = jnp.linalg.norm(g0)
    zero = jnp.asarray(0)
    carry = Carry(
        z0,
        state0,
        v0,
        g0norm,
        v0,
        zero,
        zero,
        status_of(v0, g0norm, zero, zero),
        hist_v,
        hist_g,
    )
    carry = jax.lax.while_loop(cond, body, carry)
    return MinimiseResult(
        x=x0 + precond @ carry.z,
        value=carry.value,
        grad_norm=carry.gnorm,
        iterations=carry.it,
        status=carry.status,
        history_value=carry.hist_v,
        history_grad_norm=carry.hist_g,
    )
