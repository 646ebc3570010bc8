"""Mounting design: the cylinder's attachment points $a_1$ (on the boom) and $a_2$ (on the
frame) that minimise the rod force or the stroke speed of a given boom-mode motion.

**Geometry.** With $\\psi = \\alpha - \\varphi$ (1), the cylinder's length, its lever and
its stroke speed are

$$L = \\sqrt{a_1^2 + a_2^2 - 2 a_1 a_2 \\cos\\psi}, \\qquad
\\ell = \\frac{a_1 a_2 \\sin\\psi}{L}, \\qquad \\dot L = \\ell\\,\\dot\\psi,$$

and the rod force is $F_1 = M/\\ell$ (eq. 3). So $F_1 \\dot L = M\\dot\\psi$ (virtual work):
the cylinder's power does not depend on the mounting.

**What the mounting does not change.** In boom mode $M(t)$ (eq. 4) and $\\varphi(t)$ (2b) do
not depend on $(a_1, a_2)$, so the motion is simulated once and $\\psi(t)$, $\\dot\\psi(t)$,
$M(t)$ are sampled on its continuous solution (`jboom.measure`'s interpolant, at the step ends
and 4 Gauss-Legendre nodes of each step of a grid with 20 steps per period of the frame).
$\\sin\\psi$, the range $[\\psi_{min}, \\psi_{max}]$ and the peak power $\\max|M\\dot\\psi|$ are
properties of the motion. Since $\\partial L/\\partial\\psi = \\ell > 0$ on $(0, \\pi)$, the
extreme lengths over the motion are $L_{min} = L(\\psi_{min})$ and $L_{max} = L(\\psi_{max})$
(in general: at the extremes of $\\cos\\psi$ over the range), closed forms in $(a_1, a_2)$.

**Objectives** (in physical units; the solver divides them by their value at the start, a
constant):
- `"peak"`: $\\max_t |F_1|$ (N), smoothed over the samples $F_i$ as
  $s_\\beta = \\frac1\\beta \\log\\sum_i (e^{\\beta F_i} + e^{-\\beta F_i})$, which satisfies
  $\\max_i|F_i| \\le s_\\beta \\le \\max_i|F_i| + \\log(2N)/\\beta$; $\\beta$ is raised by
  continuation (warm starts) until that bound is `smoothing` times the start's peak;
- `"rms"`: $\\sqrt{\\frac1T\\int_0^T F_1^2 dt}$ (N) by the samples' Gauss-Legendre weights;
- `"speed"`: $\\max_t |\\dot L|$ (m/s), smoothed as `"peak"`.

**Constraints:** $a_k \\in [lo_k, hi_k]$; $L_{min} \\ge$ `min_length`; $L_{max} \\le$
`max_length`; $L_{max}/L_{min} \\le$ `max_stroke_ratio`; $|\\dot L(t_i)| \\le$
`max_stroke_speed` at every sample (then, where the continuous peak exceeds the limit,
again with the limit at the samples lowered by that excess, until it holds to $10^{-9}$); and $\\min\\sin\\psi \\ge$ `min_sin_psi`, which the
mounting cannot change: it is checked on the motion. In $x = \\log a$, the scaled constraints
go to the augmented Lagrangian of `jboom._optim` with Newton inner solves. Without active limits the
optimum runs to the upper bounds (the force falls as both mounts grow); a unit scaling of both
mounts leaves $L_{max}/L_{min}$ unchanged, so the stroke ratio fixes the shape $a_1/a_2$ and
the lengths fix the size.

The reported values (`MountingDesign`) are exact at the design: `jboom.measure`'s extremes of
the continuous solution and its RMS quadrature.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import GeometryError, OptimizationError, ParameterError, format_value
from .._model.dynamics import cylinder_length, rod_force
from .._model.parameters import BoomParameters
from .._motion.trajectory import BoomMotion
from .._optim.augmented_lagrangian import ConstrainedSettings, augmented_lagrangian
from .._optim.minimize import MinimizeSettings, Status
from .._simulation.frame import SimulationSettings, check_simulation, fixed_steps_for, simulate
from .._simulation.measures import dense_samples, measure, save_points_for
from .schema import DESIGN_OBJECTIVES

__all__ = ["OBJECTIVES", "ROBUST", "MountingConstraint", "MountingDesign", "design_mounting"]

#: The objectives of `design_mounting`.
OBJECTIVES = DESIGN_OBJECTIVES
#: The stiffnesses of a robust design's sample over `stiffness_range`.
STIFFNESS_POINTS = 5
#: How a robust design combines the objective over a stiffness sample.
ROBUST = ("mean", "max")
#: Units of the objectives.
OBJECTIVE_UNITS = {"peak": "N", "rms": "N", "speed": "m/s"}
#: A constraint is reported active where its scaled margin is within this.
ACTIVE_TOLERANCE = 1e-6
#: The smallest $\sin\psi$ at which eq. (3) counts as regular.
SINGULAR_SIN = 1e-6
#: Solves at most, each with the stroke speed's limit at the samples tightened by the
#: continuous peak's excess over it, and the excess they leave (relative).
_SPEED_ROUNDS = 4
_SPEED_RTOL = 1e-9
#: The scaled violations within which the starts beside the best feasible one are the best
#: grid points (the first: feasible).
_START_SLACKS = (0.0, 0.01, 0.03, 0.1)
#: Points per mount of the grid on which the limits are checked before a solve.
_GRID = 81


@dataclasses.dataclass(frozen=True)
class MountingConstraint:
    """One constraint at the design: its `name`, the design's `value` and the `limit` (SI
    units), the `margin` by which the limit is kept (same units, $\\ge 0$ when met), whether it
    is `active`, and its `multiplier`: the rate of change of the optimal objective with the
    limit (objective units per limit unit; e.g. N per m for `max_length`), from the augmented
    Lagrangian's multiplier; 0 for an inactive constraint."""

    name: str
    value: float
    limit: float
    margin: float
    active: bool
    multiplier: float


