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
integrand), and saves $F_1$ on an even grid for the smooth maximum. For a `BoomMotion` its
derivatives come from forward sensitivities (`jboom._simulation.integrate.integrate_sensitivities`):
one integration of the state with its variational equations over the spline's control points
gives the measures and their Jacobian, and a `jax.custom_jvp` rule hands that Jacobian to
forward and reverse mode alike (no reverse pass through the solver's loop, a program that
compiles in a few seconds). Derivatives with respect to the parameters or the duration
(design sensitivities, implicit differentiation) take forward mode through the same solve.
"""

from __future__ import annotations

import functools

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError, SimulationError
from .._model.dynamics import (
    EQUILIBRIUM_ITERATIONS,
    boom_torque,
    cylinder_length,
    frame_acceleration,
    holding_torque,
    rod_force,
    static_frame_angle,
)
from .._model.parameters import BoomParameters
from .._motion import bspline as _bspline
from .._motion.trajectory import BoomMotion, PiecewiseMotion
from .duhamel import frame_end_duhamel, panels_for
from .integrate import (
    SOLVERS,
    SimulationSettings,
    diffrax_solver,
    equal_step_settings,
    equal_steps,
    fixed_steps_for,
    integrate,
    integrate_sensitivities,
)

__all__ = [
    "FRAME_INTEGRALS",
    "FRAME_STARTS",
    "SOLVERS",
    "FrameMeasures",
    "Simulation",
    "SimulationSettings",
    "boom_torque_along",
    "check_frame_start",
    "diffrax_solver",
    "equal_step_settings",
    "equal_steps",
    "fixed_steps_for",
    "frame_field",
    "frame_initial_angle",
    "frame_measures",
    "frame_rates",
    "integrate_frame",
    "simulate",
]

#: Values of `frame_start`: the frame starts at rest at $\varphi_0$ ("zero", the paper) or at its
#: static equilibrium under the holding torque ("equilibrium").
FRAME_STARTS = ("zero", "equilibrium")
#: The running integrals `frame_measures` can carry as extra states.
FRAME_INTEGRALS = ("deflection", "rod_force")


def check_frame_start(frame_start: str) -> str:
    """`frame_start` if it is one of `FRAME_STARTS`, else `ParameterError`."""
    if frame_start not in FRAME_STARTS:
        raise ParameterError(f"frame_start must be one of {FRAME_STARTS}, got {frame_start!r}.")
    return frame_start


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
    if check_frame_start(frame_start) == "zero":
        return params.frame_rest_angle * jnp.ones_like(jnp.asarray(alpha_start, dtype=float))
    return static_frame_angle(params, alpha_start)


def frame_rates(params: BoomParameters, phi, phi_dot, torque):
    """$(\\dot\\varphi, \\ddot\\varphi)$ of (2b) driven by the torque $M$: the frame's vector
    field, the one every simulation of the frame uses."""
    return phi_dot, frame_acceleration(params, phi, torque)


def frame_field(torque_fn):
    """The vector field `field(t, (phi, phi_dot), params)` of (2b) driven by `torque_fn(t)`."""

    def field(t, y, params):
        return frame_rates(params, *y, torque_fn(t))

    return field


def integrate_frame(
    params: BoomParameters,
    torque_fn,
    y0,
    t0,
    t1,
    ts,
    settings: SimulationSettings = SimulationSettings(),
    tolerance_scale=None,
    forward: bool = False,
):
    """Integrate (2b) driven by the torque `torque_fn(t)` from `y0 = (phi, phi_dot)`
    (`tolerance_scale`, `forward`: see `integrate`).

    Returns diffrax's `Solution` (with `throw=False`: check `sol.result`).
    """
    return integrate(
        frame_field(torque_fn),
        y0,
        t0,
        t1,
        settings,
        args=params,
        ts=ts,
        tolerance_scale=tolerance_scale,
        forward=forward,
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
    tolerance_scale=None,
    forward: bool = False,
) -> Simulation:
    """Simulate both equations in boom-angle mode on `n_save` equally spaced times in [0, T].

    With `hold` $H > 0$ (s) the simulation continues on $(T, T + H]$ (`n_hold` more equally
    spaced times) with the boom held at $\\alpha_T$ by the static torque $S\\cos\\alpha_T$.
    `tolerance_scale` (an array, `None`: 1) multiplies the adaptive controller's tolerances:
    a tighter twin of a simulation on the same grid estimates its error. `forward`: diffrax's
    `ForwardMode` adjoint, for forward-mode derivatives (`jax.jvp`, `jax.jacfwd`; e.g. with
    respect to the parameters) instead of reverse mode.

    Jitted (`frame_start`, `n_save`, `settings`, `hold`, `n_hold` and `forward` are static);
    `vmap`/`grad`-friendly. It does not raise on solver failure (so that it can run under
    `vmap`); call `check_simulation` on the result outside of `jit` for a clear error.
    """
    duration = motion.duration
    ts = jnp.linspace(0.0, 1.0, n_save) * duration
    phi_start = frame_initial_angle(params, motion(0.0), frame_start)
    y0 = (phi_start, jnp.zeros_like(phi_start))
    torque_fn = boom_torque_along(params, motion)
    sol = integrate_frame(
        params, torque_fn, y0, 0.0, duration, ts, settings, tolerance_scale, forward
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
            tolerance_scale,
            forward,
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
    - `phi`, `phi_dot`: $\\varphi$ (rad) and $\\dot\\varphi$ (rad/s) on that grid (its two ends
      for `end_only`), with the same derivatives as the rest;
    - `succeeded`: whether diffrax succeeded.
    """

    phi_end: jax.Array
    phi_dot_end: jax.Array
    mean_square_deflection: jax.Array
    mean_square_rod_force: jax.Array
    rod_force: jax.Array
    phi: jax.Array
    phi_dot: jax.Array
    succeeded: jax.Array


