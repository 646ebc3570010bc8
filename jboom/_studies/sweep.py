"""The sweep runner: a grid of problems, cut into chunks, each chunk optimized and simulated in
one batched call (`jboom.solve_batch`) and written atomically; a killed run resumes.

Output folder layout:

- `sweep.json`: the configuration and its hash (written first; a folder whose `sweep.json`
  holds another hash is refused, and nothing in it is touched);
- `chunks/chunk-NNNNN.npz`: one file per finished chunk (written to a temporary file, synced,
  then renamed: a chunk file is complete or absent), holding its point indices, the
  configuration hash and a checksum (`jboom._io.chunks`); at a resume, a file that fails its
  checks is moved to `chunks/damaged/` and its chunk computed again;
- `sweep.nc` (the labelled dataset, `jboom._io.dataset`), `summary.json` and `provenance.json`,
  written when every chunk is done;
- `.jboom-lock`: the lock the run holds on the folder (`jboom._io.lock`).

Which folders a sweep takes (missing, empty, a sweep's; others with `overwrite`) is
`jboom._io.folders`'s rule; the temporary files of a killed run are removed at the next
(`jboom._io.leftovers`).

Points are sorted by the number of frame steps they need before being cut into chunks (most
expensive first, so that the progress bar's ETA errs on the long side), so that the lanes of one
chunk need similar step counts (see `jboom._studies.batch`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import re
import sys
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .._errors import ParameterError
from .._io.chunks import ChunkError, load_chunk, save_chunk, set_aside
from .._io.files import json_bytes, write_atomic
from .._io.folders import check_output_folder, check_writable, clear_folder, folder_kind
from .._io.leftovers import clean_file_leftovers
from .._io.lock import FolderLock, lock_name, remove_free_locks
from .._problems.problem import Problem
from .._problems.schema import OPTIONS, WEIGHT_AXIS, axis_option, check_keys, options_for
from .grid import (
    Axis,
    check_positive,
    chunk_slices,
    parse_choices,
    parse_values,
    product_points,
)
from .status import (
    PointStatus,
    constrained_status,
    failure_counts,
    infeasible_reasons,
    mask_failed,
)

__all__ = ["Group", "SweepConfig", "run_sweep", "sweep_config_from_mapping"]


#: The bounds of a constrained problem: numeric axes (their presence is the group's).
_BOUNDS = ("max_speed", "max_torque", "max_rod_force")

#: A grid of more points than this is refused unless the runner's `force` is set.
MAX_POINTS = 10**6

#: The runner's settings that say how a sweep runs, not what it computes: left out of
#: `SweepConfig.to_dict` and so of the configuration hash.
RUN_ONLY = ("force", "num_processes", "process_id", "coordinator")

#: The memory of the process itself in `SweepConfig.memory_estimate`: JAX, XLA and the
#: compiled programs.
RUNTIME_BYTES = 10**9


def _sweep_defaults() -> dict:
    """The options whose default differs in a sweep (e.g. `n_save`: no trajectories)."""
    return {
        o.name: o.default_for(command="sweep")
        for o in options_for()
        if o.default_for(command="sweep") is not o.default
    }


def _swept_names() -> list[str]:
    return [o.name for o in options_for() if o.sweep in ("axis", "group")]


def _option_axis(option, name: str, spec) -> Axis:
    """The axis of `spec` (text or a list) for `option`, by its kind."""
    if option.kind is bool:
        return parse_choices(spec, name, (False, True))
    if option.choices:
        return parse_choices(spec, name, option.choices)
    return parse_values(spec, name, integer=option.kind is int)


def _check_axis(axis: Axis, option) -> None:
    """Every value of `axis` checked against `option`'s type and range."""
    if option.kind is dict:
        check_positive(axis, allow_zero=True)
    elif option.kind is int:
        for value in axis.values.tolist():
            option.check(value)
    elif option.low == 0 and not axis.categorical:
        check_positive(axis, allow_zero=not option.low_open, unit=" " + option.unit)


def _item(value):
    """A NumPy scalar of an axis as a plain Python value."""
    return value.item() if hasattr(value, "item") else value


