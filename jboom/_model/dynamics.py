"""The equations of the model: motion (2a), (2b), kinematics (1), rod force (3), torque (4),
and the frame's static equilibrium.

    (J1 + m l1^2) a'' = M - (m + m1/2) g l1 cos a                     (2a)
    J2 phi''          = -M - m2 g arm cos phi - c l2^2 (phi - phi0)    (2b)
    a = psi + phi                                                      (1)
    F1 = M sqrt(a1^2 + a2^2 - 2 a1 a2 cos psi) / (a1 a2 sin psi)       (3)
    M  = (J1 + m l1^2) a'' + (m + m1/2) g l1 cos a                     (4)

and the residual vibration after the move, $A_{res}$ (design notes).

Every function is elementwise in its array arguments and works under `jit`, `vmap` and `grad`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import GeometryError
from .parameters import BoomParameters

__all__ = [
    "EQUILIBRIUM_ITERATIONS",
    "boom_torque",
    "check_geometry",
    "cylinder_length",
    "frame_acceleration",
    "frame_energy",
    "frame_natural_frequency",
    "holding_torque",
    "residual_amplitude",
    "residual_square",
    "rod_force",
    "static_frame_angle",
    "torque_rate",
]


def boom_torque(params: BoomParameters, alpha, alpha_ddot):
    """Drive torque (eq. 4), N m: $M = J \\ddot\\alpha + S \\cos\\alpha$."""
    return params.driven_inertia * alpha_ddot + params.static_moment * jnp.cos(alpha)


def torque_rate(params: BoomParameters, alpha, alpha_dot, alpha_dddot):
    """Time derivative of the drive torque (4), N m/s:
    $\\dot M = J\\dddot\\alpha - S\\dot\\alpha\\sin\\alpha$."""
    return params.driven_inertia * alpha_dddot - params.static_moment * alpha_dot * jnp.sin(alpha)


def holding_torque(params: BoomParameters, alpha):
    """Torque that holds the boom still at angle `alpha` (eq. 4 with $\\ddot\\alpha = 0$)."""
    return params.static_moment * jnp.cos(alpha)


def frame_acceleration(params: BoomParameters, phi, torque):
    """Frame angular acceleration from (2b): the drive torque acts on the frame as $-M$."""
    restoring = params.frame_spring_stiffness * (phi - params.frame_rest_angle)
    gravity = params.frame_gravity_moment * jnp.cos(phi)
    return (-torque - gravity - restoring) / params.frame_inertia


def frame_energy(params: BoomParameters, phi, phi_dot):
    """Mechanical energy of the frame alone (kinetic + gravity + spring), conserved by (2b)
    when $M = 0$: $\\tfrac12 J_2 \\dot\\varphi^2 + m_2 g\\,\\mathrm{arm} \\sin\\varphi
    + \\tfrac12 c l_2^2 (\\varphi - \\varphi_0)^2$."""
    kinetic = 0.5 * params.frame_inertia * phi_dot**2
    gravity = params.frame_gravity_moment * jnp.sin(phi)
    spring = 0.5 * params.frame_spring_stiffness * (phi - params.frame_rest_angle) ** 2
    return kinetic + gravity + spring


def cylinder_length(params: BoomParameters, psi):
    """Length of the cylinder between its mounts at relative angle `psi` (law of cosines), m."""
    a1, a2 = params.boom_mount, params.frame_mount
    return jnp.sqrt(a1**2 + a2**2 - 2 * a1 * a2 * jnp.cos(psi))


def rod_force(params: BoomParameters, torque, psi):
    """Cylinder rod force (eq. 3), N: $F_1 = M L(\\psi) / (a_1 a_2 \\sin\\psi)$, the inverse of
    the paper's $M = F_1 a_1 a_2 \\sin\\psi / L(\\psi)$. Singular where $\\sin\\psi = 0$ or
    $L(\\psi) = 0$; `jboom.check_geometry` reports such motions before this is used."""
    lever = params.boom_mount * params.frame_mount * jnp.sin(psi) / cylinder_length(params, psi)
    return torque / lever


#: Most Newton steps of `static_frame_angle` (enough for every admissible stiffness but within
#: 1e-6 of the stability limit $c l_2^2 = m_2 g\,\mathrm{arm}$).
EQUILIBRIUM_ITERATIONS = 16


def static_frame_angle(params: BoomParameters, alpha, *, iterations: int = EQUILIBRIUM_ITERATIONS):
    """The frame's static equilibrium $\\varphi_{eq}(\\alpha)$ under the holding torque of a boom
    at rest at angle `alpha`: the root of (2b) with $\\ddot\\varphi = 0$,

    $$r(\\varphi) = -S\\cos\\alpha - w\\cos\\varphi - k (\\varphi - \\varphi_0) = 0,
    \\qquad k = c l_2^2,\\; w = m_2 g\\,\\mathrm{arm},$$

    solved exactly (not only linearised). Since $k > w$ (checked by `BoomParameters`), $r$ is
    strictly decreasing and its root lies in the bracket
    $\\varphi_0 + [(-S\\cos\\alpha - w)/k,\\; (-S\\cos\\alpha + w)/k]$. Newton's method
    from the linearised root, each step clipped into the bracket (which shrinks to the iterates
    on either side of the root), converges quadratically: its error obeys
    $e_{n+1} \\le \\frac{q}{2(1-q)} e_n^2$ with $q = w/k$ and starts below the bracket's width
    $2q$. Each element stops once its step is at round-off (4 ulp of $|\\varphi| + w/k$):
    2 steps reach round-off for the paper's $q \\approx 10^{-3}$, at most `iterations` (static, default
    `EQUILIBRIUM_ITERATIONS`, round-off for every $q \\le 1 - 10^{-6}$: tests/test_dynamics.py).
    An element's value does not depend on the others of its array or batch: the loop runs
    until every element has stopped, and a stopped element is left as it is.
    Derivatives use the implicit function theorem (`jax.lax.custom_root`).
    """
    alpha = jnp.asarray(alpha, dtype=params.stiffness.dtype)
    k = params.frame_spring_stiffness
    w = params.frame_gravity_moment
    phi0 = params.frame_rest_angle
    load = -holding_torque(params, alpha)

    def residual(phi):
        return load - w * jnp.cos(phi) - k * (phi - phi0)

    def clipped_newton(f, guess):
        lo, hi = phi0 + (load - w) / k, phi0 + (load + w) / k
        scale = 4 * jnp.finfo(guess.dtype).eps
        active = jnp.ones(jnp.shape(guess), bool)

        def unfinished(state):
            _, _, _, active, count = state
            return jnp.any(active) & (count < iterations)

        def step(state):
            phi, lo, hi, active, count = state
            r = f(phi)
            lo = jnp.where(r > 0, phi, lo)  # r decreasing: r > 0 means the root is above
            hi = jnp.where(r < 0, phi, hi)
            newton = phi - r / (-k + w * jnp.sin(phi))
            # A step beyond the bracket lands on its end: where the root lies close to an end
            # (cos(phi) near -1 for a soft base) Newton overshoots it slightly.
            newton = jnp.clip(newton, lo, hi)
            moving = jnp.abs(newton - phi) > scale * (jnp.abs(phi) + w / k)
            return jnp.where(active, newton, phi), lo, hi, active & moving, count + 1

        state = (guess, lo, hi, active, 0)
        return jax.lax.while_loop(unfinished, step, state)[0]

    def tangent_solve(g, y):
        return y / jax.grad(lambda p: jnp.sum(g(p)))(jnp.zeros_like(y))

    linear = phi0 + (load - w * jnp.cos(phi0)) / k
    return jax.lax.custom_root(residual, linear, clipped_newton, tangent_solve)


def frame_natural_frequency(params: BoomParameters, mode: str = "boom"):
    """Angular natural frequency of the frame in the hold phase, rad/s.

    `mode="boom"`: the boom angle is held, $\\omega = \\sqrt{c l_2^2 / J_2}$;
    `mode="cylinder"`: the cylinder holds $\\psi$, $\\omega = \\sqrt{c l_2^2/(J_2 + J_1 + m l_1^2)}$.
    (Small oscillations; the gravity terms' stiffness is neglected, as in the design notes.)
    """
    if mode == "boom":
        inertia = params.frame_inertia
    elif mode == "cylinder":
        inertia = params.frame_inertia + params.driven_inertia
    else:
        raise ValueError(f"mode must be 'boom' or 'cylinder', got {mode!r}")
    return jnp.sqrt(params.frame_spring_stiffness / inertia)


def residual_amplitude(params: BoomParameters, alpha_end, phi_end, phi_dot_end):
    """Residual vibration amplitude after the move (rad), boom mode (boom held at $\\alpha_T$):

    $$A_{res} = \\sqrt{(\\varphi(T) - \\varphi_{eq}(\\alpha_T))^2 + (\\dot\\varphi(T)/\\omega)^2},
    \\qquad \\omega = \\sqrt{c l_2^2/J_2},$$

    the amplitude of the free oscillation $\\varphi_{eq} + A_{res}\\cos(\\omega t + \\cdot)$ that
    (2b), linearised about $\\varphi_{eq}$, makes of the state at $T$ (exact for small
    amplitudes, up to the gravity term's share $m_2 g\\,\\mathrm{arm}\\sin\\varphi_{eq}/c l_2^2$
    of the stiffness, which `frame_natural_frequency` neglects)."""
    return jnp.sqrt(residual_square(params, alpha_end, phi_end, phi_dot_end))


def residual_square(params: BoomParameters, alpha_end, phi_end, phi_dot_end):
    """$A_{res}^2$ (rad$^2$) of `residual_amplitude` (smooth where $A_{res} = 0$)."""
    offset = phi_end - static_frame_angle(params, alpha_end)
    return offset**2 + (phi_dot_end / frame_natural_frequency(params, "boom")) ** 2


def check_geometry(
    params: BoomParameters, psi, t=None, *, margin: float = 1e-6, lengths=None
) -> None:
    """Raise `GeometryError` if eq. (3) is singular along `psi` (concrete values): where
    $\\sin\\psi \\le$ `margin` (the cylinder's lever vanishes or reverses) or the cylinder length
    $\\le$ `margin` (the mounts coincide). Names the worst angle and, if `t` is given, its time.
    `lengths`: the cylinder lengths along `psi` if already computed (else from `psi`)."""
    psi = np.asarray(psi, dtype=float).reshape(-1)
    times = None if t is None else np.asarray(t, dtype=float).reshape(-1)
    i = int(np.argmin(np.sin(psi)))
    if np.sin(psi[i]) <= margin:
        at = "" if times is None else f" at t={times[i]:.6g} s"
        raise GeometryError(
            f"eq. (3) is singular: the relative angle psi reaches {np.rad2deg(psi[i]):.6g} deg"
            f"{at}, where sin(psi) <= {margin}. The cylinder cannot drive the boom there; keep "
            "the boom between 0 and 180 deg above the frame, or change the motion."
        )
    lengths = np.asarray(cylinder_length(params, psi) if lengths is None else lengths)
    j = int(np.argmin(lengths))
    if lengths[j] <= margin:
        raise GeometryError(
            f"eq. (3) is singular: the cylinder length falls to {lengths[j]:.3g} m (mounts "
            f"a1={float(params.boom_mount)} m, a2={float(params.frame_mount)} m). "
            "Use different mounting distances."
        )
