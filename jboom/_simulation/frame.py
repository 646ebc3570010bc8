"""Simulation of both equations of motion with diffrax, in boom-angle mode (the paper's).

In boom-angle mode the drive imposes $\\alpha(t)$ (the spline). The drive torque then follows
from (2a), i.e. eq. (4), independently of the stiffness, and the frame obeys (2b) driven by
$-M(t)$:

$$J_2 \\ddot\\varphi = -M(t) - m_2 g\\,\\mathrm{arm} \\cos\\varphi - c l_2^2 (\\varphi - \\varphi_0),
\\qquad \\psi = \\alpha - \\varphi \\;\\text{(1)}, \\qquad F_1 \\text{ from (3)}.$$

The frame starts at rest, either at $\\varphi(0) = \\varphi_0$ (`frame_start="zero"`, the paper's
choice, $\\varphi_0 = 0$) or at its static equilibrium $\\varphi_{eq}(\\alpha_0)$ under the
holding torque (`frame_start="equilibrium"`, the physical start).

The frame is a stiff, lightly loaded oscillator (about 19.5 Hz for the paper's values); diffrax's
explicit 8th-order Dormand-Prince with a PID step controller at tight tolerances resolves it.

**Hold phase.** `simulate(..., hold=H)` continues for $H$ seconds after the move with the boom held
still at $\\alpha_T$ by the static torque $S\\cos\\alpha_T$ (a second integration from the state at
$T$, so the torque's jump at $T$ for `"rest"` ends falls on a segment boundary). The frame then
oscillates freely about $\\varphi_{eq}(\\alpha_T)$ with, for small amplitudes, the residual
amplitude $A_{res} = \\sqrt{(\\varphi(T) - \\varphi_{eq}(\\alpha_T))^2 + (\\dot\\varphi(T)/\\omega)^2}$,
$\\omega = \\sqrt{c l_2^2/J_2}$ (`jboom.residual_amplitude`).

**Frame measures for criteria.** `frame_measures` integrates (2b) together with the running
integrals $\\int (\\varphi - \\varphi_{eq}(\\alpha))^2 dt$ and $\\int F_1^2 dt$ as extra states (so the
RMS values are as accurate as the ODE solution, not limited by a quadrature of an oscillating
integrand), and saves $F_1$ on an even grid for the smooth maximum. It is differentiable in
reverse mode through diffrax's default `RecursiveCheckpointAdjoint`.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError, SimulationError
from .._model.dynamics import (
    boom_torque,
    cylinder_length,
    frame_acceleration,
    holding_torque,
    rod_force,
    static_frame_angle,
)
from .._model.parameters import BoomParameters
from .._motion.trajectory import BoomMotion, PiecewiseMotion
from .duhamel import (
    DEFAULT_PICARD_ITERATIONS,
    MAX_PICARD_ITERATIONS,
    frame_end_duhamel,
    panels_for,
    picard_iterations_for,
)
from .solver import UnrolledDopri8

__all__ = [
    "FRAME_STARTS",
    "FrameMeasures",
    "Simulation",
    "SimulationSettings",
    "boom_torque_along",
    "frame_initial_angle",
    "frame_measures",
    "fixed_steps_for",
    "simulate",
]

#: Values of `frame_start`: the frame starts at rest at $\varphi_0$ ("zero", the paper) or at its
#: static equilibrium under the holding torque ("equilibrium").
FRAME_STARTS = ("zero", "equilibrium")


class SimulationSettings(eqx.Module):
    """Numerical settings of `simulate` (static).

    - `rtol`, `atol`: tolerances of the PID step-size controller.
    - `max_steps`: step limit; reaching it is an error (`SimulationError`), never a silent
      truncation.
    - `solver`: `"dopri8"` (default: Dormand-Prince 8(7) with its stages unrolled,
      `jboom._solver.UnrolledDopri8`, 3-10 times cheaper per step than diffrax's for the
      frame's few states), `"dopri8-diffrax"` (`diffrax.Dopri8`, the same method to round-off,
      whose program compiles faster: for a simulation that runs once), `"tsit5"` or
      `"dopri5"`.
    - `fixed_steps`: if set, integrate with this many equal steps instead of the adaptive
      controller (`rtol`/`atol` then unused). Under `vmap` an adaptive controller makes every
      lane take the slowest lane's steps; equal steps sized once for the whole batch (from its
      fastest natural frequency) cost every lane the same, predictable amount.
    - `solver="duhamel"` (with `fixed_steps`, which sizes its panels): no time stepping; the
      frame's **end state** in boom mode by variation of constants with Picard iteration on
      the gravity term (`jboom._duhamel`), a few vectorised array operations instead of
      hundreds of sequential steps. It serves what needs only $(\\varphi(T),
      \\dot\\varphi(T))$: the `residual` term of a `WeightedCriterion` (alone among the
      simulated terms) and the zero-residual end condition's forward simulation; anything
      that needs the frame's history (`simulate`, the other frame terms, cylinder mode)
      raises `ParameterError`. `picard_iterations` (default 8) is its number of Picard
      iterations (`jboom._duhamel.picard_iterations_for` sizes it from the parameters, as
      `jboom optimize` and `jboom sweep` do); too few are reported as a failed simulation.
    """

    rtol: float = eqx.field(static=True, default=1e-10)
    atol: float = eqx.field(static=True, default=1e-12)
    max_steps: int = eqx.field(static=True, default=100_000)
    solver: str = eqx.field(static=True, default="dopri8")
    fixed_steps: int | None = eqx.field(static=True, default=None)
    picard_iterations: int = eqx.field(static=True, default=DEFAULT_PICARD_ITERATIONS)

    def __check_init__(self):
        if self.solver not in SOLVERS:
            raise ParameterError(f"solver must be one of {list(SOLVERS)}, got {self.solver!r}.")
        if not (isinstance(self.picard_iterations, int) and self.picard_iterations >= 1):
            raise ParameterError(
                f"picard_iterations must be an integer >= 1, got {self.picard_iterations!r}."
            )
        if self.solver == "duhamel" and self.fixed_steps is None:
            raise ParameterError(
                "solver='duhamel' sizes its Gauss panels from fixed_steps: give "
                "SimulationSettings(solver='duhamel', fixed_steps=N), e.g. "
                "N = jboom.fixed_steps_for(params, T)."
            )
        if not (self.rtol > 0 and self.atol > 0):
            raise ParameterError(f"rtol and atol must be positive, got {self.rtol}, {self.atol}.")
        if not (isinstance(self.max_steps, int) and self.max_steps > 0):
            raise ParameterError(f"max_steps must be a positive integer, got {self.max_steps!r}.")
        if self.fixed_steps is not None and not (
            isinstance(self.fixed_steps, int) and self.fixed_steps > 0
        ):
            raise ParameterError(
                f"fixed_steps must be None or a positive integer, got {self.fixed_steps!r}."
            )


_SOLVERS = {
    "dopri8": UnrolledDopri8,
    "dopri8-diffrax": diffrax.Dopri8,
    "tsit5": diffrax.Tsit5,
    "dopri5": diffrax.Dopri5,
}
#: `SimulationSettings.solver`'s choices: diffrax's time-stepping solvers and `"duhamel"`.
SOLVERS = (*_SOLVERS, "duhamel")


def diffrax_solver(settings: SimulationSettings):
    """The diffrax solver of `settings`; `ParameterError` for `"duhamel"`, which has no time
    history to give."""
    if settings.solver == "duhamel":
        raise ParameterError(
            "solver='duhamel' gives only the frame's end state in boom mode (the 'residual' "
            "term alone, the zero-residual end condition); this simulation needs the frame's "
            "history: use a time-stepping solver, e.g. SimulationSettings(solver='dopri8')."
        )
    return _SOLVERS[settings.solver]()


def equal_step_settings(params: BoomParameters, duration, fixed_steps: int, solver: str):
    """`SimulationSettings` with `fixed_steps` and `solver` for the frame of `params` over
    `duration` (concrete values, e.g. a whole batch): for `"duhamel"` with the Picard
    iterations of `jboom._duhamel.picard_iterations_for`, or `ParameterError` where the base
    is too soft for them."""
    if solver != "duhamel":
        return SimulationSettings(fixed_steps=fixed_steps, solver=solver)
    iterations = picard_iterations_for(params, duration)
    if iterations > MAX_PICARD_ITERATIONS:
        stiffness = float(np.min(np.asarray(params.stiffness)))
        raise ParameterError(
            f"frame_solver 'duhamel': the frame's gravity term is too strong against the "
            f"spring at stiffness {stiffness:g} N/m over {float(np.max(duration)):g} s for its "
            f"Picard iteration (more than {MAX_PICARD_ITERATIONS} iterations): use "
            "frame_solver 'dopri8'."
        )
    return SimulationSettings(fixed_steps=fixed_steps, solver=solver, picard_iterations=iterations)


def frame_end_state(params: BoomParameters, motion, phi_start, settings: SimulationSettings):
    """$(\\varphi(T), \\dot\\varphi(T))$ of (2b) from rest at `phi_start` and whether that
    succeeded, by `"duhamel"` (`settings.solver` must be it; the motion a `BoomMotion`)."""
    if not isinstance(motion, BoomMotion):
        raise ParameterError(
            f"solver='duhamel' needs a B-spline motion (jboom.BoomMotion), got "
            f"{type(motion).__name__}: use a time-stepping solver, e.g. 'dopri8'."
        )
    panels = panels_for(settings.fixed_steps, motion.n_control - motion.degree)
    return frame_end_duhamel(
        params, motion, phi_start, panels, iterations=settings.picard_iterations
    )


class Simulation(eqx.Module):
    """Time histories on the grid `t` (s): boom angle `alpha`, its derivatives, relative angle
    `psi` = alpha - phi, frame angle `phi` and rate `phi_dot` (rad, rad/s), drive torque `torque`
    (N m), rod force `rod_force` (N), the cylinder's length (m), whether the solver succeeded,
    diffrax's `result` code and its number of steps."""

    t: jax.Array
    alpha: jax.Array
    alpha_dot: jax.Array
    alpha_ddot: jax.Array
    psi: jax.Array
    phi: jax.Array
    phi_dot: jax.Array
    torque: jax.Array
    rod_force: jax.Array
    cylinder_length: jax.Array
    succeeded: jax.Array
    result: diffrax.RESULTS
    num_steps: jax.Array


