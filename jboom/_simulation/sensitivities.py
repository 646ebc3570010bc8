"""The frame's end state in boom mode and its derivatives over the motion: forward mode, the
transition matrix, and the sensitivity quadrature.

The zero-residual end condition and the residual-vibration criterion need
$y(T) = (\\varphi(T), \\dot\\varphi(T))$ of (2b) and its Jacobian over the free control points
$x$. Three ways, each one integration with equal steps (`SimulationSettings.fixed_steps`):

- **forward mode** (`frame_end_forward`): diffrax's `ForwardMode` adjoint, so that
  `jax.jacfwd` pushes all $n$ tangents through the steps;
- the **transition matrix** read at Gauss nodes (`frame_end_transition`): the tangent equation
  of (2b), $\\delta\\dot y = A(t)\\,\\delta y + b(t)\\,\\delta M(t)$ with
  $A = \\begin{bmatrix}0 & 1\\\\ \\partial a/\\partial\\varphi & 0\\end{bmatrix}$,
  $b = (0, \\partial a/\\partial M)$ ($a$ the frame's acceleration) and $\\delta y(0) = 0$, has
  the solution $\\delta y(T) = \\Phi(T)\\int_0^T \\Phi(t)^{-1} b(t)\\,\\delta M(t)\\,dt$,
  $\\dot\\Phi = A\\Phi$, $\\Phi(0) = I$ ($\\det\\Phi = 1$, so $\\Phi^{-1}$ is explicit): four more
  states, whatever $n$;
- the transition matrix with the **sensitivity quadrature** in the same integration
  (`frame_end_jacobian`): $Q(t) = \\int_0^t \\Phi^{-1} b\\,\\partial M/\\partial c\\,d\\tau$ over
  the control points $c$, $2 \\times$ `n_control` accumulators that never enter the vector
  field.
"""

from __future__ import annotations

import functools

import diffrax
import jax
import jax.numpy as jnp

from .._errors import ParameterError
from .._model.dynamics import boom_torque
from .._model.parameters import BoomParameters
from .._motion import bspline as _bspline
from .._motion.trajectory import BoomMotion, SplineSpace
from .frame import (
    boom_torque_along,
    frame_end_state,
    frame_field,
    frame_initial_angle,
    frame_rates,
)
from .integrate import SimulationSettings, integrate

__all__ = [
    "frame_end_forward",
    "frame_end_jacobian",
    "frame_end_sensitivity",
    "frame_end_transition",
    "transition_order",
]


def _equal_steps(settings: SimulationSettings, what: str):
    if settings.fixed_steps is None:
        raise ParameterError(
            f"the {what} needs equal steps: give SimulationSettings(fixed_steps=N) "
            "(e.g. jboom.fixed_steps_for(params, T, 40))."
        )


def frame_end_forward(
    params: BoomParameters, motion: BoomMotion, frame_start: str, settings: SimulationSettings
):
    """$(\\varphi(T), \\dot\\varphi(T))$ of (2b) from rest at `frame_start`, by `settings.solver`
    with `settings.fixed_steps` equal steps and diffrax's `ForwardMode` adjoint (so that
    `jax.jacfwd` works; reverse mode does not), and whether diffrax succeeded. With
    `solver="duhamel"`: by `jboom._simulation.duhamel` (no time stepping; forward and reverse
    mode both work), and whether its Picard iteration converged."""
    _equal_steps(settings, "forward-mode frame simulation")
    phi0 = frame_initial_angle(params, motion(0.0), frame_start)
    if settings.solver == "duhamel":
        return frame_end_state(params, motion, phi0, settings)
    field = frame_field(boom_torque_along(params, motion))
    y0 = (phi0, jnp.zeros_like(phi0))
    sol = integrate(field, y0, 0.0, motion.duration, settings, args=params, forward=True)
    return sol.ys[0][-1], sol.ys[1][-1], sol.result == diffrax.RESULTS.successful