@dataclasses.dataclass(frozen=True)
class Group:
    """The points of a sweep that share one compiled program: the `values` of the swept
    options that change the program's shape or structure (`Option.sweep == "group"`), the
    points' flat indices `index` (C order, increasing), and the `problem` that stands for them
    (their group values, the fixed values and the first value of each other axis)."""

    values: dict
    index: np.ndarray
    problem: Problem


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A whole sweep: the swept `axes`, the `problem` every point solves (a `Problem`, or a
    mapping of its values; a swept option takes the axis' values) and the `runner`'s settings
    (`chunk_size`, `steps_per_period`, `min_steps`, `force`, and `num_processes`,
    `process_id`, `coordinator` for a sweep across processes: the schema's `runner` section,
    defaults filled in).

    An axis is named by its option (`stiffness`, `rate_weight`, `ends`, `n_control`, ...) or,
    for a weight of the criterion, `weight_<term>` (`weight_residual`). Numeric options of the
    model, the manoeuvre and the criterion vary between the lanes of one compiled program;
    the options that change its shape or structure (`Option.sweep == "group"`: `n_control`,
    `degree`, `ends`, `monotone`, `mode`, `frame_start`, `zero_residual`,
    `constraint_method`) split the grid into `groups`, one compiled program each. A
    cylinder-mode group (`mode = "cylinder"`) solves each point as
    `jboom.optimize_cylinder_motion` does: the boom-mode problem with the frame's terminal
    condition (`zero_residual`) and the frame starting in equilibrium, in the spline space of
    $\\alpha$ that resolves the frame's period (`Problem.space`, sized for the group's
    stiffest point and longest duration unless `n_control` is given). A term of the criterion is in every
    point's program when it is given (fixed or swept), also where its weight is 0; so is a
    bound (`max_speed`, `max_torque`, `max_rod_force`), whose values are per-lane data
    (`constraints`).

    Validated at construction, before anything is computed or written: every point's values,
    every group's problem (its error names the group), the grid's size (at most `MAX_POINTS`
    points) and its estimated memory (`memory_estimate`, at most the machine's), both unless
    `force`; a constraint method that cannot solve a group's criterion
    (`jboom._problems.boom.check_constraint_method`); a cylinder-mode point whose base is too
    soft for a unique cylinder-held equilibrium; an option the batched solver does not run
    (`Option.sweep == "no"`: `rtol`, `curve_rtol`, `max_n_control`) is refused unless at its
    default. Bounds that no
    motion of a point meets are not refused: that point ends `infeasible`."""

    axes: tuple[Axis, ...]
    problem: Problem | Mapping = dataclasses.field(default_factory=dict)
    runner: Mapping = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        axes = tuple(self.axes)
        if not axes:
            raise ParameterError(
                "nothing to sweep: give a range (START:STOP:N[:log]) or a list (A,B,...) for "
                f"at least one of {_swept_names()} or a criterion weight (--weight TERM=...)."
            )
        product_points(axes)  # no parameter twice
        given = self.problem.given if isinstance(self.problem, Problem) else dict(self.problem)
        for axis in axes:
            option = axis_option(axis.name)
            if option.sweep not in ("axis", "group"):
                raise ParameterError(
                    f"{axis.name} cannot vary between the points of a sweep yet: give it one "
                    f"value. Options that may be swept: {_swept_names()}."
                )
            term = axis.name[len(WEIGHT_AXIS) :] if option.kind is dict else None
            if axis.name in given or term in given.get("weights", {}):
                raise ParameterError(f"{axis.name} is given both as a fixed value and swept.")
            _check_axis(axis, option)
        check_keys(self.runner, "sweep")
        runner = {}
        for option in options_for("sweep", section="runner"):
            runner[option.name] = option.check(self.runner.get(option.name, option.default))
        unknown = sorted(set(self.runner) - set(runner))
        if unknown:
            raise ParameterError(f"{unknown} are options of the problem, not of the runner.")
        object.__setattr__(self, "axes", axes)
        object.__setattr__(self, "runner", runner)
        n_points = self.n_points
        if n_points > MAX_POINTS and not runner["force"]:
            raise ParameterError(
                f"the grid has {n_points:,} points ({' x '.join(map(str, self.shape))}), more "
                f"than {MAX_POINTS:,}: refused before anything runs. Use fewer points, or pass "
                "--force (key force) to run it."
            )
        self._check_weight_lanes()
        groups = self._build_groups(given)
        object.__setattr__(self, "groups", groups)
        object.__setattr__(self, "problem", groups[0].problem)
        for option in options_for():
            value = getattr(self.problem, option.name)
            if option.sweep == "no" and value != option.default_for(self.problem.mode, "sweep"):
                raise ParameterError(
                    f"{option.name} = {value!r} cannot run in a sweep yet: the batched solver "
                    "(jboom.solve_batch) solves each point with its group's fixed number of "
                    "control points (n_control), without jboom optimize's error-controlled "
                    f"choice. Leave {option.name} out, or run jboom optimize for this case."
                )
        from .._problems.boom import check_constraint_method

        self.batch()  # every point's parameters are checked here
        for group in groups:
            self._check_cylinder_points(group)
        for group in groups:
            try:
                criterion = self.criterion(group)
                constraints = self.constraints(group)
                if constraints is not None:
                    check_constraint_method(constraints, criterion)
            except ParameterError as error:
                raise ParameterError(f"{self._in_group(group)}{error}") from None
        self._check_memory()

    def _in_group(self, group: Group) -> str:
        return f"in the group {group.values}: " if group.values else ""

    def _build_groups(self, given: Mapping) -> tuple[Group, ...]:
        """The groups of the grid, in C order of their first point, each with its problem."""
        positions = [k for k, a in enumerate(self.axes) if axis_option(a.name).sweep == "group"]
        index = np.unravel_index(np.arange(self.n_points), self.shape)
        group_shape = tuple(len(self.axes[k]) for k in positions)
        if positions:
            group_of = np.ravel_multi_index([index[k] for k in positions], group_shape)
        else:
            group_of = np.zeros(self.n_points, dtype=int)
        lanes = {}
        for axis in self.axes:
            option = axis_option(axis.name)
            if option.sweep == "axis" and option.kind is dict:
                lanes.setdefault("weights", {})[axis.name[len(WEIGHT_AXIS) :]] = float(
                    np.max(axis.values)
                )
            elif option.sweep == "axis":
                lanes[axis.name] = float(axis.values[0])
        weights = {**given.get("weights", {}), **lanes.pop("weights", {})}
        groups = []
        for g in range(int(np.prod(group_shape))):
            sub = np.unravel_index(g, group_shape)
            values = {
                self.axes[k].name: _item(self.axes[k].values[i])
                for k, i in zip(positions, sub, strict=True)
            }
            mapping = {**_sweep_defaults(), **given, **lanes, **values}
            if weights:
                mapping["weights"] = weights
            try:
                problem = Problem(mapping)
            except ParameterError as error:
                point = {**lanes, **values}
                where = f"in the group {values}" if values else f"at grid point {point}"
                raise ParameterError(f"{where}: {error}") from None
            groups.append(Group(values, np.flatnonzero(group_of == g), problem))
        return tuple(groups)

    def _check_weight_lanes(self) -> None:
        """Refuse a point where every weight of the criterion is 0."""
        swept = self.lane_values()
        terms = {a.name[len(WEIGHT_AXIS) :] for a in self.axes if axis_option(a.name).kind is dict}
        if not terms:
            return
        total = np.zeros(self.n_points)
        for term, weight in {"torque": 1.0, **self._given_weights()}.items():
            if term not in terms:
                total += weight
        for term in terms:
            total += swept[WEIGHT_AXIS + term]
        if np.any(total <= 0):
            i = int(np.argmax(total <= 0))
            point = {name: _item(values[i]) for name, values in swept.items()}
            raise ParameterError(
                f"at grid point {point}: every weight of the criterion is 0, there is nothing "
                "to minimize. Give a term a positive weight at every point (torque weighs 1 "
                "unless given)."
            )

    def _given_weights(self) -> dict:
        given = self.problem.given if isinstance(self.problem, Problem) else dict(self.problem)
        return dict(given.get("weights", {}))

    @classmethod
    def from_mapping(cls, mapping: Mapping) -> SweepConfig:
        """A `SweepConfig` from `{key: value}` (the keys of `jboom sweep`: every option of the
        schema): a value of a numeric option given as text (`"1e5:1e7:64:log"`,
        `"0,450,900"`) or a list of numbers is an axis, and so is a list of values of an
        option of choices or a boolean (`"rest,smooth"`, `[false, true]`) and a weight given
        as text or a list (`weights = {residual = "0,1,10"}`: the axis `weight_residual`);
        anything else is a fixed value."""
        check_keys(mapping, "sweep")
        axes, values, runner = [], {}, {}
        for key, value in mapping.items():
            option = OPTIONS[key]
            if option.section == "runner":
                runner[key] = value
            elif option.kind is dict and isinstance(value, Mapping):
                fixed = {}
                for term, weight in value.items():
                    if isinstance(weight, str | list | tuple):
                        axes.append(parse_values(weight, WEIGHT_AXIS + str(term)))
                        axis_option(WEIGHT_AXIS + str(term))  # a known term
                    else:
                        fixed[term] = weight
                if fixed or not value:
                    values[key] = fixed
            elif _is_axis(option, value):
                if option.sweep not in ("axis", "group"):
                    raise ParameterError(
                        f"{key} cannot vary between the points of a sweep yet: give it one "
                        f"value, got {value!r}. Options that may be swept: {_swept_names()}."
                    )
                axes.append(_option_axis(option, key, value))
            else:
                values[key] = value
        return cls(tuple(axes), values, runner)

    # -- derived --------------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a) for a in self.axes)

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape))

    def to_dict(self) -> dict:
        """The axes, the problem's values (`fixed`, without the swept options) and the
        runner's settings (without `RUN_ONLY`'s): the record of `sweep.json` and of the dataset."""
        swept = {a.name for a in self.axes}
        fixed = {k: v for k, v in self.problem.to_dict().items() if k not in swept}
        fixed["weights"] = {
            k: v for k, v in fixed["weights"].items() if WEIGHT_AXIS + k not in swept
        }
        return {
            "axes": [a.to_dict() for a in self.axes],
            "fixed": dict(sorted(fixed.items())),
            **{k: v for k, v in self.runner.items() if k not in RUN_ONLY},
        }

    @property
    def hash(self) -> str:
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def lane_values(self, index=None) -> dict[str, np.ndarray]:
        """The swept values of the points `index` (default: all), one flat array per axis."""
        swept = product_points(self.axes)
        if index is not None:
            swept = {k: v[index] for k, v in swept.items()}
        return swept

    def batch(self, index=None):
        """`(BoomParameters, Manoeuvre)` of the points `index` (default: all), each leaf of
        leading length `len(index)`. A `ParameterError` names the first bad point."""
        swept = self.lane_values(index)
        try:
            params = self.problem.parameters(swept)
            manoeuvre = self.problem.manoeuvre(swept)
        except ParameterError:
            self._raise_at_first_bad_point()
            raise
        from .batch import broadcast_batch

        size = len(next(iter(swept.values())))
        return broadcast_batch(params, size), broadcast_batch(manoeuvre, size)

    def _raise_at_first_bad_point(self, group: Group | None = None):
        """Raise the `ParameterError` of the first point (of `group`: with its problem; default
        every point, with the first group's) whose model or manoeuvre the problem refuses."""
        names = [o.name for o in options_for() if o.section in ("model", "manoeuvre")]
        problem = self.problem if group is None else group.problem
        index = np.arange(self.n_points) if group is None else group.index
        swept = {k: v for k, v in self.lane_values(index).items() if k in names}
        where = "" if group is None else self._in_group(group)
        for i in range(index.size):
            point = {name: float(values[i]) for name, values in swept.items()}
            try:
                problem.replace(**point)
            except ParameterError as error:
                raise ParameterError(f"{where}at grid point {point}: {error}") from None

    def _check_cylinder_points(self, group: Group) -> None:
        """In a cylinder-mode group, refuse the first point whose base is too soft for a unique
        cylinder-held equilibrium (`jboom._problems.cylinder.check_held_stability`)."""
        if group.problem.mode != "cylinder":
            return
        from .._problems.cylinder import check_held_stability

        params, _ = self.batch(group.index)
        try:
            check_held_stability(params)
        except ParameterError:
            self._raise_at_first_bad_point(group)
            raise

    def minimize_settings(self, group: Group | None = None):
        return (group or self.groups[0]).problem.minimize_settings()

    @property
    def criterion_swept(self) -> list[str]:
        """The axes of the criterion: `rate_weight` and `weight_<term>`."""
        return [
            a.name for a in self.axes if a.name == "rate_weight" or axis_option(a.name).kind is dict
        ]

    @property
    def criterion_name(self) -> str:
        """`"rms_torque"` (eq. 5), or the weighted criterion's terms, e.g.
        `"weighted: torque=1, residual=10"` (with `rate_weight` if not 0); a swept weight or
        `rate_weight` is named by its axis (`residual=weight_residual`)."""
        swept = set(self.criterion_swept)
        problem = self.problem
        if problem.trivial_criterion and not swept:
            return "rms_torque"
        weights = {"torque": 1.0, **problem.weights}
        text = "weighted: " + ", ".join(
            f"{k}={WEIGHT_AXIS + k if WEIGHT_AXIS + k in swept else f'{float(w):g}'}"
            for k, w in weights.items()
        )
        if "rate_weight" in swept:
            return text + "; rate_weight=rate_weight (swept) s"
        return text + (f"; rate_weight={problem.rate_weight:g} s" if problem.rate_weight else "")

    @property
    def criterion_definition(self) -> str:
        """The criterion's definition in words and formulas (the dataset's attribute)."""
        if self.criterion_name == "rms_torque":
            return "RMS drive torque sqrt(mean(M^2)) (eq. 5), N m"
        return (
            "S sqrt(sum_i w_i (v_i/s_i)^2) (N m, an equivalent torque; docs/criteria.md): "
            "terms v_i with reference scales s_i, torque = C_delta = sqrt(mean(M^2 + delta^2 "
            f"M'^2)) with delta = rate_weight; {self.criterion_name.removeprefix('weighted: ')}"
        )

    def criterion(self, group: Group | None = None, steps_per_period: int = 20):
        """The criterion of the points of `group` (default: the first): `RMSTorque()` without
        `weights` and `rate_weight`, else the group's `WeightedCriterion` (as `jboom
        optimize`'s) with a leading axis of the group's points on its weights and
        `rate_weight` where they are swept; its simulated terms use equal steps,
        `steps_per_period` per frame period, sized for the group's stiffest point and longest
        duration (`jboom.fixed_steps_for`): one static setting, so one compiled program for
        every chunk of the group."""
        from .._criteria.criteria import RMSTorque, WeightedCriterion

        group = group or self.groups[0]
        problem = group.problem
        swept = self.criterion_swept
        if problem.trivial_criterion and not swept:
            return RMSTorque()
        params, manoeuvre = self.batch(group.index)
        criterion = problem.criterion(params, np.asarray(manoeuvre.duration), steps_per_period)
        if not swept:
            return criterion
        lanes = self.lane_values(group.index)
        weights = {
            name: lanes.get(WEIGHT_AXIS + name, np.full(group.index.size, float(weight)))
            for name, weight in criterion.weights.items()
        }
        rate = lanes.get("rate_weight", np.full(group.index.size, float(criterion.rate_weight)))
        return WeightedCriterion(
            weights,
            rate,
            frame_start=criterion.frame_start,
            simulation=criterion.simulation,
            n_grid=criterion.n_grid,
            sharpness=criterion.sharpness,
            quadrature_order=criterion.quadrature_order,
        )

    def space(self, group: Group | None = None):
        """The `SplineSpace` of the points of `group` (default: the first): the group's
        (`Problem.space`); in cylinder mode without `n_control`, the resolution of the frame's
        period for the group's stiffest point and longest duration (one program for the
        group; a point then equals `jboom optimize --mode cylinder` with that `n_control`)."""
        group = group or self.groups[0]
        if group.problem.mode != "cylinder" or group.problem.n_control is not None:
            return group.problem.space()
        params, manoeuvre = self.batch(group.index)
        return group.problem.space(params=params, duration=np.asarray(manoeuvre.duration))

    def constraints(self, group: Group | None = None):
        """The `jboom.MotionConstraints` of the points of `group` (default: the first), or
        `None` without constraints: the group's (`zero_residual`, `constraint_method` and which
        bounds are set are structural), with a leading axis of the group's points on each
        swept bound (SI units), and the frame simulation of `jboom.constraint_simulation`
        sized for the group's stiffest point and longest duration: one static setting, so one
        compiled program for every chunk of the group."""
        from .._problems.boom import constraint_simulation

        group = group or self.groups[0]
        constraints = group.problem.constraints()
        if constraints is None:
            return None
        params, manoeuvre = self.batch(group.index)
        lanes = self.lane_values(group.index)
        bounds = {
            name: OPTIONS[name].to_si(np.asarray(lanes[name], dtype=float))
            for name in _BOUNDS
            if name in lanes
        }
        space = self.space(group)
        simulation = constraint_simulation(params, np.asarray(manoeuvre.duration), space)
        return dataclasses.replace(constraints, simulation=simulation, **bounds)

    def group_batch(self, group: Group | None = None, criterion=None) -> tuple:
        """`(params, manoeuvre, criterion, constraints)` of the points of `group` (default:
        the first), every array leaf with the leading axis of the group's points: the
        arguments of `jboom.solve_batch` for the whole group (`criterion` default: the
        group's, `criterion(group)`)."""
        from .batch import broadcast_batch

        group = group or self.groups[0]
        size = group.index.size
        params, manoeuvre = self.batch(group.index)
        lanes = criterion if criterion is not None else self.criterion(group)
        constraints = broadcast_batch(self.constraints(group), size)
        return params, manoeuvre, broadcast_batch(lanes, size), constraints

    def frame_settings(self, group: Group | None = None):
        """The `jboom.FrameSettings` of the frame response of the points of `group` (default:
        the first): the runner's steps per period, at most the group's largest equal-step
        count, a grid that resolves its frame periods, the group's frame start and saved
        points."""
        from .._simulation.measures import save_points_for
        from .batch import FrameSettings

        group = group or self.groups[0]
        params, manoeuvre = self.batch(group.index)
        steps = _equal_steps(params, manoeuvre.duration, self.runner)
        return FrameSettings(
            steps_per_period=self.runner["steps_per_period"],
            min_steps=self.runner["min_steps"],
            max_steps=int(steps.max()),
            n_grid=max(FrameSettings().n_grid, save_points_for(params, manoeuvre.duration)),
            frame_start=group.problem.frame_start,
            n_save=group.problem.n_save,
        )

    @property
    def constrained(self) -> dict:
        """What the sweep constrains: `{"zero_residual": in any group (cylinder mode's
        terminal condition included), "max_speed": set, ...}` (the bounds are set in every
        group or in none)."""
        problems = [group.problem for group in self.groups]
        out = {"zero_residual": any(p.zero_residual or p.mode == "cylinder" for p in problems)}
        out.update({name: getattr(self.problem, name) is not None for name in _BOUNDS})
        return out

    # -- size -----------------------------------------------------------------------------

    def memory_estimate(self) -> int:
        """A rough estimate (bytes) of the sweep's largest memory: the chunk being solved
        (per lane, the frame response's step buffers, the criterion's simulation with its
        sensitivities over the control points, the optimizer's curvature and the saved
        trajectories) plus every point's results, held about three times over (the chunk
        files, the assembled fields, the dataset), plus `RUNTIME_BYTES` for JAX and the
        compiled programs."""
        from .batch import FrameSettings

        lanes = min(self.runner["chunk_size"], self.n_points)
        n_save = self.problem.n_save
        n_grid = FrameSettings().n_grid
        chunk = 0
        widest = 0
        for group in self.groups:
            params, manoeuvre = self.batch(group.index)
            steps = _equal_steps(params, manoeuvre.duration, self.runner)
            n = self.space(group).n_control
            widest = max(widest, n)
            simulated = 0
            if not group.problem.trivial_criterion or self.criterion_swept:
                if group.problem.criterion(params, np.asarray(manoeuvre.duration)).needs_simulation:
                    simulated = 13 * int(np.max(steps)) * 2 * (n + 1)
            per_lane = 40 * int(np.max(steps)) + 10 * n_grid + 4 * n * n + simulated + 4 * n_save
            chunk = max(chunk, 8 * min(lanes, group.index.size) * per_lane)
        results = 3 * 8 * self.n_points * (widest + 3 * n_save + 24)
        return RUNTIME_BYTES + chunk + results

    def _check_memory(self) -> None:
        available = _machine_memory()
        if self.runner["force"] or available is None:
            return
        needed = self.memory_estimate()
        if needed > available:
            raise ParameterError(
                f"the sweep needs an estimated {_bytes_text(needed)} of memory, more than this "
                f"machine's {_bytes_text(available)} ({self.n_points:,} points, chunk_size "
                f"{self.runner['chunk_size']}, n_save {self.problem.n_save}): refused before "
                "anything runs. Use fewer points, a smaller --chunk-size or --n-save, or pass "
                "--force (key force) to run it."
            )


def _is_axis(option, value) -> bool:
    """Whether `value` of `option` (from a config file or the command line) is an axis: a list,
    or text that is a range or list of a numeric option, or a list of choices."""
    if isinstance(value, list | tuple):
        return True
    if not isinstance(value, str):
        return False
    if option.choices or option.kind is bool:
        return "," in value
    return option.kind in (int, float)


def _equal_steps(params, duration, runner) -> np.ndarray:
    """Each point's equal frame steps (`jboom.frame_steps` with the runner's settings)."""
    from .batch import FrameSettings, frame_steps

    settings = FrameSettings(
        steps_per_period=runner["steps_per_period"], min_steps=runner["min_steps"]
    )
    return np.asarray(frame_steps(params, duration, settings))


def _machine_memory() -> int | None:
    """The machine's physical memory in bytes (`None` where the system does not say)."""
    import os

    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def _bytes_text(n: int) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 1e3:.3g} kB"


