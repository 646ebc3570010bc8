"""Optimal motion: minimise a criterion over the free spline control points (eq. 6 for the RMS
torque), with the end conditions (eq. 9) exact by construction.

`optimise_motion` is the entry point: it validates its input, runs the jitted optimisation
(`solve_motion`, which is pure and can be vmapped), and raises a clear error if the optimiser
diverged. The numerical methods (modified Newton, preconditioned L-BFGS) are in
`jboom._minimise`.
"""

from __future__ import annotations

import dataclasses
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._criteria import RMSTorque
from ._errors import OptimisationError
from ._minimise import MinimiseSettings, Status, minimise
from ._parameters import BoomParameters
from ._trajectory import BoomMotion, Manoeuvre, SplineSpace

__all__ = ["OptimisationResult", "optimise_motion", "solve_motion"]


class OptimisationResult(eqx.Module):
    """An optimised motion and how the optimiser got there.

    - `motion`: the optimal `BoomMotion`.
    - `criterion`: the criterion's value at the optimum (N m for `RMSTorque`).
    - `status`: a `jboom.Status` code; `converged` is `status == Status.CONVERGED`.
    - `iterations`, `decrement`: iterations taken and the final Newton decrement (the
      convergence measure, see `jboom.minimise`).
    - `history`: the criterion after each iteration (NaN past `iterations`).
    - `decrement_history`: the Newton decrement after each iteration.
    """

    motion: BoomMotion
    criterion: jax.Array
    status: jax.Array
    iterations: jax.Array
    decrement: jax.Array
    history: jax.Array
    decrement_history: jax.Array

    @property
    def converged(self):
        return self.status == Status.CONVERGED


def solve_motion(
    params: BoomParameters,
    manoeuvre: Manoeuvre,
    space: SplineSpace,
    criterion=RMSTorque(),
    settings: MinimiseSettings = MinimiseSettings(),
    initial_free=None,
) -> OptimisationResult:
    """The pure optimisation (no checks, no exceptions): `jit`-, `vmap`- and `grad`-friendly.

    Starts from the quintic rest-to-rest motion unless `initial_free` gives the free control
    points (for a monotone `space`, the increment parameters $z$: see `SplineSpace.free_part`).

    **Monotone motion** (`space.monotone`): the loss is minimised over the parameters $z$ of the
    monotone set (`jboom._trajectory`), plus $(\\lVert z\\rVert^2 - 1)^2$ to pin their scale; the
    reported `criterion` is the criterion alone.

    A criterion whose loss needs a simulation (`criterion.needs_simulation`, e.g. a
    `WeightedCriterion` with a frame term) is always minimised by preconditioned L-BFGS, with
    the Hessian of its simulation-free `criterion.preconditioner_loss` at the start as the
    preconditioner: the modified Newton method's `jax.hessian` is forward-over-reverse, and
    diffrax's reverse-mode `RecursiveCheckpointAdjoint` has no forward mode. For the same
    reason the optimal motion of such a criterion is not differentiated implicitly (that needs
    the loss's Hessian): its control points carry no derivative, while the optimal value's
    derivative is still right by the envelope theorem ($\\nabla_x f = 0$ at the optimum).

    Derivatives with respect to `params` and `manoeuvre` (a design sensitivity) do not
    differentiate the iterations: the optimum $x^*(\\theta)$ is a root of
    $\\nabla_x f(x, \\theta) = 0$, so `jax.lax.custom_root` applies the implicit function
    theorem, $\\partial x^*/\\partial\\theta = -H^{-1} \\partial_\\theta \\nabla_x f$, and the
    criterion's derivative reduces to the envelope theorem's $\\partial_\\theta f(x^*, \\theta)$.
    """
    if initial_free is None:
        initial = space.initial_coefficients(manoeuvre.alpha_start, manoeuvre.alpha_end)
        initial_free = space.free_part(initial)

    def criterion_loss(free, params, manoeuvre):
        return criterion.loss(params, space.motion(free, manoeuvre))

    def loss_at(free, params, manoeuvre):
        # A monotone space's parameters are scale-invariant: pin the scale (see _trajectory).
        return criterion_loss(free, params, manoeuvre) + space.scale_penalty(free)

    constants = jax.lax.stop_gradient((params, manoeuvre, initial_free))
    hessian = None
    if getattr(criterion, "needs_simulation", False):
        # Simulated terms: preconditioned L-BFGS, preconditioner from the simulation-free part.
        settings = dataclasses.replace(settings, method="lbfgs")

        def preconditioner(free):
            motion = space.motion(free, constants[1])
            return criterion.preconditioner_loss(constants[0], motion) + space.scale_penalty(free)

        hessian = jax.hessian(preconditioner)(constants[2])
    result = minimise(lambda x: loss_at(x, *constants[:2]), constants[2], settings, hessian)

    def gradient(free):
        return jax.grad(loss_at)(free, params, manoeuvre)

    def tangent_solve(linear, rhs):
        return jnp.linalg.solve(jax.jacobian(linear)(rhs), rhs)

    if hessian is None:
        free = jax.lax.custom_root(gradient, result.x, lambda _, x: x, tangent_solve)
    else:  # no implicit differentiation through a simulation (see the docstring)
        free = result.x
    value = criterion_loss(free, params, manoeuvre)
    # The history holds loss + scale penalty; the penalty is ~0 after the first Newton steps.
    return OptimisationResult(
        motion=space.motion(free, manoeuvre),
        criterion=criterion.from_loss(params, value),
        status=result.status,
        iterations=result.iterations,
        decrement=result.decrement,
        history=criterion.from_loss(constants[0], result.history_value),
        decrement_history=result.history_decrement,
    )


