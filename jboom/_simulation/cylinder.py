"""Cylinder-mode simulation: the drive commands the relative angle $\\psi(t)$ and the boom and
the frame move as one coupled system (see `jboom._problems.cylinder` for the problem).

With $\\alpha = \\psi + \\varphi$ (1), adding (2a) and (2b) eliminates $M$:

$$(J_2 + J)\\,\\ddot\\varphi = -J\\ddot\\psi - S\\cos(\\psi + \\varphi) - w\\cos\\varphi
- k(\\varphi - \\varphi_0),$$

$J = J_1 + m l_1^2$, $S = (m + m_1/2) g l_1$, $w = m_2 g\\,\\mathrm{arm}$, $k = c l_2^2$; the torque
then comes out of (2b), $M = -J_2\\ddot\\varphi - w\\cos\\varphi - k(\\varphi - \\varphi_0)$.
The frame starts at rest at the equilibrium of the cylinder-held system (`held_frame_angle`).
diffrax integrates $(\\varphi, \\dot\\varphi)$ together with the running integral
$q = \\frac1T\\int_0^t M^2\\,dt$, so the RMS torque $\\sqrt{q(T)}$ is exact to the solver's
tolerance (no quadrature of an oscillating integrand).
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from .._model.dynamics import cylinder_length, rod_force
from .._model.parameters import BoomParameters
from .._motion.trajectory import BoomMotion
from .integrate import SimulationSettings, integrate

__all__ = [
    "CylinderMeasures",
    "CylinderSimulation",
    "cylinder_measures",
    "held_frame_angle",
    "simulate_cylinder",
]


def held_frame_angle(params: BoomParameters, psi, iterations: int = 8):
    """The frame's equilibrium with the cylinder holding $\\psi$: the root of
    $r(\\varphi) = -S\\cos(\\psi + \\varphi) - w\\cos\\varphi - k(\\varphi - \\varphi_0)$.

    $r' = -k + S\\sin(\\psi+\\varphi) + w\\sin\\varphi < 0$ wherever $k > S + w$, so Newton's method
    from the linearised start converges quadratically; `iterations` steps are unrolled (their
    derivative converges with them). For a concrete input whose $k \\le S + w$ the result is
    checked by `evaluate_cylinder_motion`."""
    k = params.frame_spring_stiffness
    w = params.frame_gravity_moment
    S = params.static_moment
    phi0 = params.frame_rest_angle
    psi = jnp.asarray(psi, dtype=params.stiffness.dtype)
    phi = phi0 + (-S * jnp.cos(psi + phi0) - w * jnp.cos(phi0)) / k
    for _ in range(iterations):
        r = -S * jnp.cos(psi + phi) - w * jnp.cos(phi) - k * (phi - phi0)
        slope = -k + S * jnp.sin(psi + phi) + w * jnp.sin(phi)
        phi = phi - r / slope
    return phi


def _accelerations(params: BoomParameters, psi, psi_ddot, phi):
    """$\\ddot\\varphi$ of the coupled system and the torque $M$ from (2b)."""
    J = params.driven_inertia
    J2 = params.frame_inertia
    spring = params.frame_gravity_moment * jnp.cos(phi) + params.frame_spring_stiffness * (
        phi - params.frame_rest_angle
    )
    phi_ddot = (-J * psi_ddot - params.static_moment * jnp.cos(psi + phi) - spring) / (J2 + J)
    return phi_ddot, -J2 * phi_ddot - spring


def _coupled_field(psi: BoomMotion):
    """The coupled system's vector field with the running integral of $M^2/T$."""
    duration = psi.duration

    def field(t, y, params):
        phi, phi_dot, _ = y
        phi_ddot, torque = _accelerations(params, psi(t, 0), psi(t, 2), phi)
        return phi_dot, phi_ddot, torque**2 / duration

    return field


def _solve(params, psi: BoomMotion, ts, settings: SimulationSettings, forward: bool):
    phi_start = held_frame_angle(params, psi(0.0))
    zero = jnp.zeros_like(phi_start)
    y0 = (phi_start, zero, zero)
    field = _coupled_field(psi)
    return integrate(field, y0, 0.0, psi.duration, settings, args=params, ts=ts, forward=forward)


class CylinderMeasures(eqx.Module):
    """What cylinder-mode criteria need from one simulation: $\\frac1T\\int_0^T M^2 dt$
    (`mean_square_torque`, N$^2$ m$^2$), $\\varphi(T)$, $\\dot\\varphi(T)$ and whether diffrax
    succeeded."""

    mean_square_torque: jax.Array
    phi_end: jax.Array
    phi_dot_end: jax.Array
    succeeded: jax.Array