def sweep_config_from_mapping(mapping: Mapping) -> SweepConfig:
    """`SweepConfig.from_mapping`: a swept option's value is a range or list (text like
    `"1e5:1e7:64:log"` or `"0,450,900"`, or a list of numbers); a number is a fixed value.
    Runner keys: `chunk_size`, `steps_per_period`, `min_steps`, `force`, `num_processes`,
    `process_id`, `coordinator`."""
    return SweepConfig.from_mapping(mapping)


# -- files ----------------------------------------------------------------------------------

#: the files a sweep writes at the top of its folder (`jboom plot` adds `sweep.png`)
_FILES = ("sweep.json", "sweep.nc", "summary.json", "provenance.json", "sweep.png")


def _chunk_path(out: Path, j: int) -> Path:
    return out / "chunks" / f"chunk-{j:05d}.npz"


def _say(text: str) -> None:
    print(f"jboom sweep: {text}", file=sys.stderr, flush=True)


def prepare_folder(out: Path, config: SweepConfig, overwrite: bool = False) -> bool:
    """Check `out` for `config` before anything is written (the caller holds its lock).
    Returns whether `out` already holds this sweep (a resume). Raises `ParameterError` if it
    holds another sweep (naming the keys that differ) or other files; with `overwrite`,
    removes what it holds instead (a fresh start)."""
    out = Path(out)
    record = out / "sweep.json"
    if out.exists() and not out.is_dir():
        raise ParameterError(f"output path {out} exists and is not a folder; choose another --out.")
    kind, entries = folder_kind(out)
    if kind == "sweep":
        stored = json.loads(record.read_text())
        if stored.get("config_hash") == config.hash:
            return True
        if not overwrite:
            old, new = stored.get("config", {}), config.to_dict()
            differing = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
            raise ParameterError(
                f"output folder {out} holds a different sweep (config hash "
                f"{stored.get('config_hash')} != {config.hash}; differing: {differing}). "
                "Nothing was written: choose another --out, or pass --overwrite to replace it."
            )
    elif kind not in ("missing", "empty") and not overwrite:
        raise ParameterError(
            f"output folder {out} is not empty and holds no sweep.json ({entries[:5]}); choose "
            "another --out, or pass --overwrite to replace it."
        )
    if kind not in ("missing", "empty"):
        _say(f"--overwrite: removing what {out} held ({len(entries)} entries)")
        clear_folder(out)
    return False