class _MeasureSpec(eqx.Module):
    """What `frame_measures` integrates and saves (static, hashable)."""

    degree: int = eqx.field(static=True)
    frame_start: str = eqx.field(static=True)
    n_grid: int = eqx.field(static=True)
    settings: SimulationSettings = eqx.field(static=True)
    iterations: int = eqx.field(static=True)
    integrals: tuple = eqx.field(static=True)


def _measure_field(spec: _MeasureSpec, params: BoomParameters, duration):
    """The vector field of (2b) with the running integrals of `spec.integrals`, as a function
    of the motion's stage evaluator `curve` (its parameters for the sensitivities)."""

    def field(t, y, curve):
        phi, phi_dot = y[0], y[1]
        alpha, alpha_ddot = _angle_and_acceleration(curve, t)
        torque = boom_torque(params, alpha, alpha_ddot)
        rates = list(frame_rates(params, phi, phi_dot, torque))
        for name in spec.integrals:
            if name == "deflection":
                eq = static_frame_angle(params, alpha, iterations=spec.iterations)
                rates.append((phi - eq) ** 2 / duration)
            else:
                rates.append(rod_force(params, torque, alpha - phi) ** 2 / duration)
        return tuple(rates)

    return field


def _measure_initial(spec: _MeasureSpec, params: BoomParameters):
    def initial(curve):
        phi_start = frame_initial_angle(params, curve(0.0), spec.frame_start)
        zero = jnp.zeros_like(phi_start)
        return (phi_start, zero, *(zero for _ in spec.integrals))

    return initial


def _measure_outputs(ys, ok):
    """(phi and phi_dot on the grid, the integrals at T, success as 1.0/0.0)."""
    phi, phi_dot, *integrals = ys
    if integrals:
        values = jnp.stack([q[-1] for q in integrals])
    else:
        values = jnp.zeros((0, *phi.shape[1:]), phi.dtype)
    return phi, phi_dot, values, jnp.where(ok, 1.0, 0.0).astype(phi.dtype)


def _grid(spec: _MeasureSpec, duration):
    """The even grid of `spec.n_grid` times, or `None` for its two ends (saved without
    interpolation)."""
    return None if spec.n_grid == 2 else jnp.linspace(0.0, 1.0, spec.n_grid) * duration


