"""Co-design: the boom's motion and the cylinder's mounting $(a_1, a_2)$ optimised together
for a rod-force objective, starting from the sequential design (the problem's optimal motion
first, then its best mounting, `jboom.design_mounting`).

**Why it does not decouple.** For a given motion the mounting design is a small problem on one
simulation (see `jboom._problems.mounting`). Here the motion changes too: the torque $M(t)$
(eq. 4), the frame's response $\\varphi(t)$ (2b), $\\psi = \\alpha - \\varphi$ (1) and so the
rod force $F_1 = M L(\\psi)/(a_1 a_2 \\sin\\psi)$ (3) all move with the control points, and
the motion that minimises the RMS torque is not the one whose rod force is least.

**Objective** (N; the solver divides it by its value at the start, a constant):
$$J = \\sqrt{F^2 + (w\\,C_\\delta)^2},$$
$F$ the RMS of $F_1$ (`"rms"`) or its peak $\\max_t|F_1|$ (`"peak"`, smoothed as in
`design_mounting`: $s_\\beta \\le \\max|F_i| + \\log(2N)/\\beta$, $\\beta$ raised by
continuation until that bound is `smoothing` of the start's peak), $C_\\delta$ the problem's
torque term $[\\frac1T\\int(M^2 + \\delta^2\\dot M^2)dt]^{1/2}$ (N m) and `torque_weight` $w$
(1/m) its weight (0: the rod force alone).

**Variables:** the free control points of the problem's spline space (its ends, duration and
end conditions fixed as in `jboom optimize`), $x = \\log a$, and, where a length limit is set,
the logarithms $u_{lo}, u_{hi}$ of two lengths that bracket the cylinder's.

**Discretisation.** One simulation of (2b) per evaluation, with equal Dopri8 steps (40 per
frame period: a loss smooth in the control points), saved on the grid of
`jboom.save_points_for`; the rod force and the cylinder are sampled at the step ends and 4
Gauss-Legendre nodes of each saved step of the quintic Hermite interpolant
(`jboom._simulation.measures.dense_samples`, as `design_mounting` samples). Derivatives in the
control points are the forward sensitivities of that simulation (`jboom.frame_measures`), in
the mounts they are analytic.

**Constraints** (scaled, $\\le 0$), at every sample $i$: $u_{lo} \\le \\log L_i \\le u_{hi}$,
$u_{lo} \\ge \\log$ `min_length`, $u_{hi} \\le \\log$ `max_length`,
$u_{hi} - u_{lo} \\le \\log$ `max_stroke_ratio`; $\\sin\\psi_i \\ge$ `min_sin_psi` (now a
constraint: the motion moves $\\psi$); $|\\dot L_i| \\le$ `max_stroke_speed`; the bounds of the
mounts; and the problem's own constraints (`jboom.MotionConstraints`: the zero residual
vibration, the bounds on speed, torque and rod force, on the save grid). They go to the
augmented Lagrangian of `jboom._optim` with inner L-BFGS solves, preconditioned by the Hessian
of the objective with the frame's response frozen at the inner start (the deflection
$\\varphi$ is small against $\\alpha$), plus the penalty's Gauss-Newton term.

**Reported values.** The joint optimum's motion gets its own mounting design
(`design_mounting` for that motion: exact lengths over the continuous $\\psi$ range, the
stroke speed refined, the constraints' margins and multipliers), so everything reported is
exact at the design. If that is not below the sequential design's objective, the sequential
design is returned (`improved` False): the co-design is never worse.
"""

from __future__ import annotations

import dataclasses
import inspect

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._criteria.constraints import (
    MotionConstraints,
    bound_inequality,
    bound_values,
    residual_constraint,
)
from .._criteria.criteria import TorqueRate
from .._errors import JboomError, ParameterError, format_value
from .._model.dynamics import cylinder_length, rod_force
from .._model.parameters import BoomParameters
from .._motion.trajectory import Manoeuvre, SplineSpace
from .._optim.augmented_lagrangian import (
    ConstrainedResult,
    ConstrainedSettings,
    augmented_lagrangian,
)
from .._optim.minimize import MinimizeSettings, Status
from .._simulation.frame import SimulationSettings, fixed_steps_for, frame_measures
from .._simulation.measures import dense_samples, save_points_for
from .mounting import MountingDesign, _mounted, _smooth_max, design_mounting

__all__ = ["CODESIGN_OBJECTIVES", "CodesignResult", "codesign_mounting"]