def frame_initial_angle(params: BoomParameters, alpha_start, frame_start: str):
    """$\\varphi(0)$ for `frame_start` `"zero"` ($\\varphi_0$) or `"equilibrium"`."""
    if frame_start == "zero":
        return params.frame_rest_angle * jnp.ones_like(jnp.asarray(alpha_start, dtype=float))
    if frame_start == "equilibrium":
        return static_frame_angle(params, alpha_start)
    raise ParameterError(f"frame_start must be one of {FRAME_STARTS}, got {frame_start!r}.")


def fixed_steps_for(params: BoomParameters, duration, steps_per_period: int = 20) -> int:
    """A number of equal steps for `SimulationSettings(fixed_steps=...)` that resolves the
    frame's oscillation over `duration` (s): `steps_per_period` per period of
    $\\omega = \\sqrt{c l_2^2/J_2}$ (concrete values; at least 50). With Dopri8, 20 steps per
    period give the frame criteria to about 1e-10 relative (measured against rtol 1e-12 for the
    paper's case, T = 1 s and 3 s), and a loss that is a smooth function of the motion, which
    the optimiser needs (an adaptive step controller makes the loss piecewise smooth at the
    level of its tolerance)."""
    params = jax.tree.map(np.asarray, params)  # NumPy: no eager JAX operations to compile
    omega = float(np.max(np.sqrt(params.frame_spring_stiffness / params.frame_inertia)))
    periods = float(np.max(duration)) * omega / (2 * np.pi)
    return max(50, int(np.ceil(steps_per_period * periods)))