def _clean_leftovers(out: Path) -> None:
    """Remove what a killed run left in `out`: its temporary files (`jboom._io.leftovers`)
    and the free lock files of its processes other than 0 (`jboom._io.lock`)."""
    clean_file_leftovers(out, [re.escape(name) for name in _FILES])
    remove_free_locks(out)
    clean_file_leftovers(out / "chunks", [r"chunk-\d{5}\.npz"])


def _field_names() -> set[str]:
    from .batch import PointResult

    return {f.name for f in dataclasses.fields(PointResult)}


def _set_aside(out: Path, j: int, reason) -> None:
    """Move chunk `j`'s file to `chunks/damaged/`, saying so in one line."""
    path = _chunk_path(out, j)
    target = set_aside(path)
    _say(
        f"{path.relative_to(out)} is unusable: {reason}. Moved to {target.relative_to(out)}; "
        "computing it again."
    )


def _verify_chunks(out: Path, chunks, config_hash: str) -> list[int]:
    """Check every chunk file on disk (`load_chunk`); move the damaged or foreign ones aside.
    Returns the chunks moved."""
    names, moved = _field_names(), []
    for j, index in enumerate(chunks):
        path = _chunk_path(out, j)
        if not path.exists():
            continue
        try:
            load_chunk(path, index, config_hash, names)
        except ChunkError as error:
            _set_aside(out, j, error)
            moved.append(j)
    return moved