def _looped(spec: _MeasureSpec) -> bool:
    """Whether the plain simulation runs the stages in a loop: yes with running integrals or
    a grid (a larger field), no for the end state alone (two states, small unrolled). The
    sensitivities always do: unrolled, their variational field compiles for many seconds."""
    return bool(spec.integrals) or spec.n_grid > 2


def _measures_plain(spec: _MeasureSpec, motion, params, forward: bool):
    """The measures' simulation without sensitivities (any motion), by the same looped solver
    as the sensitivities (the same values as their integration, and a small program)."""
    duration = motion.duration
    curve = _stage_evaluator(motion)
    field = _measure_field(spec, params, duration)
    y0 = _measure_initial(spec, params)(curve)
    sol = integrate(
        field,
        y0,
        0.0,
        duration,
        spec.settings,
        args=curve,
        ts=_grid(spec, duration),
        forward=forward,
        looped=_looped(spec),
        save_start=True,
    )
    return _measure_outputs(sol.ys, sol.result == diffrax.RESULTS.successful)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _measures_of_spline(spec: _MeasureSpec, coefficients, duration, params):
    """`_measures_plain` of the spline with these control points, with derivatives from the
    forward sensitivities over the control points (the rule below)."""
    motion = BoomMotion(coefficients, duration, spec.degree)
    return _measures_plain(spec, motion, params, forward=True)


def _instantiate(tangent, primal):
    if isinstance(tangent, jax.custom_derivatives.SymbolicZero):
        return jnp.zeros_like(primal)
    return tangent


def _measures_of_spline_jvp(spec: _MeasureSpec, primals, tangents):
    coefficients, duration, params = primals
    d_coefficients, d_duration, d_params = tangents
    motion = BoomMotion(coefficients, duration, spec.degree)
    curve = motion.piecewise()
    # every control point a direction: the Taylor form is linear in the control points
    matrix = jnp.asarray(_bspline.taylor_matrix(motion.n_control, motion.degree))
    directions = PiecewiseMotion(
        jnp.moveaxis(matrix, -1, 0).astype(coefficients.dtype),
        jnp.zeros((motion.n_control,), jnp.result_type(duration)),
    )
    sol = integrate_sensitivities(
        _measure_field(spec, params, duration),
        _measure_initial(spec, params),
        curve,
        directions,
        0.0,
        duration,
        spec.settings,
        ts=_grid(spec, duration),
        save_start=True,
    )
    (y, s), ok = sol.ys, sol.result == diffrax.RESULTS.successful
    outputs = _measure_outputs(y, ok)
    jacobian = _measure_outputs(s, ok)[:3]  # each with the control points' axis last but one
    zero = isinstance(d_coefficients, jax.custom_derivatives.SymbolicZero)
    dc = jnp.zeros_like(coefficients) if zero else d_coefficients
    phi_j, phi_dot_j, values_j = jacobian
    tangent = (
        jnp.einsum("tj,j->t", phi_j, dc),
        jnp.einsum("tj,j->t", phi_dot_j, dc),
        jnp.einsum("...j,j->...", values_j, dc),
        jnp.zeros_like(outputs[3]),
    )
    others = jax.tree.leaves(
        (d_duration, d_params), is_leaf=lambda x: isinstance(x, jax.custom_derivatives.SymbolicZero)
    )
    if not all(isinstance(x, jax.custom_derivatives.SymbolicZero) for x in others):
        # a design sensitivity: forward mode through the same simulation
        d_duration = _instantiate(d_duration, duration)
        d_params = jax.tree.map(
            _instantiate,
            d_params,
            params,
            is_leaf=lambda x: isinstance(x, jax.custom_derivatives.SymbolicZero),
        )

        def of_design(duration, params):
            motion = BoomMotion(coefficients, duration, spec.degree)
            return _measures_plain(spec, motion, params, forward=True)

        _, extra = jax.jvp(of_design, (duration, params), (d_duration, d_params))
        tangent = jax.tree.map(jnp.add, tangent, extra)
    return outputs, tangent


_measures_of_spline.defjvp(_measures_of_spline_jvp, symbolic_zeros=True)