@dataclasses.dataclass(frozen=True)
class MountingDesign:
    """The result of `design_mounting`, in SI units.

    - `a1`, `a2` (m): the mounts; `objective` and `objective_value` (N or m/s, exact).
    - `peak_force` $\\max|F_1|$ and `rms_force` (N), exact at the design; `peak_power`
      $\\max|M\\dot\\psi|$ (W, the same for every mounting); `peak_stroke_speed`
      $\\max|\\dot L|$ (m/s); `cylinder_length_min`, `cylinder_length_max` (m) and
      `stroke_ratio` $L_{max}/L_{min}$; `sin_psi_min` (of the motion).
    - `constraints`: a `MountingConstraint` per constraint set; `active_constraints` names the
      active ones.
    - `smoothing_bound`: for `"peak"` and `"speed"`, the bound $\\log(2N)/\\beta$ (objective
      units) on the final smooth maximum's excess over the samples' maximum; 0 for `"rms"`.
    - `converged`, `iterations` (inner Newton iterations in all), `outer_iterations`.
    - For a stiffness sample (robust design): `robust` (`"mean"` or `"max"`),
      `objective_value` the mean or the largest of the exact objective over the sample, the
      other values the worst over it, and `per_stiffness` each stiffness's `peak_rod_force`,
      `rms_rod_force`, `peak_stroke_speed` and `peak_power` (tuples, with `stiffness`).
    - `params`: the `BoomParameters` with the designed mounts, `given` those passed in;
      `motion`: the motion; `simulation`: its frame (`jboom.simulate`, the grid of
      `jboom.save_points_for`), from `frame_start`; `problem`: the `jboom.Problem` whose
      optimum the motion is (`None` for a motion given); `arrays()`: what `jboom design`
      writes.
    """

    a1: float
    a2: float
    objective: str
    objective_value: float
    peak_force: float
    rms_force: float
    peak_power: float
    peak_stroke_speed: float
    cylinder_length_min: float
    cylinder_length_max: float
    stroke_ratio: float
    sin_psi_min: float
    constraints: tuple[MountingConstraint, ...]
    smoothing_bound: float
    converged: bool
    iterations: int
    outer_iterations: int
    params: BoomParameters = dataclasses.field(repr=False)
    given: BoomParameters = dataclasses.field(repr=False)
    motion: BoomMotion = dataclasses.field(repr=False)
    simulation: object = dataclasses.field(repr=False)
    robust: str | None = None
    per_stiffness: dict = dataclasses.field(default_factory=dict)
    frame_start: str = "zero"
    problem: object = dataclasses.field(default=None, repr=False)

    def arrays(self) -> dict[str, np.ndarray]:
        """The motion and the cylinder over it (the saved grid of `simulation`): `t`,
        `alpha`, `phi`, `psi`, `psi_dot`, `torque`, `power` $M\\dot\\psi$, and at the design
        and at the `given` mounting `rod_force`, `stroke_speed`, `cylinder_length` (each
        with the suffix `_given` for the latter); `mounts` $(a_1, a_2)$ of both (rows)."""
        sim = jax.tree.map(np.asarray, self.simulation)
        psi_dot = sim.alpha_dot - sim.phi_dot
        arrays = {
            "t": sim.t,
            "alpha": sim.alpha,
            "phi": sim.phi,
            "psi": sim.psi,
            "psi_dot": psi_dot,
            "torque": sim.torque,
            "power": sim.torque * psi_dot,
        }
        for suffix, params in (("", self.params), ("_given", self.given)):
            force = np.asarray(rod_force(params, sim.torque, sim.psi))
            arrays["rod_force" + suffix] = force
            arrays["stroke_speed" + suffix] = sim.torque * psi_dot / force
            arrays["cylinder_length" + suffix] = np.asarray(cylinder_length(params, sim.psi))
        arrays["mounts"] = np.array(
            [[float(p.boom_mount), float(p.frame_mount)] for p in (self.params, self.given)]
        )
        return arrays

    @property
    def active_constraints(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.constraints if c.active)

    def summary(self) -> dict:
        """The design as plain JSON values (what `jboom design --json` prints)."""
        keys = (
            "a1",
            "a2",
            "objective",
            "objective_value",
            "peak_force",
            "rms_force",
            "peak_power",
            "peak_stroke_speed",
            "cylinder_length_min",
            "cylinder_length_max",
            "stroke_ratio",
            "sin_psi_min",
            "smoothing_bound",
            "converged",
            "iterations",
            "outer_iterations",
        )
        out = {k: getattr(self, k) for k in keys}
        if self.robust is not None:
            out["robust"] = self.robust
            out["per_stiffness"] = {k: list(v) for k, v in self.per_stiffness.items()}
        out["active_constraints"] = list(self.active_constraints)
        out["constraints"] = {c.name: dataclasses.asdict(c) for c in self.constraints}
        return out