def _acceleration_slopes(params: BoomParameters, phi):
    """$(\\partial a/\\partial\\varphi, \\partial a/\\partial M)$ of the frame's acceleration
    $a = (-M - w\\cos\\varphi - k(\\varphi - \\varphi_0))/J_2$ (2b), in closed form."""
    inertia = params.frame_inertia
    slope = (params.frame_gravity_moment * jnp.sin(phi) - params.frame_spring_stiffness) / inertia
    return slope, -jnp.ones_like(phi) / inertia


def _transition_solve(free, params, manoeuvre, space, frame_start, settings, order):
    """(phi, phi_dot) at the Gauss nodes and at T, the transition matrix Phi(t, 0) there, and
    the nodes and weights."""
    motion = space.motion(free, manoeuvre)
    duration = manoeuvre.duration
    nodes, weights, _ = motion.on_quadrature(order, max_derivative=0)
    torque_of = boom_torque_along(params, motion)

    def field(t, y, args):
        phi, phi_dot, transition = y
        torque = torque_of(t)
        s, _ = _acceleration_slopes(params, phi)
        rates = frame_rates(params, phi, phi_dot, torque)
        return (*rates, jnp.stack([transition[1], s * transition[0]]))

    phi0 = frame_initial_angle(params, motion(0.0), frame_start)
    ts = jnp.append(nodes, duration)
    y0 = (phi0, jnp.zeros_like(phi0), jnp.eye(2, dtype=phi0.dtype))
    sol = integrate(field, y0, 0.0, duration, settings, ts=ts, forward=True)
    nan = jnp.where(sol.result == diffrax.RESULTS.successful, 0.0, jnp.nan)
    phi, phi_dot, transition = (y + nan for y in sol.ys)
    return phi, phi_dot, transition, nodes, weights


@functools.partial(jax.custom_jvp, nondiff_argnums=(3, 4, 5, 6))
def frame_end_transition(free, params, manoeuvre, space, frame_start, settings, order=16):
    """$(\\varphi(T), \\dot\\varphi(T))$ of (2b) for the motion `space.motion(free, manoeuvre)`
    from rest at `frame_start` (NaN if diffrax failed), with `settings.fixed_steps` equal
    steps, differentiable with respect to `free` **only** (pass `params` and `manoeuvre`
    under `stop_gradient`), by the transition matrix instead of forward or reverse mode
    through the solver (see the module's docstring).

    $\\Phi$ is integrated with the frame and read by Dopri8's dense output at the composite
    Gauss-Legendre nodes of `order` points on each knot interval, where $\\delta M$ (eq. 4)
    is the spline's own tangent: one integration gives the whole $2 \\times n$ Jacobian,
    whatever $n$, where forward mode pushes $n$ tangents through every step. $\\delta M$ is
    smooth on each knot interval and $\\Phi$ turns by a fraction of a frame period there
    in the spaces jboom uses (3 intervals per period by default), which the 16-point rule
    integrates to round-off. It agrees with `jax.jacfwd` through `frame_end_forward` to
    2e-11 (T = 1 s, 60 control points) and 3e-11 (T = 3 s, 200) relative; tested against
    the DOP853 variational equations (tests/test_sqp.py)."""
    _equal_steps(settings, "transition-matrix Jacobian")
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

    _, d_torque = jax.jvp(torque, (free,), (d_free,))
    _, gain = _acceleration_slopes(params, phi[:-1])
    t = transition[:-1]
    # Phi^{-1} b with det Phi = 1: b = (0, gain).
    inverse_b = jnp.stack([-t[:, 0, 1] * gain, t[:, 0, 0] * gain], axis=-1)
    integral = manoeuvre.duration * jnp.sum((weights * d_torque)[:, None] * inverse_b, axis=0)
    d_end = transition[-1] @ integral
    return (phi[-1], phi_dot[-1]), (d_end[0], d_end[1])


