"""One `jboom optimize` run: optimise, simulate both equations, check, summarise."""

from __future__ import annotations

import concurrent.futures
import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._criteria.constraints import check_feasible
from .._criteria.criteria import mean_square_torque, mean_square_torque_rate, residual_amplitude
from .._errors import OptimisationError, ParameterError
from .._model.dynamics import check_geometry
from .._motion.trajectory import BoomMotion
from .._optim.minimise import Status
from .._problems.boom import OptimisationResult, optimise_motion
from .._problems.problem import Problem
from .._simulation.frame import Simulation, SimulationSettings, check_simulation, simulate

__all__ = ["OptimizeRun", "run_optimize"]


@dataclasses.dataclass(frozen=True)
class OptimizeRun:
    """The outcome of one run: the optimiser's result, the simulation on a fine grid, and the
    JSON summary."""

    config: Problem
    result: OptimisationResult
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


def _rms(values, t):
    return float(np.sqrt(np.trapezoid(np.asarray(values) ** 2, np.asarray(t)) / float(t[-1])))


def _overshoot(alpha, alpha_start: float, alpha_end: float) -> float:
    """How far (deg) the sampled motion passes beyond its end angles, in either direction:
    $\\max(\\max_t \\alpha - \\max(\\alpha_0, \\alpha_T),\\ \\min(\\alpha_0, \\alpha_T) - \\min_t\\alpha, 0)$."""
    alpha = np.rad2deg(np.asarray(alpha))
    high, low = max(alpha_start, alpha_end), min(alpha_start, alpha_end)
    return float(max(np.max(alpha) - high, low - np.min(alpha), 0.0))


def _reversal(values, start: float, end: float) -> float:
    """The largest retreat (deg) of sampled angles against the direction of the move from
    `start` to `end`: $\\max_t \\max_{t' \\le t} \\sigma(v(t') - v(t))$, $\\sigma = \\mathrm{sign}(end -
    start)$; 0 when they never move backwards."""
    forward = np.sign(end - start) * np.rad2deg(np.asarray(values))
    return float(np.max(np.maximum.accumulate(forward) - forward))


def _criterion_name(config: Problem) -> str:
    """`rms_torque` (eq. 5), `torque_rate` (the comprehensive criterion) or `weighted`."""
    if any(w != 0 for name, w in config.weights.items() if name != "torque"):
        return "weighted"
    if config.weights.get("torque", 1.0) != 1.0:
        return "weighted"
    return "torque_rate" if config.rate_weight > 0 else "rms_torque"


@eqx.filter_jit
def _measures(params, motion, simulation):
    """RMS torque, RMS torque rate and residual amplitude (rad), in one compiled call (eager
    evaluation would compile each small operation separately, seconds in a cold process)."""
    residual = residual_amplitude(
        params, motion(motion.duration), simulation.phi[-1], simulation.phi_dot[-1]
    )
    rms = jnp.sqrt(mean_square_torque(params, motion))
    return rms, jnp.sqrt(mean_square_torque_rate(params, motion)), residual


def _simulate_and_measure(params, motion, config: Problem, settings: SimulationSettings):
    simulation = simulate(
        params, motion, frame_start=config.frame_start, n_save=config.n_save, settings=settings
    )
    return simulation, _measures(params, motion, simulation)


def _compile_ahead(params, manoeuvre, space, config: Problem, settings):
    """Run the simulation and the measures once on a stand-in motion of the optimum's shape
    (a linear ramp of control points, built in NumPy: no eager JAX operations to compile),
    only to get them compiled. Started in a thread while the optimiser compiles: XLA releases
    the GIL while it compiles, so a cold run compiles both programs on two cores at once.
    Whatever goes wrong here is repeated, and reported, by the real call."""
    ramp = np.linspace(float(manoeuvre.alpha_start), float(manoeuvre.alpha_end), space.n_control)
    start = BoomMotion(jnp.asarray(ramp), manoeuvre.duration, space.degree)
    jax.block_until_ready(_simulate_and_measure(params, start, config, settings))


