"""The zero-residual boom-mode problem solved by SQP (`jboom._sqp`): minimise a simulation-free
criterion over the free control points subject to the frame's terminal rest,
$$c(x) = \\Big(\\frac{\\varphi(T) - \\varphi_{eq}(\\alpha_T)}{d},\\;
\\frac{\\dot\\varphi(T)}{\\omega d}\\Big) = 0$$
(`jboom._constraints.residual_constraint`; $\\varphi$ from (2b) driven by the torque (4) of
the motion).

The criterion's Hessian is exact and cheap (no simulation). The constraint's $2 \\times n$
Jacobian is not taken by checkpointed reverse mode (two backward passes, ~15 times a forward
solve each) but by the frame's **transition matrix** read at Gauss nodes and a quadrature
afterwards (`frame_end_transition`, the default: four more states, whatever $n$), by the
transition matrix with the **sensitivity quadrature** in the same integration
(`residual_and_jacobian`: $2 \\times$ `n_control` accumulators that never enter the vector
field; the Gauss-Newton path's Jacobian, `jboom._gauss_newton`), or by **forward mode** (`frame_end_forward`: diffrax's `ForwardMode` adjoint pushes all $n$ tangents
of the control points through one Dopri8 integration with equal steps). Each SQP iteration
costs one Jacobian and usually one plain simulation (the line search's trial point); see
docs/constraints.md for the timings against the augmented Lagrangian and CasADi + IPOPT.
"""

from __future__ import annotations

import dataclasses
import functools

import diffrax
import jax
import jax.numpy as jnp

from .._criteria.constraints import residual_constraint
from .._errors import ParameterError
from .._model.dynamics import boom_torque, frame_acceleration
from .._model.parameters import BoomParameters
from .._motion import bspline as _bspline
from .._motion.trajectory import BoomMotion, Manoeuvre, SplineSpace
from .._optim.sqp import SQPResult, SQPSettings, sqp
from .._simulation.frame import (
    SimulationSettings,
    boom_torque_along,
    diffrax_solver,
    frame_end_state,
    frame_initial_angle,
)

__all__ = [
    "JACOBIANS",
    "frame_end_forward",
    "frame_end_transition",
    "residual_and_jacobian",
    "solve_zero_residual",
    "transition_order",
]

#: How `solve_zero_residual` takes the constraint's Jacobian.
JACOBIANS = ("sensitivity", "transition", "forward")


def _fixed_steps(field, y0, duration, settings: SimulationSettings, saveat):
    """`settings.fixed_steps` equal steps of `settings.solver` over $[0, T]$, with diffrax's
    `ForwardMode` adjoint (forward-differentiable; cheap to compile), `throw=False`."""
    return diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax_solver(settings),
        t0=0.0,
        t1=duration,
        dt0=duration / settings.fixed_steps,
        y0=y0,
        saveat=saveat,
        stepsize_controller=diffrax.ConstantStepSize(),
        max_steps=settings.fixed_steps + 1,
        adjoint=diffrax.ForwardMode(),
        throw=False,
    )


def frame_end_forward(
    params: BoomParameters, motion: BoomMotion, frame_start: str, settings: SimulationSettings
):
    """$(\\varphi(T), \\dot\\varphi(T))$ of (2b) from rest at `frame_start`, by `settings.solver`
    with `settings.fixed_steps` equal steps and diffrax's `ForwardMode` adjoint (so that
    `jax.jacfwd` works; reverse mode does not), and whether diffrax succeeded. With
    `solver="duhamel"`: by the Duhamel end state (no time stepping; forward and reverse mode both
    work), and whether its Picard iteration converged."""
    if settings.fixed_steps is None:
        raise ParameterError(
            "the forward-mode frame simulation needs equal steps: give "
            "SimulationSettings(fixed_steps=N) (e.g. jboom.fixed_steps_for(params, T, 40))."
        )
    phi0 = frame_initial_angle(params, motion(0.0), frame_start)
    if settings.solver == "duhamel":
        return frame_end_state(params, motion, phi0, settings)
    torque_of = boom_torque_along(params, motion)

    def field(t, y, args):
        phi, phi_dot = y
        return phi_dot, frame_acceleration(params, phi, torque_of(t))

    duration = motion.duration
    sol = _fixed_steps(
        field, (phi0, jnp.zeros_like(phi0)), duration, settings, diffrax.SaveAt(t1=True)
    )
    return sol.ys[0][-1], sol.ys[1][-1], sol.result == diffrax.RESULTS.successful


