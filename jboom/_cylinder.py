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

**Simulation.** diffrax's Dopri8 integrates $(\\varphi, \\dot\\varphi)$ together with the running
integral $q = \\frac1T\\int_0^t M^2\\,dt$, so the RMS torque $\\sqrt{q(T)}$ is exact to the solver's
tolerance (no quadrature of an oscillating integrand).

**Terminal condition.** A rest-to-rest move ends with the frame at rest in equilibrium,
$\\varphi(T) = \\varphi_{eq}(\\alpha_T)$, $\\dot\\varphi(T) = 0$; then $\\alpha(T) = \\alpha_T$,
$\\dot\\alpha(T) = 0$, and with $\\psi$ held after $T$ nothing moves. `optimise_cylinder_motion`
imposes it by the augmented Lagrangian of `jboom._constrained` on the scaled constraint
$$c(x) = \\big((\\varphi(T) - \\varphi_{eq}(\\alpha_T))/d,\\; \\dot\\varphi(T)/(\\omega d)\\big),
\\qquad d = S/k,$$
whose norm is the residual amplitude $A_{res}$ (cylinder mode) in units of the static deflection
$d$; the result reports it.

**Open loop off the design point.** `evaluate_cylinder_motion` runs a given $\\psi(t)$ at other
parameters (say another stiffness): the frame starts at the cylinder-held equilibrium of those
parameters and the result reports the RMS torque, where the boom ends and the residual
vibration about the cylinder-held equilibrium at $\\psi(T)$.
"""

from __future__ import annotations

import warnings

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._constrained import ConstrainedSettings, augmented_lagrangian
from ._criteria import mean_square_torque
from ._dynamics import check_geometry, cylinder_length, rod_force, static_frame_angle
from ._errors import OptimisationError, ParameterError, SimulationError
from ._minimise import MinimiseSettings, Status
from ._parameters import BoomParameters
from ._simulation import SimulationSettings
from ._trajectory import BoomMotion, Manoeuvre, SplineSpace
from ._validation import concrete_or_none

__all__ = [
    "CylinderMeasures",
    "CylinderResult",
    "CylinderSimulation",
    "cylinder_end_angles",
    "cylinder_measures",
    "evaluate_cylinder_motion",
    "held_frame_angle",
    "optimise_cylinder_motion",
    "simulate_cylinder",
    "solve_cylinder_motion",
]

#: Equal Dopri8 steps per knot interval of the fixed-step simulation whose exact Hessian
#: preconditions the inner L-BFGS solves.
HESSIAN_STEPS_PER_INTERVAL = 3

#: Preconditioners of the inner solves (see `solve_cylinder_motion`).
PRECONDITIONERS = ("exact", "surrogate")

#: Default settings of the cylinder-mode optimiser.
CYLINDER_CONSTRAINED = ConstrainedSettings(
    inner=MinimiseSettings(method="lbfgs", gtol=1e-6, max_iterations=200), ctol=1e-9
)

_SOLVERS = {"dopri8": diffrax.Dopri8, "tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5}


def cylinder_end_angles(params: BoomParameters, manoeuvre: Manoeuvre):
    """$\\psi(0) = \\alpha_0 - \\varphi_{eq}(\\alpha_0)$ and $\\psi(T) = \\alpha_T - \\varphi_{eq}(\\alpha_T)$
    (rad): the cylinder's end angles of the rest-to-rest move."""
    psi_start = manoeuvre.alpha_start - static_frame_angle(params, manoeuvre.alpha_start)
    psi_end = manoeuvre.alpha_end - static_frame_angle(params, manoeuvre.alpha_end)
    return psi_start, psi_end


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


def _solve(params, psi: BoomMotion, ts, settings: SimulationSettings, adjoint):
    duration = psi.duration

    def field(t, y, params):
        phi, phi_dot, _ = y
        phi_ddot, torque = _accelerations(params, psi(t, 0), psi(t, 2), phi)
        return phi_dot, phi_ddot, torque**2 / duration

    phi_start = held_frame_angle(params, psi(0.0))
    zero = jnp.zeros_like(phi_start)
    if settings.fixed_steps is None:
        controller = diffrax.PIDController(rtol=settings.rtol, atol=settings.atol)
        dt0, max_steps = None, settings.max_steps
    else:
        controller = diffrax.ConstantStepSize()
        dt0, max_steps = duration / settings.fixed_steps, settings.fixed_steps + 1
    return diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        _SOLVERS[settings.solver](),
        t0=0.0,
        t1=duration,
        dt0=dt0,
        y0=(phi_start, zero, zero),
        args=params,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=controller,
        max_steps=max_steps,
        adjoint=adjoint,
        throw=False,
    )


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
    adjoint=None,
) -> CylinderMeasures:
    """One simulation of the coupled system, returning only its end values (not jitted: it is
    called inside losses). Differentiable in reverse mode with diffrax's default
    `RecursiveCheckpointAdjoint`; pass `adjoint=diffrax.ForwardMode()` for forward mode."""
    adjoint = diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint
    ts = jnp.stack([psi.duration])
    sol = _solve(params, psi, ts, settings, adjoint)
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
    sol = _solve(params, psi, ts, settings, diffrax.RecursiveCheckpointAdjoint())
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


