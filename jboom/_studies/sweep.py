"""The sweep runner: a grid of problems, cut into chunks, each chunk optimized and simulated in
one batched call (`jboom.solve_batch`) and written atomically; a killed run resumes.

Output folder layout:

- `sweep.json`: the configuration and its hash (written first; a folder whose `sweep.json`
  holds another hash is refused, and nothing in it is touched);
- `chunks/chunk-NNNNN.npz`: one file per finished chunk (written to a temporary file, synced,
  then renamed: a chunk file is complete or absent), holding its point indices;
- `sweep.nc` (the labelled dataset, `jboom._io.dataset`), `summary.json` and `provenance.json`,
  written when every chunk is done.

Points are sorted by the number of frame steps they need before being cut into chunks (most
expensive first, so that the progress bar's ETA errs on the long side), so that the lanes of one
chunk need similar step counts (see `jboom._studies.batch`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .._errors import ParameterError
from .._io.files import json_bytes, write_atomic
from .._problems.problem import Problem
from .._problems.schema import OPTIONS, check_keys, options_for
from .grid import Axis, check_positive, chunk_slices, parse_values, product_points
from .status import PointStatus, failure_counts, mask_failed, point_status

__all__ = ["SweepConfig", "run_sweep", "sweep_config_from_mapping"]


def _sweep_defaults() -> dict:
    """The options whose default differs in a sweep (e.g. `n_save`: no trajectories)."""
    return {
        o.name: o.default_for(command="sweep")
        for o in options_for()
        if o.default_for(command="sweep") is not o.default
    }


def _swept_names() -> list[str]:
    return [o.name for o in options_for() if o.sweep == "axis"]


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A whole sweep: the swept `axes`, the `problem` every point solves (a `Problem`, or a
    mapping of its values; a swept option takes the axis' values) and the `runner`'s settings
    (`chunk_size`, `steps_per_period`, `min_steps`: the schema's `runner` section, defaults
    filled in). Validated at construction: every point of the grid is checked before anything
    is computed or written; an option the batched solver cannot run yet (`Option.sweep ==
    "no"`, e.g. `mode`, the constraints) is refused unless at its default."""

    axes: tuple[Axis, ...]
    problem: Problem | Mapping = dataclasses.field(default_factory=dict)
    runner: Mapping = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        axes = tuple(self.axes)
        if not axes:
            raise ParameterError(
                "nothing to sweep: give a range (START:STOP:N[:log]) or a list (A,B,...) for "
                f"at least one of {_swept_names()}."
            )
        product_points(axes)  # no parameter twice
        given = self.problem.given if isinstance(self.problem, Problem) else dict(self.problem)
        for axis in axes:
            check_keys({axis.name: None}, "sweep")
            option = OPTIONS[axis.name]
            if option.sweep != "axis":
                raise ParameterError(
                    f"{axis.name} cannot vary between the points of a sweep yet: give it one "
                    f"value. Options that may be swept: {_swept_names()}."
                )
            if axis.name in given:
                raise ParameterError(f"{axis.name} is given both as a fixed value and swept.")
            if option.low == 0:
                check_positive(axis, allow_zero=not option.low_open, unit=" " + option.unit)
        check_keys(self.runner, "sweep")
        runner = {}
        for option in options_for("sweep", section="runner"):
            runner[option.name] = option.check(self.runner.get(option.name, option.default))
        unknown = sorted(set(self.runner) - set(runner))
        if unknown:
            raise ParameterError(f"{unknown} are options of the problem, not of the runner.")
        first = {a.name: float(a.values[0]) for a in axes}
        try:
            problem = Problem({**_sweep_defaults(), **given, **first})
        except ParameterError as error:
            raise ParameterError(f"at grid point {first}: {error}") from None
        for option in options_for():
            value = getattr(problem, option.name)
            if option.sweep == "no" and value != option.default_for(problem.mode, "sweep"):
                raise ParameterError(
                    f"{option.name} = {value!r} cannot run in a sweep yet: the batched solver "
                    "(jboom.solve_batch) solves unconstrained boom-mode problems. Leave "
                    f"{option.name} out, or run jboom optimize for this case."
                )
        object.__setattr__(self, "axes", axes)
        object.__setattr__(self, "problem", problem)
        object.__setattr__(self, "runner", runner)
        self.batch()  # every point's parameters are checked here

    @classmethod
    def from_mapping(cls, mapping: Mapping) -> SweepConfig:
        """A `SweepConfig` from `{key: value}` (the keys of `jboom sweep`: every option of the
        schema): a value of a numeric option given as text (`"1e5:1e7:64:log"`,
        `"0,450,900"`) or a list of numbers is an axis; anything else a fixed value."""
        check_keys(mapping, "sweep")
        axes, values, runner = [], {}, {}
        for key, value in mapping.items():
            option = OPTIONS[key]
            numeric = option.kind in (int, float) and not isinstance(value, bool)
            if option.section == "runner":
                runner[key] = value
            elif isinstance(value, list | tuple) or (numeric and isinstance(value, str)):
                if option.sweep != "axis":
                    raise ParameterError(
                        f"{key} cannot vary between the points of a sweep yet: give it one "
                        f"value, got {value!r}. Options that may be swept: {_swept_names()}."
                    )
                axes.append(parse_values(value, key))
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
        runner's settings: the record of `sweep.json` and of the dataset."""
        swept = {a.name for a in self.axes}
        fixed = {k: v for k, v in self.problem.to_dict().items() if k not in swept}
        return {
            "axes": [a.to_dict() for a in self.axes],
            "fixed": dict(sorted(fixed.items())),
            **self.runner,
        }

    @property
    def hash(self) -> str:
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def batch(self, index=None):
        """`(BoomParameters, Manoeuvre)` of the points `index` (default: all), each leaf of
        leading length `len(index)`. A `ParameterError` names the first bad point."""
        swept = product_points(self.axes)
        if index is not None:
            swept = {k: v[index] for k, v in swept.items()}
        try:
            params = self.problem.parameters(swept)
            manoeuvre = self.problem.manoeuvre(swept)
        except ParameterError:
            self._raise_at_first_bad_point()
            raise
        from .batch import broadcast_batch

        size = len(next(iter(swept.values())))
        return broadcast_batch(params, size), broadcast_batch(manoeuvre, size)

    def _raise_at_first_bad_point(self):
        swept = product_points(self.axes)
        for i in range(self.n_points):
            point = {name: float(values[i]) for name, values in swept.items()}
            try:
                self.problem.replace(**point)
            except ParameterError as error:
                raise ParameterError(f"at grid point {point}: {error}") from None

    def minimize_settings(self):
        return self.problem.minimize_settings()

    @property
    def criterion_name(self) -> str:
        """`"rms_torque"` (eq. 5), or the weighted criterion's terms, e.g.
        `"weighted: torque=1, residual=10"` (with `rate_weight` if not 0)."""
        problem = self.problem
        if problem.trivial_criterion:
            return "rms_torque"
        weights = {"torque": 1.0, **problem.weights}
        text = "weighted: " + ", ".join(f"{k}={float(w):g}" for k, w in weights.items())
        return text + (f"; rate_weight={problem.rate_weight:g} s" if problem.rate_weight else "")

    def criterion(self, steps_per_period: int = 20):
        """The criterion of every point: `RMSTorque()` without `weights` and `rate_weight`,
        else the problem's `WeightedCriterion` (as `jboom optimize`'s) whose simulated terms
        use equal steps, `steps_per_period` per frame period, sized for the stiffest point and
        the longest duration of the grid (`jboom.fixed_steps_for`): one static setting, so one
        compiled program for every chunk."""
        from .._criteria.criteria import RMSTorque

        if self.problem.trivial_criterion:
            return RMSTorque()
        params, manoeuvre = self.batch()
        return self.problem.criterion(params, np.asarray(manoeuvre.duration), steps_per_period)

    def space(self):
        return self.problem.space()