def _transition_solve(free, params, manoeuvre, space, frame_start, settings, order):
    """(phi, phi_dot) at the Gauss nodes and at T, the transition matrix Phi(t, 0) there, and
    the nodes and weights."""
    motion = space.motion(free, manoeuvre)
    duration = manoeuvre.duration
    nodes, weights, _ = motion.on_quadrature(order, max_derivative=0)
    torque_of = boom_torque_along(params, motion)
    slope = jax.grad(frame_acceleration, argnums=1)

    def field(t, y, args):
        phi, phi_dot, transition = y
        torque = torque_of(t)
        s = slope(params, phi, torque)
        row = transition[1]
        return phi_dot, frame_acceleration(params, phi, torque), jnp.stack([row, s * transition[0]])

    phi0 = frame_initial_angle(params, motion(0.0), frame_start)
    saveat = diffrax.SaveAt(ts=jnp.append(nodes, duration))
    y0 = (phi0, jnp.zeros_like(phi0), jnp.eye(2, dtype=phi0.dtype))
    sol = _fixed_steps(field, y0, duration, settings, saveat)
    nan = jnp.where(sol.result == diffrax.RESULTS.successful, 0.0, jnp.nan)
    phi, phi_dot, transition = (y + nan for y in sol.ys)
    return phi, phi_dot, transition, nodes, weights


@functools.partial(jax.custom_jvp, nondiff_argnums=(3, 4, 5, 6))
def frame_end_transition(free, params, manoeuvre, space, frame_start, settings, order=16):
    """$(\\varphi(T), \\dot\\varphi(T))$ of (2b) for the motion `space.motion(free, manoeuvre)`
    from rest at `frame_start` (NaN if diffrax failed), with `settings.fixed_steps` equal
    steps, differentiable with respect to `free` **only** (pass `params` and `manoeuvre`
    under `stop_gradient`), by the transition matrix instead of forward or reverse mode
    through the solver.

    The tangent equation of (2b), $\\delta\\dot y = A(t)\\,\\delta y + b(t)\\,\\delta M(t)$ with
    $A = \\begin{bmatrix}0 & 1\\\\ \\partial a/\\partial\\varphi & 0\\end{bmatrix}$,
    $b = (0, \\partial a/\\partial M)$ ($a$ the frame's acceleration, `frame_acceleration`)
    and $\\delta y(0) = 0$ (the start is fixed), has the solution
    $$\\delta y(T) = \\Phi(T)\\int_0^T \\Phi(t)^{-1} b(t)\\,\\delta M(t)\\,dt,
    \\qquad \\dot\\Phi = A\\Phi,\\ \\Phi(0) = I$$
    ($\\det\\Phi = 1$ since $A$ is traceless, so $\\Phi^{-1}$ is explicit). $\\Phi$ (four more
    states) is integrated with the frame and read by Dopri8's dense output at the composite
    Gauss-Legendre nodes of `order` points on each knot interval, where $\\delta M$ (eq. 4)
    is the spline's own tangent: one integration gives the whole $2 \\times n$ Jacobian,
    whatever $n$, where forward mode pushes $n$ tangents through every step. $\\delta M$ is
    smooth on each knot interval and $\\Phi$ turns by a fraction of a frame period there
    in the spaces jboom uses (3 intervals per period by default), which the 16-point rule
    integrates to round-off. Measured against `jax.jacfwd` through `frame_end_forward`:
    2e-11 (T = 1 s, 60 control points) and 3e-11 (T = 3 s, 200) relative; tested against
    the DOP853 variational equations (tests/test_sqp.py)."""
    phi, phi_dot, *_ = _transition_solve(
        free, params, manoeuvre, space, frame_start, settings, order
    )
    return phi[-1], phi_dot[-1]


@frame_end_transition.defjvp
def _frame_end_transition_jvp(space, frame_start, settings, order, primals, tangents):
    free, params, manoeuvre = primals
    d_free = tangents[0]
    phi, phi_dot, transition, nodes, weights = _transition_solve(
        free, params, manoeuvre, space, frame_start, settings, order
    )

    def torque(x):
        motion = space.motion(x, manoeuvre)
        return boom_torque(params, motion(nodes, 0), motion(nodes, 2))

    torque_q, d_torque = jax.jvp(torque, (free,), (d_free,))
    gain = jax.vmap(jax.grad(frame_acceleration, argnums=2), in_axes=(None, 0, 0))(
        params, phi[:-1], torque_q
    )
    t = transition[:-1]
    # Phi^{-1} b with det Phi = 1: b = (0, gain).
    inverse_b = jnp.stack([-t[:, 0, 1] * gain, t[:, 0, 0] * gain], axis=-1)
    integral = manoeuvre.duration * jnp.sum((weights * d_torque)[:, None] * inverse_b, axis=0)
    d_end = transition[-1] @ integral
    return (phi[-1], phi_dot[-1]), (d_end[0], d_end[1])