def run_optimize(config: Problem) -> OptimizeRun:
    """Run the optimisation described by `config`; raise a `JboomError` on any failure."""
    if config.n_save < 2:
        raise ParameterError(
            f"n_save must be >= 2 for jboom optimize (its arrays and figures), got {config.n_save}."
        )
    if config.mode == "cylinder":
        return _run_cylinder(config)
    params = config.parameters()
    criterion = config.criterion()
    manoeuvre, space = config.manoeuvre(), config.space()
    constraints = config.constraints()
    if constraints is not None:  # infeasible bounds fail now, before anything compiles
        check_feasible(params, manoeuvre, constraints)
    # diffrax's own Dopri8 (the same method as the default unrolled one, to round-off): one
    # simulation runs here, and its program compiles 0.5 s faster (docs/performance.md).
    settings = SimulationSettings(solver="dopri8-diffrax")
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        ahead = pool.submit(_compile_ahead, params, manoeuvre, space, config, settings)
        result = optimise_motion(
            params,
            manoeuvre,
            space,
            criterion,
            config.minimise_settings(),
            constraints=constraints,
            frame_start=config.frame_start,
        )
        jax.block_until_ready(result)
        ahead.exception()  # wait; a failure there shows again below, with a clear error
    if int(result.status) != Status.CONVERGED:
        raise OptimisationError(
            f"the optimiser did not converge in {config.max_iterations} iterations (status "
            f"{Status(int(result.status)).name}, Newton decrement {float(result.decrement):.3g}"
            f" > gtol {config.effective_gtol():g}). Raise --max-iterations, or loosen --gtol."
        )
    simulation, measures = _simulate_and_measure(params, result.motion, config, settings)
    # NumPy from here on (eager JAX would compile every small operation: seconds when cold).
    simulation, measures = jax.tree.map(np.asarray, (simulation, measures))
    check_simulation(simulation, settings)
    check_geometry(params, simulation.psi, simulation.t, lengths=simulation.cylinder_length)
    rms_torque, rms_torque_rate, residual = measures
    summary = _summary(
        config,
        criterion,
        simulation,
        criterion_value=float(result.criterion),
        rms_torque=float(rms_torque),
        rms_torque_rate=float(rms_torque_rate),
        residual=float(residual),
        iterations=int(result.iterations),
        decrement=None if result.violation is not None else float(result.decrement),
    )
    if result.violation is not None:
        summary.update(_constraint_summary(config, result))
    return OptimizeRun(config, result, simulation, summary)


def _constraint_summary(config: Problem, result: OptimisationResult) -> dict:
    """The constraints, their remaining violations (degrees for angles) and whether they are
    satisfied (`optimise_motion` raises when they are not, so a written result always is)."""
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


def _summary(
    config, criterion, sim, *, criterion_value, rms_torque, rms_torque_rate, residual, **run
) -> dict:
    """The JSON summary's keys common to both modes; `run` holds the iteration counts."""
    return {
        "rms_torque": float(rms_torque),
        "rms_torque_rate": float(rms_torque_rate),
        "peak_torque": float(np.max(np.abs(sim.torque))),
        "criterion": float(criterion_value),
        "criterion_name": _criterion_name(config),
        "weights": {name: float(w) for name, w in criterion.weights.items()},
        "rate_weight": float(config.rate_weight),
        "ends": config.ends,
        "monotone": bool(config.monotone),
        "overshoot": _overshoot(sim.alpha, config.alpha_start, config.alpha_end),
        "psi_reversal": _reversal(sim.psi, sim.psi[0], sim.psi[-1]),
        "residual_amplitude": float(np.rad2deg(residual)),
        "duration": float(config.duration),
        "converged": True,
        **run,
        "alpha_min": float(np.rad2deg(np.min(sim.alpha))),
        "alpha_max": float(np.rad2deg(np.max(sim.alpha))),
        "phi_min": float(np.rad2deg(np.min(sim.phi))),
        "phi_max": float(np.rad2deg(np.max(sim.phi))),
        "psi_min": float(np.rad2deg(np.min(sim.psi))),
        "psi_max": float(np.rad2deg(np.max(sim.psi))),
        "peak_rod_force": float(np.max(np.abs(sim.rod_force))),
        "rms_rod_force": _rms(sim.rod_force, sim.t),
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
    """Cylinder mode (`jboom.optimise_cylinder_motion`): the arrays' `psi` is the command
    $\\psi = \\alpha - \\varphi$ of the optimum, `residual_amplitude` the frame's vibration once
    the cylinder holds $\\psi(T)$ (from the coupled simulation of the command), and the summary
    adds the terminal violation of the solve and the command's round trip."""
    from .._problems.cylinder import optimise_cylinder_motion

    params = config.parameters()
    criterion = config.criterion()
    result = optimise_cylinder_motion(
        params, config.manoeuvre(), config.space(), criterion, n_save=config.n_save
    )
    boom = result.boom
    _, rms_torque_rate, _ = _measures(params, result.motion, result.simulation)
    simulation, check = jax.tree.map(np.asarray, (result.simulation, result.check))
    check_geometry(params, simulation.psi, simulation.t, lengths=simulation.cylinder_length)
    summary = _summary(
        config,
        criterion,
        simulation,
        criterion_value=float(result.criterion),
        rms_torque=float(result.rms_torque),
        rms_torque_rate=float(rms_torque_rate),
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