def point_fields(result) -> dict[str, np.ndarray]:
    """The per-point arrays of a `PointResult` (NumPy, leading axis = points)."""
    return {f.name: np.asarray(getattr(result, f.name)) for f in dataclasses.fields(result)}


def run_sweep(
    config: SweepConfig,
    out: Path,
    *,
    progress: bool = True,
    devices=None,
    criterion=None,
    argv: list[str] | None = None,
    overwrite: bool = False,
) -> dict:
    """Run (or resume) the sweep `config` into the folder `out`; returns the summary.

    Each group of `config.groups` is one compiled, vmapped program (`jboom.solve_batch`); its
    points are cut into chunks of at most `chunk_size`, computed group by group. `criterion`
    defaults to each group's `config.criterion(group)`; any criterion pytree works (its
    array leaves are shared by every point).

    The folder is checked first (`jboom._io.folders.check_output_folder`): missing, empty, or
    a sweep's (resumed if it is this one); anything else is refused unless `overwrite`, which
    removes what it holds. The run holds the folder's lock (`jboom._io.lock.FolderLock`)
    throughout: a second run into the same folder is refused while this one lives. A chunk
    file found damaged or foreign (`jboom._io.chunks.load_chunk`) is moved to
    `chunks/damaged/` and computed again; the summary lists them under `chunks_set_aside`.

    With several processes joined by `jax.distributed` (`jboom._studies.processes`), every
    process calls this with the same `config` and `out` (a folder they all see), and
    `devices` defaults to each one's `jax.local_devices()`. Process 0 checks, locks and
    prepares the folder as above and writes `sweep.json`; the others then check its hash
    against their own configuration and lock their own file (`jboom._io.lock.lock_name`).
    Process 0 deals out the chunks not on disk, the $k$-th of them to process $k \\bmod N$; each
    process computes its own into the shared `chunks/` and waits for the others; process 0
    then computes any chunk still missing and assembles the dataset and the summary, which it
    returns. The others return a summary of their own share (`process_id`, `chunks_computed`,
    `points_computed`, ...).
    A rerun after any process stopped, with any number of processes, computes only the
    chunks not on disk.
    """
    from .processes import Team

    out = Path(out)
    team = Team.current()
    if team.count > 1 and devices is None:
        import jax

        devices = jax.local_devices()
    if not team.leader:
        missing = team.wait_for_leader()
        with FolderLock(out, f"jboom sweep (process {team.index})", lock_name(team.index)):
            return _run_share(config, out, devices, criterion, team, missing)
    with team.leading():  # a refusal of the folder goes to the other processes too
        check_output_folder(out, "sweep", overwrite)
        out.mkdir(parents=True, exist_ok=True)
        with FolderLock(out, "jboom sweep") as lock:
            if lock.previous is not None:
                _say(f"{out}: {lock.describe_previous()}")
            return _run_locked(config, out, progress, devices, criterion, argv, overwrite, team)


