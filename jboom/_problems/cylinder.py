"""Cylinder mode: the drive commands the relative angle $\\psi(t)$ (what a hydraulic cylinder
physically sets), and the boom and the frame move as one coupled system.

**Dynamics.** With $\\alpha = \\psi + \\varphi$ (1), adding (2a) and (2b) eliminates $M$:

$$(J_2 + J)\\,\\ddot\\varphi = -J\\ddot\\psi - S\\cos(\\psi + \\varphi) - w\\cos\\varphi
- k(\\varphi - \\varphi_0),$$

$J = J_1 + m l_1^2$, $S = (m + m_1/2) g l_1$, $w = m_2 g\\,\\mathrm{arm}$, $k = c l_2^2$; the torque
then comes out of (2b), $M = -J_2\\ddot\\varphi - w\\cos\\varphi - k(\\varphi - \\varphi_0)$ (equal to
$J\\ddot\\alpha + S\\cos\\alpha$, eq. 4), so it depends on $c$. With $\\psi$ held the frame
oscillates at $\\omega = \\sqrt{k/(J_2 + J)}$ (1.77 Hz for the paper's values), much slower than
with $\\alpha$ held (19.5 Hz).

**Trajectory.** $\\psi(t) = \\Psi(t/T)$, a clamped B-spline (a `BoomMotion` whose values are
$\\psi$) with rest ends exact by construction and the end values
$\\psi(0) = \\alpha_0 - \\varphi_{eq}(\\alpha_0)$, $\\psi(T) = \\alpha_T - \\varphi_{eq}(\\alpha_T)$, so
that the boom stands at $\\alpha_0$ and $\\alpha_T$ when the frame is at rest in equilibrium. The
frame starts at rest at the equilibrium of the cylinder-held system,
$-S\\cos(\\psi(0) + \\varphi) - w\\cos\\varphi - k(\\varphi - \\varphi_0) = 0$, which is
$\\varphi_{eq}(\\alpha_0)$ at the design parameters (`held_frame_angle`).

**Simulation** (`jboom._simulation.cylinder`). diffrax's Dopri8 integrates
$(\\varphi, \\dot\\varphi)$ together with the running integral $q = \\frac1T\\int_0^t M^2\\,dt$,
so the RMS torque $\\sqrt{q(T)}$ is exact to the solver's tolerance (no quadrature of an
oscillating integrand).

**Optimal motion** (`optimize_cylinder_motion`). A rest-to-rest move ends with the frame at
rest in equilibrium, $\\varphi(T) = \\varphi_{eq}(\\alpha_T)$, $\\dot\\varphi(T) = 0$; then
$\\alpha(T) = \\alpha_T$, $\\dot\\alpha(T) = 0$, and with $\\psi$ held after $T$ nothing moves.
Through (1) this problem is the boom-mode problem with the zero-residual end condition and the
frame starting in equilibrium (same motions, same $M(t)$, same criterion), so it is solved in
that form, where the unknown $\\alpha$ is smooth; the command is $\\psi = \\alpha - \\varphi$,
fitted by a fine spline and checked by running it through the coupled simulation. Validated
against an independent CasADi/IPOPT transcription of the problem *in $\\psi$*
(`jboom.reference.transcription`): docs/cylinder-mode.md.

**Open loop off the design point.** `evaluate_cylinder_motion` runs a given $\\psi(t)$ at other
parameters (say another stiffness): the frame starts at the cylinder-held equilibrium of those
parameters and the result reports the RMS torque, where the boom ends and the residual
vibration about the cylinder-held equilibrium at $\\psi(T)$.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._criteria.constraints import MotionConstraints
from .._criteria.criteria import mean_square_torque
from .._errors import ParameterError, SimulationError, format_value
from .._model.dynamics import (
    check_geometry,
    frame_natural_frequency,
    static_frame_angle,
)
from .._model.parameters import BoomParameters
from .._motion import bspline as _bspline
from .._motion.trajectory import BoomMotion, Manoeuvre, SplineSpace
from .._simulation.cylinder import (
    CylinderMeasures,
    CylinderSimulation,
    cylinder_measures,
    held_frame_angle,
    simulate_cylinder,
)
from .._simulation.frame import Simulation, SimulationSettings, check_simulation, simulate
from .._validation import concrete_or_none
from .boom import OptimizationResult, optimize_motion

__all__ = [
    "CylinderMeasures",
    "CylinderResult",
    "CylinderSimulation",
    "resolving_control_points",
    "cylinder_end_angles",
    "cylinder_measures",
    "evaluate_cylinder_motion",
    "fit_command",
    "held_frame_angle",
    "optimize_cylinder_motion",
    "simulate_cylinder",
]


def cylinder_end_angles(params: BoomParameters, manoeuvre: Manoeuvre):
    """$\\psi(0) = \\alpha_0 - \\varphi_{eq}(\\alpha_0)$ and $\\psi(T) = \\alpha_T - \\varphi_{eq}(\\alpha_T)$
    (rad): the cylinder's end angles of the rest-to-rest move."""
    psi_start = manoeuvre.alpha_start - static_frame_angle(params, manoeuvre.alpha_start)
    psi_end = manoeuvre.alpha_end - static_frame_angle(params, manoeuvre.alpha_end)
    return psi_start, psi_end