# -- the design problem in arrays ---------------------------------------------------------


class _Data(eqx.Module):
    """What the design needs from the motion (arrays): the samples, one row per stiffness of
    the sample (one row: the given one), and the range of $\\cos\\psi$
    ($[\\cos_{min}, \\cos_{max}]$ over $[\\psi_{min}, \\psi_{max}]$ of every row)."""

    params: BoomParameters
    psi: jax.Array
    psi_dot: jax.Array
    torque: jax.Array
    weight: jax.Array
    cos_min: jax.Array
    cos_max: jax.Array


class _Limits(eqx.Module):
    """The limits as arrays: log-bounds of the mounts, and the others in the forms that the
    scaled constraints take, 0 where a limit is not set: `min_length` $q$ (as
    $q/L_{min} - 1 \\le 0$), and the inverses $1/q$ of `max_length`, `max_stroke_ratio`,
    `max_stroke_speed` (as $v/q - 1 \\le 0$)."""

    log_lo: jax.Array
    log_hi: jax.Array
    min_length: jax.Array
    inv_max_length: jax.Array
    inv_max_ratio: jax.Array
    inv_max_speed: jax.Array


def _mounted(params: BoomParameters, a):
    return eqx.tree_at(lambda p: (p.boom_mount, p.frame_mount), params, (a[0], a[1]))


def _geometry(data: _Data, a):
    """(F_1 at the samples, $\\dot L$ at the samples, $L_{min}$, $L_{max}$) at mounts `a`."""
    params = _mounted(data.params, a)
    per_torque = rod_force(params, jnp.ones_like(data.psi), data.psi)  # 1 / lever, eq. (3)
    force = data.torque * per_torque
    speed = data.psi_dot / per_torque  # L' = lever psi'
    lengths = cylinder_length(params, jnp.arccos(jnp.stack([data.cos_max, data.cos_min])))
    return force, speed, lengths[0], lengths[1]


def _smooth_max(values, beta):
    """$\\frac1\\beta\\log\\sum_i(e^{\\beta v_i} + e^{-\\beta v_i}) \\ge \\max_i|v_i|$, within
    $\\log(2N)/\\beta$; `beta` `None`: $\\max_i|v_i|$."""
    if beta is None:
        return jnp.max(jnp.abs(values))
    both = jnp.concatenate([values, -values])
    top = jax.lax.stop_gradient(jnp.max(both))
    return top + jnp.log(jnp.sum(jnp.exp(beta * (both - top)))) / beta


def _objective(objective: str, robust: str, data: _Data, a, beta=None):
    """The objective at mounts `a`: of each row of samples, combined over the rows by their
    mean or (`robust="max"`) their smooth maximum."""
    force, speed, _, _ = _geometry(data, a)
    if objective == "rms":
        each = jnp.sqrt(jnp.sum(data.weight * force**2, axis=-1))
        return _smooth_max(each, beta) if robust == "max" else jnp.mean(each)
    values = force if objective == "peak" else speed
    if robust == "max":
        return _smooth_max(values.ravel(), beta)
    return jnp.mean(jax.vmap(lambda v: _smooth_max(v, beta))(values))


