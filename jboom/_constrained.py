"""Equality constraints on top of `jboom.minimise`: the augmented Lagrangian method.

For $\\min f(x)$ subject to $c(x) = 0$ ($c: \\mathbb R^n \\to \\mathbb R^m$, $m$ small), each outer
iteration minimises
$$\\mathcal L_\\mu(x, \\lambda) = f(x) + \\lambda^\\top c(x) + \\tfrac{\\mu}{2}\\lVert c(x)\\rVert^2$$
over $x$ (an inner `minimise`, warm-started), then updates the multipliers
$\\lambda \\leftarrow \\lambda + \\mu\\,c(x)$ and, when $\\lVert c\\rVert$ did not fall by the factor
`required_decrease`, raises the penalty $\\mu \\leftarrow$ `penalty_growth` $\\mu$ (the standard
method; Nocedal & Wright, *Numerical Optimization*, algorithm 17.4). Convergence: the inner solve
converged and $\\lVert c\\rVert \\le$ `ctol`. The result always reports the remaining violation
$\\lVert c(x)\\rVert$, converged or not.

Inner solves use `"lbfgs"` by default, preconditioned by a given matrix $H$ (or a function
giving the Hessian of $f$ at each inner start, e.g. through a cheaper discretisation) plus the penalty's Gauss-Newton term $\\mu\\,C^\\top C$,
$C = \\partial c/\\partial x$ at the inner start (reverse mode, $m$ rows), so that the
preconditioner keeps up as $\\mu$ grows. With `"newton"` the exact Hessian of $\\mathcal L_\\mu$ is
used instead (it needs forward-over-reverse derivatives of $f$ and $c$).

Nothing here is specific to cylinder mode: any criterion of the spline's control points with a
few equality constraints (e.g. zero residual vibration in boom mode) can use it.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from ._errors import ParameterError
from ._minimise import MinimiseSettings, Status, minimise

__all__ = ["ConstrainedResult", "ConstrainedSettings", "augmented_lagrangian"]


class ConstrainedSettings(eqx.Module):
    """Settings of `augmented_lagrangian` (static).

    - `inner`: the `MinimiseSettings` of each inner solve (default L-BFGS, gtol 1e-7).
    - `max_outer`: cap on outer iterations.
    - `ctol`: convergence when $\\lVert c\\rVert \\le$ `ctol` (in the constraint's own units).
    - `penalty`: initial $\\mu$; `penalty_growth`: factor applied when the violation did not
      fall by `required_decrease`.
    """

    inner: MinimiseSettings = MinimiseSettings(method="lbfgs", gtol=1e-7, max_iterations=300)
    max_outer: int = eqx.field(static=True, default=20)
    ctol: float = eqx.field(static=True, default=1e-9)
    penalty: float = eqx.field(static=True, default=10.0)
    penalty_growth: float = eqx.field(static=True, default=10.0)
    required_decrease: float = eqx.field(static=True, default=0.25)

    def __check_init__(self):
        if not (isinstance(self.max_outer, int) and self.max_outer >= 1):
            raise ParameterError(f"max_outer must be an integer >= 1, got {self.max_outer!r}.")
        if not self.ctol > 0:
            raise ParameterError(f"ctol must be positive, got {self.ctol!r}.")
        if not self.penalty > 0:
            raise ParameterError(f"penalty must be positive, got {self.penalty!r}.")
        if not self.penalty_growth >= 1:
            raise ParameterError(f"penalty_growth must be >= 1, got {self.penalty_growth!r}.")
        if not 0 < self.required_decrease < 1:
            raise ParameterError(
                f"required_decrease must be in (0, 1), got {self.required_decrease!r}."
            )


class ConstrainedResult(NamedTuple):
    """Outcome of `augmented_lagrangian`: the point `x`, the objective `value` $f(x)$, the
    remaining `violation` $\\lVert c(x)\\rVert$, the `multipliers` $\\lambda$, the final
    `penalty` $\\mu$, a `Status` (`CONVERGED` only if the inner solve converged and the
    violation is within `ctol`), and the iteration counts."""

    x: jax.Array
    value: jax.Array
    violation: jax.Array
    multipliers: jax.Array
    penalty: jax.Array
    status: jax.Array
    outer_iterations: jax.Array
    inner_iterations: jax.Array


class _Outer(NamedTuple):
    x: jax.Array
    lam: jax.Array
    mu: jax.Array
    violation: jax.Array
    inner_status: jax.Array
    it: jax.Array
    inner_its: jax.Array


def augmented_lagrangian(
    fun,
    constraint,
    x0,
    settings: ConstrainedSettings = ConstrainedSettings(),
    hessian=None,
) -> ConstrainedResult:
    """Minimise `fun(x)` subject to `constraint(x) == 0` by the augmented Lagrangian method.

    **Arguments:**
    - `fun`: scalar, JAX-traceable, reverse-differentiable.
    - `constraint`: vector-valued (shape `(m,)`, `m >= 0`), reverse-differentiable.
    - `x0`: starting point, shape `(n,)`.
    - `settings`: a `ConstrainedSettings`.
    - `hessian`: for `"lbfgs"` inner solves, the preconditioner's Hessian of `fun`: a matrix
      (fixed), or a function of `x` evaluated at each inner start (default: `jax.hessian(fun)`,
      which needs forward-over-reverse derivatives of `fun`).

    **Returns:** a `ConstrainedResult`. Works under `jit`.
    """
    x0 = jnp.asarray(x0)
    c0 = constraint(x0)
    lam0 = jnp.zeros_like(c0)
    inner = settings.inner
    if hessian is None and inner.method == "lbfgs":
        hessian = jax.hessian(fun)
    hessian_at = hessian if callable(hessian) else (lambda _: hessian)

    def inner_solve(x, lam, mu):
        def lagrangian(y):
            c = constraint(y)
            return fun(y) + lam @ c + 0.5 * mu * (c @ c)

        if inner.method == "lbfgs":
            jac = jax.jacrev(constraint)(x)
            h = hessian_at(x) + mu * jac.T @ jac
        else:
            h = None
        return minimise(lagrangian, x, inner, h)

    def body(s: _Outer) -> _Outer:
        result = inner_solve(s.x, s.lam, s.mu)
        c = constraint(result.x)
        violation = jnp.linalg.norm(c)
        enough = violation <= settings.required_decrease * s.violation
        return _Outer(
            x=result.x,
            lam=s.lam + s.mu * c,
            mu=jnp.where(enough, s.mu, s.mu * settings.penalty_growth),
            violation=violation,
            inner_status=result.status,
            it=s.it + 1,
            inner_its=s.inner_its + result.iterations,
        )

    def done(s: _Outer):
        return (s.violation <= settings.ctol) & (s.inner_status == Status.CONVERGED)

    def keep_going(s: _Outer):
        diverged = s.inner_status == Status.DIVERGED
        return ~done(s) & ~diverged & (s.it < settings.max_outer)

    dtype = x0.dtype
    state = _Outer(
        x=x0,
        lam=lam0,
        mu=jnp.asarray(settings.penalty, dtype),
        violation=jnp.linalg.norm(c0) if c0.size else jnp.asarray(0.0, dtype),
        inner_status=jnp.asarray(-1),
        it=jnp.asarray(0),
        inner_its=jnp.asarray(0),
    )
    state = jax.lax.while_loop(keep_going, body, state)
    status = jnp.where(done(state), Status.CONVERGED, Status.MAX_ITERATIONS)
    status = jnp.where(state.inner_status == Status.DIVERGED, Status.DIVERGED, status)
    return ConstrainedResult(
        x=state.x,
        value=fun(state.x),
        violation=state.violation,
        multipliers=state.lam,
        penalty=state.mu,
        status=status,
        outer_iterations=state.it,
        inner_iterations=state.inner_its,
    )