def cylinder_measures(
    params: BoomParameters,
    psi: BoomMotion,
    settings: SimulationSettings = SimulationSettings(),
    forward: bool = False,
) -> CylinderMeasures:
    """One simulation of the coupled system, returning only its end values (not jitted: it is
    called inside losses). Differentiable in reverse mode with diffrax's default
    `RecursiveCheckpointAdjoint`; `forward=True` for forward mode (diffrax's `ForwardMode`)."""
    ts = jnp.stack([psi.duration])
    sol = _solve(params, psi, ts, settings, forward)
    phi, phi_dot, q = sol.ys
    return CylinderMeasures(
        mean_square_torque=q[-1],
        phi_end=phi[-1],
        phi_dot_end=phi_dot[-1],
        succeeded=sol.result == diffrax.RESULTS.successful,
    )


class CylinderSimulation(eqx.Module):
    """Time histories of a cylinder-mode simulation on the grid `t` (s): `psi`, `psi_dot`
    (commanded), `phi`, `phi_dot` (frame), `alpha` = psi + phi, `alpha_dot` (rad, rad/s),
    `torque` $M$ (N m), `rod_force` $F_1$ (N), `cylinder_length` (m); `rms_torque` (N m) from
    the integrated $\\int M^2$; the residual vibration `residual_amplitude` (rad) about the
    cylinder-held equilibrium at $\\psi(T)$ with $\\omega = \\sqrt{k/(J_2 + J)}$;
    `alpha_end_error` $= \\alpha(T) - \\alpha_T$ where given (rad), else NaN; `succeeded`,
    `num_steps`."""

    t: jax.Array
    psi: jax.Array
    psi_dot: jax.Array
    phi: jax.Array
    phi_dot: jax.Array
    alpha: jax.Array
    alpha_dot: jax.Array
    torque: jax.Array
    rod_force: jax.Array
    cylinder_length: jax.Array
    rms_torque: jax.Array
    residual_amplitude: jax.Array
    alpha_end_error: jax.Array
    succeeded: jax.Array
    num_steps: jax.Array


@eqx.filter_jit
def simulate_cylinder(
    params: BoomParameters,
    psi: BoomMotion,
    *,
    alpha_end=jnp.nan,
    n_save: int = 201,
    settings: SimulationSettings = SimulationSettings(),
) -> CylinderSimulation:
    """Simulate the motion $\\psi(t)$ in cylinder mode (jitted, no checks: see
    `evaluate_cylinder_motion` for the checked version).

    **Arguments:**
    - `params`: the `BoomParameters` the motion is executed at.
    - `psi`: the commanded relative angle, a `BoomMotion` on $[0, T]$.
    - `alpha_end`: the target boom angle (rad), to report $\\alpha(T) - \\alpha_T$.
    - `n_save`: number of equally spaced output times on $[0, T]$.
    - `settings`: a `SimulationSettings` (tolerances, solver, fixed steps).
    """
    ts = jnp.linspace(0.0, 1.0, n_save) * psi.duration
    sol = _solve(params, psi, ts, settings, forward=False)
    phi, phi_dot, q = sol.ys
    psi_t, psi_dot, psi_ddot = psi(ts, 0), psi(ts, 1), psi(ts, 2)
    _, torque = _accelerations(params, psi_t, psi_ddot, phi)
    omega = jnp.sqrt(params.frame_spring_stiffness / (params.frame_inertia + params.driven_inertia))
    offset = phi[-1] - held_frame_angle(params, psi_t[-1])
    return CylinderSimulation(
        t=ts,
        psi=psi_t,
        psi_dot=psi_dot,
        phi=phi,
        phi_dot=phi_dot,
        alpha=psi_t + phi,
        alpha_dot=psi_dot + phi_dot,
        torque=torque,
        rod_force=rod_force(params, torque, psi_t),
        cylinder_length=cylinder_length(params, psi_t),
        rms_torque=jnp.sqrt(q[-1]),
        residual_amplitude=jnp.sqrt(offset**2 + (phi_dot[-1] / omega) ** 2),
        alpha_end_error=psi_t[-1] + phi[-1] - alpha_end,
        succeeded=sol.result == diffrax.RESULTS.successful,
        num_steps=sol.stats["num_steps"],
    )