def _constraints(data: _Data, limits: _Limits, x):
    """The scaled inequalities $g(x) \\le 0$: the lower bounds of $\\log a_1, \\log a_2$, their
    upper bounds, `min_length`, `max_length`, `max_stroke_ratio`, and `max_stroke_speed` at
    every sample ($+\\dot L$, then $-\\dot L$)."""
    _, speed, l_min, l_max = _geometry(data, jnp.exp(x))
    return jnp.concatenate(
        [
            limits.log_lo - x,
            x - limits.log_hi,
            jnp.stack(
                [
                    limits.min_length / l_min - 1,
                    l_max * limits.inv_max_length - 1,
                    l_max / l_min * limits.inv_max_ratio - 1,
                ]
            ),
            speed.ravel() * limits.inv_max_speed - 1,
            -speed.ravel() * limits.inv_max_speed - 1,
        ]
    )


_SETTINGS = ConstrainedSettings(
    inner=MinimizeSettings(method="newton", gtol=1e-9, max_iterations=100),
    max_outer=40,
    ctol=1e-10,
    penalty=1e3,
)


@eqx.filter_jit
def _solve(objective: str, robust: str, data: _Data, limits: _Limits, starts, scale, betas):
    """Minimise the objective / `scale` over $x = \\log a$ for each $\\beta$ of `betas` in turn
    (warm-started), from each row of `starts` (vmapped); returns the last
    `ConstrainedResult` and the iterations in all of each start."""

    def solve(x0):
        return _solve_from(objective, robust, data, limits, x0, scale, betas)

    return jax.vmap(solve)(starts)


def _solve_from(objective: str, robust: str, data: _Data, limits: _Limits, x0, scale, betas):
    def stage_at(x, beta, warm):
        return augmented_lagrangian(
            lambda y: _objective(objective, robust, data, jnp.exp(y), beta) / scale,
            None,
            x,
            _SETTINGS,
            inequality=lambda y: _constraints(data, limits, y),
            warm_start=warm,
        )

    # the first stage from zero multipliers; each next one from the last's (and its penalty),
    # so that it starts at the last optimum's KKT point rather than wandering off it
    first = stage_at(x0, betas[0], None)

    def stage(carry, beta):
        previous, iterations = carry
        result = stage_at(previous.x, beta, previous)
        return (result, iterations + result.inner_iterations), None

    (last, iterations), _ = jax.lax.scan(stage, (first, first.inner_iterations), betas[1:])
    return last, iterations


@eqx.filter_jit
def _on_grid(objective: str, robust: str, data: _Data, limits: _Limits, x):
    """The objective (its samples' maximum for `"peak"` and `"speed"`), the largest scaled constraint, $L_{min}$ and
    $L_{max}$ at each row of `x` ($\\log a$)."""

    def at(y):
        _, _, l_min, l_max = _geometry(data, jnp.exp(y))
        g = _constraints(data, limits, y)
        return _objective(objective, robust, data, jnp.exp(y)), jnp.max(g[4:]), l_min, l_max

    return jax.vmap(at)(x)


# -- checks -------------------------------------------------------------------------------


def _bounds(name: str, bounds, unit: str = "m") -> tuple[float, float]:
    try:
        lo, hi = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ParameterError(
            f"{name} must be two numbers LO HI ({unit}), got {format_value(bounds)}."
        ) from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo > 0):
        raise ParameterError(
            f"{name} must be finite with LO > 0, got LO={format_value(lo, unit)}, "
            f"HI={format_value(hi, unit)}. Give positive values."
        )
    if lo >= hi:
        raise ParameterError(
            f"{name}: LO={format_value(lo, unit)} must be below HI={format_value(hi, unit)}. "
            "Give the bounds in increasing order (a fixed value: a narrow interval)."
        )
    return lo, hi


def _optional_positive(name: str, value, unit: str):
    if value is None:
        return None
    value = float(value)
    if not (np.isfinite(value) and value > 0):
        raise ParameterError(
            f"{name} must be positive, got {format_value(value, unit)}. Omit it for no limit."
        )
    return value


def _check_limits(min_length, max_length, max_stroke_ratio, min_sin_psi, max_stroke_speed):
    min_length = _optional_positive("min_length", min_length, "m")
    max_length = _optional_positive("max_length", max_length, "m")
    max_stroke_speed = _optional_positive("max_stroke_speed", max_stroke_speed, "m/s")
    if max_stroke_ratio is not None:
        max_stroke_ratio = float(max_stroke_ratio)
        if not (np.isfinite(max_stroke_ratio) and max_stroke_ratio > 1):
            raise ParameterError(
                f"max_stroke_ratio must exceed 1, got {format_value(max_stroke_ratio)}: the "
                "cylinder's extended length L_max is always longer than its retracted length "
                "L_min. Give a ratio above 1 (a cylinder's body holds its stroke: below 2)."
            )
    if min_length is not None and max_length is not None and min_length >= max_length:
        raise ParameterError(
            f"min_length={format_value(min_length, 'm')} must be below max_length="
            f"{format_value(max_length, 'm')}."
        )
    min_sin_psi = float(min_sin_psi)
    if not 0 <= min_sin_psi < 1:
        raise ParameterError(
            f"min_sin_psi must be in [0, 1), got {format_value(min_sin_psi)} (a margin on "
            "sin psi away from the singularity of eq. 3)."
        )
    return min_length, max_length, max_stroke_ratio, min_sin_psi, max_stroke_speed


