"""Jitted minimization with curvature: modified Newton or preconditioned L-BFGS, each with an
optax line search, and a real convergence test. (`scale_by_modified_newton` is the Newton step
as an optax gradient transformation, for loops of one's own; `minimize` computes the same step
once per iterate, with the decrement.)

The criteria jboom minimizes are nearly quadratic in the spline's control points, with a Hessian
whose condition number grows like $n^4$ (the criterion weighs $\\ddot\\alpha$): plain gradient
steps stall. Two methods use curvature instead:

- `"newton"` (default): the step is $d = -|H|_\\epsilon^{-1} \\nabla f$, where $|H|_\\epsilon$ is
  the exact Hessian with its eigenvalues replaced by their magnitudes, floored at
  $\\epsilon \\max|\\lambda|$ (a descent direction even where $H$ is indefinite), followed by
  optax's backtracking (Armijo) line search. Quadratic convergence; the Hessian of an
  $n \\le 60$ problem is cheap when the criterion needs no simulation.
- `"lbfgs"`: a change of variables $x = x_0 + P z$, $P = |H_0|_\\epsilon^{-1/2}$ from the Hessian
  at the start (or a given matrix), then `optax.lbfgs` with its zoom line search on $z$. For
  criteria whose Hessian is expensive (through a simulation).

Convergence, for both: the Newton decrement $\\lambda = (\\nabla f^\\top |H|^{-1} \\nabla f)^{1/2}$
(with $H$ current for Newton, $H_0$ for L-BFGS, where $\\lambda = \\|\\nabla_z f\\|$) is at most
`gtol`. Since $f - f^* \\approx \\lambda^2/2$, this is independent of the scaling of $x$.
Newton first tests a new iterate with the last Hessian and computes the current one only if
that test fails, so the converged iterate's Hessian is never evaluated (near the optimum
the two decrements differ at the order of the last step). The step itself is a Cholesky
solve where $H$ is positive definite and well conditioned (`newton_direction`), the
floored eigendecomposition otherwise.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import optax

from .._errors import ParameterError

__all__ = [
    "MinimizeResult",
    "MinimizeSettings",
    "Status",
    "minimize",
    "newton_direction",
    "scale_by_modified_newton",
]

METHODS = ("newton", "lbfgs")


class Status(enum.IntEnum):
    """Why the optimizer stopped."""

    CONVERGED = 0
    MAX_ITERATIONS = 1
    DIVERGED = 2  # the criterion or its gradient became non-finite
    STALLED = 3  # the line search can no longer decrease the criterion


class MinimizeSettings(eqx.Module):
    """Settings of `minimize` (all static: changing them recompiles).

    - `method`: `"newton"` or `"lbfgs"` (see the module's docstring).
    - `max_iterations`: iteration cap.
    - `gtol`: convergence when the Newton decrement is at most this.
    - `memory_size`: L-BFGS history length.
    - `max_linesearch_steps`: line search budget per iteration.
    - `stall_iterations`: stop as stalled after this many iterations without decrease.
    - `eigenvalue_floor`: relative floor on the eigenvalues of $|H|$.
    - `roundoff_rtol`: relative slack of the line search's decrease test (round-off of $f$).
    """

    method: str = eqx.field(static=True, default="newton")
    max_iterations: int = eqx.field(static=True, default=200)
    gtol: float = eqx.field(static=True, default=1e-8)
    memory_size: int = eqx.field(static=True, default=20)
    max_linesearch_steps: int = eqx.field(static=True, default=30)
    stall_iterations: int = eqx.field(static=True, default=5)
    eigenvalue_floor: float = eqx.field(static=True, default=1e-12)
    roundoff_rtol: float = eqx.field(static=True, default=1e-14)

    def __check_init__(self):
        if self.method not in METHODS:
            raise ParameterError(f"method must be one of {METHODS}, got {self.method!r}.")
        if not (isinstance(self.max_iterations, int) and self.max_iterations >= 1):
            raise ParameterError(
                f"max_iterations must be an integer >= 1, got {self.max_iterations!r}."
            )
        if not self.gtol > 0:
            raise ParameterError(f"gtol must be positive, got {self.gtol!r}.")


class MinimizeResult(NamedTuple):
    """Outcome of `minimize`.

    `history_value[i]` and `history_decrement[i]` are the criterion and the Newton decrement
    after `i` iterations (NaN beyond `iterations`).
    """

    x: jax.Array
    value: jax.Array
    decrement: jax.Array
    iterations: jax.Array
    status: jax.Array
    history_value: jax.Array
    history_decrement: jax.Array

    @property
    def converged(self):
        return self.status == Status.CONVERGED


def _modified_eigh(hessian, floor):
    """Eigenvectors and floored eigenvalue magnitudes of the symmetrised `hessian`."""
    hessian = 0.5 * (hessian + hessian.T)
    eigenvalues, vectors = jnp.linalg.eigh(hessian)
    magnitude = jnp.abs(eigenvalues)
    magnitude = jnp.maximum(magnitude, floor * jnp.max(magnitude))
    magnitude = jnp.where(jnp.isfinite(magnitude) & (magnitude > 0), magnitude, 1.0)
    return vectors, magnitude


def newton_direction(hessian, grad, floor):
    """The modified Newton step $d = -|H|_\\epsilon^{-1} g$ of `minimize`'s Newton method.

    $|H|_\\epsilon = V \\max(|\\Lambda|, \\epsilon\\max|\\Lambda|) V^\\top$ for the eigendecomposition
    $H = V\\Lambda V^\\top$ of the symmetrised Hessian: the eigenvalues' magnitudes, floored at
    `floor` $= \\epsilon$ times the largest, so that $d$ is a descent direction for any $H$. Where
    $H$ is positive definite and well conditioned (the usual case near an optimum) this is the
    exact Newton step $-H^{-1} g$, computed by a Cholesky factorisation (far cheaper than an
    eigendecomposition): it is taken when the factorisation succeeds and
    the step's Rayleigh quotient $d^\\top H d / d^\\top d$ (a weighted mean of the eigenvalues
    that the step is made of) is at least $\\epsilon \\lVert H\\rVert_F \\ge
    \\epsilon\\lambda_{max}$; a step dominated by eigenvalues below the floor (or an indefinite
    $H$) takes the eigendecomposition.

    **Arguments:** `hessian` $H$ ($n \\times n$), `grad` $g$ ($n$), `floor` $\\epsilon$ (e.g.
    1e-12). Jit-, vmap- and grad-friendly.

    **Returns:** the step $d$ ($n$).
    """
    step, definite = _cholesky_step(hessian, grad, floor)

    def by_eigh():
        vectors, magnitude = _modified_eigh(hessian, floor)
        return -vectors @ ((vectors.T @ grad) / magnitude)

    return jax.lax.cond(definite, lambda: step, by_eigh)


def _cholesky_step(hessian, grad, floor):
    """The exact Newton step $-H^{-1} g$ by Cholesky, and whether `newton_direction` takes it
    (the factorisation succeeded and the step's Rayleigh quotient is at least
    $\\epsilon\\lVert H\\rVert_F$)."""
    hessian = 0.5 * (hessian + hessian.T)
    factor = jnp.linalg.cholesky(hessian)  # NaN where H is not positive definite
    step = -jax.scipy.linalg.cho_solve((factor, True), grad)
    rayleigh = step @ (hessian @ step) / (step @ step)
    return step, jnp.all(jnp.isfinite(step)) & (rayleigh >= floor * jnp.linalg.norm(hessian))


def scale_by_modified_newton(
    eigenvalue_floor: float = 1e-12,
) -> optax.GradientTransformationExtraArgs:
    """optax transformation: gradient $g$ to the modified Newton step $-|H|_\\epsilon^{-1} g$.

    Its `update` needs the keyword argument `hessian` (the Hessian at `params`). Follow it with
    a line search, e.g. `optax.scale_by_backtracking_linesearch` (as `minimize` does).
    """

    def init(params):
        del params
        return optax.EmptyState()

    def update(updates, state, params=None, *, hessian, **extra_args):
        del params, extra_args
        return newton_direction(hessian, updates, eigenvalue_floor), state

    return optax.GradientTransformationExtraArgs(init, update)


def _status(value, decrement, it, since_best, settings: MinimizeSettings):
    finite = jnp.isfinite(value) & jnp.isfinite(decrement)
    status = jnp.where(it >= settings.max_iterations, Status.MAX_ITERATIONS, -1)
    status = jnp.where(since_best >= settings.stall_iterations, Status.STALLED, status)
    status = jnp.where(decrement <= settings.gtol, Status.CONVERGED, status)
    return jnp.where(finite, status, Status.DIVERGED)


def _linesearch(settings: MinimizeSettings, store_grad: bool = True):
    """optax's backtracking (Armijo) line search, trying the full (quasi-)Newton step first
    every iteration, and accepting a step whose increase is within round-off of the value
    (`rtol`): near the optimum the predicted decrease $\\lambda^2/2$ falls below the
    resolution of $f$, where a strict Armijo test would reject the correct step and stall."""
    return optax.scale_by_backtracking_linesearch(
        max_backtracking_steps=settings.max_linesearch_steps,
        decrease_factor=0.5,
        increase_factor=jnp.inf,
        max_learning_rate=1.0,
        rtol=settings.roundoff_rtol,
        store_grad=store_grad,
    )


class _Carry(NamedTuple):
    x: jax.Array
    opt_state: optax.OptState
    direction: jax.Array  # the modified Newton step at x (Newton) or a placeholder (L-BFGS)
    curvature: jax.Array  # the Hessian (or curvature) behind `direction`; (0, 0) for L-BFGS
    value: jax.Array
    grad: jax.Array
    decrement: jax.Array
    best: jax.Array
    since_best: jax.Array
    it: jax.Array
    status: jax.Array
    history_value: jax.Array
    history_decrement: jax.Array


def minimize(
    fun, x0, settings: MinimizeSettings = MinimizeSettings(), hessian=None, derivatives=None
):
    """Minimize the scalar `fun(x)` over a 1-D array `x` from `x0`.

    **Arguments:**
    - `fun`: a JAX-traceable function of `x` (closures over arrays are fine).
    - `x0`: starting point, shape `(n,)`.
    - `settings`: a `MinimizeSettings`.
    - `hessian`: for `"lbfgs"`, an optional matrix for the preconditioner instead of the exact
      Hessian at `x0` (useful when that is expensive, e.g. through a simulation).
    - `derivatives`: for `"newton"`, an optional function `x -> (gradient, curvature)` that
      replaces `jax.grad(fun)` and `jax.hessian(fun)` (e.g. a Gauss-Newton curvature, or
      derivatives that `fun` cannot give in reverse mode); `fun` is then only evaluated (the
      line search's trial points), never differentiated. The gradient must be accurate to
      well below `gtol`: the convergence test uses it.

    **Returns:** a `MinimizeResult`. Works under `jit` and `vmap` (each lane has its own
    status; finished lanes stop changing).
    """
    x0 = jnp.asarray(x0)
    floor = settings.eigenvalue_floor
    if settings.method == "newton":
        objective = fun
        start = x0
        optimizer = _linesearch(settings, store_grad=derivatives is None)

        def step(grad, opt_state, y, value, direction):
            return optimizer.update(
                direction, opt_state, y, value=value, grad=grad, value_fn=objective
            )

        def to_x(y):
            return y

        def newton_step(grad, hess):
            # The step is computed once per iterate (one factorisation) and carried.
            direction = newton_direction(hess, grad, floor)
            return jnp.sqrt(jnp.maximum(-grad @ direction, 0.0)), direction

        if derivatives is None:

            def derivatives_at(y, opt_state, previous):
                """The line search's gradient; the Hessian only if the iterate has not
                converged by the decrement with the last Hessian (`previous`)."""
                grad = optax.tree.get(opt_state, "grad")
                # The test with the last Hessian by its Cholesky step alone (no
                # eigendecomposition: under vmap both branches of a cond run).
                direction, definite = _cholesky_step(previous, grad, floor)
                decrement = jnp.where(
                    definite, jnp.sqrt(jnp.maximum(-grad @ direction, 0.0)), jnp.inf
                )

                def fresh():
                    hess = jax.hessian(objective)(y)
                    return (hess, *newton_step(grad, hess))

                hess, decrement, direction = jax.lax.cond(
                    decrement <= settings.gtol, lambda: (previous, decrement, direction), fresh
                )
                return grad, hess, decrement, direction

        else:

            def derivatives_at(y, opt_state, previous):
                del opt_state, previous
                grad, hess = derivatives(y)
                return grad, hess, *newton_step(grad, hess)

    else:
        h0 = jax.hessian(fun)(x0) if hessian is None else hessian
        vectors, magnitude = _modified_eigh(h0, floor)
        precond = (vectors / jnp.sqrt(magnitude)) @ vectors.T

        def to_x(z):
            return x0 + precond @ z

        def objective(z):
            return fun(to_x(z))

        start = jnp.zeros_like(x0)
        optimizer = optax.lbfgs(
            memory_size=settings.memory_size,
            linesearch=_linesearch(settings),
        )

        def step(grad, opt_state, z, value, direction):
            del direction
            return optimizer.update(grad, opt_state, z, value=value, grad=grad, value_fn=objective)

        def derivatives_at(z, opt_state, previous):
            grad = optax.tree.get(opt_state, "grad")
            return grad, previous, jnp.linalg.norm(grad), jnp.zeros((0,), grad.dtype)

    n_history = settings.max_iterations + 1
    nan = jnp.full((n_history,), jnp.nan, dtype=start.dtype)
    zero = jnp.asarray(0)

    def body(c: _Carry) -> _Carry:
        updates, opt_state = step(c.grad, c.opt_state, c.x, c.value, c.direction)
        x = optax.apply_updates(c.x, updates)
        new_value = optax.tree.get(opt_state, "value")
        new_grad, hess, decrement, direction = derivatives_at(x, opt_state, c.curvature)
        it = c.it + 1
        improved = new_value < c.best
        since_best = jnp.where(improved, 0, c.since_best + 1)
        return _Carry(
            x=x,
            opt_state=opt_state,
            direction=direction,
            curvature=hess,
            value=new_value,
            grad=new_grad,
            decrement=decrement,
            best=jnp.where(improved, new_value, c.best),
            since_best=since_best,
            it=it,
            status=_status(new_value, decrement, it, since_best, settings),
            history_value=c.history_value.at[it].set(new_value),
            history_decrement=c.history_decrement.at[it].set(decrement),
        )

    if settings.method == "newton":
        # The loop's first pass is the start's evaluation: a zero step, whose line search
        # evaluates `x0` (accepted against an infinite previous value), then the derivatives
        # there. Each function is traced once, in the loop.
        inf = jnp.asarray(jnp.inf, start.dtype)
        n = start.shape[0]
        carry = _Carry(
            x=start,
            opt_state=optimizer.init(start),
            direction=jnp.zeros_like(start),
            curvature=jnp.zeros((n, n), start.dtype),
            value=inf,
            grad=jnp.zeros_like(start),
            decrement=inf,
            best=inf,
            since_best=zero,
            it=jnp.asarray(-1),
            status=jnp.asarray(-1),
            history_value=nan,
            history_decrement=nan,
        )
    else:
        v0, g0 = jax.value_and_grad(objective)(start)
        d0 = jnp.linalg.norm(g0)
        carry = _Carry(
            x=start,
            opt_state=optimizer.init(start),
            direction=jnp.zeros((0,), g0.dtype),
            curvature=jnp.zeros((0, 0), start.dtype),
            value=v0,
            grad=g0,
            decrement=d0,
            best=v0,
            since_best=zero,
            it=zero,
            status=_status(v0, d0, zero, zero, settings),
            history_value=nan.at[0].set(v0),
            history_decrement=nan.at[0].set(d0),
        )
    carry = jax.lax.while_loop(lambda c: c.status < 0, body, carry)
    return MinimizeResult(
        x=to_x(carry.x),
        value=carry.value,
        decrement=carry.decrement,
        iterations=carry.it,
        status=carry.status,
        history_value=carry.history_value,
        history_decrement=carry.history_decrement,
    )
