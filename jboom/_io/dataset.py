"""A sweep's results as one labelled `xarray.Dataset`, written to NetCDF-4 (h5netcdf),
following the CF conventions (CF-1.10) so that any NetCDF client reads it.

Dimensions are the swept parameters (coordinates: their values, in the user's units, with a
`spacing` attribute; text for a categorical axis such as `ends`, with `categorical = "true"`
on every axis that splits the grid into groups), plus `control` (spline control points) and `time_fraction` (t/T, when
trajectories are saved). Variables: the criterion and the frame's measures (angles in
degrees; NaN where a point's status makes a value meaningless), each point's `status`, the
optimizer's status and the flags (flag variables), each point's `n_control` (its group's, unless
it is swept). Attributes: `Conventions`, the
configuration and the provenance (as JSON and as one attribute per value), the configuration's
hash, the criterion's name and definition, the `mode` and `frame_start` (swept, one value, or
each group's), the number of groups and the jboom version."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = [
    "CONSTRAINT_VARIABLES",
    "FLAGS",
    "VARIABLES",
    "build_dataset",
    "load_sweep",
    "write_netcdf",
]

_DEG = float(np.rad2deg(1.0))

#: field of `PointResult` -> (variable name, scale to the stored unit, unit, long name); no
#: unit for a dimensionless count
VARIABLES = {
    "criterion": ("criterion", 1.0, "N m", "optimal criterion (attribute criterion_name)"),
    "peak_torque": ("peak_torque", 1.0, "N m", "max |M| of the optimum"),
    "peak_rod_force": ("peak_rod_force", 1.0, "N", "max |F1| (eq. 3)"),
    "rms_rod_force": ("rms_rod_force", 1.0, "N", "RMS of F1 over the motion"),
    "phi_min": ("phi_min", _DEG, "deg", "min frame angle"),
    "phi_max": ("phi_max", _DEG, "deg", "max frame angle"),
    "phi_deviation_rms": (
        "phi_deviation_rms",
        _DEG,
        "deg",
        "RMS of phi - phi_eq(alpha) over the motion",
    ),
    "residual_amplitude": (
        "residual_amplitude",
        _DEG,
        "deg",
        "residual vibration amplitude sqrt((phi(T)-phi_eq(aT))^2 + (phi'(T)/w)^2)",
    ),
    "psi_min": ("psi_min", _DEG, "deg", "min relative angle psi = alpha - phi"),
    "psi_max": ("psi_max", _DEG, "deg", "max relative angle psi"),
    "iterations": ("iterations", None, None, "optimizer iterations"),
    "decrement": ("decrement", None, None, "final Newton decrement"),
    "frame_steps": ("frame_steps", None, None, "equal Dopri8 steps of the frame simulation"),
}

#: constraint field of `PointResult` -> (the option that sets it: the variable is written when
#: the sweep has it, variable name, scale, unit, long name)
CONSTRAINT_VARIABLES = {
    "constraint_violation": (
        None,
        "constraint_violation",
        None,
        None,
        "the constrained solver's scaled violation max(|c|, max(g, 0)) (docs/constraints.md)",
    ),
    "constraint_residual": (
        "zero_residual",
        "constraint_residual",
        _DEG,
        "deg",
        "residual amplitude of the zero-residual condition in the solver's simulation "
        "(NaN where the point's group has no zero_residual)",
    ),
    "speed_excess": (
        "max_speed",
        "speed_excess",
        _DEG,
        "deg/s",
        "largest excess of |alpha'| over max_speed (0 within the bound)",
    ),
    "torque_excess": (
        "max_torque",
        "torque_excess",
        1.0,
        "N m",
        "largest excess of |M| over max_torque (0 within the bound)",
    ),
    "rod_force_excess": (
        "max_rod_force",
        "rod_force_excess",
        1.0,
        "N",
        "largest excess of |F1| over max_rod_force (0 within the bound)",
    ),
}

#: boolean field of `PointResult` -> (variable name, long name, meaning of 0, meaning of 1)
FLAGS = {
    "frame_ok": ("frame_ok", "frame simulation succeeded with finite values", "failed", "ok"),
    "geometry_ok": ("geometry_ok", "eq. (3) regular along the motion", "singular", "regular"),
}


def _units(unit: str | None) -> dict:
    """The `units` attribute of a quantity in `unit` (UDUNITS spelling: `degree` for `deg`);
    none for a dimensionless one."""
    return {"units": unit.replace("deg", "degree")} if unit else {}


def _flag(dims, values, long_name: str, meanings) -> tuple:
    """A CF flag variable: `int8` codes `0..len(meanings)-1` with `flag_values` and
    `flag_meanings` (blank-separated words)."""
    attrs = {
        "long_name": long_name,
        "flag_values": np.arange(len(meanings), dtype=np.int8),
        "flag_meanings": " ".join(meanings),
    }
    return dims, np.asarray(values).astype(np.int8), attrs


def _attribute(value):
    """`value` as a NetCDF attribute: numbers and text as they are, `None` as `"none"`,
    booleans as `"true"`/`"false"`, mappings as `"key=value, ..."`, lists as `"a, b, ..."`."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, dict):
        return ", ".join(f"{k}={_attribute(v)}" for k, v in value.items()) or "none"
    if isinstance(value, list | tuple):
        return ", ".join(str(_attribute(v)) for v in value)
    return value