@dataclasses.dataclass(frozen=True)
class _Plan:
    """How a sweep is computed: per group its batch (parameters, manoeuvre, criterion, over
    the group's points) and frame settings, and the chunks, each `(group number, point
    indices)`: a group's points sorted by their frame steps (most first), cut into chunks;
    the groups' chunks one after another."""

    batches: list
    frames: list
    chunks: list


def _plan(config: SweepConfig, criterion) -> _Plan:
    runner = config.runner
    batches, frames, chunks = [], [], []
    for g, group in enumerate(config.groups):
        batch = config.group_batch(group, criterion)
        steps = _equal_steps(batch[0], batch[1].duration, runner)
        batches.append(batch)
        frames.append(config.frame_settings(group))
        order = group.index[np.argsort(-steps, kind="stable")]
        chunks += [(g, index) for index in chunk_slices(order, runner["chunk_size"])]
    return _Plan(batches, frames, chunks)


def _widen(fields: dict, n_control: int) -> dict:
    """`fields` with the control points padded with NaN to `n_control` columns (the widest
    group's), so that every chunk's fields have one shape."""
    coefficients = fields["coefficients"]
    extra = n_control - coefficients.shape[-1]
    if extra > 0:
        pad = np.full((coefficients.shape[0], extra), np.nan)
        fields = {**fields, "coefficients": np.concatenate([coefficients, pad], axis=-1)}
    return fields