def check_held_stability(params: BoomParameters):
    """Raise `ParameterError` unless the frame's angular spring $c l_2^2$ exceeds
    $S + m_2 g\\,\\mathrm{arm}$ (concrete values; elementwise for a batch): below it the
    cylinder-held equilibrium may not be unique."""
    k = concrete_or_none(params.frame_spring_stiffness)
    bound = concrete_or_none(params.static_moment + params.frame_gravity_moment)
    if k is not None and bound is not None and not np.all(k > bound):
        raise ParameterError(
            f"stiffness c={np.max(concrete_or_none(params.stiffness)):g} N/m is "
            f"too soft for cylinder mode: the frame's angular spring c l2^2 = "
            f"{np.max(k):g} N m/rad must exceed S + m2 g arm = {np.max(bound):g} N m, or the cylinder-held equilibrium may not be "
            "unique. Raise the stiffness."
        )


def evaluate_cylinder_motion(
    psi: BoomMotion,
    params: BoomParameters | None = None,
    *,
    alpha_end=None,
    n_save: int = 201,
    settings: SimulationSettings = SimulationSettings(),
) -> CylinderSimulation:
    """Execute a given cylinder motion $\\psi(t)$ open-loop at `params` (default: the paper's),
    e.g. a motion optimized for one stiffness run on a base of another: the robustness
    question of the paper's conclusion. Checks its input and the simulation.

    **Returns:** a `CylinderSimulation`; `residual_amplitude` is the frame's vibration after
    the move about the cylinder-held equilibrium at $\\psi(T)$, `alpha_end_error` the boom's
    miss of `alpha_end` (rad, if given).

    Raises `ParameterError` for a non-positive duration or too soft a base, `GeometryError`
    where eq. (3) is singular along $\\psi$ and `SimulationError` if the solver failed.
    """
    params = BoomParameters() if params is None else params
    if not isinstance(psi, BoomMotion):
        raise ParameterError(f"psi must be a jboom.BoomMotion, got {type(psi).__name__}.")
    duration = concrete_or_none(psi.duration)
    if duration is not None and not (np.isfinite(duration) and duration > 0):
        raise ParameterError(
            f"duration T = {format_value(duration, 's')} must be positive and finite."
        )
    check_held_stability(params)
    target = jnp.nan if alpha_end is None else jnp.asarray(alpha_end, dtype=float)
    sim = simulate_cylinder(params, psi, alpha_end=target, n_save=n_save, settings=settings)
    if not bool(sim.succeeded):
        raise SimulationError(
            f"the cylinder-mode simulation failed after {int(sim.num_steps)} steps "
            f"(max_steps={settings.max_steps}, rtol={settings.rtol}); raise max_steps."
        )
    check_geometry(params, np.asarray(sim.psi), np.asarray(sim.t))
    return sim