_solve_motion_jit = eqx.filter_jit(solve_motion)


def optimise_motion(
    params: BoomParameters | None = None,
    manoeuvre: Manoeuvre | None = None,
    space: SplineSpace | None = None,
    criterion=None,
    settings: MinimiseSettings | None = None,
    initial_free=None,
) -> OptimisationResult:
    """Optimise the boom's motion for `criterion` (default: RMS torque, eq. 5).

    **Arguments:**
    - `params`: a `BoomParameters` (default: the paper's values).
    - `manoeuvre`: a `Manoeuvre` (default: 45 deg to 85 deg in 1 s).
    - `space`: a `SplineSpace` (default: 20 control points, degree 5, rest ends).
    - `criterion`: default `RMSTorque()`.
    - `settings`: a `MinimiseSettings` (iteration cap, tolerance).
    - `initial_free`: optional starting free control points.

    **Returns:** an `OptimisationResult`. Raises `OptimisationError` if the optimiser diverged
    (non-finite criterion). A run that hits the iteration cap is returned with
    `converged == False`.
    """
    params = BoomParameters() if params is None else params
    manoeuvre = Manoeuvre() if manoeuvre is None else manoeuvre
    space = SplineSpace() if space is None else space
    criterion = RMSTorque() if criterion is None else criterion
    settings = MinimiseSettings() if settings is None else settings
    if not jax.config.jax_enable_x64:
        warnings.warn(
            "jboom is running in float32 (jax_enable_x64 is off): results will be accurate to "
            "about 1e-4 at best. Call jax.config.update('jax_enable_x64', True) first.",
            stacklevel=2,
        )
    result = _solve_motion_jit(params, manoeuvre, space, criterion, settings, initial_free)
    status = int(result.status)
    if status == Status.DIVERGED:
        raise OptimisationError(
            f"the optimiser diverged after {int(result.iterations)} iterations (the criterion "
            "or its gradient became non-finite). Check the parameters, or use fewer control "
            "points or a different starting motion."
        )
    if not np.all(np.isfinite(np.asarray(result.motion.coefficients))):
        raise OptimisationError("the optimiser returned non-finite control points.")
    return result