#: The objectives of `codesign_mounting` (those of the rod force).
CODESIGN_OBJECTIVES = ("peak", "rms")
#: Relative margin by which the samples keep $\sin\psi$ above `min_sin_psi` (the continuous
#: minimum may lie between them).
_SIN_MARGIN = 1e-6

_SETTINGS = ConstrainedSettings(
    inner=MinimizeSettings(method="newton", gtol=1e-9, max_iterations=100),
    max_outer=40,
    ctol=1e-10,
    penalty=1e3,
)
#: Linearisations of the frame at most per smoothing stage, and the step in the variables
#: (max norm) below which a stage has converged.
_LINEARISATIONS = 30
_STEP_TOLERANCE = 1e-9


@dataclasses.dataclass(frozen=True)
class CodesignResult:
    """The result of `codesign_mounting`, in SI units.

    - `design`: the co-design, a `jboom.MountingDesign` (its `motion` the co-designed motion,
      its mounts and every value exact at it); `sequential`: the same for the problem's
      optimal motion with its best mounting (motion first, mounting second).
    - `objective` (`"peak"` or `"rms"`), `torque_weight` $w$ (1/m); `objective_value` and
      `sequential_value`: $J$ (N) of each; `gain`: $1 - J/J_{seq}$ (relative, $\\ge 0$).
    - `torque_criterion`, `sequential_torque_criterion`: $C_\\delta$ (N m) of each motion;
      `criterion`, `sequential_criterion`: the problem's criterion (N m) of each motion.
    - `improved`: whether the joint solve improved on the sequential design (else `design`
      is the sequential one); `converged`, `iterations` (inner iterations in all) and
      `outer_iterations` of the joint solve; `smoothing_bound` (N) of its smooth maximum.
    """

    design: MountingDesign
    sequential: MountingDesign
    objective: str
    torque_weight: float
    objective_value: float
    sequential_value: float
    torque_criterion: float
    sequential_torque_criterion: float
    criterion: float
    sequential_criterion: float
    improved: bool
    converged: bool
    iterations: int
    outer_iterations: int
    smoothing_bound: float

    @property
    def gain(self) -> float:
        return 1.0 - self.objective_value / self.sequential_value

    @property
    def a1(self) -> float:
        return self.design.a1

    @property
    def a2(self) -> float:
        return self.design.a2

    @property
    def motion(self):
        return self.design.motion

    def arrays(self) -> dict[str, np.ndarray]:
        """`design.arrays()` and the sequential design's (suffix `_sequential`): the motion,
        the frame and the cylinder of each, on the same grid."""
        arrays = self.design.arrays()
        for name, value in self.sequential.arrays().items():
            if not name.endswith("_given") and name != "t":
                arrays[name + "_sequential"] = value
        return arrays

    def summary(self) -> dict:
        """What `jboom design --codesign --json` prints: the design's `summary()` with
        `objective_value` $J$, and the motion's criterion values and the sequential design's
        beside it."""
        out = self.design.summary()
        out.update(
            codesign=True,
            objective_value=self.objective_value,
            objective_force=self.design.objective_value,
            torque_weight=self.torque_weight,
            torque_criterion=self.torque_criterion,
            criterion=self.criterion,
            rms_torque=_rms_torque(self.design),
            gain=self.gain,
            improved=self.improved,
            converged=self.converged,
            iterations=self.iterations,
            outer_iterations=self.outer_iterations,
            smoothing_bound=self.smoothing_bound,
        )
        sequential = {
            k: out_k
            for k, out_k in self.sequential.summary().items()
            if k not in ("constraints", "converged", "iterations", "outer_iterations")
        }
        sequential.update(
            objective_value=self.sequential_value,
            objective_force=self.sequential.objective_value,
            torque_criterion=self.sequential_torque_criterion,
            criterion=self.sequential_criterion,
            rms_torque=_rms_torque(self.sequential),
        )
        out["sequential"] = sequential
        return out


def _rms_torque(design: MountingDesign) -> float:
    return float(TorqueRate(0.0)(design.params, design.motion))


# -- the joint problem in arrays ----------------------------------------------------------