def _check_held_stability(params: BoomParameters):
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
    e.g. a motion optimised for one stiffness run on a base of another: the robustness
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
        raise ParameterError(f"duration T={float(duration)!r} s must be positive and finite.")
    _check_held_stability(params)
    target = jnp.nan if alpha_end is None else jnp.asarray(alpha_end, dtype=float)
    sim = simulate_cylinder(params, psi, alpha_end=target, n_save=n_save, settings=settings)
    if not bool(sim.succeeded):
        raise SimulationError(
            f"the cylinder-mode simulation failed after {int(sim.num_steps)} steps "
            f"(max_steps={settings.max_steps}, rtol={settings.rtol}); raise max_steps."
        )
    check_geometry(params, np.asarray(sim.psi), np.asarray(sim.t))
    return sim


# Optimisation ----------------------------------------------------------------------------


class CylinderResult(eqx.Module):
    """An optimised cylinder motion.

    - `psi`: the optimal $\\psi(t)$ (`BoomMotion`); `free`: its free control points.
    - `rms_torque`: $\\sqrt{\\frac1T\\int M^2 dt}$ at the optimum (N m), from the simulation.
    - `violation`: $\\lVert c(x)\\rVert$, the remaining violation of the terminal condition in
      units of the static deflection $d = S/k$ (so $A_{res} = d\\,$`violation` rad).
    - `residual_amplitude`: $A_{res}$ (rad) after the move.
    - `status`: a `jboom.Status` of the last inner solve (CONVERGED when also the violation
      met its tolerance); `outer_iterations`, `inner_iterations` (total).
    - `multipliers`: the Lagrange multipliers of the two terminal constraints.
    """

    psi: BoomMotion
    free: jax.Array
    rms_torque: jax.Array
    violation: jax.Array
    residual_amplitude: jax.Array
    status: jax.Array
    outer_iterations: jax.Array
    inner_iterations: jax.Array
    multipliers: jax.Array

    @property
    def converged(self):
        return self.status == Status.CONVERGED


def _problem(params, manoeuvre, space, settings: SimulationSettings, terminal_rest: bool):
    psi_start, psi_end = cylinder_end_angles(params, manoeuvre)
    phi_target = static_frame_angle(params, manoeuvre.alpha_end)
    scale = params.static_moment / params.frame_spring_stiffness
    omega = jnp.sqrt(params.frame_spring_stiffness / (params.frame_inertia + params.driven_inertia))

    def motion(free):
        return BoomMotion(
            space.assemble(free, psi_start, psi_end), manoeuvre.duration, space.degree
        )

    def measures(free):
        return cylinder_measures(params, motion(free), settings)

    def loss(free):
        return measures(free).mean_square_torque / params.static_moment**2

    def constraint(free):
        m = measures(free)
        c = jnp.stack([(m.phi_end - phi_target) / scale, m.phi_dot_end / (omega * scale)])
        return c if terminal_rest else c[:0]

    def surrogate(free):
        # Boom-mode RMS torque of alpha = psi (a ~ psi up to the frame's small deflection).
        return mean_square_torque(params, motion(free)) / params.static_moment**2

    hessian_settings = SimulationSettings(
        fixed_steps=HESSIAN_STEPS_PER_INTERVAL * space.n_intervals
    )

    def exact(free):
        # The same loss, with equal steps and DirectAdjoint: forward-over-reverse works.
        m = cylinder_measures(params, motion(free), hessian_settings, diffrax.DirectAdjoint())
        return m.mean_square_torque / params.static_moment**2

    initial = space.free_part(space.initial_coefficients(psi_start, psi_end))
    return motion, loss, constraint, {"exact": exact, "surrogate": surrogate}, initial


