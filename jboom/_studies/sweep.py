"""The sweep runner: a grid of problems, cut into chunks, each chunk optimised and simulated in
one batched call (`jboom.solve_batch`) and written atomically; a killed run resumes.

Output folder layout:

- `sweep.json`: the configuration and its hash (written first; a folder whose `sweep.json`
  holds another hash is refused, and nothing in it is touched);
- `chunks/chunk-NNNNN.npz`: one file per finished chunk (written to a temporary file, synced,
  then renamed: a chunk file is complete or absent), holding its point indices;
- `sweep.nc` (the labelled dataset, `jboom._dataset`), `summary.json` and `provenance.json`,
  written when every chunk is done.

Points are sorted by the number of frame steps they need before being cut into chunks (most
expensive first, so that the progress bar's ETA errs on the long side), so that the lanes of one
chunk need similar step counts (see `jboom._sweep`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

from .._errors import ParameterError
from .._io.files import json_bytes, write_atomic
from .grid import Axis, check_positive, chunk_slices, parse_values, product_points

__all__ = ["SWEEPABLE", "SweepConfig", "run_sweep", "sweep_config_from_mapping"]

#: Parameters that can be swept, with their unit in the user's terms and the admissible sign
#: ("positive", "non-negative" or None).
SWEEPABLE = {
    "duration": ("s", "positive"),
    "alpha_start": ("deg", None),
    "alpha_end": ("deg", None),
    "boom_mass": ("kg", "positive"),
    "frame_mass": ("kg", "positive"),
    "payload_mass": ("kg", "non-negative"),
    "boom_length": ("m", "positive"),
    "frame_length": ("m", "positive"),
    "gravity": ("m/s^2", "positive"),
    "stiffness": ("N/m", "positive"),
    "frame_rest_angle": ("deg", None),
    "boom_inertia": ("kg m^2", "positive"),
    "frame_inertia": ("kg m^2", "positive"),
    "frame_gravity_arm": ("m", "non-negative"),
    "boom_mount": ("m", "positive"),
    "frame_mount": ("m", "positive"),
}
#: Settings shared by every point of a sweep (static: one compiled program).
FIXED_ONLY = (
    "n_control",
    "degree",
    "frame_start",
    "max_iterations",
    "gtol",
    "weights",
    "rate_weight",
    "frame_solver",
)
#: Settings of the runner itself, with defaults.
RUNNER_DEFAULTS = {"chunk_size": 64, "steps_per_period": 16, "min_steps": 64, "n_save": 0}
_DEGREES = ("alpha_start", "alpha_end", "frame_rest_angle")


def _positive_int(name, value, minimum=1):
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ParameterError(f"{name} must be an integer >= {minimum}, got {value!r}.")
    return value


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A whole sweep: the swept `axes`, the `fixed` values (the keys of `jboom optimize`, in
    its units) and the runner's settings. Validated at construction: every point of the grid
    is checked before anything is computed or written."""

    axes: tuple[Axis, ...]
    fixed: dict
    chunk_size: int = 64
    steps_per_period: int = 16
    min_steps: int = 64
    n_save: int = 0

    def __post_init__(self):
        if not self.axes:
            raise ParameterError(
                "nothing to sweep: give a range (START:STOP:N[:log]) or a list (A,B,...) for "
                f"at least one of {sorted(SWEEPABLE)}."
            )
        product_points(self.axes)  # no parameter twice
        for axis in self.axes:
            if axis.name not in SWEEPABLE:
                raise ParameterError(
                    f"{axis.name} cannot be swept; sweepable parameters: {sorted(SWEEPABLE)}."
                )
            if axis.name in self.fixed:
                raise ParameterError(f"{axis.name} is given both as a fixed value and swept.")
            sign = SWEEPABLE[axis.name][1]
            if sign is not None:
                unit = " " + SWEEPABLE[axis.name][0]
                check_positive(axis, allow_zero=sign == "non-negative", unit=unit)
        unknown = sorted(set(self.fixed) - set(SWEEPABLE) - set(FIXED_ONLY))
        if unknown:
            raise ParameterError(
                f"unknown sweep key(s) {unknown}; valid keys are "
                f"{sorted([*SWEEPABLE, *FIXED_ONLY, *RUNNER_DEFAULTS])}."
            )
        _positive_int("chunk_size", self.chunk_size)
        _positive_int("steps_per_period", self.steps_per_period)
        _positive_int("min_steps", self.min_steps)
        _positive_int("n_save", self.n_save, minimum=0)
        self.base()
        self.batch()  # every point's parameters are checked here

    # -- derived --------------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a) for a in self.axes)

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape))

    def base(self):
        """The fixed values as an `OptimizeConfig` (its checks and defaults)."""
        from .._problems.config import OptimizeConfig

        return OptimizeConfig.from_mapping(dict(self.fixed))

    def to_dict(self) -> dict:
        return {
            "axes": [a.to_dict() for a in self.axes],
            "fixed": dict(sorted(self.fixed.items())),
            "chunk_size": self.chunk_size,
            "steps_per_period": self.steps_per_period,
            "min_steps": self.min_steps,
            "n_save": self.n_save,
        }

    @property
    def hash(self) -> str:
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def point_values(self) -> dict[str, np.ndarray]:
        """Every model value at every point (flat, C order over the axes), user units; `None`
        for the defaults of inertias and gravity arm that are neither fixed nor swept."""
        base = self.base().to_dict()
        swept = product_points(self.axes)
        n = self.n_points
        values = {}
        for name in SWEEPABLE:
            if name in swept:
                values[name] = swept[name]
            elif base[name] is not None:
                values[name] = np.full(n, float(base[name]))
            else:
                values[name] = None
        return values

    def batch(self, index=None):
        """`(BoomParameters, Manoeuvre)` of the points `index` (default: all), each leaf of
        leading length `len(index)`. A `ParameterError` names the first bad point."""
        from .._model.parameters import BoomParameters
        from .._motion.trajectory import Manoeuvre

        values = self.point_values()
        if index is not None:
            values = {k: None if v is None else v[index] for k, v in values.items()}
        si = {
            k: None if v is None else (np.deg2rad(v) if k in _DEGREES else v)
            for k, v in values.items()
        }
        manoeuvre_keys = ("alpha_start", "alpha_end", "duration")
        try:
            params = BoomParameters(**{k: v for k, v in si.items() if k not in manoeuvre_keys})
            manoeuvre = Manoeuvre(*(si[k] for k in manoeuvre_keys))
        except ParameterError:
            self._raise_at_first_bad_point(values)
            raise
        from .batch import broadcast_batch

        size = len(next(v for v in values.values() if v is not None))
        return broadcast_batch(params, size), broadcast_batch(manoeuvre, size)

    def _raise_at_first_bad_point(self, values):
        from .._problems.config import OptimizeConfig

        base = self.base().to_dict()
        names = [a.name for a in self.axes]
        for i in range(self.n_points):
            point = {name: float(values[name][i]) for name in names}
            try:
                OptimizeConfig.from_mapping({**base, **point})
            except ParameterError as error:
                raise ParameterError(f"at grid point {point}: {error}") from None

    def minimise_settings(self):
        return self.base().minimise_settings()

    @property
    def criterion_name(self) -> str:
        """`"rms_torque"` (eq. 5), or the weighted criterion's terms, e.g.
        `"weighted: torque=1, residual=10"` (with `rate_weight` if not 0)."""
        base = self.base()
        if not base.weights and base.rate_weight == 0:
            return "rms_torque"
        weights = {"torque": 1.0, **base.weights}
        text = "weighted: " + ", ".join(f"{k}={float(w):g}" for k, w in weights.items())
        return text + (f"; rate_weight={base.rate_weight:g} s" if base.rate_weight else "")

    def criterion(self, steps_per_period: int = 20):
        """The criterion of every point: `RMSTorque()` without `weights` and `rate_weight`,
        else the `WeightedCriterion` of `jboom optimize` whose simulated terms use equal
        steps, `steps_per_period` per frame period, sized for the stiffest point and the
        longest duration of the grid (`jboom.fixed_steps_for`): one static setting, so one
        compiled program for every chunk."""
        from .._criteria.criteria import RMSTorque, WeightedCriterion
        from .._simulation.frame import equal_step_settings, fixed_steps_for

        base = self.base()
        if self.criterion_name == "rms_torque":
            return RMSTorque()
        params, manoeuvre = self.batch()
        steps = fixed_steps_for(params, np.asarray(manoeuvre.duration), steps_per_period)
        return WeightedCriterion(
            {"torque": 1.0, **base.weights},
            base.rate_weight,
            frame_start=base.frame_start,
            simulation=equal_step_settings(
                params, np.asarray(manoeuvre.duration), steps, base.frame_solver
            ),
        )

    def space(self):
        return self.base().space()