def frame_measures(
    params: BoomParameters,
    motion: BoomMotion,
    *,
    frame_start: str = "zero",
    n_grid: int = 201,
    settings: SimulationSettings = SimulationSettings(),
    equilibrium_iterations: int = EQUILIBRIUM_ITERATIONS,
    end_only: bool = False,
    integrals: tuple[str, ...] = FRAME_INTEGRALS,
) -> FrameMeasures:
    """Integrate (2b) with the running integrals of $(\\varphi - \\varphi_{eq}(\\alpha))^2$ and
    $F_1^2$ as more states (see the module's docstring). Not jitted (it is called inside
    the optimizer's loss). Differentiable in forward and reverse mode: for a `BoomMotion` by
    forward sensitivities over its control points (one integration gives the whole Jacobian),
    for any other motion through diffrax's `RecursiveCheckpointAdjoint`.

    `integrals`: which running integrals to carry (`FRAME_INTEGRALS`; those left out are
    NaN): fewer states where a criterion needs fewer. `n_grid`: times of the even grid that
    `rod_force` is saved on (at least 2).

    `end_only`: integrate $(\\varphi, \\dot\\varphi)$ alone and save only the end state, for
    a criterion that needs nothing else (the residual vibration): a much smaller integration. The
    mean squares are then NaN and `rod_force` is empty.

    `equilibrium_iterations`: Newton steps of `jboom.static_frame_angle` for
    $\\varphi_{eq}(\\alpha(t))$ at every stage of the solver (its default: round-off for every
    admissible stiffness).
    """
    check_frame_start(frame_start)
    unknown = sorted(set(integrals) - set(FRAME_INTEGRALS))
    if unknown:
        raise ParameterError(f"unknown integral(s) {unknown}; valid are {FRAME_INTEGRALS}.")
    if not (isinstance(n_grid, int) and n_grid >= 2):
        raise ParameterError(f"n_grid must be an integer >= 2, got {n_grid!r}.")
    duration = motion.duration
    if end_only and settings.solver == "duhamel":
        phi_start = frame_initial_angle(params, motion(0.0), frame_start)
        phi_end, phi_dot_end, succeeded = frame_end_state(params, motion, phi_start, settings)
        nan = jnp.full_like(phi_start, jnp.nan)
        return FrameMeasures(
            phi_end=phi_end,
            phi_dot_end=phi_dot_end,
            mean_square_deflection=nan,
            mean_square_rod_force=nan,
            rod_force=jnp.zeros((0,), phi_start.dtype),
            phi=jnp.stack([phi_start, phi_end]),
            phi_dot=jnp.stack([jnp.zeros_like(phi_dot_end), phi_dot_end]),
            succeeded=succeeded,
        )
    if end_only:
        integrals, n_grid = (), 2
    kept = tuple(name for name in FRAME_INTEGRALS if name in integrals)
    spec = _MeasureSpec(
        degree=getattr(motion, "degree", 0),
        frame_start=frame_start,
        n_grid=n_grid,
        settings=settings,
        iterations=equilibrium_iterations,
        integrals=kept,
    )
    if isinstance(motion, BoomMotion):
        outputs = _measures_of_spline(spec, motion.coefficients, duration, params)
    else:
        outputs = _measures_plain(spec, motion, params, forward=False)
    phi, phi_dot, values, ok = outputs
    phi_dot_end = phi_dot[-1]
    squares = dict(zip(kept, values, strict=True))
    nan = jnp.full_like(phi_dot_end, jnp.nan)
    ts = jnp.linspace(0.0, 1.0, n_grid) * duration
    alpha = motion(ts, 0)
    torque = boom_torque(params, alpha, motion(ts, 2))
    force = rod_force(params, torque, alpha - phi)
    return FrameMeasures(
        phi_end=phi[-1],
        phi_dot_end=phi_dot_end,
        mean_square_deflection=squares.get("deflection", nan),
        mean_square_rod_force=squares.get("rod_force", nan),
        rod_force=force[:0] if end_only else force,
        phi=phi,
        phi_dot=phi_dot,
        succeeded=ok > 0.5,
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