def _readable_attributes(config: dict, provenance: dict) -> dict:
    """The configuration and the provenance as one attribute per value
    (`config_<key>`, `config_axis_<name>`, `provenance_<key>`, `provenance_<package>_version`)."""
    attrs = {}
    for axis in config["axes"]:
        values = ", ".join(
            f"{v:g}" if isinstance(v, float) else str(_attribute(v)) for v in axis["values"]
        )
        attrs[f"config_axis_{axis['name']}"] = f"{axis['spacing']}: {values}"
    for key, value in config["fixed"].items():
        attrs[f"config_{key}"] = _attribute(value)
    for key, value in config.items():
        if key not in ("axes", "fixed"):
            attrs[f"config_{key}"] = _attribute(value)
    for key, value in provenance.items():
        if key == "packages":
            for name, version in value.items():
                attrs[f"provenance_{name}_version"] = _attribute(version)
        elif key == "command":
            attrs["provenance_command"] = " ".join(value)
        else:
            attrs[f"provenance_{key}"] = _attribute(value)
    return attrs


def _group_axes(config) -> set[str]:
    from .._problems.schema import axis_option

    return {a.name for a in config.axes if axis_option(a.name).sweep == "group"}


def _group_text(config, name: str) -> str:
    """The value of the option `name` as an attribute: `"swept (coordinate NAME)"`, the one
    value of every group, or each group's (e.g. `frame_start` by `mode`: `"mode=boom: zero;
    mode=cylinder: equilibrium"`)."""
    if name in (a.name for a in config.axes):
        return f"swept (coordinate {name})"
    values = {}
    for group in config.groups:
        label = ", ".join(f"{k}={v}" for k, v in group.values.items())
        values.setdefault(label, str(getattr(group.problem, name)))
    if len(set(values.values())) == 1:
        return next(iter(values.values()))
    return "; ".join(f"{label}: {value}" for label, value in values.items())


def _n_control(config, dims, shape) -> tuple:
    """Each point's number of control points, its group's (`SweepConfig.space`)."""
    n = np.zeros(config.n_points, dtype=np.int32)
    for group in config.groups:
        n[group.index] = config.space(group).n_control
    return dims, n.reshape(shape), {"long_name": "control points of the point's spline of alpha"}


def _coordinate(axis, option) -> tuple:
    """The coordinate of a swept `axis` of `option`: its values (text for a categorical axis,
    `"true"`/`"false"` for a boolean one), `long_name`, `spacing`, `units` from the schema and,
    for an option that splits the grid into groups, `categorical = "true"`."""
    values = axis.values
    if values.dtype.kind == "b":
        values = np.asarray(["true" if v else "false" for v in values])
    attrs = {"long_name": option.help, "spacing": axis.spacing, **_units(option.unit)}
    if option.kind is dict:
        term = axis.name.split("_", 1)[1]
        attrs["long_name"] = f"weight of the criterion term {term} (--weight {term}=W)"
    if option.sweep == "group":
        attrs["categorical"] = "true"
    return axis.name, values, attrs


def _constraint_variables(config, fields, dims, shape) -> dict:
    """The constraint measures of a constrained sweep (`CONSTRAINT_VARIABLES`, those of the
    constraints it sets), the `feasible` flag and the text `infeasible_reason`; none without
    constraints. `fields["infeasible_reason"]` holds the reasons' text."""
    constrained = config.constrained
    if not any(constrained.values()):
        return {}
    data = {}
    for field, (option, name, scale, unit, description) in CONSTRAINT_VARIABLES.items():
        if option is not None and not constrained[option]:
            continue
        value = fields[field].reshape(shape)
        value = value if scale is None else value * scale
        data[name] = (dims, value, {"long_name": description, **_units(unit)})
    data["feasible"] = _flag(
        dims,
        fields["feasible"].reshape(shape),
        "constraints met: scaled violation within ctol, every bound within fine_tolerance",
        ["violated", "met"],
    )
    data["infeasible_reason"] = (
        dims,
        np.asarray(fields["infeasible_reason"], dtype=str).reshape(shape),
        {"long_name": "why an infeasible point's constraints are violated (empty otherwise)"},
    )
    return data


