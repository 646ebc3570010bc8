"""Equality and inequality constraints on top of `jboom.minimize`: the augmented Lagrangian
method.

For $\\min f(x)$ subject to $c(x) = 0$ ($c: \\mathbb R^n \\to \\mathbb R^m$, $m$ small) and
$g(x) \\le 0$ ($g: \\mathbb R^n \\to \\mathbb R^p$, optional), each outer iteration minimizes the
Powell-Hestenes-Rockafellar (PHR) augmented Lagrangian
$$\\mathcal L_\\mu(x, \\lambda, \\nu) = f(x) + \\lambda^\\top c(x) + \\tfrac{\\mu}{2}\\lVert c(x)\\rVert^2
+ \\frac{1}{2\\mu}\\sum_{i=1}^p \\big(\\max(0, \\nu_i + \\mu g_i(x))^2 - \\nu_i^2\\big)$$
over $x$ (an inner `minimize`, warm-started; $\\mathcal L_\\mu$ is once continuously
differentiable in $x$), then updates the multipliers
$\\lambda \\leftarrow \\lambda + \\mu\\,c(x)$, $\\nu \\leftarrow \\max(0, \\nu + \\mu\\,g(x))$ and, when the
measure
$$V = \\max\\big(\\lVert c\\rVert_2,\\ \\lVert \\max(g, -\\nu/\\mu)\\rVert_\\infty\\big)$$
(feasibility and complementarity, with the multipliers before the update) did not fall by the
factor `required_decrease`, raises the penalty $\\mu \\leftarrow$ `penalty_growth` $\\mu$ (the
standard method: Nocedal & Wright, *Numerical Optimization*, algorithm 17.4 and eq. 17.65;
Bertsekas, *Constrained Optimization and Lagrange Multiplier Methods*, section 3.1;
Birgin & Martinez's ALGENCAN uses the same $V$). Convergence: the inner solve converged and
$V \\le$ `ctol`. The result always reports the remaining violation
$\\max(\\lVert c(x)\\rVert_2, \\max_i \\max(g_i(x), 0))$, converged or not. Scale $c$ and $g$ so
that `ctol` means the same for every component (e.g. $g = |v|/v_{max} - 1$).

Inner solves use `"lbfgs"` by default, preconditioned by a given matrix $H$ (or a function
giving the Hessian of $f$ at each inner start, e.g. through a cheaper discretisation) plus the penalty's Gauss-Newton term $\\mu\\,C^\\top C$,
$C = \\partial c/\\partial x$ at the inner start (reverse mode, $m$ rows), and
$\\mu\\,G_A^\\top G_A$ for the inequalities active there ($\\nu_i + \\mu g_i > 0$;
$G = \\partial g/\\partial x$, or a cheaper stand-in for it given as `inequality_jacobian`), so
that the preconditioner keeps up as $\\mu$ grows. With `"newton"` the exact Hessian of $\\mathcal L_\\mu$ is
used instead (it needs forward-over-reverse derivatives of $f$ and $c$).

Nothing here is specific to a problem: cylinder mode's terminal condition, boom mode's zero
residual vibration and its bounds on speed, torque and rod force (`jboom._criteria.constraints`) all use
it.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .._errors import ParameterError
from .minimize import MinimizeSettings, Status, minimize

__all__ = ["ConstrainedResult", "ConstrainedSettings", "augmented_lagrangian"]


class ConstrainedSettings(eqx.Module):
    """Settings of `augmented_lagrangian` (static).

    - `inner`: the `MinimizeSettings` of each inner solve (default L-BFGS, gtol 1e-7).
    - `max_outer`: cap on outer iterations.
    - `ctol`: convergence when $\\lVert c\\rVert \\le$ `ctol` (in the constraint's own units).
    - `penalty`: initial $\\mu$; `penalty_growth`: factor applied when the violation did not
      fall by `required_decrease`.
    """

    inner: MinimizeSettings = MinimizeSettings(method="lbfgs", gtol=1e-7, max_iterations=300)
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
    remaining `violation` $\\max(\\lVert c(x)\\rVert_2, \\max_i \\max(g_i(x), 0))$, the
    `multipliers` $\\lambda$ of the equalities, the final `penalty` $\\mu$, a `Status`
    (`CONVERGED` only if the inner solve converged and the measure $V$ is within `ctol`), the
    iteration counts, the `inequality_multipliers` $\\nu \\ge 0$ and the final measure
    `kkt_violation` $V$."""

    x: jax.Array
    value: jax.Array
    violation: jax.Array
    multipliers: jax.Array
    penalty: jax.Array
    status: jax.Array
    outer_iterations: jax.Array
    inner_iterations: jax.Array
    inequality_multipliers: jax.Array | None = None
    kkt_violation: jax.Array | None = None


class _Outer(NamedTuple):
    x: jax.Array
    lam: jax.Array
    nu: jax.Array
    mu: jax.Array
    measure: jax.Array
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
    *,
    inequality=None,
    inequality_jacobian=None,
    warm_start: ConstrainedResult | None = None,
) -> ConstrainedResult:
    """Minimize `fun(x)` subject to `constraint(x) == 0` and `inequality(x) <= 0` by the
    augmented Lagrangian method.

    **Arguments:**
    - `fun`: scalar, JAX-traceable, reverse-differentiable.
    - `constraint`: vector-valued (shape `(m,)`, `m >= 0`), reverse-differentiable; `None`
      for none.
    - `x0`: starting point, shape `(n,)`.
    - `settings`: a `ConstrainedSettings`.
    - `hessian`: for `"lbfgs"` inner solves, the preconditioner's Hessian of `fun`: a matrix
      (fixed), or a function of `x` evaluated at each inner start (default: `jax.hessian(fun)`,
      which needs forward-over-reverse derivatives of `fun`).
    - `inequality`: optional, vector-valued (shape `(p,)`), reverse-differentiable:
      the constraints $g(x) \\le 0$.
    - `inequality_jacobian`: optional function of `x` giving the `(p, n)` matrix used for
      $G$ in the preconditioner (default: `jax.jacrev(inequality)`); a cheap approximation
      is fine, it changes only the inner solves' speed.
    - `warm_start`: optional, the `ConstrainedResult` of a related problem (the same
      constraints' shapes, e.g. a continuation in a parameter of `fun`): its multipliers
      $\\lambda$, $\\nu$ and penalty $\\mu$ start the method instead of $0$, $0$ and
      `settings.penalty` (`x0` is still the start).

    **Returns:** a `ConstrainedResult`. Works under `jit`.
    """
    x0 = jnp.asarray(x0)
    dtype = x0.dtype
    if constraint is None:

        def constraint(x):
            return jnp.zeros((0,), dtype)

    if inequality is None:

        def inequality(x):
            return jnp.zeros((0,), dtype)

    if inequality_jacobian is None:
        inequality_jacobian = jax.jacrev(inequality)
    c0 = constraint(x0)
    g0 = inequality(x0)
    lam0 = jnp.zeros_like(c0)
    nu0 = jnp.zeros_like(g0)
    mu0 = jnp.asarray(settings.penalty, dtype)
    if warm_start is not None:
        lam0, nu0 = warm_start.multipliers, warm_start.inequality_multipliers
        mu0 = jnp.asarray(warm_start.penalty, dtype)
    inner = settings.inner
    if hessian is None and inner.method == "lbfgs":
        hessian = jax.hessian(fun)
    hessian_at = hessian if callable(hessian) else (lambda _: hessian)

    def inner_solve(x, lam, nu, mu):
        def lagrangian(y):
            c = constraint(y)
            shifted = jnp.maximum(nu + mu * inequality(y), 0.0)
            phr = (shifted @ shifted - nu @ nu) / (2 * mu)
            return fun(y) + lam @ c + 0.5 * mu * (c @ c) + phr

        if inner.method == "lbfgs":
            jac = jax.jacrev(constraint)(x)
            h = hessian_at(x) + mu * jac.T @ jac
            if g0.size:
                active = (nu + mu * inequality(x) > 0).astype(dtype)
                gjac = inequality_jacobian(x)
                h = h + mu * (gjac.T * active) @ gjac
        else:
            h = None
        return minimize(lagrangian, x, inner, h)

    def measures(x, nu, mu):
        """(V, violation): the convergence measure and the plain feasibility violation."""
        c, g = constraint(x), inequality(x)
        norm_c = jnp.linalg.norm(c) if c.size else jnp.zeros((), dtype)
        if not g.size:
            return norm_c, norm_c
        complementarity = jnp.max(jnp.abs(jnp.maximum(g, -nu / mu)))
        return jnp.maximum(norm_c, complementarity), jnp.maximum(norm_c, jnp.max(g).clip(0.0))

    def body(s: _Outer) -> _Outer:
        result = inner_solve(s.x, s.lam, s.nu, s.mu)
        c, g = constraint(result.x), inequality(result.x)
        measure, violation = measures(result.x, s.nu, s.mu)
        enough = measure <= settings.required_decrease * s.measure
        return _Outer(
            x=result.x,
            lam=s.lam + s.mu * c,
            nu=jnp.maximum(s.nu + s.mu * g, 0.0),
            mu=jnp.where(enough, s.mu, s.mu * settings.penalty_growth),
            measure=measure,
            violation=violation,
            inner_status=result.status,
            it=s.it + 1,
            inner_its=s.inner_its + result.iterations,
        )

    def done(s: _Outer):
        return (s.measure <= settings.ctol) & (s.inner_status == Status.CONVERGED)

    def keep_going(s: _Outer):
        diverged = s.inner_status == Status.DIVERGED
        return ~done(s) & ~diverged & (s.it < settings.max_outer)

    measure0, violation0 = measures(x0, nu0, mu0)
    state = _Outer(
        x=x0,
        lam=lam0,
        nu=nu0,
        mu=mu0,
        measure=jnp.maximum(measure0, violation0),
        violation=violation0,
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
        inequality_multipliers=state.nu,
        kkt_violation=state.measure,
    )
