"""Batched optimization: a whole batch of problems optimized and simulated in one compiled,
vmapped (and sharded) call.

A *batch* is a `BoomParameters`, a `Manoeuvre` and a criterion whose array leaves all carry one
leading axis of the same length $B$ (`broadcast_batch` builds it from scalars and 1-D arrays).
Anything numeric can differ between lanes: stiffness, masses, lengths, mounts, duration (the
motion lives in normalised time), the end angles, and the array fields of a criterion (its
weights); the discretisation and the numerical settings are static and shared.

Each lane runs `jboom.solve_motion` (its own while loop and convergence status: under `vmap` a
finished lane stops changing) and then the frame's response to the optimum, (2b) driven by
$-M(t)$ in boom-angle mode. With the RMS-torque criterion the optimum does not depend on the
stiffness, the frame's response does: `PointResult` records both.

**Integration strategy under vmap.** An adaptive step controller under `vmap` makes every lane
take the slowest lane's steps, and a step count sized once for the batch makes a soft-base lane
pay for the stiffest one. Here each lane integrates with its own number of equal Dopri8 steps,

$$N = \\max\\big(N_{min},\\; \\lceil n_p\\, \\omega T / 2\\pi \\rceil\\big),
\\qquad \\omega = \\sqrt{c\\, l_2^2 / J_2},$$

that is `steps_per_period` $n_p$ steps per period of the frame's natural oscillation (and at
least `min_steps` for the drive torque's own time scale). Because $N$ depends on the lane only,
a lane's result does not depend on which other lanes share its batch (or on the device count).
The vmapped loop still runs until its longest lane is done, so the sweep runner sorts the points
by $N$ before cutting them into chunks: lanes of one chunk need similar step counts. At the
default $n_p = 16$ the frame angle agrees with the adaptive rtol $10^{-10}$ solve to about
$10^{-8}$ of its amplitude (see `docs/sweeps.md` for the measurement).

**Constraints** (`constraints=jboom.MotionConstraints(...)`): each lane solves its
constrained problem (`jboom.solve_motion`: SQP for the zero-residual condition alone with a
simulation-free criterion, else the augmented Lagrangian), its bounds array leaves with one
value per lane; which constraints are set, their simulation (static equal steps, sized for
the batch's stiffest point) and the solver's settings are shared. The lane reports its
remaining violations and whether they are within tolerance (`PointResult.feasible`); nothing
is raised for a lane that cannot meet them.

**Cylinder mode** (`jboom.optimize_cylinder_motion`'s problem) is this batch with
`constraints=MotionConstraints(zero_residual=True)` (the frame's terminal condition) and
`FrameSettings(frame_start="equilibrium")`: each lane solves the cylinder-mode problem in
$\\alpha$, its command being $\\psi = \\alpha - \\varphi$ (`PointResult.psi_min`, `psi_max`
are its range), and reports its terminal violation; the sweep runner builds it for a group of
`mode = "cylinder"` (`jboom.Problem.constraints`).

A frame-dependent criterion (e.g. `WeightedCriterion` with a `residual` term) simulates the
frame inside the loss with its own `SimulationSettings`; its `fixed_steps` is static, so one
compiled batch shares one step count in the loss (the sweep runner sizes it for the stiffest
point of the grid), and each lane equals the same problem solved alone with that setting.

**Sharding.** The batch is placed on the devices with a `NamedSharding` over its leading axis
and the vmapped program is compiled once under `jax.jit`; XLA's SPMD partitioner gives each
device its slice of the lanes (its own arrays of length $B/n$) and adds one all-reduce of a
boolean per iteration of every batched loop (the loop runs while any lane of the batch runs, so
the devices step together: a device whose lanes are done idles until the batch is). Lanes never
exchange data, so a lane's result does not depend on the device count. `jax.shard_map` (one
independent loop per device) is not used: under it, the reverse pass of diffrax's
`RecursiveCheckpointAdjoint` (the gradient of any simulated criterion term) fails with
"Closure-converted function called with different dynamic arguments", because equinox's
`filter_closure_convert` compares the loop state's avals including their sharding, and the
loop counters, concrete constants in the forward pass, come back in the backward pass as
tracers that carry the manual mesh (diffrax issue 765; equinox pull request 1261 proposes to
ignore that metadata).
"""

from __future__ import annotations