def _frame_vector_field(torque_fn):
    def field(t, y, params):
        phi, phi_dot = y
        return phi_dot, frame_acceleration(params, phi, torque_fn(t))

    return field


def integrate_frame(
    params: BoomParameters,
    torque_fn,
    y0,
    t0,
    t1,
    ts,
    settings: SimulationSettings = SimulationSettings(),
):
    """Integrate (2b) driven by the torque `torque_fn(t)` from `y0 = (phi, phi_dot)`.

    Returns diffrax's `Solution` (with `throw=False`: check `sol.result`).
    """
    return _diffeqsolve(_frame_vector_field(torque_fn), y0, t0, t1, ts, params, settings)


def _diffeqsolve(field, y0, t0, t1, ts, params, settings: SimulationSettings):
    """diffrax's `diffeqsolve` with `settings`, saving at `ts` (`None`: at `t1` only)."""
    if settings.fixed_steps is None:
        controller = diffrax.PIDController(rtol=settings.rtol, atol=settings.atol)
        dt0, max_steps = None, settings.max_steps
    else:
        controller = diffrax.ConstantStepSize()
        dt0, max_steps = (t1 - t0) / settings.fixed_steps, settings.fixed_steps + 1
    return diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax_solver(settings),
        t0=t0,
        t1=t1,
        dt0=dt0,
        y0=y0,
        args=params,
        saveat=diffrax.SaveAt(t1=True) if ts is None else diffrax.SaveAt(ts=ts),
        stepsize_controller=controller,
        max_steps=max_steps,
        throw=False,
    )