def solve_cylinder_motion(
    params: BoomParameters,
    manoeuvre: Manoeuvre,
    space: SplineSpace,
    constrained: ConstrainedSettings = CYLINDER_CONSTRAINED,
    simulation: SimulationSettings = SimulationSettings(),
    terminal_rest: bool = True,
    initial_free=None,
    preconditioner: str = "exact",
) -> CylinderResult:
    """The pure optimisation (no checks): minimise the RMS torque over the free control points
    of $\\psi$ subject to the terminal condition, by the augmented Lagrangian
    (`jboom._constrained.augmented_lagrangian`) with inner L-BFGS solves preconditioned by
    $H + \\mu\\,C^\\top C$ ($C$ the constraint's Jacobian):

    - `preconditioner="exact"` (default): $H$ is the exact Hessian of the loss at each inner
      start, through a simulation with `HESSIAN_STEPS_PER_INTERVAL` equal Dopri8 steps per
      knot interval and `diffrax.DirectAdjoint` (forward-over-reverse works there; it does not
      through the default `RecursiveCheckpointAdjoint`). The loss and its gradient themselves
      use the adaptive `simulation` settings.
    - `"surrogate"`: $H$ is the Hessian of the boom-mode RMS torque of $\\alpha = \\psi$
      (simulation-free). Cheap, but a poor model above the cylinder-held frequency, where
      $\\alpha \\approx J_2/(J_2 + J)\\,\\psi$: the preconditioned spectrum spans about 4e7
      (measured, 60 control points, T = 1 s), and L-BFGS needs hundreds of iterations.
    """
    motion, loss, constraint, hessians, initial = _problem(
        params, manoeuvre, space, simulation, terminal_rest
    )
    x0 = initial if initial_free is None else jnp.asarray(initial_free)
    x0 = jax.lax.stop_gradient(x0)
    if preconditioner == "exact":
        hessian = jax.hessian(hessians["exact"])
    else:
        hessian = jax.hessian(hessians["surrogate"])(x0)
    out = augmented_lagrangian(loss, constraint, x0, constrained, hessian)
    psi = motion(out.x)
    m = cylinder_measures(params, psi, simulation)
    omega = jnp.sqrt(params.frame_spring_stiffness / (params.frame_inertia + params.driven_inertia))
    offset = m.phi_end - static_frame_angle(params, manoeuvre.alpha_end)
    return CylinderResult(
        psi=psi,
        free=out.x,
        rms_torque=jnp.sqrt(m.mean_square_torque),
        violation=out.violation,
        residual_amplitude=jnp.sqrt(offset**2 + (m.phi_dot_end / omega) ** 2),
        status=out.status,
        outer_iterations=out.outer_iterations,
        inner_iterations=out.inner_iterations,
        multipliers=out.multipliers,
    )


_solve_cylinder_jit = eqx.filter_jit(solve_cylinder_motion)


def optimise_cylinder_motion(
    params: BoomParameters | None = None,
    manoeuvre: Manoeuvre | None = None,
    space: SplineSpace | None = None,
    constrained: ConstrainedSettings | None = None,
    simulation: SimulationSettings | None = None,
    *,
    terminal_rest: bool = True,
    initial_free=None,
    preconditioner: str = "exact",
) -> CylinderResult:
    """Optimise the cylinder motion $\\psi(t)$ for the RMS torque (eq. 5) in cylinder mode, with
    the frame at rest in equilibrium at $T$ (`terminal_rest=True`, the rest-to-rest move).

    **Status: experimental, not validated and not exported.** Measured (docs/cylinder-mode.md):
    it is slow (tens of seconds per solve) and stops 0.25-0.55 % above the CasADi/IPOPT reference
    optimum; do not use its results as optima yet.

    **Arguments:**
    - `params`: a `BoomParameters` (default: the paper's values).
    - `manoeuvre`: a `Manoeuvre` (default: 45 deg to 85 deg in 1 s).
    - `space`: the spline of $\\psi$ (default: 40 control points, degree 5, rest ends).
    - `constrained`: a `ConstrainedSettings` (tolerances of the augmented Lagrangian).
    - `simulation`: a `SimulationSettings` for the coupled simulation.
    - `terminal_rest`: impose $\\varphi(T) = \\varphi_{eq}(\\alpha_T)$, $\\dot\\varphi(T) = 0$.
    - `initial_free`: optional starting free control points (default: the quintic).
    - `preconditioner`: `"exact"` or `"surrogate"` (see `solve_cylinder_motion`).

    **Returns:** a `CylinderResult`; check `converged` and `violation`. Raises
    `ParameterError` for bad input and `OptimisationError` if the optimiser diverged.
    """
    params = BoomParameters() if params is None else params
    manoeuvre = Manoeuvre() if manoeuvre is None else manoeuvre
    space = SplineSpace(n_control=40) if space is None else space
    constrained = CYLINDER_CONSTRAINED if constrained is None else constrained
    simulation = SimulationSettings() if simulation is None else simulation
    if preconditioner not in PRECONDITIONERS:
        raise ParameterError(
            f"preconditioner must be one of {PRECONDITIONERS}, got {preconditioner!r}."
        )
    if space.ends != "rest":
        raise ParameterError(f"cylinder mode supports ends='rest' only, got {space.ends!r}.")
    _check_held_stability(params)
    if not jax.config.jax_enable_x64:
        warnings.warn(
            "jboom is running in float32 (jax_enable_x64 is off): cylinder-mode results will "
            "be inaccurate. Call jax.config.update('jax_enable_x64', True) first.",
            stacklevel=2,
        )
    result = _solve_cylinder_jit(
        params,
        manoeuvre,
        space,
        constrained,
        simulation,
        terminal_rest,
        initial_free,
        preconditioner,
    )
    if int(result.status) == Status.DIVERGED or not np.isfinite(float(result.rms_torque)):
        raise OptimisationError(
            f"the cylinder-mode optimiser diverged after {int(result.outer_iterations)} outer "
            "iterations. Check the parameters, or use fewer control points."
        )
    return result