# Optimization ----------------------------------------------------------------------------


class CylinderResult(eqx.Module):
    """An optimal cylinder-mode motion (see `optimize_cylinder_motion`).

    - `psi`: the command $\\psi(t)$, a `BoomMotion` (the clamped spline fitted to
      $\\alpha - \\varphi$; execute it with `evaluate_cylinder_motion`).
    - `motion`: the optimal boom motion $\\alpha(t)$ (`BoomMotion`, the optimized spline).
    - `criterion`: the criterion's value (N m); `rms_torque`: $\\sqrt{\\frac1T\\int M^2 dt}$ (N m).
    - `violation`: the remaining terminal violation $A_{res}/d$ of
      $\\varphi(T) = \\varphi_{eq}(\\alpha_T)$, $\\dot\\varphi(T) = 0$ (units of the static
      deflection $d = S/(c l_2^2)$, $\\omega = \\sqrt{c l_2^2/J_2}$); `residual_amplitude`:
      the same in rad.
    - `simulation`: the boom-mode `jboom.Simulation` of `motion` (frame from equilibrium):
      $\\alpha, \\varphi, \\psi = \\alpha - \\varphi, M, F_1$ on `n_save` times.
    - `check`: the `CylinderSimulation` of `psi` (the coupled system, run open-loop);
      `command_error`: $\\max_t|\\psi_{spline} - (\\alpha - \\varphi)|$ (rad) on the fitting grid;
      `alpha_error` (rad) and `torque_error` (N m): the largest differences between the
      coupled simulation of `psi` and `simulation` on the saved times.
    - `boom`: the boom-mode `OptimizationResult` (iterations, multipliers, ...).
    """

    psi: BoomMotion
    motion: BoomMotion
    criterion: jax.Array
    rms_torque: jax.Array
    violation: jax.Array
    residual_amplitude: jax.Array
    simulation: Simulation
    check: CylinderSimulation
    command_error: jax.Array
    alpha_error: jax.Array
    torque_error: jax.Array
    boom: OptimizationResult

    @property
    def converged(self):
        return self.boom.converged


#: Knot intervals of the optimized boom motion per period of the frame's boom-held oscillation,
#: and intervals added for the smooth part of the motion (default `SplineSpace` of
#: `optimize_cylinder_motion`). The terminal condition's price is carried by a component of
#: $M$ at that frequency spread over the whole move, which the spline must resolve: for
#: the paper's T = 3 s case (58 periods), 60, 100 and 140 control points end 25.7, 4.9 and
#: 0.03 N m above the converged optimum (docs/cylinder-mode.md).
ALPHA_INTERVALS_PER_PERIOD = 3
ALPHA_EXTRA_INTERVALS = 15


def resolving_control_points(params: BoomParameters, duration, intervals_per_period: int) -> int:
    """Control points of a quintic spline with `intervals_per_period` knot intervals per period
    of the frame's boom-held oscillation $\\omega = \\sqrt{c l_2^2/J_2}$ over `duration`
    (concrete), and at least 15 intervals."""
    omega = float(np.max(np.asarray(frame_natural_frequency(params, "boom"))))
    periods = float(np.max(np.asarray(duration))) * omega / (2 * np.pi)
    return max(15, int(np.ceil(intervals_per_period * periods))) + 5


def default_alpha_space(params: BoomParameters, duration, **options) -> SplineSpace:
    """The `SplineSpace` of $\\alpha$ that resolves the terminal condition's price:
    `ALPHA_INTERVALS_PER_PERIOD` knot intervals per frame period plus `ALPHA_EXTRA_INTERVALS`
    (`duration` concrete); `options` (`ends`, `monotone`) go to `SplineSpace`."""
    n = resolving_control_points(params, duration, ALPHA_INTERVALS_PER_PERIOD)
    return SplineSpace(n_control=n + ALPHA_EXTRA_INTERVALS, **options)