def _stage_evaluator(motion):
    """What the vector field evaluates at every solver stage: a `BoomMotion`'s
    piecewise-polynomial form (a small program, quick to compile and to run), or the motion
    itself for any other motion (e.g. the baselines' `ShapedMotion`)."""
    return motion.piecewise() if isinstance(motion, BoomMotion) else motion


def _angle_and_acceleration(curve, t):
    """$(\\alpha(t), \\ddot\\alpha(t))$, with one interval search for a piecewise motion."""
    if isinstance(curve, PiecewiseMotion):
        return curve.derivatives(t, (0, 2))
    return curve(t, 0), curve(t, 2)


def boom_torque_along(params: BoomParameters, motion: BoomMotion):
    """$M(t)$ of eq. (4) along `motion` (see `_stage_evaluator`)."""
    curve = _stage_evaluator(motion)

    def torque_fn(t):
        return boom_torque(params, *_angle_and_acceleration(curve, t))

    return torque_fn


@eqx.filter_jit
def simulate(
    params: BoomParameters,
    motion: BoomMotion,
    *,
    frame_start: str = "zero",
    n_save: int = 501,
    settings: SimulationSettings = SimulationSettings(),
    hold: float = 0.0,
    n_hold: int = 501,
) -> Simulation:
    """Simulate both equations in boom-angle mode on `n_save` equally spaced times in [0, T].

    With `hold` $H > 0$ (s) the simulation continues on $(T, T + H]$ (`n_hold` more equally
    spaced times) with the boom held at $\\alpha_T$ by the static torque $S\\cos\\alpha_T$.

    Jitted (`frame_start`, `n_save`, `settings`, `hold` and `n_hold` are static);
    `vmap`/`grad`-friendly. It does not raise on solver failure (so that it can run under
    `vmap`); call `check_simulation` on the result outside of `jit` for a clear error.
    """
    duration = motion.duration
    ts = jnp.linspace(0.0, 1.0, n_save) * duration
    phi_start = frame_initial_angle(params, motion(0.0), frame_start)
    y0 = (phi_start, jnp.zeros_like(phi_start))
    sol = integrate_frame(
        params, boom_torque_along(params, motion), y0, 0.0, duration, ts, settings
    )
    phi, phi_dot = sol.ys
    alpha = motion(ts, 0)
    alpha_dot = motion(ts, 1)
    alpha_ddot = motion(ts, 2)
    result, num_steps = sol.result, sol.stats["num_steps"]
    if hold > 0:
        t_hold = duration + jnp.linspace(0.0, 1.0, n_hold + 1)[1:] * hold
        alpha_end = motion(duration)
        held = holding_torque(params, alpha_end)
        sol_hold = integrate_frame(
            params,
            lambda t: held,
            (phi[-1], phi_dot[-1]),
            duration,
            duration + hold,
            t_hold,
            settings,
        )
        ts = jnp.concatenate([ts, t_hold])
        phi = jnp.concatenate([phi, sol_hold.ys[0]])
        phi_dot = jnp.concatenate([phi_dot, sol_hold.ys[1]])
        alpha = jnp.concatenate([alpha, jnp.full((n_hold,), alpha_end)])
        alpha_dot = jnp.concatenate([alpha_dot, jnp.zeros(n_hold)])
        alpha_ddot = jnp.concatenate([alpha_ddot, jnp.zeros(n_hold)])
        result = diffrax.RESULTS.where(
            result == diffrax.RESULTS.successful, sol_hold.result, result
        )
        num_steps = jnp.maximum(num_steps, sol_hold.stats["num_steps"])
    torque = boom_torque(params, alpha, alpha_ddot)
    psi = alpha - phi
    return Simulation(
        t=ts,
        alpha=alpha,
        alpha_dot=alpha_dot,
        alpha_ddot=alpha_ddot,
        psi=psi,
        phi=phi,
        phi_dot=phi_dot,
        torque=torque,
        rod_force=rod_force(params, torque, psi),
        cylinder_length=cylinder_length(params, psi),
        succeeded=result == diffrax.RESULTS.successful,
        result=result,
        num_steps=num_steps,
    )


class FrameMeasures(eqx.Module):
    """What the frame-dependent criteria need from one simulation of the move (boom mode).

    - `phi_end`, `phi_dot_end`: $\\varphi(T)$ (rad), $\\dot\\varphi(T)$ (rad/s);
    - `mean_square_deflection`: $\\frac1T\\int_0^T (\\varphi - \\varphi_{eq}(\\alpha(t)))^2 dt$ (rad$^2$);
    - `mean_square_rod_force`: $\\frac1T\\int_0^T F_1^2 dt$ (N$^2$);
    - `rod_force`: $F_1$ (N) on `n_grid` equally spaced times in $[0, T]$;
    - `succeeded`: whether diffrax succeeded.
    """

    phi_end: jax.Array
    phi_dot_end: jax.Array
    mean_square_deflection: jax.Array
    mean_square_rod_force: jax.Array
    rod_force: jax.Array
    succeeded: jax.Array