def sweep_config_from_mapping(mapping: Mapping) -> SweepConfig:
    """`SweepConfig.from_mapping`: a swept option's value is a range or list (text like
    `"1e5:1e7:64:log"` or `"0,450,900"`, or a list of numbers); a number is a fixed value.
    Runner keys: `chunk_size`, `steps_per_period`, `min_steps`."""
    return SweepConfig.from_mapping(mapping)


# -- files ----------------------------------------------------------------------------------


def _chunk_path(out: Path, j: int) -> Path:
    return out / "chunks" / f"chunk-{j:05d}.npz"


def prepare_folder(out: Path, config: SweepConfig) -> bool:
    """Check `out` for `config` before anything is written. Returns whether `out` already
    holds this sweep (a resume). Raises `ParameterError` if it holds another sweep or other
    files."""
    out = Path(out)
    record = out / "sweep.json"
    if out.exists() and not out.is_dir():
        raise ParameterError(f"output path {out} exists and is not a folder; choose another --out.")
    if record.exists():
        stored = json.loads(record.read_text())
        if stored.get("config_hash") != config.hash:
            old, new = stored.get("config", {}), config.to_dict()
            differing = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
            raise ParameterError(
                f"output folder {out} holds a different sweep (config hash "
                f"{stored.get('config_hash')} != {config.hash}; differing: {differing}). "
                "Nothing was written: choose another --out, or delete that folder."
            )
        return True
    if out.exists() and any(out.iterdir()):
        raise ParameterError(
            f"output folder {out} is not empty and holds no sweep.json; choose another --out."
        )
    return False


def _save_chunk(path: Path, index: np.ndarray, fields: dict[str, np.ndarray]) -> None:
    import io

    buffer = io.BytesIO()
    np.savez(buffer, index=index, **fields)
    write_atomic(path, buffer.getvalue())