def _check_motion(base, min_sin_psi: float) -> None:
    """The motion's $\\psi$ keeps eq. (3) regular, with the margin (the mounts cannot
    change it)."""
    sin_min = float(base.sin_psi_min)
    psi = f"psi ranges over [{format_value(np.rad2deg(base.psi_min), 'deg')}, " + (
        f"{format_value(np.rad2deg(base.psi_max), 'deg')}]"
    )
    if sin_min <= SINGULAR_SIN:
        raise GeometryError(
            f"eq. (3) is singular along this motion: {psi}, where sin(psi) reaches "
            f"{format_value(sin_min)}. No mounting can drive it; keep the boom between 0 and "
            "180 deg above the frame (change the motion)."
        )
    if sin_min < min_sin_psi:
        raise GeometryError(
            f"the motion's smallest sin(psi) is {format_value(sin_min)} ({psi}), below "
            f"min_sin_psi={format_value(min_sin_psi)}. psi does not depend on the mounts: "
            "change the motion or lower min_sin_psi."
        )


# -- the design ---------------------------------------------------------------------------


def _problem_motion(problem, params):
    """The optimum of `problem` (boom mode) as `jboom.optimize` solves it."""
    from .._criteria.constraints import check_feasible
    from .boom import optimize_motion

    if problem.mode != "boom":
        raise ParameterError(
            "mounting design takes a boom-mode motion (in boom mode M(t) and phi(t) do not "
            f"depend on the mounts), got mode {problem.mode!r}: use mode 'boom'."
        )
    manoeuvre, constraints = problem.manoeuvre(), problem.constraints()
    if constraints is not None:
        check_feasible(params, manoeuvre, constraints)
    result = optimize_motion(
        params,
        manoeuvre,
        problem.space(),
        problem.criterion(),
        problem.minimize_settings(),
        constraints=constraints,
        frame_start=problem.frame_start,
    )
    if int(result.status) != Status.CONVERGED:
        raise OptimizationError(
            f"the motion's optimizer did not converge (status {Status(int(result.status)).name})"
            ": raise max_iterations or loosen gtol of the problem, or give the motion."
        )
    return result.motion


def simulation_settings(params, duration) -> SimulationSettings:
    """The settings of a design's simulations: adaptive Dopri8 (diffrax), with room for 40
    steps per period of the frame."""
    max_steps = max(SimulationSettings().max_steps, fixed_steps_for(params, duration, 40))
    return SimulationSettings(solver="dopri8-diffrax", max_steps=max_steps)


def _simulated(params, motion, frame_start: str, n_save: int):
    settings = simulation_settings(params, motion.duration)
    sim = simulate(params, motion, frame_start=frame_start, n_save=n_save, settings=settings)
    check_simulation(sim, settings)
    return sim


def _range_text(values, unit):
    return f"[{format_value(np.min(values), unit)}, {format_value(np.max(values), unit)}]"


def _starts(objective, robust, data, limits, bounds, limit_values):
    """The solve's starts: the best point of a log-spaced grid over the bounds that meets the
    limits, and the best that meet them within each of `_START_SLACKS` (a feasible set
    narrower than the grid's spacing lies near those); or `GeometryError` naming the lengths
    the bounds can reach."""
    axes = [np.linspace(np.log(lo), np.log(hi), _GRID) for lo, hi in bounds]
    x = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
    values, worst, l_min, l_max = (
        np.asarray(v) for v in _on_grid(objective, robust, data, limits, x)
    )
    ok = worst <= 0
    if not np.any(ok):
        min_length, max_length, ratio, _, speed = limit_values
        ratios = l_max / l_min
        raise GeometryError(
            "no mounting within a1 in "
            f"[{format_value(bounds[0][0], 'm')}, {format_value(bounds[0][1], 'm')}], a2 in "
            f"[{format_value(bounds[1][0], 'm')}, {format_value(bounds[1][1], 'm')}] meets the "
            f"limits (min_length={format_value(min_length, 'm')}, max_length="
            f"{format_value(max_length, 'm')}, max_stroke_ratio={format_value(ratio)}, "
            f"max_stroke_speed={format_value(speed, 'm/s')}) over this motion: the bounds "
            f"reach L_min in {_range_text(l_min, 'm')}, L_max in {_range_text(l_max, 'm')} and "
            f"stroke ratios in {_range_text(ratios, '')}; the closest to the limits is L_min = "
            f"{format_value(l_min[np.argmin(worst)], 'm')}, L_max = "
            f"{format_value(l_max[np.argmin(worst)], 'm')}. Widen the bounds or relax the limits."
        )
    return np.stack([x[np.argmin(np.where(worst <= s, values, np.inf))] for s in _START_SLACKS])


