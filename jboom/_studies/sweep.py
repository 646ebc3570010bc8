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
from .._io.lock import FolderLock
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
    """Remove what a killed run left in `out`: its temporary files (`jboom._io.leftovers`)."""
    clean_file_leftovers(out, [re.escape(name) for name in _FILES])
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

    `criterion` defaults to `config.criterion()`; any criterion pytree works (its array leaves
    are shared by every point).

    The folder is checked first (`jboom._io.folders.check_output_folder`): missing, empty, or
    a sweep's (resumed if it is this one); anything else is refused unless `overwrite`, which
    removes what it holds. The run holds the folder's lock (`jboom._io.lock.FolderLock`)
    throughout: a second run into the same folder is refused while this one lives. A chunk
    file found damaged or foreign (`jboom._io.chunks.load_chunk`) is moved to
    `chunks/damaged/` and computed again; the summary lists them under `chunks_set_aside`.
    """
    out = Path(out)
    check_output_folder(out, "sweep", overwrite)
    out.mkdir(parents=True, exist_ok=True)
    with FolderLock(out, "jboom sweep") as lock:
        if lock.previous is not None:
            _say(f"{out}: {lock.describe_previous()}")
        return _run_locked(config, out, progress, devices, criterion, argv, overwrite)


def _run_locked(config, out, progress, devices, criterion, argv, overwrite) -> dict:
    from tqdm import tqdm

    from .._io.dataset import build_dataset, write_netcdf
    from .._io.provenance import provenance
    from .._simulation.measures import save_points_for
    from .batch import FrameSettings, broadcast_batch, frame_steps, solve_batch

    resumed = prepare_folder(out, config, overwrite)
    _clean_leftovers(out)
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
        n_grid=max(FrameSettings().n_grid, save_points_for(params, manoeuvre.duration)),
        frame_start=config.problem.frame_start,
        n_save=config.problem.n_save,
    )
    order = np.argsort(-steps, kind="stable")
    chunks = chunk_slices(order, runner["chunk_size"])
    if not resumed:
        record = {"config": config.to_dict(), "config_hash": config.hash}
        record.update(points=config.n_points, chunks=len(chunks))
        write_atomic(out / "sweep.json", json_bytes(record))
    set_aside_now = _verify_chunks(out, chunks, config.hash)
    (out / "chunks").mkdir(exist_ok=True)
    check_writable(out / "chunks")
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
    computed = []
    with bar:
        for _ in range(3):  # later passes recompute the chunks unlike the others (`_gather`)
            for j, index in enumerate(chunks):
                path = _chunk_path(out, j)
                if path.exists():
                    continue
                padded = np.concatenate(
                    [index, np.full(runner["chunk_size"] - index.size, index[-1])]
                )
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
                save_chunk(path, index, fields, config.hash)
                if first_chunk_seconds is None:
                    first_chunk_seconds = time.perf_counter() - t0
                computed.append(j)
                bar.update(index.size)
            fields, unlike = _gather(out, chunks, config, computed[0] if computed else None)
            if not unlike:
                break
            for j in unlike:
                _set_aside(out, j, "its fields' shapes or dtypes differ from this run's")
                bar.update(-len(chunks[j]))
            set_aside_now += unlike
        else:
            raise ParameterError(f"the chunk files in {out / 'chunks'} do not agree; rerun.")
    seconds = time.perf_counter() - start
    codes = point_status(fields["status"], fields["frame_ok"], fields["geometry_ok"])
    fields = mask_failed(fields, codes, tuple(config.problem.weights))
    record = provenance(argv)
    dataset = build_dataset(config, fields, codes, PointStatus, record)
    write_netcdf(dataset, out / "sweep.nc")
    summary = summarise(
        config, fields, codes, seconds, len(computed), len(chunks), first_chunk_seconds
    )
    summary.update(output_dir=str(out), resumed=resumed)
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
        "swept": {a.name: [float(a.values[0]), float(a.values[-1]), len(a)] for a in config.axes},
        "criterion_min": float(np.min(criterion)) if criterion.size else None,
        "criterion_max": float(np.max(criterion)) if criterion.size else None,
        "max_frame_steps": int(np.max(fields["frame_steps"])),
        "config_hash": config.hash,
    }