def _chunk_solver(config: SweepConfig, out: Path, plan: _Plan, devices):
    """`solve(j)`: compute chunk `j` of `plan` (one batched call, `jboom.solve_batch`) and
    write its file; returns the seconds it took."""
    from .batch import solve_batch

    runner = config.runner
    spaces = [config.space(group) for group in config.groups]
    settings = [config.minimize_settings(group) for group in config.groups]
    n_control = max(space.n_control for space in spaces)

    def solve(j: int) -> float:
        g, index = plan.chunks[j]
        # the chunk's lanes within its group's batch, padded with its last lane
        lanes = np.searchsorted(config.groups[g].index, index)
        padded = np.concatenate([lanes, np.full(runner["chunk_size"] - lanes.size, lanes[-1])])
        t0 = time.perf_counter()
        params, manoeuvre, lane_criterion, constraints = _take_points(plan.batches[g], padded)
        result = solve_batch(
            params,
            manoeuvre,
            spaces[g],
            lane_criterion,
            settings[g],
            plan.frames[g],
            devices,
            constraints=constraints,
        )
        fields = {k: v[: index.size] for k, v in point_fields(result).items()}
        save_chunk(_chunk_path(out, j), index, _widen(fields, n_control), config.hash)
        return time.perf_counter() - t0

    return solve


def _missing(out: Path, plan: _Plan) -> list[int]:
    return [j for j in range(len(plan.chunks)) if not _chunk_path(out, j).exists()]


def _run_share(config: SweepConfig, out: Path, devices, criterion, team, missing) -> dict:
    """A process other than 0: compute its share of the chunks `missing` into `out`
    (prepared by process 0, whose `sweep.json` must hold this configuration's hash), wait
    for the others, and return a summary of its share. A process that fails still reaches
    the barrier, so that process 0 goes on and computes its chunks."""
    start, mine = time.perf_counter(), team.share(missing)
    try:
        record = _read_record(out)
        if record.get("config_hash") != config.hash:
            raise ParameterError(
                f"process {team.index}: the sweep in {out} (config hash "
                f"{record.get('config_hash')}) is not this process's ({config.hash}): every "
                "process must be given the same options. This process computed nothing."
            )
        plan = _plan(config, criterion)
        solve = _chunk_solver(config, out, plan, devices)
        for j in mine:
            solve(j)
    except Exception:
        with contextlib.suppress(Exception):
            team.barrier("computed")
        raise
    team.barrier("computed")
    return {
        "process_id": team.index,
        "processes": team.count,
        "chunks": len(plan.chunks),
        "chunks_missing": len(missing),
        "chunks_computed": len(mine),
        "points_computed": int(sum(plan.chunks[j][1].size for j in mine)),
        "seconds": time.perf_counter() - start,
        "output_dir": str(out),
        "config_hash": config.hash,
    }


def _read_record(out: Path) -> dict:
    try:
        record = json.loads((out / "sweep.json").read_text())
    except (OSError, ValueError) as error:
        raise ParameterError(f"cannot read {out / 'sweep.json'}: {error}") from None
    return record if isinstance(record, dict) else {}