def frame_end_jacobian(x, params, manoeuvre, space: SplineSpace, frame_start, settings):
    """$y(T) = (\\varphi(T), \\dot\\varphi(T))$ of the motion `space.motion(x, manoeuvre)`,
    its $2 \\times n$ Jacobian over `x`, and whether diffrax succeeded: one integration of the
    frame, its transition matrix $\\Phi$ and the sensitivity quadrature $Q$
    ($\\delta y(T) = \\Phi(T) Q(T)\\, \\partial c/\\partial x$; see the module's docstring and
    `frame_end_sensitivity`).

    This is the continuous problem's sensitivity integrated by the same equal steps, not the
    derivative of the discrete simulation: the two differ by 2e-10 to 9e-10 relative
    (c = 1e5 to 1e7, T = 1 s, 20 control points, against `jax.jacfwd` through
    `frame_end_forward`). `params` and `manoeuvre` are constants (no derivative flows
    through this function)."""
    dc_dx = jax.jacfwd(lambda y: space.motion(y, manoeuvre).coefficients)(x)
    end, d_end, ok = frame_end_sensitivity(
        params, space.motion(x, manoeuvre), frame_start, settings
    )
    return end, d_end @ dc_dx, ok


def frame_end_sensitivity(params, motion: BoomMotion, frame_start, settings):
    """$y(T) = (\\varphi(T), \\dot\\varphi(T))$ of `motion`, its $2 \\times$ `n_control`
    Jacobian $\\Phi(T) Q(T)$ over the motion's control points $c$ (all of them, the fixed
    ends included), and whether diffrax succeeded: one integration of the frame, its
    transition matrix $\\Phi$ and the sensitivity quadrature
    $Q(T) = \\int_0^T \\Phi^{-1} b\\,\\partial M/\\partial c\\,dt$. $Q$ never enters the vector
    field, so the unrolled solver's stage combinations for it are dead code that XLA
    removes: the cost is that of the frame and $\\Phi$ plus the quadrature's integrand.
    `settings` must have `fixed_steps`; `params` and `motion` are constants (no derivative
    flows through this function)."""
    _equal_steps(settings, "sensitivity quadrature")
    duration = motion.duration
    # every basis function in Taylor form, (K, n_control, p + 1)
    basis = jnp.asarray(_bspline.taylor_matrix(motion.n_control, motion.degree)).transpose(0, 2, 1)
    curve = motion.piecewise()

    def field(t, y, args):
        phi, phi_dot, transition, _ = y
        b0, b2 = _bspline.evaluate_piecewise_derivatives(basis, t / duration, (0, 2))
        alpha, alpha_ddot = curve.derivatives(t, (0, 2))
        torque = boom_torque(params, alpha, alpha_ddot)
        d_torque = (
            params.driven_inertia * b2 / duration**2 - params.static_moment * jnp.sin(alpha) * b0
        )
        slope, g = _acceleration_slopes(params, phi)
        inverse_b = jnp.stack([-transition[0, 1] * g, transition[0, 0] * g])
        return (
            *frame_rates(params, phi, phi_dot, torque),
            jnp.stack([transition[1], slope * transition[0]]),
            inverse_b[:, None] * d_torque[None, :],
        )

    phi0 = frame_initial_angle(params, motion(0.0), frame_start)
    zero = jnp.zeros_like(phi0)
    y0 = (phi0, zero, jnp.eye(2, dtype=phi0.dtype), jnp.zeros((2, motion.n_control), phi0.dtype))
    sol = integrate(field, y0, 0.0, duration, settings, forward=True)
    phi, phi_dot, transition, quadrature = (leaf[-1] for leaf in sol.ys)
    end = jnp.stack([phi, phi_dot])
    return end, transition @ quadrature, sol.result == diffrax.RESULTS.successful


def transition_order(space: SplineSpace, settings: SimulationSettings) -> int:
    """Gauss-Legendre points per knot interval for `frame_end_transition`: 16, or as many as
    the simulation's equal steps per knot interval if that is more (a stiff base turns $\\Phi$
    through several periods on one knot interval, where 16 points no longer integrate it:
    against forward mode, relative errors 1.8e-4 at c = 1e7 and 6 at c = 1e8 with 16
    points, 1.6e-9 and 3.3e-9 with this rule; T = 1 s, 20 control points)."""
    return max(16, -(-settings.fixed_steps // space.n_intervals))
