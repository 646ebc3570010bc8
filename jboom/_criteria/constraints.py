"""Constraints on a boom-mode motion: what they are, how they are scaled, how far a motion
violates them. `jboom.optimize_motion(..., constraints=MotionConstraints(...))` imposes them
by the augmented Lagrangian of `jboom._optim.augmented_lagrangian` or the SQP of
`jboom._optim.sqp`.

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

**Bounds** (`max_speed` $v$ in rad/s, `max_torque` $M_{max}$ in N m, `max_rod_force`
$F_{max}$ in N; `None` = no bound): $|\\dot\\alpha| \\le v$, $|M| \\le M_{max}$ (eq. 4) and
$|F_1| \\le F_{max}$ (eq. 3, with $\\psi = \\alpha - \\varphi$ from the simulation) on the
`n_grid` equally spaced times $t_i = iT/(n-1)$, as the scaled inequalities
$\\pm\\dot\\alpha(t_i)/v - 1 \\le 0$ (and likewise for $M$, $F_1$), so that the solver's `ctol`
is a relative excess. Between grid points a smooth quantity $q$ can exceed its grid maximum by
at most $h^2 \\max|\\ddot q|/8$ ($h = T/(n-1)$; the parabola through a peak):
`optimize_motion` therefore checks every bound again on a grid ten times finer and reports
the excess it finds there (`ConstraintViolation.*_fine`), raising `OptimizationError` when it
is above `fine_tolerance` (relative).

**Infeasible bounds** that no motion can satisfy are detected before solving
(`check_feasible`): a `max_speed` below the mean speed $|\\alpha_T - \\alpha_0|/T$, a
`max_torque` below the holding torque $S|\\cos\\alpha|$ at either end, a `max_rod_force`
below the rod force that holds the boom at rest at either end (frame in equilibrium).
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import OptimizationError, ParameterError, format_value
from .._model.dynamics import (
    boom_torque,
    frame_natural_frequency,
    holding_torque,
    rod_force,
    static_frame_angle,
)
from .._model.parameters import BoomParameters
from .._motion.trajectory import BoomMotion, Manoeuvre
from .._optim.augmented_lagrangian import ConstrainedSettings
from .._optim.minimize import MinimizeSettings
from .._simulation.frame import (
    SimulationSettings,
    boom_torque_along,
    frame_initial_angle,
    integrate_frame,
)
from .._validation import concrete_or_none

__all__ = [
    "CONSTRAINED_METHODS",
    "ConstraintViolation",
    "MOTION_CONSTRAINED",
    "MotionConstraints",
    "bound_excess",
    "bound_inequality",
    "bound_values",
    "check_feasible",
    "frame_on_grid",
    "residual_constraint",
]

#: Default augmented-Lagrangian settings of a constrained motion: inner L-BFGS solves to a
#: Newton decrement of 1e-7 (the loss is then within ~5e-15 of its minimum: far below 1e-7
#: relative in the criterion) and a scaled violation of at most 1e-9 (for the zero-residual
#: condition, $A_{res} \\le 10^{-9} d$, i.e. 2e-11 rad at the paper's stiffness).
MOTION_CONSTRAINED = ConstrainedSettings(
    inner=MinimizeSettings(method="lbfgs", gtol=1e-7, max_iterations=300),
    ctol=1e-9,
    max_outer=30,
)


#: Solvers of a constrained motion: the augmented Lagrangian (`jboom._optim.augmented_lagrangian`,
#: any constraints) and SQP (`jboom._problems.zero_residual`, the zero-residual condition alone).
CONSTRAINED_METHODS = ("auto", "augmented_lagrangian", "sqp")


def _bound(name, value, unit):
    if value is None:
        return None
    value = jnp.asarray(value, dtype=float)
    v = concrete_or_none(value)
    if v is not None and not (np.all(np.isfinite(v)) and np.all(v > 0)):
        raise ParameterError(
            f"{name} must be a positive, finite bound in {unit} (or None for no bound), got {format_value(v)}."
        )
    return value


class MotionConstraints(eqx.Module):
    """Constraints of an optimal boom-mode motion.

    - `zero_residual` (static): the frame ends at rest in its equilibrium (see the module's
      docstring); the remaining $A_{res}$ is reported.
    - `max_speed` (rad/s), `max_torque` (N m), `max_rod_force` (N): bounds on $|\\dot\\alpha|$,
      $|M|$, $|F_1|$, array leaves (batchable); `None` for no bound. Positive.
    - `n_grid` (static): points of the time grid on which the bounds are imposed.
    - `fine_tolerance` (static): the largest relative excess over a bound that
      `optimize_motion` accepts on the ten-times finer check grid.
    - `simulation` (static): `SimulationSettings` of the frame simulation in the constraint.
      `None` (default): `optimize_motion` picks equal Dopri8 steps, 40 per frame period
      (`jboom.fixed_steps_for`), which make the constraint a smooth function of the motion;
      inside `solve_motion`, `None` means the adaptive default `SimulationSettings()`.
    - `solver` (static): the `ConstrainedSettings` of the augmented Lagrangian
      (default `MOTION_CONSTRAINED`); its `ctol` is also the SQP's.
    - `method` (static): `"auto"` (default), `"augmented_lagrangian"` or `"sqp"`: Newton-KKT
      steps with the criterion's exact Hessian and the constraint's Jacobian by the frame's
      transition matrix (`jboom._problems.zero_residual`, `jboom._optim.sqp`; fewer simulations
      than the augmented Lagrangian, docs/constraints.md). SQP takes the zero-residual condition
      alone (no bounds) and a criterion that needs no simulation; `"auto"` uses it exactly
      then (`resolved_method`), and the augmented Lagrangian otherwise.
    """

    zero_residual: bool = eqx.field(static=True)
    max_speed: jax.Array | None
    max_torque: jax.Array | None
    max_rod_force: jax.Array | None
    n_grid: int = eqx.field(static=True)
    fine_tolerance: float = eqx.field(static=True)
    simulation: SimulationSettings | None = eqx.field(static=True)
    solver: ConstrainedSettings = eqx.field(static=True)
    method: str = eqx.field(static=True)

    def __init__(
        self,
        zero_residual: bool = False,
        max_speed=None,
        max_torque=None,
        max_rod_force=None,
        *,
        n_grid: int = 201,
        fine_tolerance: float = 1e-3,
        simulation: SimulationSettings | None = None,
        solver: ConstrainedSettings = MOTION_CONSTRAINED,
        method: str = "auto",
    ):
        self.zero_residual = zero_residual
        self.max_speed = _bound("max_speed", max_speed, "rad/s")
        self.max_torque = _bound("max_torque", max_torque, "N m")
        self.max_rod_force = _bound("max_rod_force", max_rod_force, "N")
        self.n_grid = n_grid
        self.fine_tolerance = fine_tolerance
        self.simulation = simulation
        self.solver = solver
        self.method = method

    def __check_init__(self):
        if not (isinstance(self.n_grid, int) and self.n_grid >= 2):
            raise ParameterError(f"n_grid must be an integer >= 2, got {self.n_grid!r}.")
        if not self.fine_tolerance > 0:
            raise ParameterError(f"fine_tolerance must be positive, got {self.fine_tolerance!r}.")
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
        if self.method not in CONSTRAINED_METHODS:
            raise ParameterError(
                f"method must be one of {CONSTRAINED_METHODS}, got {self.method!r}."
            )
        if self.method == "sqp" and (self.bounds or not self.zero_residual):
            raise ParameterError(
                "method='sqp' solves the zero-residual condition alone: set "
                "zero_residual=True and no max_speed/max_torque/max_rod_force, or use "
                "method='augmented_lagrangian' for bounds."
            )

    def resolved_method(self, criterion) -> str:
        """The method that solves these constraints with `criterion`: `method`, or for
        `"auto"`, `"sqp"` if only the zero-residual condition is set and the criterion needs
        no simulation, else `"augmented_lagrangian"`."""
        if self.method != "auto":
            return self.method
        simple = self.zero_residual and not self.bounds
        simulated = getattr(criterion, "needs_simulation", False)
        return "sqp" if simple and not simulated else "augmented_lagrangian"

    @property
    def bounds(self) -> dict:
        """The bounds that are set, by name (`speed`, `torque`, `rod_force`)."""
        named = {"speed": self.max_speed, "torque": self.max_torque}
        named["rod_force"] = self.max_rod_force
        return {name: value for name, value in named.items() if value is not None}

    @property
    def needs_simulation(self) -> bool:
        """Whether a constraint needs the frame's simulation."""
        return self.zero_residual or self.max_rod_force is not None

    @property
    def any(self) -> bool:
        """Whether any constraint is set."""
        return self.zero_residual or bool(self.bounds)