def _run_locked(config, out, progress, devices, criterion, argv, overwrite, team) -> dict:
    from tqdm import tqdm

    from .._io.dataset import build_dataset, write_netcdf
    from .._io.provenance import provenance

    resumed = prepare_folder(out, config, overwrite)
    _clean_leftovers(out)
    plan = _plan(config, criterion)
    index_of = [index for _, index in plan.chunks]
    if not resumed:
        record = {"config": config.to_dict(), "config_hash": config.hash}
        record.update(points=config.n_points, chunks=len(plan.chunks), groups=len(config.groups))
        write_atomic(out / "sweep.json", json_bytes(record))
    set_aside_now = _verify_chunks(out, index_of, config.hash)
    (out / "chunks").mkdir(exist_ok=True)
    check_writable(out / "chunks")
    solve = _chunk_solver(config, out, plan, devices)
    missing = _missing(out, plan)
    team.announce(missing)
    start = time.perf_counter()
    done = [j for j in range(len(plan.chunks)) if _chunk_path(out, j).exists()]
    bar = tqdm(
        total=config.n_points,
        initial=sum(len(index_of[j]) for j in done),
        unit="pt",
        desc="sweep",
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    first_chunk_seconds = None
    computed, elsewhere = [], 0

    def compute(j: int) -> None:
        nonlocal first_chunk_seconds
        seconds = solve(j)
        if first_chunk_seconds is None:
            first_chunk_seconds = seconds
        computed.append(j)
        bar.update(len(index_of[j]))

    with bar:
        if team.count > 1:  # this process's share, then the others' chunks are on disk
            mine = team.share(missing)
            for j in mine:
                compute(j)
            team.barrier("computed")
            elsewhere = len(missing) - len(mine)
            bar.update(sum(len(index_of[j]) for j in missing if j not in mine))
        for _ in range(3):  # later passes recompute the chunks unlike the others (`_gather`)
            for j in _missing(out, plan):
                compute(j)
            fields, unlike = _gather(out, index_of, config, computed[0] if computed else None)
            if not unlike:
                break
            for j in unlike:
                _set_aside(out, j, "its fields' shapes or dtypes differ from this run's")
                bar.update(-len(index_of[j]))
            set_aside_now += unlike
        else:
            raise ParameterError(f"the chunk files in {out / 'chunks'} do not agree; rerun.")
    seconds = time.perf_counter() - start
    codes = constrained_status(fields)
    terms = {*config.problem.weights, *(t for g in config.groups for t in g.problem.weights)}
    fields = mask_failed(fields, codes, tuple(sorted(terms)))
    constrained = [c for c in map(config.constraints, config.groups) if c is not None]
    if constrained:
        fields["infeasible_reason"] = infeasible_reasons(fields, codes, constrained[0].solver.ctol)
    record = provenance(argv)
    dataset = build_dataset(config, fields, codes, PointStatus, record)
    write_netcdf(dataset, out / "sweep.nc")
    summary = summarise(
        config,
        fields,
        codes,
        seconds,
        len(computed) + elsewhere,
        len(plan.chunks),
        first_chunk_seconds,
    )
    summary.update(output_dir=str(out), resumed=resumed, processes=team.count)
    summary.update(chunks_set_aside=[_chunk_path(out, j).name for j in set_aside_now])
    write_atomic(out / "provenance.json", json_bytes(record))
    write_atomic(out / "summary.json", json_bytes(summary))
    return summary


def _take_points(tree, index):
    import equinox as eqx
    import jax

    return jax.tree.map(lambda x: x[index] if eqx.is_array(x) else x, tree)


def _signature(data: dict[str, np.ndarray]) -> tuple:
    return tuple(sorted((name, value.dtype.str, value.shape[1:]) for name, value in data.items()))


def _gather(out: Path, chunks, config, reference: int | None):
    """Every point's fields, assembled from the chunk files (verified: `load_chunk`; each
    point exactly once), and the chunks whose fields' dtypes or trailing shapes differ from
    those of chunk `reference` (of most chunks if `None`); with any such chunk, the fields
    are `None`."""
    names = _field_names()
    loaded = {}
    for j, index in enumerate(chunks):
        try:
            loaded[j] = load_chunk(_chunk_path(out, j), index, config.hash, names)
        except (ChunkError, FileNotFoundError) as error:
            raise ParameterError(
                f"chunk file {_chunk_path(out, j)} changed during the run ({error}); rerun the "
                "same command to compute it again."
            ) from None
    signatures = [_signature(data) for data in loaded.values()]
    if reference is None:
        expected = max(set(signatures), key=signatures.count)
    else:
        expected = _signature(loaded[reference])
    unlike = [j for j, data in loaded.items() if _signature(data) != expected]
    if unlike:
        return None, unlike
    fields, seen = {}, np.zeros(config.n_points, dtype=int)
    for j, index in enumerate(chunks):
        seen[index] += 1
        for name, value in loaded[j].items():
            if name not in fields:
                fields[name] = np.zeros((config.n_points, *value.shape[1:]), dtype=value.dtype)
            fields[name][index] = value
    if not np.all(seen == 1):
        raise ParameterError("the chunk files do not cover every point exactly once.")
    return fields, []


def summarise(config, fields, codes, seconds, computed, n_chunks, first_chunk_seconds) -> dict:
    """The sweep's summary (`summary.json`, `jboom sweep --json`): the number of points, of
    `ok` points and of `failed` ones with their count per status (`failures`, the names of
    `PointStatus`), and the criterion's range over the `ok` points (`None` if there is
    none)."""
    from .._optim.minimize import Status

    ok = codes == PointStatus.OK
    criterion = fields["criterion"][ok]
    return {
        "points": config.n_points,
        "ok": int(np.sum(ok)),
        "failed": int(np.sum(~ok)),
        "failures": failure_counts(codes),
        "converged": int(np.sum(fields["status"] == Status.CONVERGED)),
        "seconds": seconds,
        "first_chunk_seconds": first_chunk_seconds,
        "chunks": n_chunks,
        "chunks_computed": computed,
        "groups": len(config.groups),
        "swept": {a.name: [_item(a.values[0]), _item(a.values[-1]), len(a)] for a in config.axes},
        "criterion_min": float(np.min(criterion)) if criterion.size else None,
        "criterion_max": float(np.max(criterion)) if criterion.size else None,
        "max_frame_steps": int(np.max(fields["frame_steps"])),
        "config_hash": config.hash,
    }