class _Spec(eqx.Module):
    """What the joint problem's structure is (static, hashable): the objective, the spline
    space, the save grid and the frame's simulation, and which constraints are set."""

    objective: str = eqx.field(static=True)
    space: SplineSpace = eqx.field(static=True)
    n_save: int = eqx.field(static=True)
    simulation: SimulationSettings = eqx.field(static=True)
    frame_start: str = eqx.field(static=True)
    lengths: tuple = eqx.field(static=True)  # of "min_length", "max_length", "max_stroke_ratio"
    sin_psi: bool = eqx.field(static=True)
    speed: bool = eqx.field(static=True)
    constraints: MotionConstraints | None = eqx.field(static=True)

    @property
    def slacks(self) -> int:
        return 2 if self.lengths else 0


class _Data(eqx.Module):
    """The joint problem's arrays: the parameters and manoeuvre, the torque term, and the
    limits (log-bounds of the mounts; the logarithms of the length limits; the least
    $\\sin\\psi$; the inverse of the stroke speed's limit)."""

    params: BoomParameters
    manoeuvre: Manoeuvre
    rate_weight: jax.Array
    torque_weight: jax.Array
    log_lo: jax.Array
    log_hi: jax.Array
    log_lengths: jax.Array
    min_sin_psi: jax.Array
    inv_max_speed: jax.Array


class _Point(eqx.Module):
    """The sampled motion and cylinder at one point of the joint problem."""

    force: jax.Array
    weight: jax.Array
    log_length: jax.Array
    sin_psi: jax.Array
    speed: jax.Array
    torque_square: jax.Array
    t: jax.Array
    phi: jax.Array
    phi_dot: jax.Array


def _split(spec: _Spec, z):
    n = spec.space.n_free
    return z[:n], z[n : n + 2], z[n + 2 :]


def _frame(spec: _Spec, data: _Data, free):
    """$(\\varphi, \\dot\\varphi)$ on the save grid (NaN where the simulation failed)."""
    motion = spec.space.motion(free, data.manoeuvre)
    frame = frame_measures(
        data.params,
        motion,
        frame_start=spec.frame_start,
        n_grid=spec.n_save,
        settings=spec.simulation,
        integrals=(),
    )
    nan = jnp.where(frame.succeeded, 0.0, jnp.nan)
    return frame.phi + nan, frame.phi_dot + nan


def _point(spec: _Spec, data: _Data, z, frame) -> _Point:
    """The samples at `z` with the frame's response `frame` (of `_frame`, at `z` or frozen)."""
    free, x, _ = _split(spec, z)
    motion = spec.space.motion(free, data.manoeuvre)
    t = jnp.linspace(0.0, 1.0, spec.n_save) * data.manoeuvre.duration
    phi, phi_dot = frame
    samples = dense_samples(data.params, motion, t, phi, phi_dot)
    params = _mounted(data.params, jnp.exp(x))
    force = rod_force(params, samples.torque, samples.psi)
    length = cylinder_length(params, samples.psi)
    torque = TorqueRate(data.rate_weight, spec.space.quadrature_order)
    return _Point(
        force=force,
        weight=samples.weight,
        log_length=jnp.log(length),
        sin_psi=jnp.sin(samples.psi),
        speed=samples.torque * samples.psi_dot / force,  # L' = M psi' / F1 (virtual work)
        torque_square=torque.loss(data.params, motion) * data.params.static_moment**2,
        t=t,
        phi=phi,
        phi_dot=phi_dot,
    )


def _objective(spec: _Spec, data: _Data, point: _Point, beta):
    """$J$ (N) at `point` (`beta`: the smooth maximum's sharpness for `"peak"`)."""
    if spec.objective == "rms":
        force = jnp.sqrt(jnp.sum(point.weight * point.force**2))
    else:
        force = _smooth_max(point.force, beta)
    return jnp.sqrt(force**2 + data.torque_weight**2 * point.torque_square)


def _inequality(spec: _Spec, data: _Data, z, point: _Point):
    free, x, u = _split(spec, z)
    parts = [data.log_lo - x, x - data.log_hi]
    if spec.lengths:
        u_lo, u_hi = u[0], u[1]
        parts += [u_lo - point.log_length, point.log_length - u_hi]
        log_min, log_max, log_ratio = data.log_lengths
        rows = {
            "min_length": log_min - u_lo,
            "max_length": u_hi - log_max,
            "max_stroke_ratio": u_hi - u_lo - log_ratio,
        }
        parts.append(jnp.stack([rows[name] for name in spec.lengths]))
    if spec.sin_psi:
        parts.append(1.0 - point.sin_psi / data.min_sin_psi)
    if spec.speed:
        parts += [point.speed * data.inv_max_speed - 1, -point.speed * data.inv_max_speed - 1]
    constraints = spec.constraints
    if constraints is not None and constraints.bounds:
        motion = spec.space.motion(free, data.manoeuvre)
        params = _mounted(data.params, jnp.exp(x))
        phi = point.phi if constraints.max_rod_force is not None else None
        parts.append(bound_inequality(constraints, bound_values(params, motion, point.t, phi)))
    return jnp.concatenate(parts)