def sweep_config_from_mapping(mapping: dict) -> SweepConfig:
    """A `SweepConfig` from `{key: value}`: a swept parameter's value is a range or list
    (text like `"1e5:1e7:64:log"` or `"0,450,900"`, or a list of numbers); a number is a fixed
    value. Runner keys: `chunk_size`, `steps_per_period`, `min_steps`, `n_save`."""
    axes, fixed, runner = [], {}, dict(RUNNER_DEFAULTS)
    for key, value in mapping.items():
        if value is None:
            continue
        if key in RUNNER_DEFAULTS:
            runner[key] = value
        elif key in SWEEPABLE and (isinstance(value, list | tuple) or isinstance(value, str)):
            axes.append(parse_values(value, key))
        elif key in SWEEPABLE and isinstance(value, int | float) and not isinstance(value, bool):
            fixed[key] = float(value)
        else:
            fixed[key] = value
    return SweepConfig(axes=tuple(axes), fixed=fixed, **runner)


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
    steps = np.asarray(
        frame_steps(
            params,
            manoeuvre.duration,
            FrameSettings(steps_per_period=config.steps_per_period, min_steps=config.min_steps),
        )
    )
    frame = FrameSettings(
        steps_per_period=config.steps_per_period,
        min_steps=config.min_steps,
        max_steps=int(steps.max()),
        frame_start=config.base().frame_start,
        n_save=config.n_save,
    )
    order = np.argsort(-steps, kind="stable")
    chunks = chunk_slices(order, config.chunk_size)
    if not resumed:
        record = {"config": config.to_dict(), "config_hash": config.hash}
        record.update(points=config.n_points, chunks=len(chunks))
        write_atomic(out / "sweep.json", json_bytes(record))
    for stale in (out / "chunks").glob(".*.tmp"):  # left by a killed run: never a chunk
        stale.unlink(missing_ok=True)
    space, settings = config.space(), config.minimise_settings()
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
            padded = np.concatenate([index, np.full(config.chunk_size - index.size, index[-1])])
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
    record = provenance(argv)
    dataset = build_dataset(config, fields, steps, record)
    write_netcdf(dataset, out / "sweep.nc")
    summary = summarise(config, fields, seconds, computed, len(chunks), first_chunk_seconds)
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


def summarise(config, fields, seconds, computed, n_chunks, first_chunk_seconds) -> dict:
    from .._optim.minimise import Status

    converged = fields["status"] == Status.CONVERGED
    ok = converged & fields["frame_ok"] & fields["geometry_ok"]
    criterion = fields["criterion"]
    return {
        "points": config.n_points,
        "converged": int(np.sum(converged)),
        "not_converged": int(np.sum(~converged)),
        "frame_failed": int(np.sum(~fields["frame_ok"])),
        "geometry_singular": int(np.sum(~fields["geometry_ok"])),
        "all_ok": int(np.sum(ok)),
        "seconds": seconds,
        "first_chunk_seconds": first_chunk_seconds,
        "chunks": n_chunks,
        "chunks_computed": computed,
        "swept": {a.name: [float(a.values[0]), float(a.values[-1]), len(a)] for a in config.axes},
        "criterion_min": float(np.min(criterion)),
        "criterion_max": float(np.max(criterion)),
        "max_frame_steps": int(np.max(fields["frame_steps"])),
        "config_hash": config.hash,
    }