def fit_command(
    t, psi, duration, n_control: int, psi_start, psi_end, n_fixed: int = 2
) -> BoomMotion:
    """The clamped quintic spline with `n_control` control points nearest (least squares) to
    the samples `psi` at the times `t` (s), with the first and last `n_fixed` control points
    fixed at `psi_start`, `psi_end` (so $\\psi$, $\\dot\\psi$, and for 3, $\\ddot\\psi$, are
    exact at the ends). Concrete NumPy; the normal equations are banded and well conditioned
    (the B-spline basis is)."""
    s = np.asarray(t, dtype=float) / float(duration)
    basis = _bspline.design_matrix(s, n_control, 5)
    fixed = np.zeros(n_control)
    fixed[:n_fixed], fixed[-n_fixed:] = float(psi_start), float(psi_end)
    free_basis = basis[:, n_fixed:-n_fixed]
    rhs = np.asarray(psi, dtype=float) - basis @ fixed
    free = np.linalg.solve(free_basis.T @ free_basis, free_basis.T @ rhs)
    coefficients = fixed.copy()
    coefficients[n_fixed:-n_fixed] = free
    return BoomMotion(jnp.asarray(coefficients), jnp.asarray(duration, dtype=float), 5)


def optimize_cylinder_motion(
    params: BoomParameters | None = None,
    manoeuvre: Manoeuvre | None = None,
    space: SplineSpace | None = None,
    criterion=None,
    *,
    constraints=None,
    n_save: int = 501,
    intervals_per_period: int = 16,
    settings: SimulationSettings = SimulationSettings(),
) -> CylinderResult:
    """Optimize a rest-to-rest cylinder-mode motion: the command $\\psi(t)$ that minimizes
    `criterion` (default the RMS torque, eq. 5) with the frame at rest in equilibrium at $T$.

    **Method.** With $\\alpha = \\psi + \\varphi$ (1), a command $\\psi$ and the frame starting
    at rest at $\\varphi_{eq}(\\alpha_0)$ give a boom motion $\\alpha$ and a torque
    $M = J\\ddot\\alpha + S\\cos\\alpha$ (eq. 4) that drives the frame by (2b); conversely every
    boom motion gives $\\psi = \\alpha - \\varphi$. The end values
    $\\psi(T) = \\alpha_T - \\varphi_{eq}(\\alpha_T)$, $\\dot\\psi(T) = 0$ with the terminal
    condition $\\varphi(T) = \\varphi_{eq}(\\alpha_T)$, $\\dot\\varphi(T) = 0$ are exactly
    $\\alpha(T) = \\alpha_T$, $\\dot\\alpha(T) = 0$ with zero residual vibration. So the
    cylinder-mode problem *is* the boom-mode problem with the zero-residual end condition and
    the frame starting in equilibrium, with the same $M(t)$ and the same criterion. It is
    solved in that form (`jboom.optimize_motion` with
    `MotionConstraints(zero_residual=True)`, `frame_start="equilibrium"`): the optimal
    $\\alpha$ is the smooth boom-mode optimum plus a small component at the frame's frequency
    $\\sqrt{c l_2^2/J_2}$ (19.5 Hz for the paper's values) that carries the terminal condition
    (the default spline resolves it: `ALPHA_INTERVALS_PER_PERIOD`), whereas
    $\\psi = \\alpha - \\varphi$ carries the frame's whole dynamic deflection. The command
    is then $\\psi = \\alpha - \\varphi$ from the simulation, fitted by a clamped quintic spline
    with `intervals_per_period` knot intervals per period of that oscillation
    (`fit_command`), and executed open-loop by the coupled simulation (`simulate_cylinder`) as
    a check: the result reports how closely that reproduces $\\alpha$ and $M$.

    **Arguments:**
    - `params`: a `BoomParameters` (default: the paper's values).
    - `manoeuvre`: a `Manoeuvre` (default: 45 deg to 85 deg in 1 s).
    - `space`: the `SplineSpace` of $\\alpha$ (default: `ALPHA_INTERVALS_PER_PERIOD` knot
      intervals per frame period plus `ALPHA_EXTRA_INTERVALS`: 79 control points for the
      paper's T = 1 s, 196 for 3 s, 47 for T = 1 s at c = 1e5; rest ends; `ends="smooth"`
      also gives $\\ddot\\psi = 0$ at the ends).
    - `criterion`: a boom-mode criterion, e.g. `RMSTorque()` (default) or `TorqueRate(delta)`.
    - `constraints`: a `jboom.MotionConstraints` with `zero_residual=True` (default: that,
      with the boom solver's default settings).
    - `n_save`: saved times of `simulation` and `check`.
    - `intervals_per_period`: resolution of the command spline (16 reproduces $M$ to a few
      N m and the RMS torque to about 1e-9 relative for the paper's T = 1 s case).
    - `settings`: `SimulationSettings` of the reported simulations.

    **Returns:** a `CylinderResult`. Raises `ParameterError` for bad input or too soft a base
    (cylinder mode needs $c l_2^2 > S + m_2 g\\,\\mathrm{arm}$), `OptimizationError` when the
    boom solver does not reach a feasible, converged motion, `SimulationError` if a
    simulation fails.
    """
    params = BoomParameters() if params is None else params
    manoeuvre = Manoeuvre() if manoeuvre is None else manoeuvre
    space = default_alpha_space(params, manoeuvre.duration) if space is None else space
    constraints = MotionConstraints(zero_residual=True) if constraints is None else constraints
    if not isinstance(constraints, MotionConstraints) or not constraints.zero_residual:
        raise ParameterError(
            "cylinder mode needs the frame's terminal condition: pass "
            f"constraints=jboom.MotionConstraints(zero_residual=True), got {constraints!r}."
        )
    if not (isinstance(intervals_per_period, int) and intervals_per_period >= 2):
        raise ParameterError(
            f"intervals_per_period must be an integer >= 2, got {intervals_per_period!r}."
        )
    check_held_stability(params)
    boom = optimize_motion(
        params,
        manoeuvre,
        space,
        criterion,
        constraints=constraints,
        frame_start="equilibrium",
    )
    n_control = resolving_control_points(params, manoeuvre.duration, intervals_per_period)
    fit_grid = 6 * (n_control - 5) + 1
    fine = simulate(
        params, boom.motion, frame_start="equilibrium", n_save=fit_grid, settings=settings
    )
    check_simulation(fine, settings)
    psi_start, psi_end = cylinder_end_angles(params, manoeuvre)
    psi = fit_command(
        fine.t, fine.psi, manoeuvre.duration, n_control, psi_start, psi_end, space.n_fixed
    )
    command_error = jnp.max(jnp.abs(psi(fine.t) - fine.psi))
    sim = simulate(params, boom.motion, frame_start="equilibrium", n_save=n_save, settings=settings)
    check_simulation(sim, settings)
    check = evaluate_cylinder_motion(
        psi, params, alpha_end=manoeuvre.alpha_end, n_save=n_save, settings=settings
    )
    return CylinderResult(
        psi=psi,
        motion=boom.motion,
        criterion=boom.criterion,
        rms_torque=jnp.sqrt(mean_square_torque(params, boom.motion)),
        violation=boom.violation.residual_relative,
        residual_amplitude=boom.violation.residual_amplitude,
        simulation=sim,
        check=check,
        command_error=command_error,
        alpha_error=jnp.max(jnp.abs(check.alpha - sim.alpha)),
        torque_error=jnp.max(jnp.abs(check.torque - sim.torque)),
        boom=boom,
    )