def build_dataset(config, fields: dict[str, np.ndarray], status, kinds, provenance: dict):
    """The `xarray.Dataset` of a finished sweep from its per-point `fields` (flat, C order;
    NaN where a value is not meaningful) and per-point `status` codes, whose meanings are the
    members of the `enum.IntEnum` `kinds` (e.g. `PointStatus`, each with a `meaning`).

    CF conventions (CF-1.10): `long_name` on every variable and coordinate, `units` only on
    dimensional ones, flags and statuses as `int8` flag variables with `flag_values` and
    `flag_meanings`, the configuration and provenance both as JSON and as one attribute per
    value."""
    import xarray as xr

    from .._optim.minimize import Status
    from .._problems.schema import axis_option

    dims = [a.name for a in config.axes]
    shape = config.shape
    coords = {a.name: _coordinate(a, axis_option(a.name)) for a in config.axes}
    data = {}
    for field, (name, scale, unit, description) in VARIABLES.items():
        value = fields[field].reshape(shape)
        if scale is not None:
            value = value * scale
        attrs = {"long_name": description, **_units(unit)}
        data[name] = (dims, value, attrs)
    members = sorted(kinds)
    data["status"] = _flag(
        dims, np.asarray(status).reshape(shape), "point status", [k.name.lower() for k in members]
    )
    data["status"][2]["comment"] = "; ".join(
        f"{int(k)} {k.name.lower()}: {k.meaning}" for k in members
    )
    data["optimizer_status"] = _flag(
        dims,
        fields["status"].reshape(shape),
        "optimizer status (jboom.Status)",
        [s.name.lower() for s in sorted(Status)],
    )
    data["converged"] = _flag(
        dims,
        (fields["status"] == Status.CONVERGED).reshape(shape),
        "optimizer converged",
        ["false", "true"],
    )
    for field, (name, long_name, off, on) in FLAGS.items():
        data[name] = _flag(dims, fields[field].reshape(shape), long_name, [off, on])
    data.update(_constraint_variables(config, fields, dims, shape))
    if "n_control" not in dims:  # else its coordinate
        data["n_control"] = _n_control(config, dims, shape)
    n_control = fields["coefficients"].shape[-1]
    coords["control"] = (
        "control",
        np.arange(n_control, dtype=np.int32),
        {"long_name": "index of the B-spline control point"},
    )
    data["control_points"] = (
        [*dims, "control"],
        fields["coefficients"].reshape(*shape, -1) * _DEG,
        {"long_name": "optimal B-spline control points of alpha(t/T)", **_units("deg")},
    )
    n_save = config.problem.n_save
    if n_save > 0:
        fraction = np.linspace(0.0, 1.0, n_save)
        coords["time_fraction"] = (
            "time_fraction",
            fraction,
            {"long_name": "time as a fraction t / T of the motion's duration"},
        )
        for name, scale, unit, long_name in (
            ("alpha", _DEG, "deg", "boom angle alpha"),
            ("phi", _DEG, "deg", "frame angle phi"),
            ("torque", 1, "N m", "drive torque M (eq. 4)"),
        ):
            data[name] = (
                [*dims, "time_fraction"],
                fields[name].reshape(*shape, -1) * scale,
                {"long_name": long_name, **_units(unit)},
            )
    from importlib.metadata import version

    record = config.to_dict()
    attrs = {
        "Conventions": "CF-1.10",
        "title": "jboom sweep",
        "source": f"jboom {version('jboom')}",
        "history": f"{provenance.get('created_utc', '')}: {' '.join(provenance.get('command', []))}",
        "jboom_version": version("jboom"),
        "config": json.dumps(record),
        "config_hash": config.hash,
        "provenance": json.dumps(provenance),
        "criterion_name": config.criterion_name,
        "criterion_definition": config.criterion_definition,
        "mode": _group_text(config, "mode"),
        "frame_start": _group_text(config, "frame_start"),
        "groups": len(config.groups),
        "groups_comment": (
            "points that share one compiled program: one per combination of the values of "
            + (", ".join(a.name for a in config.axes if a.name in _group_axes(config)) or "none")
        ),
        "frame_integration": (
            f"Dopri8, equal steps per lane: max({config.runner['min_steps']}, "
            f"ceil({config.runner['steps_per_period']} * w T / 2 pi)), w = sqrt(c l2^2 / J2)"
        ),
        **_readable_attributes(record, provenance),
    }
    dataset = xr.Dataset(data, coords=coords, attrs=attrs)
    for name in dataset.coords:
        dataset[name].encoding["_FillValue"] = None  # coordinates have no missing values
    return dataset


def write_netcdf(dataset, path: Path) -> None:
    """Write `dataset` to the NetCDF-4 file `path` atomically (temporary file, then rename)."""
    from .files import write_atomic

    write_atomic(Path(path), bytes(dataset.to_netcdf(engine="h5netcdf")))


def load_sweep(path):
    """Load a sweep's dataset from its folder (or the `.nc` file itself), fully into memory."""
    import xarray as xr

    path = Path(path)
    if path.is_dir():
        path = path / "sweep.nc"
    from .._errors import ParameterError

    if not path.exists():
        raise ParameterError(f"no sweep dataset at {path} (run `jboom sweep` first).")
    with xr.open_dataset(path, engine="h5netcdf") as dataset:
        return dataset.load()