def residual_and_jacobian(x, params, manoeuvre, space, frame_start, settings):
    """The scaled zero-residual constraint $r(x)$ (`residual_constraint`) of the motion
    `space.motion(x, manoeuvre)` and its $2 \\times n$ Jacobian over `x`, from one integration
    of the frame, its transition matrix $\\Phi$ and the sensitivity quadrature
    $Q(t) = \\int_0^t \\Phi^{-1} b\\, \\partial M/\\partial c\\, d\\tau$ over the control points $c$
    ($\\delta y(T) = \\Phi(T) Q(T)\\, \\partial c/\\partial x$: the tangent equation of (2b)
    solved by variation of constants). $Q$ never enters the
    vector field, so the unrolled solver's stage combinations for it are dead code that XLA
    removes: the cost is that of the frame and $\\Phi$ plus the quadrature's integrand.

    This is the continuous problem's sensitivity integrated by the same equal steps, not the
    derivative of the discrete simulation: the two differ by 2e-10 to 9e-10 relative
    (c = 1e5 to 1e7, T = 1 s, 20 control points, against `jax.jacfwd` through
    `frame_end_forward`), and the quadrature needs no nodes (unlike `frame_end_transition`).
    `params` and `manoeuvre` are constants (no derivative flows through this function)."""
    motion = space.motion(x, manoeuvre)
    duration = manoeuvre.duration
    dc_dx = jax.jacfwd(lambda y: space.motion(y, manoeuvre).coefficients)(x)
    # every basis function in Taylor form, (K, n_control, p + 1)
    basis = jnp.asarray(_bspline.taylor_matrix(space.n_control, space.degree)).transpose(0, 2, 1)
    curve = motion.piecewise()
    slope = jax.grad(frame_acceleration, argnums=1)
    gain = jax.grad(frame_acceleration, argnums=2)

    def field(t, y, args):
        phi, phi_dot, transition, _ = y
        b0, b2 = _bspline.evaluate_piecewise_derivatives(basis, t / duration, (0, 2))
        alpha, alpha_ddot = curve.derivatives(t, (0, 2))
        torque = boom_torque(params, alpha, alpha_ddot)
        d_torque = (
            params.driven_inertia * b2 / duration**2 - params.static_moment * jnp.sin(alpha) * b0
        )
        g = gain(params, phi, torque)
        inverse_b = jnp.stack([-transition[0, 1] * g, transition[0, 0] * g])
        return (
            phi_dot,
            frame_acceleration(params, phi, torque),
            jnp.stack([transition[1], slope(params, phi, torque) * transition[0]]),
            inverse_b[:, None] * d_torque[None, :],
        )

    phi0 = frame_initial_angle(params, motion(0.0), frame_start)
    zero = jnp.zeros_like(phi0)
    y0 = (phi0, zero, jnp.eye(2, dtype=phi0.dtype), jnp.zeros((2, space.n_control), phi0.dtype))
    sol = _fixed_steps(field, y0, duration, settings, diffrax.SaveAt(t1=True))
    phi, phi_dot, transition, quadrature = (leaf[-1] for leaf in sol.ys)
    nan = jnp.where(sol.result == diffrax.RESULTS.successful, 0.0, jnp.nan)

    def constraint(end):
        return residual_constraint(params, motion(duration), end[0], end[1])

    end = jnp.stack([phi, phi_dot])
    d_end = transition @ quadrature @ dc_dx  # d(phi(T), phi'(T)) / dx
    return constraint(end) + nan, jax.jacfwd(constraint)(end) @ d_end + nan


def transition_order(space: SplineSpace, settings: SimulationSettings) -> int:
    """Gauss-Legendre points per knot interval for `frame_end_transition`: 16, or as many as
    the simulation's equal steps per knot interval if that is more (a stiff base turns $\\Phi$
    through several periods on one knot interval, where 16 points no longer integrate it:
    measured against forward mode, relative errors 1.8e-4 at c = 1e7 and 6 at c = 1e8 with 16
    points, 1.6e-9 and 3.3e-9 with this rule; T = 1 s, 20 control points)."""
    return max(16, -(-settings.fixed_steps // space.n_intervals))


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
    """Minimise `criterion.loss` (+ the space's scale penalty) over the free control points
    subject to the zero-residual condition, by `jboom.sqp` with the criterion's exact
    Hessian. The constraint's Jacobian: `jacobian="transition"` (default,
    `frame_end_transition`: the transition matrix read at Gauss nodes), `"sensitivity"`
    (`residual_and_jacobian`: the transition matrix with the sensitivity quadrature in the
    integration; with the 60-200 control points of the zero-residual problems its $2 \\times$
    `n_control` accumulators gain nothing on the nodes: T = 1 s took 53 ms in a run where
    CasADi took 39 ms, against 43 ms when CasADi took 28 ms) or `"forward"` (`jax.jacfwd` through `frame_end_forward`); the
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
