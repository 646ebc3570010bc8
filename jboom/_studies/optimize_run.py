"""One `jboom optimize` run: optimize, simulate both equations, check, summarise."""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math

import jax
import numpy as np

from .._criteria.constraints import check_feasible
from .._errors import (
    GeometryError,
    OptimizationError,
    ParameterError,
    SimulationError,
    format_value,
)
from .._model.dynamics import check_geometry, frame_natural_frequency
from .._motion.trajectory import BoomMotion
from .._optim.minimize import Status
from .._problems.boom import OptimizationResult, optimize_motion
from .._problems.problem import Problem
from .._simulation.frame import (
    Simulation,
    SimulationSettings,
    check_simulation,
    fixed_steps_for,
    simulate,
)
from .._simulation.measures import Measures, measure, save_points_for
from . import refine

__all__ = ["OptimizeRun", "optimize"]


@dataclasses.dataclass(frozen=True)
class OptimizeRun:
    """The outcome of one run: the optimizer's result, the simulation on a fine grid, and the
    JSON summary."""

    config: Problem
    result: OptimizationResult
    simulation: Simulation
    summary: dict
    command: BoomMotion | None = None  # cylinder mode: the command psi(t) as a spline

    def arrays(self) -> dict[str, np.ndarray]:
        sim = self.simulation
        fields = ("t", "alpha", "alpha_dot", "alpha_ddot", "psi", "phi", "phi_dot", "torque")
        arrays = {name: np.asarray(getattr(sim, name)) for name in fields}
        arrays["rod_force"] = np.asarray(sim.rod_force)
        arrays["control_points"] = np.asarray(self.result.motion.coefficients)
        iterations = int(self.result.iterations)
        arrays["history_criterion"] = np.asarray(self.result.history)[: iterations + 1]
        arrays["history_decrement"] = np.asarray(self.result.decrement_history)[: iterations + 1]
        if self.command is not None:
            arrays["command_control_points"] = np.asarray(self.command.coefficients)
        return arrays


def _criterion_name(config: Problem) -> str:
    """`rms_torque` (eq. 5), `torque_rate` (the comprehensive criterion) or `weighted`."""
    if any(w != 0 for name, w in config.weights.items() if name != "torque"):
        return "weighted"
    if config.weights.get("torque", 1.0) != 1.0:
        return "weighted"
    return "torque_rate" if config.rate_weight > 0 else "rms_torque"


#: Adaptive Dopri8 steps per period of the frame that the step limit of a run's simulation
#: allows: the default tolerances take fewer than half as many.
STEP_LIMIT_PER_PERIOD = 40


def step_limit(params, duration) -> int:
    """The step limit of a run's simulation, sized from the problem: `STEP_LIMIT_PER_PERIOD`
    steps per period of the frame over `duration` (`jboom.fixed_steps_for`), and at least
    `SimulationSettings`' default, so that a stiff base simulates as in `jboom sweep`."""
    periods = fixed_steps_for(params, duration, STEP_LIMIT_PER_PERIOD)
    return max(SimulationSettings().max_steps, periods)


def _check_run_simulation(simulation, settings, config: Problem) -> None:
    """`check_simulation`, with advice that names the options of a run where the step limit
    is reached (the limit itself is sized from the problem, `step_limit`)."""
    if not bool(simulation.succeeded) and int(simulation.num_steps) >= settings.max_steps:
        raise SimulationError(
            f"the frame simulation of the optimum reached its step limit of "
            f"{settings.max_steps} steps ({STEP_LIMIT_PER_PERIOD} per period of the frame over "
            f"{config.duration:g} s): the frame's response is not resolved. Shorten the move "
            "(--duration) or soften the base (--stiffness); a motion that drives psi towards "
            "0 or 180 deg (eq. 3) can cause it too: try --monotone."
        )
    check_simulation(simulation, settings)


def _singular_time(simulation, margin: float = 1e-6) -> int | None:
    """The index of the time where $\\psi$ comes nearest the singularities of eq. (3), if it
    leaves the range the cylinder can drive there ($\\sin\\psi \\le$ `margin`) while its ends
    are in it; else `None`."""
    sin_psi = np.sin(simulation.psi)
    i = int(np.argmin(sin_psi))
    if sin_psi[i] <= margin and np.all(sin_psi[[0, -1]] > margin):
        return i
    return None


