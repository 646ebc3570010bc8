"""Equality-constrained sequential quadratic programming (SQP): a Newton method on the KKT
conditions, for $\\min f(x)$ subject to $c(x) = 0$ with few constraints ($c: \\mathbb R^n \\to
\\mathbb R^m$, $m \\ll n$).

**Step** (Nocedal & Wright, *Numerical Optimization*, ch. 18, eq. 18.9): at $x_k$ with
multipliers $\\lambda_k$, solve the KKT system of the quadratic model
$$\\begin{bmatrix} B_k & A_k^\\top \\\\ A_k & 0 \\end{bmatrix}
\\begin{bmatrix} p_k \\\\ \\lambda_{k+1} \\end{bmatrix}
= -\\begin{bmatrix} \\nabla f(x_k) \\\\ c(x_k) \\end{bmatrix},
\\qquad A_k = \\partial c/\\partial x\\,(x_k),$$
by the null-space method (section 16.2): $A_k^\\top = [Y\\ Z]\\,[R;\\,0]$ (QR),
$p = Y p_Y + Z p_Z$ with $R^\\top p_Y = -c$ and
$M p_Z = -Z^\\top(\\nabla f + B_k Y p_Y)$, where $M$ is the reduced Hessian $Z^\\top B_k Z$ with its
eigenvalues replaced by their magnitudes, floored (as in `jboom._optim.minimize`), so that $p_Z$ is a
descent step even where $B_k$ is indefinite on the null space; then
$R\\lambda_{k+1} = -Y^\\top(\\nabla f + B_k p)$.

**Hessian** of the Lagrangian $\\nabla^2 f + \\sum_i \\lambda_i \\nabla^2 c_i$: the first term
exact (`hessian`, cheap when $f$ needs no simulation), the constraint curvature by a symmetric
rank-one (SR1) quasi-Newton matrix $S_k$, $B_k = \\nabla^2 f(x_k) + S_k$, updated with
$s = x_{k+1} - x_k$ and $y = (A_{k+1} - A_k)^\\top\\lambda_{k+1}$:
$S_{k+1} = S_k + r r^\\top/(r^\\top s)$, $r = y - S_k s$, skipped when
$|r^\\top s| < 10^{-8}\\lVert r\\rVert\\lVert s\\rVert$ (N&W eq. 6.24 and 6.26: the structured
update of section 18.3; SR1 because the constraint curvature, $\\lambda$ times an indefinite
matrix, need not be positive; with large multipliers, e.g. a soft base, this term is what a
Gauss-Newton or $\\nabla^2 f$-only model misses, and what limits it to linear convergence).

**Globalisation:** the $\\ell_1$ merit function $\\phi_\\mu(x) = f(x) + \\mu\\lVert c(x)\\rVert_1$,
$\\mu \\ge 1.1\\lVert\\lambda_{k+1}\\rVert_\\infty$ (non-decreasing, eq. 18.32 and 18.36), with a
backtracking Armijo line search on $\\phi_\\mu(x_k + t p_k) \\le \\phi_\\mu(x_k) + \\eta\\,t\\,D$,
$D = \\nabla f^\\top p - \\mu\\lVert c\\rVert_1$ (the directional derivative, eq. 18.29, negative
for a descent step). When the full step is rejected, a second-order correction (eq. 18.38)
$\\hat p = -A^\\top(AA^\\top)^{-1} c(x_k + p_k)$ is tried first, which avoids the Maratos effect
(full steps rejected near the solution because $c$ is curved).

**Convergence:** $\\lVert c(x_k)\\rVert_2 \\le$ `ctol` and the reduced Newton decrement
$(p_Z^\\top M p_Z)^{1/2} \\le$ `gtol` (the Lagrangian is then within about
$\\tfrac12$ `gtol`$^2$ of its stationary value along the constraint manifold, independent of the
scaling of $x$, as in `jboom.minimize`). The result reports the remaining violation
$\\lVert c\\rVert_2$, the multipliers, the KKT residual $\\lVert\\nabla f + A^\\top\\lambda\\rVert_\\infty$
and a `Status`.

The constraint Jacobian is taken by `jacobian` (default `jax.jacfwd(constraint)`): for a
constraint through an ODE with few states and tens of parameters, forward mode pushes all $n$
tangents through one integration, which is far cheaper than $m$ checkpointed reverse passes.
Each iteration costs one Jacobian, one Hessian of $f$ and a few constraint evaluations (one
when the full step is accepted). Works under `jit` (`lax.while_loop`).
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .._errors import ParameterError
from .minimize import Status, _modified_eigh

__all__ = ["SQPResult", "SQPSettings", "sqp"]


class SQPSettings(eqx.Module):
    """Settings of `sqp` (static).

    - `max_iterations`: cap on SQP iterations.
    - `gtol`: convergence when the reduced Newton decrement is at most this.
    - `ctol`: convergence when $\\lVert c\\rVert_2 \\le$ `ctol` (the constraint's own units).
    - `max_linesearch_steps`: backtracking steps per iteration (halving).
    - `armijo`: the sufficient-decrease fraction $\\eta$.
    - `eigenvalue_floor`: relative floor on the reduced Hessian's eigenvalues.
    - `roundoff_rtol`: relative slack of the merit test (the merit's round-off).
    """

    max_iterations: int = eqx.field(static=True, default=50)
    gtol: float = eqx.field(static=True, default=1e-7)
    ctol: float = eqx.field(static=True, default=1e-9)
    max_linesearch_steps: int = eqx.field(static=True, default=30)
    armijo: float = eqx.field(static=True, default=1e-4)
    eigenvalue_floor: float = eqx.field(static=True, default=1e-12)
    roundoff_rtol: float = eqx.field(static=True, default=1e-14)

    def __check_init__(self):
        if not (isinstance(self.max_iterations, int) and self.max_iterations >= 1):
            raise ParameterError(
                f"max_iterations must be an integer >= 1, got {self.max_iterations!r}."
            )
        if not self.gtol > 0:
            raise ParameterError(f"gtol must be positive, got {self.gtol!r}.")
        if not self.ctol > 0:
            raise ParameterError(f"ctol must be positive, got {self.ctol!r}.")
        if not 0 < self.armijo < 0.5:
            raise ParameterError(f"armijo must be in (0, 0.5), got {self.armijo!r}.")


class SQPResult(NamedTuple):
    """Outcome of `sqp`: the point `x`, `value` $f(x)$, the remaining `violation`
    $\\lVert c(x)\\rVert_2$, the `multipliers` $\\lambda$, the reduced Newton `decrement`, the
    KKT residual `kkt_residual` $\\lVert\\nabla f + A^\\top\\lambda\\rVert_\\infty$, a `Status`,
    the `iterations`, the constraint evaluations `constraint_evaluations` (line search
    included) and the final merit `penalty` $\\mu$."""

    x: jax.Array
    value: jax.Array
    violation: jax.Array
    multipliers: jax.Array
    decrement: jax.Array
    kkt_residual: jax.Array
    status: jax.Array
    iterations: jax.Array
    constraint_evaluations: jax.Array
    penalty: jax.Array


class _Point(NamedTuple):
    """Everything known at an iterate, and the KKT step from it."""

    x: jax.Array
    f: jax.Array
    grad: jax.Array
    c: jax.Array
    jac: jax.Array
    step: jax.Array
    lam: jax.Array  # lambda_{k+1} of the step
    decrement: jax.Array


class _State(NamedTuple):
    point: _Point
    correction: jax.Array  # S_k, the quasi-Newton constraint curvature
    mu: jax.Array
    it: jax.Array
    evaluations: jax.Array
    status: jax.Array


def _kkt_step(hess, grad, c, jac, floor):
    """(p, lambda_{k+1}, reduced decrement) of the KKT system, by the null-space method."""
    m = jac.shape[0]
    q, r = jnp.linalg.qr(jac.T, mode="complete")
    y, z, r = q[:, :m], q[:, m:], r[:m, :]
    p_y = jax.scipy.linalg.solve_triangular(r.T, -c, lower=True)
    range_step = y @ p_y
    vectors, magnitude = _modified_eigh(z.T @ hess @ z, floor)
    rhs = -z.T @ (grad + hess @ range_step)
    p_z = vectors @ ((vectors.T @ rhs) / magnitude)
    step = range_step + z @ p_z
    lam = jax.scipy.linalg.solve_triangular(r, -y.T @ (grad + hess @ step), lower=False)
    coords = vectors.T @ p_z
    decrement = jnp.sqrt(jnp.sum(magnitude * coords**2))
    return step, lam, decrement


def sqp(
    fun,
    constraint,
    x0,
    settings: SQPSettings = SQPSettings(),
    hessian=None,
    jacobian=None,
) -> SQPResult:
    """Minimize `fun(x)` subject to `constraint(x) == 0` by line-search SQP (see the module's
    docstring).

    **Arguments:**
    - `fun`: scalar, JAX-traceable, twice differentiable.
    - `constraint`: vector-valued, shape `(m,)` with `1 <= m < n`.
    - `x0`: starting point, shape `(n,)`.
    - `settings`: an `SQPSettings`.
    - `hessian`: function of `x` giving $\\nabla^2 f$ (default `jax.hessian(fun)`).
    - `jacobian`: function of `x` giving the `(m, n)` constraint Jacobian (default
      `jax.jacfwd(constraint)`).

    **Returns:** an `SQPResult`. Works under `jit` (and, by construction, `vmap`: each lane
    has its own status and stops changing when done; tested on an analytic problem).
    """
    x0 = jnp.asarray(x0)
    hessian = jax.hessian(fun) if hessian is None else hessian
    jacobian = jax.jacfwd(constraint) if jacobian is None else jacobian
    value_and_grad = jax.value_and_grad(fun)
    floor = settings.eigenvalue_floor

    def point_at(x, c, correction):
        f, grad = value_and_grad(x)
        jac = jacobian(x)
        step, lam, decrement = _kkt_step(hessian(x) + correction, grad, c, jac, floor)
        return _Point(x, f, grad, c, jac, step, lam, decrement)

    def status_of(point: _Point, it):
        finite = jnp.all(jnp.isfinite(point.step)) & jnp.isfinite(point.f)
        finite = finite & jnp.all(jnp.isfinite(point.c))
        converged = (jnp.linalg.norm(point.c) <= settings.ctol) & (point.decrement <= settings.gtol)
        status = jnp.where(it >= settings.max_iterations, Status.MAX_ITERATIONS, -1)
        status = jnp.where(converged, Status.CONVERGED, status)
        return jnp.where(finite, status, Status.DIVERGED)

    def line_search(point: _Point, mu):
        """(accepted x, its c, constraint evaluations, whether a step was found)."""
        merit0 = point.f + mu * jnp.sum(jnp.abs(point.c))
        slope = point.grad @ point.step - mu * jnp.sum(jnp.abs(point.c))
        slack = settings.roundoff_rtol * jnp.abs(merit0)

        def accepts(x, c, t):
            merit = fun(x) + mu * jnp.sum(jnp.abs(c))
            return jnp.isfinite(merit) & (merit <= merit0 + settings.armijo * t * slope + slack)

        full = point.x + point.step
        c_full = constraint(full)
        # Second-order correction (N&W eq. 18.38), tried only if the full step fails.
        gram = point.jac @ point.jac.T
        correction = -point.jac.T @ jnp.linalg.solve(gram, c_full)
        soc = full + correction
        ok_full = accepts(full, c_full, 1.0)
        c_soc = jax.lax.cond(ok_full, lambda: c_full, lambda: constraint(soc))
        ok_soc = ~ok_full & accepts(soc, c_soc, 1.0)

        def keep(carry):
            t, _, _, ok, k = carry
            return ~ok & (k < settings.max_linesearch_steps)

        def halve(carry):
            t, _, _, _, k = carry
            t = 0.5 * t
            x = point.x + t * point.step
            c = constraint(x)
            return t, x, c, accepts(x, c, t), k + 1

        first_ok = ok_full | ok_soc
        x1 = jnp.where(ok_full, full, soc)
        c1 = jnp.where(ok_full, c_full, c_soc)
        start = (jnp.ones((), x0.dtype), x1, c1, first_ok, jnp.asarray(0))
        _, x, c, ok, k = jax.lax.while_loop(keep, halve, start)
        evaluations = 1 + (~ok_full).astype(int) + k
        return x, c, evaluations, ok

    def body(s: _State) -> _State:
        p = s.point
        mu = jnp.maximum(s.mu, 1.1 * jnp.max(jnp.abs(p.lam)))
        x, c, evaluations, ok = line_search(p, mu)
        f, grad = value_and_grad(x)
        jac = jacobian(x)
        # SR1 update of the constraint curvature, with the step's multipliers.
        step = x - p.x
        y = (jac - p.jac).T @ p.lam
        r = y - s.correction @ step
        denominator = r @ step
        update = jnp.abs(denominator) >= 1e-8 * jnp.linalg.norm(r) * jnp.linalg.norm(step)
        update = update & jnp.isfinite(denominator)
        safe = jnp.where(update, denominator, 1.0)
        correction = s.correction + jnp.where(update, jnp.outer(r, r) / safe, 0.0)
        step, lam, decrement = _kkt_step(hessian(x) + correction, grad, c, jac, floor)
        new = _Point(x, f, grad, c, jac, step, lam, decrement)
        it = s.it + 1
        status = status_of(new, it)
        status = jnp.where(ok | (status == Status.CONVERGED), status, Status.STALLED)
        out = _State(new, correction, mu, it, s.evaluations + evaluations, status)
        # Under vmap the loop runs until every lane is done: finished lanes stop changing.
        finished = s.status >= 0
        return jax.tree.map(lambda old, updated: jnp.where(finished, old, updated), s, out)

    n = x0.shape[0]
    correction0 = jnp.zeros((n, n), x0.dtype)
    point0 = point_at(x0, constraint(x0), correction0)
    zero = jnp.asarray(0)
    state = _State(
        point0, correction0, jnp.zeros((), x0.dtype), zero, jnp.asarray(1), status_of(point0, zero)
    )
    state = jax.lax.while_loop(lambda s: s.status < 0, body, state)
    p = state.point
    return SQPResult(
        x=p.x,
        value=p.f,
        violation=jnp.linalg.norm(p.c),
        multipliers=p.lam,
        decrement=p.decrement,
        kkt_residual=jnp.max(jnp.abs(p.grad + p.jac.T @ p.lam)),
        status=state.status,
        iterations=state.it,
        constraint_evaluations=state.evaluations,
        penalty=state.mu,
    )