def design_mounting(
    problem=None,
    *,
    motion: BoomMotion | None = None,
    params: BoomParameters | None = None,
    objective: str = "peak",
    a1_bounds=(0.2, 2.0),
    a2_bounds=(0.2, 2.0),
    min_length: float | None = None,
    max_length: float | None = None,
    max_stroke_ratio: float | None = 2.0,
    min_sin_psi: float = 0.05,
    max_stroke_speed: float | None = None,
    frame_start: str | None = None,
    smoothing: float = 1e-6,
    stiffness=None,
    robust: str = "mean",
    stiffness_range=None,
) -> MountingDesign:
    """The cylinder's mounting $(a_1, a_2)$ that minimises `objective` for a boom-mode motion
    (see the module's docstring for the maths).

    **Arguments:**
    - `problem`: a `jboom.Problem` (default: the paper's case, RMS torque over 1 s); its
      optimum is the motion unless `motion` is given, and it gives `params` and `frame_start`.
    - `motion`: the boom's motion $\\alpha(t)$ (a `jboom.BoomMotion`), instead of the optimum.
    - `params`: the `jboom.BoomParameters` (default: the problem's); their mounts are
      replaced by the design. The solve starts from the best points of an 81 x 81
      log-spaced grid over the bounds that meet the limits (or nearly), and the best of the
      optima is taken.
    - `objective`: `"peak"` (max $|F_1|$, N), `"rms"` (RMS of $F_1$, N) or `"speed"`
      (max $|\\dot L|$, m/s).
    - `a1_bounds`, `a2_bounds`: `(LO, HI)` in m.
    - `min_length`, `max_length` (m): limits on the cylinder's length over the motion;
      `max_stroke_ratio`: on $L_{max}/L_{min}$ (above 1; `None`: no limit);
      `min_sin_psi`: the margin of $\\sin\\psi$ (a check of the motion);
      `max_stroke_speed` (m/s): on $|\\dot L|$.
    - `frame_start`: `"zero"` or `"equilibrium"` (default: the problem's).
    - `smoothing`: the smooth maximum's error bound, relative to the start's peak.
    - `stiffness`: optional, a sample of base stiffnesses $c$ (N/m) for a robust design: the
      motion is simulated at each, the objective is their mean (`robust="mean"`) or their
      smooth maximum (`robust="max"`), and the limits hold at every one;
      `stiffness_range` `(LO, HI)`: instead, `STIFFNESS_POINTS` log-spaced values in it.

    **Returns:** a `MountingDesign`. Raises `ParameterError` for bad limits, `GeometryError`
    where the motion makes eq. (3) singular or no mounting in the bounds meets the limits, and
    `OptimizationError` if the solve fails.
    """
    from .problem import Problem

    if objective not in OBJECTIVES:
        raise ParameterError(f"objective must be one of {OBJECTIVES}, got {objective!r}.")
    if not 0 < smoothing < 1:
        raise ParameterError(f"smoothing must be in (0, 1), got {format_value(smoothing)}.")
    bounds = (_bounds("a1_bounds", a1_bounds), _bounds("a2_bounds", a2_bounds))
    limit_values = _check_limits(
        min_length, max_length, max_stroke_ratio, min_sin_psi, max_stroke_speed
    )
    min_length, max_length, max_stroke_ratio, min_sin_psi, max_stroke_speed = limit_values
    problem = Problem() if problem is None else problem
    params = problem.parameters() if params is None else params
    frame_start = problem.frame_start if frame_start is None else frame_start
    optimal = motion is None
    motion = _problem_motion(problem, params) if optimal else motion

    if stiffness_range is not None:
        if stiffness is not None:
            raise ParameterError("give stiffness or stiffness_range, not both.")
        low, high = _bounds("stiffness_range", stiffness_range, "N/m")
        stiffness = np.geomspace(low, high, STIFFNESS_POINTS)
    samples_of = _stiffness_sample(params, stiffness, robust)
    n_save = max(save_points_for(p, motion.duration) for p in (params, *samples_of))
    sim = _simulated(params, motion, frame_start, n_save)
    rows = []  # per stiffness: its parameters, simulation and measures
    for p in samples_of or [params]:
        run = sim if p is params else _simulated(p, motion, frame_start, n_save)
        base = jax.tree.map(np.asarray, measure(p, motion, run.t, run.phi, run.phi_dot))
        _check_motion(base, min_sin_psi)
        rows.append((p, run, base, dense_samples(p, motion, run.t, run.phi, run.phi_dot)))
    samples = [row[3] for row in rows]
    # sin(psi) > 0 along the motion: psi stays in one interval where cos is decreasing
    data = _Data(
        params=params,
        psi=jnp.stack([x.psi for x in samples]),
        psi_dot=jnp.stack([x.psi_dot for x in samples]),
        torque=jnp.stack([x.torque for x in samples]),
        weight=jnp.stack([x.weight for x in samples]),
        cos_min=jnp.asarray(np.cos(max(row[2].psi_max for row in rows))),
        cos_max=jnp.asarray(np.cos(min(row[2].psi_min for row in rows))),
    )

    def inverse(value):
        return 0.0 if value is None else 1.0 / value

    limits = _Limits(
        log_lo=jnp.log(jnp.asarray([b[0] for b in bounds])),
        log_hi=jnp.log(jnp.asarray([b[1] for b in bounds])),
        min_length=jnp.asarray(0.0 if min_length is None else min_length),
        inv_max_length=jnp.asarray(inverse(max_length)),
        inv_max_ratio=jnp.asarray(inverse(max_stroke_ratio)),
        inv_max_speed=jnp.asarray(inverse(max_stroke_speed)),
    )
    k, n = data.psi.shape
    # the values a smooth maximum takes: +-v of each sample (of one row, or of all rows)
    n_values = {"rms": 2 * k, "mean": 2 * n, "max": 2 * k * n}
    n_values = n_values["rms" if objective == "rms" else robust]
    starts = _starts(objective, robust, data, limits, bounds, limit_values)
    at_start = _objective(objective, robust, data, jnp.exp(jnp.asarray(starts[0])))
    scale = float(np.asarray(at_start))
    if objective == "rms" and robust == "mean":
        targets = np.array([1.0])
    else:
        stages = int(np.ceil(np.log10(1e-2 / smoothing))) + 1
        targets = np.geomspace(1e-2, smoothing, max(stages, 2))
    betas = np.log(n_values) / (targets * scale)
    iterations, within = 0, True
    for _ in range(_SPEED_ROUNDS):
        results, used = _solve(
            objective, robust, data, limits, starts, jnp.asarray(scale), jnp.asarray(betas)
        )
        results = jax.tree.map(np.asarray, results)
        # the best of the starts' optima (converged ones first)
        rank = np.where(results.status == Status.CONVERGED, results.value, np.inf)
        rank = rank if np.isfinite(rank).any() else results.value
        # of equal optima (the objective is symmetric in a1 and a2), the smallest a1
        ties = rank <= np.min(rank) + 1e-9 * abs(np.min(rank))
        best = int(np.argmin(np.where(ties, results.x[:, 0], np.inf)))
        result = jax.tree.map(lambda r, i=best: r[i], results)
        iterations += int(used[best])
        if int(result.status) == Status.DIVERGED or not np.all(np.isfinite(result.x)):
            raise OptimizationError(
                "the mounting design diverged (non-finite objective or constraints); check "
                "the motion and the limits."
            )
        a = np.exp(result.x)
        exact = [
            jax.tree.map(
                np.asarray,
                measure(_mounted(p, jnp.asarray(a)), motion, run.t, run.phi, run.phi_dot),
            )
            for p, run, _, _ in rows
        ]
        worst = _worst(exact)
        if max_stroke_speed is None:
            break
        # the limit holds at the samples; tighten it there by the continuous peak's excess
        excess = worst["peak_stroke_speed"] / max_stroke_speed
        within = excess <= 1 + _SPEED_RTOL
        if within:
            break
        limits = eqx.tree_at(lambda m: m.inv_max_speed, limits, limits.inv_max_speed * excess)
        starts = np.concatenate([result.x[None], starts[1:]])
    reports = _reports(data, limits, result, a, scale, limit_values, bounds, worst)
    fields = {"peak": "peak_rod_force", "rms": "rms_rod_force", "speed": "peak_stroke_speed"}
    each = np.array([float(getattr(m, fields[objective])) for m in exact])
    per_stiffness = {}
    if samples_of:
        per_stiffness = {"stiffness": tuple(float(p.stiffness) for p in samples_of)}
        for name in ("peak_rod_force", "rms_rod_force", "peak_stroke_speed", "peak_power"):
            per_stiffness[name] = tuple(float(getattr(m, name)) for m in exact)
    return MountingDesign(
        a1=float(a[0]),
        a2=float(a[1]),
        objective=objective,
        objective_value=float(np.max(each) if robust == "max" else np.mean(each)),
        peak_force=worst["peak_rod_force"],
        rms_force=worst["rms_rod_force"],
        peak_power=worst["peak_power"],
        peak_stroke_speed=worst["peak_stroke_speed"],
        cylinder_length_min=worst["length_min"],
        cylinder_length_max=worst["length_max"],
        stroke_ratio=worst["length_max"] / worst["length_min"],
        sin_psi_min=worst["sin_psi_min"],
        constraints=reports,
        smoothing_bound=0.0 if len(targets) == 1 else float(np.log(n_values) / betas[-1]),
        converged=int(result.status) == Status.CONVERGED and within,
        iterations=int(iterations),
        outer_iterations=int(result.outer_iterations),
        params=_mounted(params, jnp.asarray(a)),
        given=params,
        motion=motion,
        simulation=sim,
        robust=robust if samples_of else None,
        per_stiffness=per_stiffness,
        frame_start=frame_start,
        problem=problem if optimal else None,
    )