def _leaves_range(simulation, i: int, what: str = "the optimal motion") -> GeometryError:
    """The error of a motion whose $\\psi$ leaves the cylinder's range at index `i`, with
    the options that keep the motion in range."""
    return GeometryError(
        f"eq. (3) is singular: the relative angle psi reaches "
        f"{format_value(np.rad2deg(simulation.psi[i]), 'deg')} at "
        f"t = {format_value(simulation.t[i], 's')}: {what} leaves the range "
        "the cylinder can drive, although its end angles are in it. Shorten the move "
        "(--duration), keep alpha between its end angles (--monotone), or bound the "
        "motion (--max-speed, --max-torque)."
    )


def _check_run_geometry(params, simulation) -> None:
    """`check_geometry` along the simulated optimum; where $\\psi$ leaves the range the
    cylinder can drive while its ends are in it (`_singular_time`), the advice names the
    options that keep the motion in range."""
    i = _singular_time(simulation)
    if i is not None:
        raise _leaves_range(simulation, i)
    check_geometry(params, simulation.psi, simulation.t, lengths=simulation.cylinder_length)


def _check_level_geometry(check: refine.Check, sims) -> None:
    """Raise `_leaves_range` where the optimum of a level and that of its check both leave
    the cylinder's range: the optima of finer levels converge to theirs, so the run would
    end in the same error after solving them."""
    coarse, fine = sims[:2]
    i = _singular_time(coarse)
    if i is not None and _singular_time(fine) is not None:
        what = (
            f"the optimal motion with {check.n_control} control points (and that of its "
            f"check with {check.check_n_control})"
        )
        raise _leaves_range(coarse, i, what)


def _refinement(params, duration, n_save: int) -> int:
    """The integer factor by which the saved grid of `n_save` points is refined for `measure`
    (`save_points_for`): the written arrays are every such point of the finer grid."""
    needed = save_points_for(params, duration)
    return max(1, math.ceil((needed - 1) / (n_save - 1)))


def _every(simulation: Simulation, factor: int) -> Simulation:
    """Every `factor`-th time of a simulation held in NumPy arrays."""
    return jax.tree.map(lambda x: x[::factor] if np.ndim(x) == 1 else x, simulation)


class _Solver:
    """The solves of one run at a number of control points, each warm-started from a motion
    (`jboom._studies.refine.free_start`), with the run's problem fixed."""

    def __init__(self, config: Problem, params, manoeuvre, criterion, constraints):
        self.config, self.params, self.manoeuvre = config, params, manoeuvre
        self.criterion, self.constraints = criterion, constraints

    def __call__(self, n_control: int, start: BoomMotion | None) -> OptimizationResult:
        """The converged optimum with `n_control` points; raises `OptimizationError`."""
        config = self.config
        space = config.space(n_control)
        result = self.solve(space, None if start is None else refine.free_start(space, start))
        jax.block_until_ready(result)
        if int(result.status) != Status.CONVERGED:
            raise OptimizationError(
                f"the optimizer did not converge in {config.max_iterations} iterations with "
                f"{n_control} control points (status {Status(int(result.status)).name}, "
                f"Newton decrement {float(result.decrement):.3g} > gtol "
                f"{config.effective_gtol():g}). Raise --max-iterations, or loosen --gtol."
            )
        return result

    def solve(self, space, initial_free):
        return optimize_motion(
            self.params,
            self.manoeuvre,
            space,
            self.criterion,
            self.config.minimize_settings(),
            initial_free,
            constraints=self.constraints,
            frame_start=self.config.frame_start,
        )

    def compile_check(self, n_fine: int, n_save: int, settings) -> None:
        """Compile the simulations of the first level and its check (`n_fine` points) by
        running them once on stand-in motions. Started in a thread while the optimizer
        compiles its two solves: XLA releases the GIL while it compiles, so a cold run
        compiles on two cores at once. Whatever goes wrong here is repeated, and reported,
        by the real call."""
        n_coarse = _first_count(self.config)
        args = (self.config.frame_start, n_save, settings)
        refine.compile_level(
            self.params, self.manoeuvre, n_coarse, n_fine, self.config.degree, *args
        )