import dataclasses

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .._criteria.constraints import MotionConstraints
from .._criteria.criteria import RMSTorque
from .._errors import ParameterError
from .._model.dynamics import boom_torque
from .._model.parameters import BoomParameters
from .._motion.trajectory import BoomMotion, Manoeuvre, SplineSpace
from .._optim.minimize import MinimizeSettings, Status
from .._problems.boom import constraint_simulation, fine_excess, solve_motion
from .._simulation.frame import (
    boom_torque_along,
    check_frame_start,
    frame_field,
    frame_initial_angle,
)
from .._simulation.integrate import SimulationSettings, equal_steps, integrate
from .._simulation.measures import measure

__all__ = [
    "FrameSettings",
    "PointResult",
    "batch_size",
    "broadcast_batch",
    "frame_steps",
    "solve_batch",
    "solve_point",
]

#: The quantities whose extremes a point reports (`jboom.measure`'s `extremes`).
_EXTREMES = ("phi", "psi", "torque", "rod_force")
#: Below this, sin(psi) or the cylinder length makes eq. (3) singular (as `check_geometry`).
_GEOMETRY_MARGIN = 1e-6


class FrameSettings(eqx.Module):
    """How the frame's response to each optimum is integrated and sampled (all static).

    - `steps_per_period`: equal Dopri8 steps per period $2\\pi/\\omega$ of the frame.
    - `min_steps`: at least this many steps per motion.
    - `max_steps`: size of the step buffers, at least every lane's step count (the sweep runner
      sets it from the whole grid, so that every chunk shares one compiled program; it does not
      change the results).
    - `n_grid`: the equally spaced times at which the frame's solution is saved and measured
      (`jboom.measure`, whose interpolant needs about 20 per period of the frame:
      `jboom.save_points_for`; the sweep runner sizes it from the whole grid).
    - `frame_start`: `"zero"` (the paper's $\\varphi(0) = \\varphi_0$) or `"equilibrium"`.
    - `n_save`: if positive, also return $\\alpha$, $\\varphi$ and $M$ at `n_save` equally
      spaced times (trajectories); 0 returns none.

    `simulation` is the integration as a `jboom.SimulationSettings` (per-lane equal steps).
    """

    steps_per_period: int = eqx.field(static=True, default=16)
    min_steps: int = eqx.field(static=True, default=64)
    max_steps: int = eqx.field(static=True, default=4096)
    n_grid: int = eqx.field(static=True, default=1001)
    frame_start: str = eqx.field(static=True, default="zero")
    n_save: int = eqx.field(static=True, default=0)

    def __check_init__(self):
        for name in ("steps_per_period", "min_steps", "max_steps", "n_grid"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ParameterError(f"{name} must be an integer >= 1, got {value!r}.")
        if self.n_grid < 2:
            raise ParameterError(f"n_grid must be >= 2, got {self.n_grid}.")
        if isinstance(self.n_save, bool) or not isinstance(self.n_save, int) or self.n_save < 0:
            raise ParameterError(f"n_save must be an integer >= 0, got {self.n_save!r}.")
        check_frame_start(self.frame_start)

    @property
    def simulation(self) -> SimulationSettings:
        """The frame response's `SimulationSettings`: unrolled Dopri8, each lane its own
        number of equal steps (`jboom.equal_steps`), buffers of `max_steps`."""
        return SimulationSettings(
            solver="dopri8",
            steps_per_period=self.steps_per_period,
            min_steps=self.min_steps,
            max_steps=self.max_steps,
        )


class PointResult(eqx.Module):
    """Per-lane outcome of `solve_point` / `solve_batch` (SI units, radians).

    Optimizer: `criterion` (N m for `RMSTorque`), `status` (a `jboom.Status`), `iterations`,
    `decrement`, `coefficients` (the optimal control points).
    Measures (`jboom.measure` of the motion and the simulated frame: extremes of the continuous
    solution). Drive: `peak_torque` max $|M|$, `peak_rod_force` max $|F_1|$, `rms_rod_force`.
    Frame: `phi_min`, `phi_max`; `phi_deviation_rms`, the RMS over the
    motion of $\\varphi - \\varphi_{eq}(\\alpha)$; `residual_amplitude`
    $A_{res} = \\sqrt{(\\varphi(T) - \\varphi_{eq}(\\alpha_T))^2 + (\\dot\\varphi(T)/\\omega)^2}$;
    `psi_min`, `psi_max`.
    Flags: `frame_steps` (equal steps taken), `frame_ok` (the solver succeeded and every value
    is finite), `geometry_ok` (eq. 3 regular along the motion).
    Constraints (`solve_point`'s `constraints`; NaN for a constraint that is not set, and
    `feasible` true, without them): `constraint_violation`, the solver's scaled violation
    $\\max(\\lVert c\\rVert_2, \\max_i \\max(g_i, 0))$; `constraint_residual`, the residual
    amplitude $A_{res}$ (rad) of the zero-residual condition in the solver's own simulation
    after the solve; `speed_excess` (rad/s), `torque_excess` (N m), `rod_force_excess` (N),
    each bound's largest violation $\\max(\\max|q| - q_{max}, 0)$ on the grid ten times finer
    than the constraint grid (`jboom.optimize_motion`'s check); `feasible`: the scaled
    violation is within the solver's `ctol` and every excess within `fine_tolerance` of its
    bound (what `jboom.optimize_motion` accepts).
    Trajectories (only if `FrameSettings.n_save > 0`, else empty): `t`, `alpha`, `phi`, `torque`.
    """

    criterion: jax.Array
    status: jax.Array
    iterations: jax.Array
    decrement: jax.Array
    coefficients: jax.Array
    peak_torque: jax.Array
    peak_rod_force: jax.Array
    rms_rod_force: jax.Array
    phi_min: jax.Array
    phi_max: jax.Array
    phi_deviation_rms: jax.Array
    residual_amplitude: jax.Array
    psi_min: jax.Array
    psi_max: jax.Array
    frame_steps: jax.Array
    frame_ok: jax.Array
    geometry_ok: jax.Array
    constraint_violation: jax.Array
    constraint_residual: jax.Array
    speed_excess: jax.Array
    torque_excess: jax.Array
    rod_force_excess: jax.Array
    feasible: jax.Array
    t: jax.Array
    alpha: jax.Array
    phi: jax.Array
    torque: jax.Array

    @property
    def converged(self):
        return self.status == Status.CONVERGED


def frame_steps(params: BoomParameters, duration, settings: FrameSettings = FrameSettings()):
    """Equal steps for the frame's response: `steps_per_period` per period of
    $\\omega = \\sqrt{c l_2^2/J_2}$ over `duration`, at least `min_steps` (elementwise;
    `jboom.equal_steps` with the settings' rule)."""
    return equal_steps(params, duration, settings.steps_per_period, settings.min_steps)


def _frame_response(params: BoomParameters, motion: BoomMotion, settings: FrameSettings):
    """Integrate (2b) driven by the optimum's torque with this lane's equal steps, saving the
    frame's state at `n_grid` equally spaced times."""
    duration = motion.duration
    n_steps = frame_steps(params, duration, settings)
    field = frame_field(boom_torque_along(params, motion))
    phi_start = frame_initial_angle(params, motion(0.0), settings.frame_start)
    grid = jnp.linspace(0.0, 1.0, settings.n_grid) * duration
    y0 = (phi_start, jnp.zeros_like(phi_start))
    sol = integrate(
        field, y0, 0.0, duration, settings.simulation, args=params, ts=grid, n_steps=n_steps
    )
    succeeded = sol.result == diffrax.RESULTS.successful
    return n_steps, succeeded, (sol.ts, *sol.ys)


def _constraint_measures(params, motion, constraints, frame_start, violation) -> dict:
    """The constraint fields of `PointResult` (see there) from a constrained solve's
    `ConstraintViolation`, or their values without constraints."""
    nan = jnp.full((), jnp.nan)
    if constraints is None or not constraints.any:
        out = dict.fromkeys(("constraint_violation", "constraint_residual"), nan)
        out.update(dict.fromkeys(("speed_excess", "torque_excess", "rod_force_excess"), nan))
        return {**out, "feasible": jnp.asarray(True)}
    fine = fine_excess(params, motion, constraints, frame_start)
    feasible = violation.scaled <= constraints.solver.ctol
    out = {
        "constraint_violation": violation.scaled,
        "constraint_residual": violation.residual_amplitude if constraints.zero_residual else nan,
    }
    for name in ("speed", "torque", "rod_force"):
        bound = constraints.bounds.get(name)
        out[f"{name}_excess"] = nan if bound is None else fine[name]
        if bound is not None:
            feasible &= fine[name] <= constraints.fine_tolerance * bound
    return {**out, "feasible": feasible}


def solve_point(
    params: BoomParameters,
    manoeuvre: Manoeuvre,
    space: SplineSpace = SplineSpace(),
    criterion=RMSTorque(),
    settings: MinimizeSettings = MinimizeSettings(),
    frame: FrameSettings = FrameSettings(),
    constraints: MotionConstraints | None = None,
) -> PointResult:
    """Optimize one problem (`jboom.solve_motion`), simulate the frame's response to the
    optimum and measure it (`jboom.measure`: extremes of the continuous solution). Pure;
    `solve_batch` is its vmapped, sharded form (each lane equals this call).

    With `constraints` (a `jboom.MotionConstraints`) the problem is solved subject to them
    (SQP or the augmented Lagrangian, `MotionConstraints.resolved_method`; the frame starts
    from `frame.frame_start` in their simulation, which must be set: e.g.
    `jboom.constraint_simulation`, as `jboom.optimize_motion` picks it), and `PointResult`
    reports the remaining violations and whether they are within the tolerances. Nothing is
    checked or raised here: bounds that no motion meets end as `feasible == False`."""
    result = solve_motion(
        params,
        manoeuvre,
        space,
        criterion,
        settings,
        constraints=constraints,
        frame_start=frame.frame_start,
    )
    motion = result.motion
    measures = _constraint_measures(
        params, motion, constraints, frame.frame_start, result.violation
    )
    n_steps, succeeded, (t_g, phi_g, dphi_g) = _frame_response(params, motion, frame)
    m = measure(params, motion, t_g, phi_g, dphi_g, extremes=_EXTREMES)
    reported = (m.peak_torque, m.peak_rod_force, m.rms_rod_force, m.phi_min, m.phi_max)
    reported += (m.deflection_rms, m.residual_amplitude, m.psi_min, m.psi_max, m.length_min)
    finite = jnp.all(jnp.isfinite(jnp.stack(reported)))
    if frame.n_save > 0:
        t_save = jnp.linspace(0.0, 1.0, frame.n_save) * motion.duration
        alpha_save = motion(t_save)
        trajectories = (
            t_save,
            alpha_save,
            jnp.interp(t_save, t_g, phi_g),  # linear between the n_grid samples
            boom_torque(params, alpha_save, motion(t_save, 2)),
        )
    else:
        trajectories = (jnp.zeros((0,), dtype=t_g.dtype),) * 4
    return PointResult(
        criterion=result.criterion,
        status=result.status,
        iterations=result.iterations,
        decrement=result.decrement,
        coefficients=motion.coefficients,
        peak_torque=m.peak_torque,
        peak_rod_force=m.peak_rod_force,
        rms_rod_force=m.rms_rod_force,
        phi_min=m.phi_min,
        phi_max=m.phi_max,
        phi_deviation_rms=m.deflection_rms,
        residual_amplitude=m.residual_amplitude,
        psi_min=m.psi_min,
        psi_max=m.psi_max,
        frame_steps=n_steps,
        frame_ok=succeeded & finite,
        geometry_ok=(m.sin_psi_min > _GEOMETRY_MARGIN) & (m.length_min > _GEOMETRY_MARGIN),
        **measures,
        t=trajectories[0],
        alpha=trajectories[1],
        phi=trajectories[2],
        torque=trajectories[3],
    )


def batch_size(*trees) -> int:
    """The common leading-axis length of every array leaf of `trees` (a `ParameterError`
    names the mismatch)."""
    sizes = {
        leaf.shape[0] if jnp.ndim(leaf) else None
        for leaf in jax.tree.leaves(trees)
        if eqx.is_array(leaf)
    }
    if None in sizes or len(sizes) != 1:
        raise ParameterError(
            "every array leaf of a batch needs the same leading axis; got leading sizes "
            f"{sorted(s for s in sizes if s is not None)}"
            + (" and scalar leaves (use jboom.broadcast_batch)" if None in sizes else "")
            + "."
        )
    return sizes.pop()


def broadcast_batch(tree, size: int | None = None):
    """`tree` with every array leaf broadcast to a leading axis of length `size` (default:
    the longest leading axis among its 1-D leaves). Scalars are repeated; 1-D leaves must
    already have that length."""
    leaves = [x for x in jax.tree.leaves(tree) if eqx.is_array_like(x)]
    if size is None:
        lengths = [np.shape(x)[0] for x in leaves if np.ndim(x) >= 1]
        size = max(lengths, default=1)
    return jax.tree.map(
        lambda x: (
            jnp.broadcast_to(x, (size, *np.shape(x)[1:]) if np.ndim(x) else (size,))
            if eqx.is_array(x)
            else x
        ),
        tree,
    )


def _take(tree, index):
    return jax.tree.map(lambda x: x[index] if eqx.is_array(x) else x, tree)


@eqx.filter_jit
def _solve_sharded(batch, space, settings, frame, sharding):
    def constrain(tree):
        return jax.tree.map(
            lambda x: jax.lax.with_sharding_constraint(x, sharding) if eqx.is_array(x) else x,
            tree,
        )

    params, manoeuvre, criterion, constraints = constrain(batch)
    result = jax.vmap(lambda p, m, c, k: solve_point(p, m, space, c, settings, frame, k))(
        params, manoeuvre, criterion, constraints
    )
    return constrain(result)


def _lanes(tree, size: int):
    """`tree` broadcast to the batch if its array leaves are all scalars (shared by every
    lane); else as it is (they must carry the axis `size`)."""
    if all(jnp.ndim(x) == 0 for x in jax.tree.leaves(tree) if eqx.is_array(x)):
        return broadcast_batch(tree, size)
    return tree


def solve_batch(
    params: BoomParameters,
    manoeuvre: Manoeuvre,
    space: SplineSpace = SplineSpace(),
    criterion=RMSTorque(),
    settings: MinimizeSettings = MinimizeSettings(),
    frame: FrameSettings = FrameSettings(),
    devices=None,
    constraints: MotionConstraints | None = None,
) -> PointResult:
    """Optimize and simulate a batch of problems in one compiled call.

    **Arguments:**
    - `params`, `manoeuvre`: a batch (every array leaf with the same leading axis $B$;
      `broadcast_batch` makes one).
    - `criterion`: a criterion whose array leaves are all scalars (shared by every lane; it
      is broadcast here) or all carry the axis $B$ (e.g. a weight per lane).
    - `space`, `settings`, `frame`: shared static settings.
    - `constraints`: a `jboom.MotionConstraints` or `None`; its bounds are scalars (shared)
      or all carry the axis $B$ (a bound per lane), its static settings (which constraints
      are set, `simulation`, the solver) are shared: one compiled program for every lane.
      A `simulation` of `None` is `jboom.constraint_simulation` of the whole batch (sized for
      its stiffest point and longest duration); a lane then equals `solve_point` with that
      setting.
    - `devices`: the devices to shard the batch over (default: all of `jax.devices()`). The
      batch is padded to a multiple of their number (repeating its last lane), placed with a
      `NamedSharding` that splits its axis over them, and the vmapped program is partitioned
      by XLA's SPMD partitioner (see "Sharding" in the module's docstring). With several
      processes (`jax.distributed.initialize`), every process calls this with the same batch
      and `jax.devices()` spans them all; each computes its devices' lanes and every process
      receives the whole result (NumPy arrays, gathered over the processes).

    **Returns:** a `PointResult` whose leaves have the leading axis $B$. Lane $i$ equals
    `solve_point` on lane $i$ alone; nothing is raised for a failed lane (read `status`,
    `frame_ok`, `geometry_ok`).
    """
    size = batch_size(params, manoeuvre)
    if constraints is not None and constraints.any and constraints.simulation is None:
        simulation = constraint_simulation(params, np.asarray(manoeuvre.duration), space)
        constraints = dataclasses.replace(constraints, simulation=simulation)
    criterion, constraints = _lanes(criterion, size), _lanes(constraints, size)
    batch_size(params, manoeuvre, criterion, constraints)
    batch = (params, manoeuvre, criterion, constraints)
    devices = list(jax.devices() if devices is None else devices)
    padded = -(-size // len(devices)) * len(devices)
    if padded != size:
        index = np.minimum(np.arange(padded), size - 1)
        batch = _take(batch, index)
    sharding = NamedSharding(Mesh(np.asarray(devices), ("points",)), PartitionSpec("points"))
    if jax.process_count() > 1:  # every process holds the whole batch: place it from NumPy
        batch = jax.tree.map(lambda x: np.asarray(x) if eqx.is_array(x) else x, batch)
    batch = jax.tree.map(lambda x: jax.device_put(x, sharding) if eqx.is_array(x) else x, batch)
    result = _solve_sharded(batch, space, settings, frame, sharding)
    if not all(x.is_fully_addressable for x in jax.tree.leaves(result)):
        # several processes (jax.distributed): every process gets the whole result
        from jax.experimental import multihost_utils

        result = multihost_utils.process_allgather(result, tiled=True)
    return _take(result, slice(0, size)) if padded != size else result