def _worst(exact) -> dict:
    """The worst of each stiffness's measures at the design: the largest peaks and RMS
    values and the extreme lengths."""
    largest = ("peak_rod_force", "rms_rod_force", "peak_stroke_speed", "peak_power", "length_max")
    out = {name: max(float(getattr(m, name)) for m in exact) for name in largest}
    for name in ("length_min", "sin_psi_min"):
        out[name] = min(float(getattr(m, name)) for m in exact)
    return out


def _stiffness_sample(params, stiffness, robust: str) -> list:
    """The `BoomParameters` of each stiffness of the sample (none: `[]`)."""
    if robust not in ROBUST:
        raise ParameterError(f"robust must be one of {ROBUST}, got {robust!r}.")
    if stiffness is None:
        return []
    values = np.atleast_1d(np.asarray(stiffness, dtype=float))
    if values.ndim != 1 or values.size == 0 or not np.all(np.isfinite(values) & (values > 0)):
        raise ParameterError(
            f"stiffness must be one or more positive values in N/m, got {format_value(values)}."
        )
    return [eqx.tree_at(lambda p: p.stiffness, params, jnp.asarray(c)) for c in values]


def _reports(data, limits, result, a, scale, limit_values, bounds, worst):
    """A `MountingConstraint` per constraint set: margins from the exact measures, multipliers
    as $\\partial f^*/\\partial q = $ `scale` $\\nu\\,\\partial g/\\partial q$."""
    min_length, max_length, max_ratio, min_sin_psi, max_speed = limit_values
    nu = result.inequality_multipliers
    g = np.asarray(_constraints(data, limits, jnp.asarray(result.x)))
    l_min, l_max = worst["length_min"], worst["length_max"]
    ratio = l_max / l_min
    reports = []

    def add(name, value, limit, margin, scaled, multiplier):
        multiplier = multiplier + 0.0  # no negative zero
        active = bool(scaled >= -ACTIVE_TOLERANCE)
        reports.append(
            MountingConstraint(name, float(value), float(limit), float(margin), active, multiplier)
        )

    for k, (lo, hi) in enumerate(bounds):
        name = f"a{k + 1}"
        add(f"{name}_min", a[k], lo, a[k] - lo, g[k], float(scale * nu[k] / lo))
        add(f"{name}_max", a[k], hi, hi - a[k], g[2 + k], float(-scale * nu[2 + k] / hi))
    if min_length is not None:
        add("min_length", l_min, min_length, l_min - min_length, g[4], float(scale * nu[4] / l_min))
    if max_length is not None:
        mult = float(-scale * nu[5] * l_max / max_length**2)
        add("max_length", l_max, max_length, max_length - l_max, g[5], mult)
    if max_ratio is not None:
        add(
            "max_stroke_ratio",
            ratio,
            max_ratio,
            max_ratio - ratio,
            g[6],
            float(-scale * nu[6] * ratio / max_ratio**2),
        )
    if max_speed is not None:
        mult = float(-scale * np.sum(nu[7:] * (g[7:] + 1)) / max_speed)
        peak = worst["peak_stroke_speed"]
        add("max_stroke_speed", peak, max_speed, max_speed - peak, np.max(g[7:]), mult)
    sin_min = worst["sin_psi_min"]
    reports.append(
        MountingConstraint("min_sin_psi", sin_min, min_sin_psi, sin_min - min_sin_psi, False, 0.0)
    )
    return tuple(reports)
