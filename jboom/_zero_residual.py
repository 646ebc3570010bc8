"""The zero-residual boom-mode problem solved by SQP (`jboom._sqp`): minimise a simulation-free
criterion over the free control points subject to the frame's terminal rest,
$$c(x) = \\Big(\\frac{\\varphi(T) - \\varphi_{eq}(\\alpha_T)}{d},\\;
\\frac{\\dot\\varphi(T)}{\\omega d}\\Big) = 0$$
(`jboom._constraints.residual_constraint`; $\\varphi$ from (2b) driven by the torque (4) of
the motion).

The criterion's Hessian is exact and cheap (no simulation). The constraint's $2 \\times n$
Jacobian is taken in **forward mode**: diffrax's `ForwardMode` adjoint pushes all $n$ tangents
of the control points through one Dopri8 integration with equal steps (the
`SimulationSettings.fixed_steps` of the constraint), instead of two checkpointed reverse
passes. Each SQP iteration costs one such Jacobian and usually one plain simulation (the line
search's trial point); see docs/constraints.md for the timings against the augmented
Lagrangian and CasADi + IPOPT.
"""

from __future__ import annotations

import diffrax
import jax
import jax.numpy as jnp

from ._constraints import residual_constraint
from ._dynamics import boom_torque, frame_acceleration
from ._errors import ParameterError
from ._parameters import BoomParameters
from ._simulation import _SOLVERS, SimulationSettings, frame_initial_angle
from ._sqp import SQPResult, SQPSettings, sqp
from ._trajectory import BoomMotion, Manoeuvre, SplineSpace

__all__ = ["frame_end_forward", "solve_zero_residual"]


def frame_end_forward(
    params: BoomParameters, motion: BoomMotion, frame_start: str, settings: SimulationSettings
):
    """$(\\varphi(T), \\dot\\varphi(T))$ of (2b) from rest at `frame_start`, by `settings.solver`
    with `settings.fixed_steps` equal steps and diffrax's `ForwardMode` adjoint (so that
    `jax.jacfwd` works; reverse mode does not), and whether diffrax succeeded."""
    if settings.fixed_steps is None:
        raise ParameterError(
            "the forward-mode frame simulation needs equal steps: give "
            "SimulationSettings(fixed_steps=N) (e.g. jboom.fixed_steps_for(params, T, 40))."
        )
    curve = motion.piecewise()

    def field(t, y, args):
        phi, phi_dot = y
        torque = boom_torque(params, curve(t, 0), curve(t, 2))
        return phi_dot, frame_acceleration(params, phi, torque)

    phi0 = frame_initial_angle(params, motion(0.0), frame_start)
    duration = motion.duration
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        _SOLVERS[settings.solver](),
        t0=0.0,
        t1=duration,
        dt0=duration / settings.fixed_steps,
        y0=(phi0, jnp.zeros_like(phi0)),
        saveat=diffrax.SaveAt(t1=True),
        stepsize_controller=diffrax.ConstantStepSize(),
        max_steps=settings.fixed_steps + 1,
        adjoint=diffrax.ForwardMode(),
        throw=False,
    )
    return sol.ys[0][-1], sol.ys[1][-1], sol.result == diffrax.RESULTS.successful


def solve_zero_residual(
    params: BoomParameters,
    manoeuvre: Manoeuvre,
    space: SplineSpace,
    criterion,
    frame_start: str,
    simulation: SimulationSettings,
    settings: SQPSettings = SQPSettings(),
    initial_free=None,
) -> tuple[jax.Array, SQPResult]:
    """Minimise `criterion.loss` (+ the space's scale penalty) over the free control points
    subject to the zero-residual condition, by `jboom._sqp.sqp` with the criterion's exact
    Hessian and the forward-mode constraint Jacobian. Pure (jit/vmap-friendly), no checks:
    the criterion must not need a simulation (`criterion.needs_simulation`).

    **Returns:** the optimal free control points and the `SQPResult` (its `value` is the loss,
    its `violation` $\\lVert c\\rVert_2 = A_{res}/d$).
    """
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

    result = sqp(loss, constraint, x0, settings)
    return result.x, result