class ConstraintViolation(eqx.Module):
    """How far a motion violates its constraints (zero for a constraint that is not set).

    - `residual_amplitude`: $A_{res}$ (rad) when `zero_residual` is set;
    - `residual_relative`: $A_{res}/d$, in units of the static deflection $d = S/(c l_2^2)$;
    - `speed` (rad/s), `torque` (N m), `rod_force` (N): the largest excess of
      $|\\dot\\alpha|$, $|M|$, $|F_1|$ over its bound on the constraint grid (0 if within);
    - `speed_fine`, `torque_fine`, `rod_force_fine`: the same on the ten-times finer check
      grid of `optimize_motion` (NaN from the pure `solve_constrained_motion`);
    - `scaled`: the solver's violation $\\max(\\lVert c\\rVert_2, \\max_i \\max(g_i, 0))$ of the
      scaled constraints, which it drives below its `ctol`.
    """

    residual_amplitude: jax.Array
    residual_relative: jax.Array
    speed: jax.Array
    torque: jax.Array
    rod_force: jax.Array
    speed_fine: jax.Array
    torque_fine: jax.Array
    rod_force_fine: jax.Array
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

    torque = boom_torque_along(params, motion)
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


def bound_values(params: BoomParameters, motion: BoomMotion, ts, phi) -> dict:
    """$\\dot\\alpha$ (rad/s), $M$ (N m) and $F_1$ (N, with $\\psi = \\alpha - \\varphi$; only if
    `phi` is given) at the times `ts`."""
    alpha = motion(ts, 0)
    torque = boom_torque(params, alpha, motion(ts, 2))
    values = {"speed": motion(ts, 1), "torque": torque}
    if phi is not None:
        values["rod_force"] = rod_force(params, torque, alpha - phi)
    return values