def _first_count(config: Problem) -> int:
    """The first level's control points: the given `n_control`, else `config.space()`'s, or
    fewer where its check would exceed `max_n_control` (but at least the smallest the spline
    space allows)."""
    n = config.space().n_control
    if config.n_control is not None:
        return n
    smallest = max(config.degree + 1, 2 * config.space().n_fixed + 1)
    return max(min(n, (config.max_n_control - config.degree) // 2 + config.degree), smallest)


def _choose_level(config: Problem, solver: _Solver, n_save: int, settings, ahead=None):
    """The level of `jboom._studies.refine`'s rule: `(result, checks, simulations)` of the
    reported level (`checks`: the `refine.Check` of each level tried, the reported one
    last; `simulations` from `refine.simulate_level`). A level whose optimum and check both
    leave the cylinder's range ends the run (`_check_level_geometry`) before finer levels
    are solved."""
    params, degree = solver.params, config.degree
    fixed = config.n_control is not None
    n = _first_count(config)
    coarse = solver(n, None)
    q_criterion, q_curves = refine.prior_orders(degree, config.rate_weight > 0)
    limit = (config.max_n_control - degree) // 2  # knot intervals whose check fits the cap
    previous, levels = None, []
    while True:
        fine = solver(refine.refined_count(n, degree), coarse.motion)
        if ahead is not None:
            ahead.exception()  # wait; a failure there shows again below, with a clear error
            ahead = None
        sims = refine.simulate_level(
            params, coarse.motion, fine.motion, config.frame_start, n_save, settings
        )
        check = refine.check_level(coarse, fine, sims)
        levels.append(check)
        _check_level_geometry(check, sims)
        criterion_ok, curves_ok = check.meets(config.rtol, config.curve_rtol)
        if fixed or (criterion_ok and curves_ok):
            return coarse, levels, sims
        intervals = n - degree
        criterion = {"criterion": (check.criterion, config.rtol, q_criterion)}
        curves = {c: (e, config.curve_rtol, q_curves) for c, e in check.curves.items()}
        wanted = 0
        if not criterion_ok:
            if intervals >= limit:
                advice = _residual_advice(config, params)
                raise refine.refinement_failed(check, config.rtol, config.max_n_control, advice)
            wanted = min(refine.next_intervals(intervals, criterion, previous), limit)
        if not curves_ok:  # pursued where the prediction reaches curve_rtol below the cap
            for_curves = refine.next_intervals(intervals, curves, previous)
            wanted = max(wanted, for_curves if for_curves <= limit else 0)
        if wanted == 0:
            return coarse, levels, sims
        previous = {name: (intervals, e[0]) for name, e in {**criterion, **curves}.items()}
        n_next = wanted + degree
        coarse = fine if n_next == fine.motion.n_control else solver(n_next, fine.motion)
        n = n_next


def _residual_advice(config: Problem, params) -> str:
    """For a criterion with a `residual` term, where its knot intervals cannot come down to
    the frame's period: the advice of a criterion that does not converge in `n_control`.
    The undamped frame rings through the rest of the move after the boom's motion excites
    it, and cancelling that vibration by $T$ takes a motion shaped on the frame's time
    scale, which a spline resolves with knot intervals of the order of its period."""
    if config.weights.get("residual", 0.0) <= 0:
        return ""
    period = 2 * math.pi / float(frame_natural_frequency(params, "boom"))
    intervals = math.ceil(config.duration / period)
    cap = (config.max_n_control - config.degree) // 2  # the finest level's knot intervals
    if intervals <= cap:
        return ""
    return (
        f"The residual term needs knot intervals of the order of the frame's period "
        f"({period:.3g} s): about {intervals} over T = {config.duration:g} s, more than the "
        f"{cap} that max_n_control = {config.max_n_control} allows. Shorten the move "
        f"(--duration; about {cap * period:.2g} s at most), "
        "or weigh the residual less (--weight residual=W)."
    )


def optimize(config: Problem | None = None) -> OptimizeRun:
    """Solve `config` (a `jboom.Problem`; default: the paper's case) as `jboom optimize` does:
    optimize the motion (boom or cylinder mode, with its criterion and constraints) with the
    number of control points chosen from `config.rtol` (or the given `n_control`, checked;
    `jboom._studies.refine`), simulate both equations of motion on a grid fine enough for
    `jboom.measure`, check the result and summarise it.

    **Returns:** an `OptimizeRun`: `result` (the optimizer's `OptimizationResult`),
    `simulation` (the time histories), `summary` (the JSON summary of `jboom optimize --json`:
    criterion, RMS and peak torque, the extremes of the continuous solution, the residual
    amplitude, convergence, the control points used and the estimated errors) and `arrays()`
    (what `arrays.npz` holds).

    Raises a `jboom.JboomError` naming the value and the fix on bad input, a failed solve, or
    an error estimate above the tolerance that the rule cannot meet.
    """
    config = Problem() if config is None else config
    if config.n_save < 2:
        raise ParameterError(
            f"n_save must be >= 2 for jboom optimize (its arrays and figures), got {config.n_save}."
        )
    if config.mode == "cylinder":
        return _run_cylinder(config)
    params = config.parameters()
    criterion = config.criterion()
    manoeuvre = config.manoeuvre()
    constraints = config.constraints()
    if constraints is not None:  # infeasible bounds fail now, before anything compiles
        check_feasible(params, manoeuvre, constraints)
    # diffrax's own Dopri8 (the same method as the default unrolled one, to round-off): the
    # simulations run once, and their program compiles faster.
    settings = refine.simulation_settings(config.rtol, step_limit(params, config.duration))
    factor = _refinement(params, config.duration, config.n_save)
    n_fine = (config.n_save - 1) * factor + 1
    solver = _Solver(config, params, manoeuvre, criterion, constraints)
    first = refine.refined_count(_first_count(config), config.degree)
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        ahead = pool.submit(solver.compile_check, first, n_fine, settings)
        result, levels, sims = _choose_level(config, solver, n_fine, settings, ahead)
    check = levels[-1]
    simulation, _, tight, measures = sims
    for lane in sims[:3]:
        _check_run_simulation(lane, settings, config)
    if check.simulation > config.rtol:
        raise refine.simulation_failed(check, config.rtol)
    _check_run_geometry(params, simulation)
    simulation = _every(simulation, factor)
    summary = _summary(
        config,
        criterion,
        measures,
        criterion_value=float(result.criterion),
        residual=float(measures.residual_amplitude),
        iterations=int(result.iterations),
        decrement=None if result.violation is not None else float(result.decrement),
    )
    summary.update(_accuracy_summary(config, levels))
    summary["units"].update(
        discretisation_error="relative (the criterion's, estimated by the check solve with "
        "check_n_control points; docs/accuracy.md)",
        trajectory_errors="fractions of each curve's peak (alpha, torque, phi, rod_force)",
        simulation_error="fraction of phi's range (the frame integration's)",
    )
    if result.violation is not None:
        summary.update(_constraint_summary(config, result))
    return OptimizeRun(config, result, simulation, summary)


def _accuracy_summary(config: Problem, levels: list[refine.Check]) -> dict:
    """The control points used, the estimated relative errors (`jboom._studies.refine`) and
    the levels tried (control points, check, criterion and largest curve estimates)."""
    check = levels[-1]
    _, curves_ok = check.meets(config.rtol, config.curve_rtol)
    return {
        "n_control": check.n_control,
        "n_control_choice": "fixed" if config.n_control is not None else "auto",
        "check_n_control": check.check_n_control,
        "rtol": config.rtol,
        "curve_rtol": config.curve_rtol,
        "discretisation_error": check.criterion,
        "trajectory_errors": dict(check.curves),
        "trajectories_within_tolerance": bool(curves_ok),
        "simulation_error": check.simulation,
        "max_n_control": config.max_n_control,
        "levels": [
            {
                "n_control": c.n_control,
                "check_n_control": c.check_n_control,
                "discretisation_error": c.criterion,
                "trajectory_error": max(c.curves.values()),
            }
            for c in levels
        ],
    }


def _constraint_summary(config: Problem, result: OptimizationResult) -> dict:
    """The constraints, their remaining violations (degrees for angles) and whether they are
    satisfied (`optimize_motion` raises when they are not, so a written result always is)."""
    v = jax.tree.map(np.asarray, result.violation)
    return {
        "constraints": {
            "zero_residual": bool(config.zero_residual),
            "max_speed": config.max_speed,
            "max_torque": config.max_torque,
            "max_rod_force": config.max_rod_force,
        },
        "constraint_method": config.constraints().resolved_method(config.criterion()),
        "violation": {
            "residual_amplitude": float(np.rad2deg(v.residual_amplitude)),
            "residual_relative": float(v.residual_relative),
            "speed": float(np.rad2deg(v.speed_fine)),
            "torque": float(v.torque_fine),
            "rod_force": float(v.rod_force_fine),
            "scaled": float(v.scaled),
        },
        "constraints_satisfied": bool(result.converged),
        "outer_iterations": int(result.outer_iterations),
    }


def _summary(config, criterion, measures: Measures, *, criterion_value, residual, **run) -> dict:
    """The JSON summary's keys common to both modes (`measures` of the boom's motion, in
    NumPy; `residual` in rad); `run` holds the iteration counts."""

    def deg(value):
        return float(np.rad2deg(value))

    return {
        "rms_torque": float(measures.rms_torque),
        "rms_torque_rate": float(measures.rms_torque_rate),
        "peak_torque": float(measures.peak_torque),
        "criterion": float(criterion_value),
        "criterion_name": _criterion_name(config),
        "weights": {name: float(w) for name, w in criterion.weights.items()},
        "rate_weight": float(config.rate_weight),
        "ends": config.ends,
        "monotone": bool(config.monotone),
        "overshoot": deg(measures.overshoot),
        "psi_reversal": deg(measures.psi_reversal),
        "residual_amplitude": deg(residual),
        "duration": float(config.duration),
        "converged": True,
        **run,
        "alpha_min": deg(measures.alpha_min),
        "alpha_max": deg(measures.alpha_max),
        "phi_min": deg(measures.phi_min),
        "phi_max": deg(measures.phi_max),
        "psi_min": deg(measures.psi_min),
        "psi_max": deg(measures.psi_max),
        "peak_rod_force": float(measures.peak_rod_force),
        "rms_rod_force": float(measures.rms_rod_force),
        "frame_start": config.frame_start,
        "mode": config.mode,
        "units": {
            "rms_torque": "N m",
            "rms_torque_rate": "N m/s",
            "criterion": "N m (S sqrt(loss), an equivalent torque)",
            "rate_weight": "s",
            "residual_amplitude": "deg",
            "peak_torque": "N m",
            "duration": "s",
            "alpha_min": "deg",
            "overshoot": "deg (how far alpha passes its end angles; 0 = never)",
            "psi_reversal": "deg (the largest backward travel of psi, the cylinder, against "
            "the move; monotone makes alpha monotone, not psi)",
            "phi_min": "deg",
            "peak_rod_force": "N",
            "constraints": "max_speed deg/s, max_torque N m, max_rod_force N",
            "violation": "residual_amplitude deg (residual_relative in static deflections "
            "S/(c l2^2)); speed deg/s, torque N m, rod_force N: excess over the bound on a "
            "grid ten times finer than the constraint grid; scaled: the solver's measure",
        },
    }


def _run_cylinder(config: Problem) -> OptimizeRun:
    """Cylinder mode (`jboom.optimize_cylinder_motion`): the arrays' `psi` is the command
    $\\psi = \\alpha - \\varphi$ of the optimum, `residual_amplitude` the frame's vibration once
    the cylinder holds $\\psi(T)$ (from the coupled simulation of the command), and the summary
    adds the terminal violation of the solve and the command's round trip."""
    from .._problems.cylinder import optimize_cylinder_motion

    params = config.parameters()
    criterion = config.criterion()
    result = optimize_cylinder_motion(
        params,
        config.manoeuvre(),
        config.space(),
        criterion,
        constraints=config.constraints(),
        n_save=config.n_save,
    )
    boom = result.boom
    # the measures of the boom's motion (its frame from equilibrium: the cylinder-mode start)
    fine = simulate(
        params,
        result.motion,
        frame_start="equilibrium",
        n_save=save_points_for(params, result.motion.duration),
    )
    measures = measure(params, result.motion, fine.t, fine.phi, fine.phi_dot)
    simulation, check, measures = jax.tree.map(
        np.asarray, (result.simulation, result.check, measures)
    )
    check_geometry(params, simulation.psi, simulation.t, lengths=simulation.cylinder_length)
    summary = _summary(
        config,
        criterion,
        measures,
        criterion_value=float(result.criterion),
        residual=float(check.residual_amplitude),
        iterations=int(boom.iterations),
        outer_iterations=int(boom.outer_iterations),
        decrement=None,
    )
    summary.update(
        n_control=int(result.motion.n_control),
        terminal_violation=float(result.violation),
        terminal_residual_amplitude=float(np.rad2deg(float(result.residual_amplitude))),
        alpha_end_error=float(np.rad2deg(float(check.alpha_end_error))),
        command_control_points=int(result.psi.n_control),
        command_error=float(np.rad2deg(float(result.command_error))),
        command_torque_error=float(result.torque_error),
    )
    summary["units"].update(
        residual_amplitude="deg (cylinder mode: the frame with the cylinder holding psi(T))",
        terminal_violation="A_res / (S/(c l2^2)) of the solve's terminal condition",
        terminal_residual_amplitude="deg",
        alpha_end_error="deg (the command run open-loop: alpha(T) - alpha_T)",
        command_error="deg (max |psi spline - (alpha - phi)|)",
        command_torque_error="N m (max |M| difference, the command run open-loop)",
    )
    return OptimizeRun(config, boom, simulation, summary, command=result.psi)
