"""Constraints on a boom-mode motion: what they are, how they are scaled, how far a motion
violates them. `jboom.optimise_motion(..., constraints=MotionConstraints(...))` imposes them
by the augmented Lagrangian of `jboom._constrained`.

**Zero residual vibration** (`zero_residual=True`): the frame ends at rest in its equilibrium,
$$\\varphi(T) = \\varphi_{eq}(\\alpha_T), \\qquad \\dot\\varphi(T) = 0,$$
so that nothing moves once the boom holds still at $\\alpha_T$. It is imposed as the scaled
equality constraint
$$c(x) = \\Big(\\frac{\\varphi(T) - \\varphi_{eq}(\\alpha_T)}{d},\\;
\\frac{\\dot\\varphi(T)}{\\omega d}\\Big) = 0, \\qquad d = \\frac{S}{c\\,l_2^2},\\;
\\omega = \\sqrt{c\\,l_2^2/J_2},$$
whose norm is the residual amplitude $A_{res}$ (`jboom.residual_amplitude`) in units of the
frame's static deflection $d$. $\\varphi$ comes from a diffrax simulation of (2b) from the
chosen frame start, differentiated in reverse mode. This is the same problem as cylinder mode
with the frame's terminal condition (design notes: $\\psi = \\alpha - \\varphi$).
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from ._constrained import ConstrainedSettings
from ._dynamics import boom_torque, frame_natural_frequency, static_frame_angle
from ._errors import ParameterError
from ._minimise import MinimiseSettings
from ._parameters import BoomParameters
from ._simulation import FRAME_STARTS, SimulationSettings, frame_initial_angle, integrate_frame
from ._trajectory import BoomMotion

__all__ = [
    "ConstraintViolation",
    "MOTION_CONSTRAINED",
    "MotionConstraints",
    "frame_on_grid",
    "residual_constraint",
]

#: Default augmented-Lagrangian settings of a constrained motion: inner L-BFGS solves to a
#: Newton decrement of 1e-7 (the loss is then within ~5e-15 of its minimum: far below 1e-7
#: relative in the criterion) and a scaled violation of at most 1e-9 (for the zero-residual
#: condition, $A_{res} \\le 10^{-9} d$, i.e. 2e-11 rad at the paper's stiffness).
MOTION_CONSTRAINED = ConstrainedSettings(
    inner=MinimiseSettings(method="lbfgs", gtol=1e-7, max_iterations=300),
    ctol=1e-9,
    max_outer=30,
)


class MotionConstraints(eqx.Module):
    """Constraints of an optimal boom-mode motion.

    - `zero_residual` (static): the frame ends at rest in its equilibrium (see the module's
      docstring); the remaining $A_{res}$ is reported.
    - `simulation` (static): `SimulationSettings` of the frame simulation in the constraint.
      `None` (default): `optimise_motion` picks equal Dopri8 steps, 40 per frame period
      (`jboom.fixed_steps_for`), which make the constraint a smooth function of the motion;
      inside `solve_motion`, `None` means the adaptive default `SimulationSettings()`.
    - `solver` (static): the `ConstrainedSettings` of the augmented Lagrangian
      (default `MOTION_CONSTRAINED`).
    """

    zero_residual: bool = eqx.field(static=True, default=False)
    simulation: SimulationSettings | None = eqx.field(static=True, default=None)
    solver: ConstrainedSettings = eqx.field(static=True, default=MOTION_CONSTRAINED)

    def __check_init__(self):
        if not isinstance(self.zero_residual, bool):
            raise ParameterError(
                f"zero_residual must be True or False, got {self.zero_residual!r}."
            )
        if self.simulation is not None and not isinstance(self.simulation, SimulationSettings):
            raise ParameterError(
                f"simulation must be a SimulationSettings or None, got {self.simulation!r}."
            )
        if not isinstance(self.solver, ConstrainedSettings):
            raise ParameterError(f"solver must be a ConstrainedSettings, got {self.solver!r}.")

    @property
    def needs_simulation(self) -> bool:
        """Whether a constraint needs the frame's simulation."""
        return self.zero_residual

    @property
    def any(self) -> bool:
        """Whether any constraint is set."""
        return self.zero_residual


class ConstraintViolation(eqx.Module):
    """How far a motion violates its constraints (zero for a constraint that is not set).

    - `residual_amplitude`: $A_{res}$ (rad) when `zero_residual` is set;
    - `residual_relative`: $A_{res}/d$, in units of the static deflection $d = S/(c l_2^2)$;
    - `scaled`: the norm of all scaled constraints, what the augmented Lagrangian drives
      below its `ctol`.
    """

    residual_amplitude: jax.Array
    residual_relative: jax.Array
    scaled: jax.Array


def frame_on_grid(
    params: BoomParameters,
    motion: BoomMotion,
    ts,
    frame_start: str,
    settings: SimulationSettings,
):
    """$(\\varphi, \\dot\\varphi)$ of (2b) at the times `ts` (the last one $T$), the frame
    starting at rest from `frame_start`, and whether diffrax succeeded."""

    def torque(t):
        return boom_torque(params, motion(t, 0), motion(t, 2))

    phi_start = frame_initial_angle(params, motion(0.0), frame_start)
    y0 = (phi_start, jnp.zeros_like(phi_start))
    sol = integrate_frame(params, torque, y0, 0.0, motion.duration, ts, settings)
    return sol.ys[0], sol.ys[1], sol.result == diffrax.RESULTS.successful


def residual_constraint(params: BoomParameters, alpha_end, phi_end, phi_dot_end):
    """The scaled zero-residual constraint
    $\\big((\\varphi(T) - \\varphi_{eq}(\\alpha_T))/d,\\ \\dot\\varphi(T)/(\\omega d)\\big)$."""
    d = params.static_moment / params.frame_spring_stiffness
    omega = frame_natural_frequency(params, "boom")
    offset = phi_end - static_frame_angle(params, alpha_end)
    return jnp.stack([offset / d, phi_dot_end / (omega * d)])


def check_frame_start(frame_start) -> str:
    if frame_start not in FRAME_STARTS:
        raise ParameterError(f"frame_start must be one of {FRAME_STARTS}, got {frame_start!r}.")
    return frame_start