def bound_inequality(constraints: MotionConstraints, values: dict):
    """The scaled inequalities $\\pm q(t_i)/q_{max} - 1 \\le 0$ of every bound that is set."""
    parts = [
        jnp.concatenate([values[name] / bound - 1.0, -values[name] / bound - 1.0])
        for name, bound in constraints.bounds.items()
    ]
    return jnp.concatenate(parts) if parts else jnp.zeros((0,))


def bound_excess(constraints: MotionConstraints, values: dict) -> dict:
    """The largest excess of $|q|$ over its bound (in its unit; 0 if within, or unbounded)."""
    out = {}
    for name in ("speed", "torque", "rod_force"):
        bound = constraints.bounds.get(name)
        if bound is None:
            out[name] = jnp.zeros(())
        else:
            out[name] = jnp.maximum(jnp.max(jnp.abs(values[name])) - bound, 0.0)
    return out


def check_feasible(params: BoomParameters, manoeuvre: Manoeuvre, constraints: MotionConstraints):
    """Raise `OptimizationError` for bounds no motion can satisfy (concrete values): a
    `max_speed` below the mean speed $|\\alpha_T - \\alpha_0|/T$ (the speed's mean over the
    move is that, so its maximum is at least that), a `max_torque` below the holding torque
    $S|\\cos\\alpha|$ at either end, or a `max_rod_force` below the holding rod force at either
    end (the boom at rest, the frame in its equilibrium: the drive holds the boom before and
    after the move)."""
    a0, a1 = np.asarray(manoeuvre.alpha_start), np.asarray(manoeuvre.alpha_end)
    T = np.asarray(manoeuvre.duration)
    bounds = {name: np.asarray(value) for name, value in constraints.bounds.items()}
    if "speed" in bounds:
        mean = np.abs(a1 - a0) / T
        if np.any(bounds["speed"] < mean):
            raise OptimizationError(
                f"infeasible constraints: max_speed {np.rad2deg(bounds['speed'])} deg/s is below "
                f"the mean speed |alpha_T - alpha_0|/T = {np.rad2deg(mean)} deg/s that any "
                "motion of this duration needs. Raise the bound or lengthen the move."
            )
    ends = np.stack([a0, a1])
    if "torque" in bounds:
        held = np.max(np.abs(np.asarray(holding_torque(params, ends))))
        if np.any(bounds["torque"] < held):
            raise OptimizationError(
                f"infeasible constraints: max_torque {bounds['torque']} N m is below the "
                f"torque {held:.6g} N m that holds the boom at rest at an end of the move. "
                "Raise the bound."
            )
    if "rod_force" in bounds:
        psi = ends - np.asarray(static_frame_angle(params, ends))
        force = np.abs(np.asarray(rod_force(params, holding_torque(params, ends), psi)))
        if np.any(bounds["rod_force"] < np.max(force)):
            raise OptimizationError(
                f"infeasible constraints: max_rod_force {bounds['rod_force']} N is below the "
                f"rod force {np.max(force):.6g} N that holds the boom at rest at an end of the "
                "move. Raise the bound."
            )
