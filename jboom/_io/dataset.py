"""A sweep's results as one labelled `xarray.Dataset`, written to NetCDF-4 (h5netcdf).

Dimensions are the swept parameters (coordinates: their values, in the user's units, with a
`spacing` attribute), plus `control` (spline control points) and `time_fraction` (t/T, when
trajectories are saved). Variables: the criterion and the frame's measures (angles in
degrees), the optimizer's status and the flags. Attributes: the configuration (JSON), its hash,
the provenance (JSON) and the jboom version.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["VARIABLES", "build_dataset", "load_sweep", "write_netcdf"]

_DEG = float(np.rad2deg(1.0))

#: field of `PointResult` -> (variable name, scale to the stored unit, unit, description)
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
    "status": ("status", None, "", "optimizer status (0 converged, 1 max iterations, ...)"),
    "iterations": ("iterations", None, "", "optimizer iterations"),
    "decrement": ("decrement", None, "", "final Newton decrement"),
    "frame_steps": ("frame_steps", None, "", "equal Dopri8 steps of the frame simulation"),
    "frame_ok": ("frame_ok", None, "", "frame simulation succeeded with finite values"),
    "geometry_ok": ("geometry_ok", None, "", "eq. (3) regular along the motion"),
}


def build_dataset(config, fields: dict[str, np.ndarray], steps, provenance: dict):
    """The `xarray.Dataset` of a finished sweep from its per-point `fields` (flat, C order)."""
    import xarray as xr

    from .._optim.minimize import Status
    from .._problems.schema import OPTIONS

    dims = [a.name for a in config.axes]
    shape = config.shape
    coords = {
        a.name: (a.name, a.values, {"units": OPTIONS[a.name].unit, "spacing": a.spacing})
        for a in config.axes
    }
    data = {}
    for field, (name, scale, unit, description) in VARIABLES.items():
        value = fields[field].reshape(shape)
        if scale is not None:
            value = value * scale
        data[name] = (dims, value, {"units": unit, "long_name": description})
    data["converged"] = (
        dims,
        (fields["status"] == Status.CONVERGED).reshape(shape),
        {"long_name": "optimizer converged"},
    )
    data["control_points"] = (
        [*dims, "control"],
        fields["coefficients"].reshape(*shape, -1) * _DEG,
        {"units": "deg", "long_name": "optimal B-spline control points of alpha(t/T)"},
    )
    n_save = config.problem.n_save
    if n_save > 0:
        fraction = np.linspace(0.0, 1.0, n_save)
        coords["time_fraction"] = ("time_fraction", fraction, {"long_name": "t / T"})
        for name, scale, unit in (
            ("alpha", _DEG, "deg"),
            ("phi", _DEG, "deg"),
            ("torque", 1, "N m"),
        ):
            data[name] = (
                [*dims, "time_fraction"],
                fields[name].reshape(*shape, -1) * scale,
                {"units": unit},
            )
    from importlib.metadata import version

    attrs = {
        "title": "jboom sweep",
        "jboom_version": version("jboom"),
        "config": json.dumps(config.to_dict()),
        "config_hash": config.hash,
        "provenance": json.dumps(provenance),
        "criterion_name": config.criterion_name,
        "mode": "boom",
        "frame_start": config.problem.frame_start,
        "frame_integration": (
            f"Dopri8, equal steps per lane: max({config.runner['min_steps']}, "
            f"ceil({config.runner['steps_per_period']} * w T / 2 pi)), w = sqrt(c l2^2 / J2)"
        ),
    }
    return xr.Dataset(data, coords=coords, attrs=attrs)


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