def frame_measures(
    params: BoomParameters,
    motion: BoomMotion,
    *,
    frame_start: str = "zero",
    n_grid: int = 201,
    settings: SimulationSettings = SimulationSettings(),
    equilibrium_iterations: int = 8,
    end_only: bool = False,
) -> FrameMeasures:
    """Integrate (2b) with the running integrals of $(\\varphi - \\varphi_{eq}(\\alpha))^2$ and
    $F_1^2$ as two more states (see the module's docstring). Not jitted (it is called inside
    the optimiser's loss); differentiable in reverse mode.

    `end_only`: integrate $(\\varphi, \\dot\\varphi)$ alone and save only the end state, for
    a criterion that needs nothing else (the residual vibration): about 10 times cheaper. The
    mean squares are then NaN and `rod_force` is empty.

    `equilibrium_iterations`: safeguarded-Newton iterations for $\\varphi_{eq}(\\alpha(t))$ at
    every stage of the solver (the iteration converges quadratically from its linearised start,
    whose error is of order $(m_2 g\\,\\mathrm{arm}/c l_2^2)^2$: 8 is round-off for every
    admissible stiffness that is not close to the stability limit).
    """
    duration = motion.duration
    if end_only:
        phi_start = frame_initial_angle(params, motion(0.0), frame_start)
        if settings.solver == "duhamel":
            phi_end, phi_dot_end, succeeded = frame_end_state(params, motion, phi_start, settings)
        else:
            field = _frame_vector_field(boom_torque_along(params, motion))
            y0 = (phi_start, jnp.zeros_like(phi_start))
            sol = _diffeqsolve(field, y0, 0.0, duration, None, params, settings)
            phi_end, phi_dot_end = sol.ys[0][-1], sol.ys[1][-1]
            succeeded = sol.result == diffrax.RESULTS.successful
        nan = jnp.full_like(phi_start, jnp.nan)
        return FrameMeasures(
            phi_end=phi_end,
            phi_dot_end=phi_dot_end,
            mean_square_deflection=nan,
            mean_square_rod_force=nan,
            rod_force=jnp.zeros((0,), phi_start.dtype),
            succeeded=succeeded,
        )
    curve = _stage_evaluator(motion)

    def field(t, y, params):
        phi, phi_dot, _, _ = y
        alpha, alpha_ddot = _angle_and_acceleration(curve, t)
        torque = boom_torque(params, alpha, alpha_ddot)
        deflection = phi - static_frame_angle(params, alpha, iterations=equilibrium_iterations)
        force = rod_force(params, torque, alpha - phi)
        return (
            phi_dot,
            frame_acceleration(params, phi, torque),
            deflection**2 / duration,
            force**2 / duration,
        )

    ts = jnp.linspace(0.0, 1.0, n_grid) * duration
    phi_start = frame_initial_angle(params, motion(0.0), frame_start)
    zero = jnp.zeros_like(phi_start)
    sol = _diffeqsolve(field, (phi_start, zero, zero, zero), 0.0, duration, ts, params, settings)
    phi, phi_dot, deflection, force = sol.ys
    alpha = motion(ts, 0)
    torque = boom_torque(params, alpha, motion(ts, 2))
    return FrameMeasures(
        phi_end=phi[-1],
        phi_dot_end=phi_dot[-1],
        mean_square_deflection=deflection[-1],
        mean_square_rod_force=force[-1],
        rod_force=rod_force(params, torque, alpha - phi),
        succeeded=sol.result == diffrax.RESULTS.successful,
    )


def check_simulation(sim: Simulation, settings: SimulationSettings = SimulationSettings()):
    """Raise `SimulationError` with a clear message if the simulation failed (concrete values;
    call it outside `jit`)."""
    if not bool(np.asarray(sim.succeeded)):
        if int(sim.num_steps) >= settings.max_steps:
            raise SimulationError(
                f"the frame simulation reached its step limit max_steps={settings.max_steps} "
                f"(rtol={settings.rtol}, atol={settings.atol}). Raise max_steps or loosen the "
                "tolerances; a very stiff base (large c) needs more steps."
            )
        raise SimulationError(f"the frame simulation failed: {sim.result}")
    if not np.all(np.isfinite(np.asarray(sim.phi))):
        raise SimulationError(
            "the frame simulation produced non-finite angles; check the parameters."
        )
