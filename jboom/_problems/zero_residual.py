"""The zero-residual boom-mode problem solved by SQP (`jboom._optim.sqp`): minimize a simulation-free
criterion over the free control points subject to the frame's terminal rest,
$$c(x) = \\Big(\\frac{\\varphi(T) - \\varphi_{eq}(\\alpha_T)}{d},\\;
\\frac{\\dot\\varphi(T)}{\\omega d}\\Big) = 0$$
(`jboom._criteria.constraints.residual_constraint`; $\\varphi$ from (2b) driven by the torque (4) of
the motion).

The criterion's Hessian is exact and cheap (no simulation). The constraint's $2 \\times n$
Jacobian is not taken by checkpointed reverse mode (two backward passes, ~15 times a forward
solve each) but by the frame's **transition matrix** read at Gauss nodes and a quadrature
afterwards (`frame_end_transition`, the default: four more states, whatever $n$), by the
transition matrix with the **sensitivity quadrature** in the same integration
(`residual_and_jacobian`: $2 \\times$ `n_control` accumulators that never enter the vector
field; the Gauss-Newton path's Jacobian, `jboom._problems.gauss_newton`), or by **forward
mode** (`frame_end_forward`: diffrax's `ForwardMode` adjoint pushes all $n$ tangents of the
control points through one Dopri8 integration with equal steps). Those simulations are in
`jboom._simulation.sensitivities`. Each SQP iteration
costs one Jacobian and usually one plain simulation (the line search's trial point); see
docs/constraints.md for the timings against the augmented Lagrangian and CasADi + IPOPT.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from .._criteria.constraints import residual_constraint
from .._errors import ParameterError
from .._model.parameters import BoomParameters
from .._motion.trajectory import Manoeuvre, SplineSpace
from .._optim.sqp import SQPResult, SQPSettings, sqp
from .._simulation.integrate import SimulationSettings
from .._simulation.sensitivities import (
    frame_end_forward,
    frame_end_jacobian,
    frame_end_sensitivity,
    frame_end_transition,
    transition_order,
)

__all__ = [
    "JACOBIANS",
    "frame_end_forward",
    "frame_end_transition",
    "residual_and_jacobian",
    "residual_sensitivity",
    "solve_zero_residual",
    "transition_order",
]

#: How `solve_zero_residual` takes the constraint's Jacobian.
JACOBIANS = ("sensitivity", "transition", "forward")


def residual_and_jacobian(x, params, manoeuvre, space, frame_start, settings):
    """The scaled zero-residual constraint $r(x)$ (`residual_constraint`) of the motion
    `space.motion(x, manoeuvre)` and its $2 \\times n$ Jacobian over `x`, from one integration
    of the frame, its transition matrix and the sensitivity quadrature
    (`jboom._simulation.sensitivities.frame_end_jacobian`); NaN where diffrax failed.
    `params` and `manoeuvre` are constants (no derivative flows through this function)."""
    end, d_end, ok = frame_end_jacobian(x, params, manoeuvre, space, frame_start, settings)
    alpha_end = space.motion(x, manoeuvre)(manoeuvre.duration)
    return _scaled_residual(params, alpha_end, end, d_end, ok)


def residual_sensitivity(params, motion, frame_start, settings):
    """The scaled zero-residual constraint $r$ of `motion` and its $2 \\times$ `n_control`
    Jacobian over the motion's control points (the fixed ends included), as
    `residual_and_jacobian` computes it
    (`jboom._simulation.sensitivities.frame_end_sensitivity`); NaN where diffrax failed."""
    end, d_end, ok = frame_end_sensitivity(params, motion, frame_start, settings)
    return _scaled_residual(params, motion(motion.duration), end, d_end, ok)


def _scaled_residual(params, alpha_end, end, d_end, ok):
    """`residual_constraint` of the end state `end` and its Jacobian from `d_end` (that of
    `end`), both NaN where `ok` is false."""
    nan = jnp.where(ok, 0.0, jnp.nan)

    def constraint(end):
        return residual_constraint(params, alpha_end, end[0], end[1])

    return constraint(end) + nan, jax.jacfwd(constraint)(end) @ d_end + nan


def solve_zero_residual(
    params: BoomParameters,
    manoeuvre: Manoeuvre,
    space: SplineSpace,
    criterion,
    frame_start: str,
    simulation: SimulationSettings,
    settings: SQPSettings = SQPSettings(),
    initial_free=None,
    jacobian: str = "transition",
) -> tuple[jax.Array, SQPResult]:
    """Minimize `criterion.loss` (+ the space's scale penalty) over the free control points
    subject to the zero-residual condition, by `jboom.sqp` with the criterion's exact
    Hessian. The constraint's Jacobian: `jacobian="transition"` (default,
    `frame_end_transition`: the transition matrix read at Gauss nodes), `"sensitivity"`
    (`residual_and_jacobian`: the transition matrix with the sensitivity quadrature in the
    integration) or `"forward"` (`jax.jacfwd` through `frame_end_forward`); the
    constraint itself (the line search's trial points) always by `frame_end_forward`. Pure
    (jit/vmap-friendly), no checks: the criterion must not need a simulation
    (`criterion.needs_simulation`). With `simulation.solver == "duhamel"` the constraint is
    the Duhamel end state and its Jacobian reverse mode through it, whatever `jacobian`.

    A monotone `space` without `initial_free` starts from the optimum of the same problem
    without `monotone` (a first SQP solve), projected onto the monotone set by `free_part`;
    the returned `SQPResult` is the second solve's (docs/monotone.md).

    **Returns:** the optimal free control points and the `SQPResult` (its `value` is the loss,
    its `violation` $\\lVert c\\rVert_2 = A_{res}/d$).
    """
    if initial_free is None and space.monotone:
        # Newton-KKT on the monotone parameters z from the quintic diverges (c(z) is far from
        # linear there and the multipliers run away); the free optimum, projected onto the
        # monotone set (`free_part`), starts it a few steps from the solution.
        unconstrained = dataclasses.replace(space, monotone=False)
        free, _ = solve_zero_residual(
            params, manoeuvre, unconstrained, criterion, frame_start, simulation, settings
        )
        coefficients = unconstrained.assemble(free, manoeuvre.alpha_start, manoeuvre.alpha_end)
        initial_free = space.free_part(coefficients)
    if initial_free is None:
        initial = space.initial_coefficients(manoeuvre.alpha_start, manoeuvre.alpha_end)
        initial_free = space.free_part(initial)
    params, manoeuvre, x0 = jax.lax.stop_gradient((params, manoeuvre, jnp.asarray(initial_free)))

    def motion_of(free):
        return space.motion(free, manoeuvre)

    def loss(free):
        return criterion.loss(params, motion_of(free)) + space.scale_penalty(free)

    def constraint(free):
        motion = motion_of(free)
        phi, phi_dot, ok = frame_end_forward(params, motion, frame_start, simulation)
        # A failed simulation makes the constraint NaN: the solver reports DIVERGED.
        c = residual_constraint(params, motion(manoeuvre.duration), phi, phi_dot)
        return c + jnp.where(ok, 0.0, jnp.nan)

    def transition_constraint(free):
        motion = motion_of(free)
        phi, phi_dot = frame_end_transition(
            free,
            params,
            manoeuvre,
            space,
            frame_start,
            simulation,
            transition_order(space, simulation),
        )
        return residual_constraint(params, motion(manoeuvre.duration), phi, phi_dot)

    if jacobian not in JACOBIANS:
        raise ParameterError(f"jacobian must be one of {JACOBIANS}, got {jacobian!r}.")
    if simulation.solver == "duhamel":
        # No time stepping to avoid: two reverse passes through the vectorised solution.
        jac = jax.jacrev(constraint)
    elif jacobian == "sensitivity":

        def jac(free):
            return residual_and_jacobian(free, params, manoeuvre, space, frame_start, simulation)[1]

    else:
        jac = jax.jacfwd(transition_constraint if jacobian == "transition" else constraint)
    result = sqp(loss, constraint, x0, settings, jacobian=jac)
    return result.x, result