def _equality(spec: _Spec, data: _Data, z, point: _Point):
    if spec.constraints is None or not spec.constraints.zero_residual:
        return jnp.zeros((0,), z.dtype)
    motion = spec.space.motion(_split(spec, z)[0], data.manoeuvre)
    alpha_end = motion(data.manoeuvre.duration)
    return residual_constraint(data.params, alpha_end, point.phi[-1], point.phi_dot[-1])


class _Linear(eqx.Module):
    """The frame's response linearised at the free control points `free`:
    $(\\varphi, \\dot\\varphi)(q) \\approx$ `phi`, `phi_dot` $+$ their Jacobians $(q - $ `free`$)$."""

    free: jax.Array
    phi: jax.Array
    phi_dot: jax.Array
    d_phi: jax.Array
    d_phi_dot: jax.Array

    def __call__(self, q):
        step = q - self.free
        return self.phi + self.d_phi @ step, self.phi_dot + self.d_phi_dot @ step


@eqx.filter_jit
def _linearise(spec: _Spec, data: _Data, free) -> _Linear:
    """One simulation with forward sensitivities: the frame and its Jacobian at `free`."""

    def frame(q):
        y = _frame(spec, data, q)
        return y, y

    (d_phi, d_phi_dot), (phi, phi_dot) = jax.jacfwd(frame, has_aux=True)(free)
    return _Linear(free, phi, phi_dot, d_phi, d_phi_dot)


def _subproblem(spec: _Spec, data: _Data, linear: _Linear, scale, beta):
    """The loss, equality and inequality of the joint problem with the frame `linear`."""

    def point_at(z):
        return _point(spec, data, z, linear(_split(spec, z)[0]))

    def loss(z):
        penalty = spec.space.scale_penalty(_split(spec, z)[0])
        return _objective(spec, data, point_at(z), beta) / scale + penalty

    zero_residual = spec.constraints is not None and spec.constraints.zero_residual
    equality = (lambda z: _equality(spec, data, z, point_at(z))) if zero_residual else None
    return loss, equality, lambda z: _inequality(spec, data, z, point_at(z))


@eqx.filter_jit
def _solve(spec: _Spec, data: _Data, linear: _Linear, warm, scale, beta):
    """Minimise $J$/`scale` with the frame `linear`, by the augmented Lagrangian with exact
    Newton inner solves, from `warm.x` and its multipliers."""
    loss, equality, inequality = _subproblem(spec, data, linear, scale, beta)
    return augmented_lagrangian(
        loss, equality, warm.x, _SETTINGS, inequality=inequality, warm_start=warm
    )


def _cold(spec: _Spec, data: _Data, linear: _Linear, z):
    """A `ConstrainedResult` at `z` with zero multipliers and the initial penalty: the first
    solve's warm start (one compiled program for every solve)."""
    _, equality, inequality = _subproblem(spec, data, linear, 1.0, None)
    m = 0 if equality is None else jax.eval_shape(equality, z).shape[0]
    p = jax.eval_shape(inequality, z).shape[0]
    zero = jnp.zeros(())
    return ConstrainedResult(
        x=z,
        value=zero,
        violation=zero,
        multipliers=jnp.zeros(m),
        penalty=jnp.asarray(_SETTINGS.penalty),
        status=jnp.asarray(0),
        outer_iterations=jnp.asarray(0),
        inner_iterations=jnp.asarray(0),
        inequality_multipliers=jnp.zeros(p),
        kkt_violation=zero,
    )


@eqx.filter_jit
def _start(spec: _Spec, data: _Data, z, beta):
    """$J$ and the log-lengths' range at `z` (the slacks' start)."""
    point = _point(spec, data, z, _frame(spec, data, _split(spec, z)[0]))
    log_length = point.log_length
    return _objective(spec, data, point, beta), jnp.min(log_length), jnp.max(log_length)


# -- the co-design ------------------------------------------------------------------------


#: The keywords of `jboom.design_mounting` that `codesign_mounting` takes (with its defaults).
CODESIGN_LIMITS = (
    "a1_bounds",
    "a2_bounds",
    "min_length",
    "max_length",
    "max_stroke_ratio",
    "min_sin_psi",
    "max_stroke_speed",
    "frame_start",
    "smoothing",
)