def _load_chunk(path: Path, index: np.ndarray) -> dict[str, np.ndarray]:
    with np.load(path) as data:
        stored = data["index"]
        if not np.array_equal(stored, index):
            raise ParameterError(f"chunk file {path} holds other points than expected; delete it.")
        return {k: data[k] for k in data.files if k != "index"}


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
) -> dict:
    """Run (or resume) the sweep `config` into the folder `out`; returns the summary.

    `criterion` defaults to `config.criterion()`; any criterion pytree works (its array leaves
    are shared by every point).
    """
    from tqdm import tqdm

    from .._io.dataset import build_dataset, write_netcdf
    from .._io.provenance import provenance
    from .batch import FrameSettings, broadcast_batch, frame_steps, solve_batch

    out = Path(out)
    resumed = prepare_folder(out, config)
    criterion = config.criterion() if criterion is None else criterion
    params, manoeuvre = config.batch()
    runner = config.runner
    steps = np.asarray(
        frame_steps(
            params,
            manoeuvre.duration,
            FrameSettings(
                steps_per_period=runner["steps_per_period"], min_steps=runner["min_steps"]
            ),
        )
    )
    frame = FrameSettings(
        steps_per_period=runner["steps_per_period"],
        min_steps=runner["min_steps"],
        max_steps=int(steps.max()),
        frame_start=config.problem.frame_start,
        n_save=config.problem.n_save,
    )
    order = np.argsort(-steps, kind="stable")
    chunks = chunk_slices(order, runner["chunk_size"])
    if not resumed:
        record = {"config": config.to_dict(), "config_hash": config.hash}
        record.update(points=config.n_points, chunks=len(chunks))
        write_atomic(out / "sweep.json", json_bytes(record))
    for stale in (out / "chunks").glob(".*.tmp"):  # left by a killed run: never a chunk
        stale.unlink(missing_ok=True)
    space, settings = config.space(), config.minimize_settings()
    start = time.perf_counter()
    done = [j for j in range(len(chunks)) if _chunk_path(out, j).exists()]
    bar = tqdm(
        total=config.n_points,
        initial=sum(len(chunks[j]) for j in done),
        unit="pt",
        desc="sweep",
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    first_chunk_seconds = None
    computed = 0
    with bar:
        for j, index in enumerate(chunks):
            path = _chunk_path(out, j)
            if path.exists():
                continue
            padded = np.concatenate([index, np.full(runner["chunk_size"] - index.size, index[-1])])
            t0 = time.perf_counter()
            result = solve_batch(
                *_take_points((params, manoeuvre), padded),
                space,
                broadcast_batch(criterion, padded.size),
                settings,
                frame,
                devices,
            )
            fields = {k: v[: index.size] for k, v in point_fields(result).items()}
            _save_chunk(path, index, fields)
            if first_chunk_seconds is None:
                first_chunk_seconds = time.perf_counter() - t0
            computed += 1
            bar.update(index.size)
    seconds = time.perf_counter() - start
    fields = _gather(out, chunks, config.n_points)
    codes = point_status(fields["status"], fields["frame_ok"], fields["geometry_ok"])
    fields = mask_failed(fields, codes, tuple(config.problem.weights))
    record = provenance(argv)
    dataset = build_dataset(config, fields, codes, PointStatus, record)
    write_netcdf(dataset, out / "sweep.nc")
    summary = summarise(config, fields, codes, seconds, computed, len(chunks), first_chunk_seconds)
    summary.update(output_dir=str(out), resumed=resumed)
    write_atomic(out / "provenance.json", json_bytes(record))
    write_atomic(out / "summary.json", json_bytes(summary))
    return summary


def _take_points(tree, index):
    import equinox as eqx
    import jax

    return jax.tree.map(lambda x: x[index] if eqx.is_array(x) else x, tree)


def _gather(out: Path, chunks, n_points: int) -> dict[str, np.ndarray]:
    """Every point's fields, assembled from the chunk files (each point exactly once)."""
    fields, seen = {}, np.zeros(n_points, dtype=int)
    for j, index in enumerate(chunks):
        data = _load_chunk(_chunk_path(out, j), index)
        seen[index] += 1
        for name, value in data.items():
            if name not in fields:
                fields[name] = np.zeros((n_points, *value.shape[1:]), dtype=value.dtype)
            fields[name][index] = value
    if not np.all(seen == 1):
        raise ParameterError("the chunk files do not cover every point exactly once.")
    return fields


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
        "swept": {a.name: [float(a.values[0]), float(a.values[-1]), len(a)] for a in config.axes},
        "criterion_min": float(np.min(criterion)) if criterion.size else None,
        "criterion_max": float(np.max(criterion)) if criterion.size else None,
        "max_frame_steps": int(np.max(fields["frame_steps"])),
        "config_hash": config.hash,
    }