def codesign_mounting(
    problem=None,
    *,
    params: BoomParameters | None = None,
    objective: str = "peak",
    torque_weight: float = 0.0,
    n_control: int | None = None,
    **limits,
) -> CodesignResult:
    """The motion and the mounting $(a_1, a_2)$ that together minimise a rod-force
    objective (see the module's docstring for the maths), from the sequential design.

    **Arguments:**
    - `problem`: a `jboom.Problem` (boom mode; default: the paper's case): its manoeuvre,
      spline space (`n_control`: that many control points instead of the problem's, whose
      default is 20), constraints and torque term $C_\\delta$; its optimum is the sequential
      design's motion.
    - `params`: the `jboom.BoomParameters` (default: the problem's).
    - `objective`: `"peak"` (max $|F_1|$) or `"rms"` (RMS of $F_1$), N.
    - `torque_weight` $w \\ge 0$ (1/m): $J = \\sqrt{F^2 + (w C_\\delta)^2}$.
    - `limits`: `a1_bounds`, `a2_bounds`, `min_length`, `max_length`, `max_stroke_ratio`,
      `min_sin_psi`, `max_stroke_speed`, `frame_start`, `smoothing`, with the meanings and
      defaults of `jboom.design_mounting` (`min_sin_psi` now constrains the motion).

    **Returns:** a `CodesignResult`. Raises `ParameterError` for bad input, `GeometryError`
    where no mounting in the bounds meets the limits over the problem's motion or its eq. (3)
    is singular, and `OptimizationError` if the sequential design fails.
    """
    from .problem import Problem

    if objective not in CODESIGN_OBJECTIVES:
        raise ParameterError(
            f"the co-design's objective must be one of {CODESIGN_OBJECTIVES} (rod force), got "
            f"{objective!r}."
        )
    torque_weight = float(torque_weight)
    if not (np.isfinite(torque_weight) and torque_weight >= 0):
        raise ParameterError(
            f"torque_weight must be a finite number >= 0 (1/m), got {format_value(torque_weight)}."
        )
    unknown = sorted(set(limits) - set(CODESIGN_LIMITS))
    if unknown:
        raise ParameterError(
            f"codesign_mounting does not take {unknown}; its limits are those of "
            f"jboom.design_mounting: {list(CODESIGN_LIMITS)}."
        )
    problem = Problem() if problem is None else problem
    if n_control is not None:
        problem = problem.replace(n_control=int(n_control))
    params = problem.parameters() if params is None else params
    defaults = inspect.signature(design_mounting).parameters
    limits = {name: limits.get(name, defaults[name].default) for name in CODESIGN_LIMITS}
    if limits["frame_start"] is None:
        limits["frame_start"] = problem.frame_start
    a1_bounds, a2_bounds = limits["a1_bounds"], limits["a2_bounds"]
    min_length, max_length = limits["min_length"], limits["max_length"]
    max_stroke_ratio, min_sin_psi = limits["max_stroke_ratio"], limits["min_sin_psi"]
    max_stroke_speed, frame_start = limits["max_stroke_speed"], limits["frame_start"]
    smoothing = limits["smoothing"]
    # checks every input, and raises for a motion or limits no mounting can serve
    sequential = design_mounting(problem, params=params, objective=objective, **limits)
    space, manoeuvre = problem.space(), problem.manoeuvre()
    duration = manoeuvre.duration
    constraints = problem.constraints()
    if constraints is not None and not constraints.any:
        constraints = None
    lengths = tuple(
        name
        for name, value in (
            ("min_length", min_length),
            ("max_length", max_length),
            ("max_stroke_ratio", max_stroke_ratio),
        )
        if value is not None
    )
    spec = _Spec(
        objective=objective,
        space=space,
        n_save=save_points_for(params, duration),
        simulation=_simulation(params, duration, space),
        frame_start=frame_start,
        lengths=lengths,
        sin_psi=float(min_sin_psi) > 0,
        speed=max_stroke_speed is not None,
        constraints=constraints,
    )
    log_lengths = [np.log(float(v)) if v is not None else 0.0 for v in (min_length, max_length)]
    log_lengths.append(np.log(float(max_stroke_ratio)) if max_stroke_ratio is not None else 0.0)
    data = _Data(
        params=params,
        manoeuvre=manoeuvre,
        rate_weight=jnp.asarray(problem.rate_weight, dtype=float),
        torque_weight=jnp.asarray(torque_weight),
        log_lo=jnp.log(jnp.asarray([a1_bounds[0], a2_bounds[0]], dtype=float)),
        log_hi=jnp.log(jnp.asarray([a1_bounds[1], a2_bounds[1]], dtype=float)),
        log_lengths=jnp.asarray(log_lengths),
        min_sin_psi=jnp.asarray(float(min_sin_psi) * (1 + _SIN_MARGIN)),
        inv_max_speed=jnp.asarray(0.0 if max_stroke_speed is None else 1 / max_stroke_speed),
    )
    free = jnp.asarray(space.free_part(sequential.motion.coefficients))
    z0 = jnp.concatenate([free, jnp.log(jnp.asarray([sequential.a1, sequential.a2]))])
    n_samples = 5 * (spec.n_save - 1) + 1  # dense_samples: the ends and 4 nodes per step
    at_start, low, high = (float(v) for v in _start(spec, data, z0, None))
    if lengths:
        z0 = jnp.concatenate([z0, jnp.asarray([low, high])])
    if objective == "rms":
        targets = np.array([1.0])
    else:
        stages = int(np.ceil(np.log10(1e-2 / smoothing))) + 1
        targets = np.geomspace(1e-2, smoothing, max(stages, 2))
    betas = np.log(2 * n_samples) / (targets * at_start)
    iterations = outer = 0
    converged, scale = False, jnp.asarray(at_start)
    z = z0
    warm = _cold(spec, data, _linearise(spec, data, z0[: space.n_free]), z0)
    for beta in betas:
        for _ in range(_LINEARISATIONS):
            linear = _linearise(spec, data, z[: space.n_free])
            warm = jax.tree.map(
                np.asarray, _solve(spec, data, linear, warm, scale, jnp.asarray(beta))
            )
            iterations += int(warm.inner_iterations)
            outer += int(warm.outer_iterations)
            if int(warm.status) == Status.DIVERGED or not np.all(np.isfinite(warm.x)):
                break
            step = float(np.max(np.abs(warm.x - z)))
            z = warm.x
            converged = step <= _STEP_TOLERANCE and int(warm.status) == Status.CONVERGED
            if converged:
                break
    result = warm
    seq_torque = _torque_term(problem, params, sequential.motion)
    seq_value = _combined(sequential.objective_value, torque_weight, seq_torque)
    design, value, torque_value = sequential, seq_value, seq_torque
    if int(result.status) != Status.DIVERGED and np.all(np.isfinite(result.x)):
        motion = space.motion(jnp.asarray(result.x[: space.n_free]), manoeuvre)
        try:
            joint = design_mounting(motion=motion, params=params, objective=objective, **limits)
        except JboomError:  # the joint optimum fails an exact check: keep the sequential
            joint = None
        if joint is not None and joint.converged:
            joint_torque = _torque_term(problem, params, motion)
            joint_value = _combined(joint.objective_value, torque_weight, joint_torque)
            if joint_value < seq_value:
                design, value, torque_value = joint, joint_value, joint_torque
    criterion = problem.criterion(params)
    return CodesignResult(
        design=design,
        sequential=sequential,
        objective=objective,
        torque_weight=torque_weight,
        objective_value=value,
        sequential_value=seq_value,
        torque_criterion=torque_value,
        sequential_torque_criterion=seq_torque,
        criterion=float(criterion(params, design.motion)),
        sequential_criterion=float(criterion(params, sequential.motion)),
        improved=design is not sequential,
        converged=converged,
        iterations=iterations,
        outer_iterations=outer,
        smoothing_bound=0.0 if objective == "rms" else float(np.log(2 * n_samples) / betas[-1]),
    )


def _simulation(params, duration, space: SplineSpace) -> SimulationSettings:
    """Equal Dopri8 steps, 20 per frame period (`jboom.fixed_steps_for`), rounded up to a
    whole number per knot interval of `space`."""
    steps = fixed_steps_for(params, duration)
    return SimulationSettings(fixed_steps=space.n_intervals * -(-steps // space.n_intervals))


def _torque_term(problem, params, motion) -> float:
    """$C_\\delta$ (N m) of `motion`, $\\delta$ the problem's `rate_weight`."""
    return float(TorqueRate(problem.rate_weight)(params, motion))


def _combined(force: float, torque_weight: float, torque: float) -> float:
    return float(np.hypot(force, torque_weight * torque))
