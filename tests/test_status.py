"""Each sweep point's status: derived from the optimizer's status and the simulation's flags,
NaN where a value is not meaningful, counted in the summary, stored as a CF flag variable that
`netCDF4` reads, and marked in `jboom plot`'s figures."""

import json

import netCDF4
import numpy as np
import pytest

from jboom._io.dataset import build_dataset, load_sweep, write_netcdf
from jboom._io.sweep_plot import sweep_figure
from jboom._optim.minimize import Status
from jboom._studies.status import PointStatus, failure_counts, mask_failed, point_status
from jboom._studies.sweep import SweepConfig, summarise


def test_point_status_names_the_first_cause():
    optimizer = [0, 1, 3, 0, 0, 2, 1, 0]
    frame_ok = [1, 1, 1, 1, 0, 0, 1, 0]
    geometry_ok = [1, 1, 1, 0, 1, 0, 0, 0]
    codes = point_status(optimizer, frame_ok, geometry_ok)
    assert codes.dtype == np.int8
    assert [PointStatus(c).name for c in codes] == [
        "OK",
        "MAX_ITERATIONS",
        "STALLED",
        "SINGULAR_GEOMETRY",
        "FRAME_FAILED",
        "DIVERGED",  # the optimizer's failure explains the rest
        "SINGULAR_GEOMETRY",  # a singular point is invalid whether or not it converged
        "FRAME_FAILED",
    ]
    assert failure_counts(codes) == {
        "max_iterations": 1,
        "diverged": 1,
        "stalled": 1,
        "singular_geometry": 2,
        "frame_failed": 2,
    }


def test_infeasible_points_and_the_codes_of_the_optimizer():
    assert all(int(PointStatus[s.name]) == s for s in Status if s != Status.CONVERGED)
    codes = point_status([0, 0, 1], [1, 1, 1], [1, 1, 1], feasible=[1, 0, 0])
    assert codes.tolist() == [PointStatus.OK, PointStatus.INFEASIBLE, PointStatus.MAX_ITERATIONS]
    assert failure_counts(point_status([0, 0], [1, 1], [1, 1])) == {}


def _fields(n):
    rng = np.random.default_rng(0)
    floats = (
        "criterion decrement peak_torque peak_rod_force rms_rod_force phi_min phi_max "
        "phi_deviation_rms residual_amplitude psi_min psi_max"
    ).split()
    fields = {name: rng.uniform(1, 2, n) for name in floats}
    fields.update(
        coefficients=rng.uniform(0.5, 1.5, (n, 6)),
        status=np.zeros(n, dtype=np.int64),
        iterations=np.full(n, 7),
        frame_steps=np.full(n, 64),
        frame_ok=np.ones(n, dtype=bool),
        geometry_ok=np.ones(n, dtype=bool),
    )
    return fields


def test_values_of_failed_points_are_nan_where_not_meaningful():
    fields = _fields(4)
    codes = np.array([0, 4, 5, 2], dtype=np.int8)
    masked = mask_failed(fields, codes)
    # ok: untouched
    for name, value in masked.items():
        np.testing.assert_array_equal(value[0], fields[name][0])
    # singular geometry: eq. (3)'s rod force only
    assert np.isnan(masked["peak_rod_force"][1]) and np.isnan(masked["rms_rod_force"][1])
    assert masked["psi_min"][1] == fields["psi_min"][1]
    assert masked["criterion"][1] == fields["criterion"][1]
    # frame failed: every measure of the simulation, not the optimizer's criterion
    assert all(np.isnan(masked[n][2]) for n in ("phi_max", "residual_amplitude", "psi_min"))
    assert masked["criterion"][2] == fields["criterion"][2]
    # diverged: every float; the counts stay
    assert np.all(np.isnan(masked["coefficients"][3])) and np.isnan(masked["criterion"][3])
    assert masked["iterations"][3] == 7 and masked["frame_ok"].dtype == bool
    # a rod-force term makes the criterion of a singular point meaningless
    with_term = mask_failed(fields, codes, terms=("torque", "peak_rod_force"))
    assert np.isnan(with_term["criterion"][1])


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """A 2 x 2 sweep's dataset with one singular point, written and read back."""
    config = SweepConfig.from_mapping(
        {"stiffness": "2e5,4e5", "alpha_end": "60,85", "n_control": 6}
    )
    fields = _fields(4)
    fields["geometry_ok"][1] = False
    fields["status"][3] = Status.MAX_ITERATIONS
    codes = point_status(fields["status"], fields["frame_ok"], fields["geometry_ok"])
    fields = mask_failed(fields, codes)
    provenance = {"created_utc": "2026-01-01T00:00:00+00:00", "command": ["jboom", "sweep"]}
    provenance.update(packages={"jax": "0.1"}, git_revision=None, git_dirty=None)
    path = tmp_path_factory.mktemp("dataset") / "sweep.nc"
    write_netcdf(build_dataset(config, fields, codes, PointStatus, provenance), path)
    summary = summarise(config, fields, codes, 1.0, 1, 1, 1.0)
    return path, summary, fields


def test_summary_counts_failed_points_by_status(written):
    _, summary, fields = written
    assert (summary["points"], summary["ok"], summary["failed"]) == (4, 2, 2)
    assert summary["failures"] == {"max_iterations": 1, "singular_geometry": 1}
    assert summary["converged"] == 3
    ok = fields["criterion"][[0, 2]]
    assert (summary["criterion_min"], summary["criterion_max"]) == (ok.min(), ok.max())


def test_netcdf4_reads_a_cf_dataset(written):
    path, _, fields = written
    with netCDF4.Dataset(path) as nc:
        assert nc.getncattr("Conventions") == "CF-1.10"
        names = list(nc.variables)
        for name in names:
            attrs = nc[name].ncattrs()
            assert "long_name" in attrs, name
            assert "dtype" not in attrs and not any(a.startswith("_Nc") for a in attrs), name
            if "units" in attrs:
                assert nc[name].getncattr("units").strip(), name
        for name in ("iterations", "decrement", "frame_steps", "control", "status"):
            assert "units" not in nc[name].ncattrs(), name
        assert nc["stiffness"].units == "N/m" and nc["alpha_end"].units == "degree"
        assert nc["phi_max"].units == "degree" and nc["criterion"].units == "N m"
        for name in ("status", "optimizer_status", "converged", "frame_ok", "geometry_ok"):
            variable = nc[name]
            assert variable.dtype == np.int8, name
            meanings = variable.flag_meanings.split()
            assert len(meanings) == len(variable.flag_values), name
            assert set(np.unique(variable[:])) <= set(variable.flag_values.tolist()), name
        status = nc["status"]
        assert status.flag_meanings.split()[:2] == ["ok", "max_iterations"]
        assert status.flag_meanings.split()[4] == "singular_geometry"
        np.testing.assert_array_equal(status[:], [[0, 4], [0, 1]])
        assert np.ma.is_masked(nc["peak_rod_force"][0, 1])  # NaN: not meaningful
        np.testing.assert_array_equal(nc["geometry_ok"][:], [[1, 0], [1, 1]])
        attrs = {a: nc.getncattr(a) for a in nc.ncattrs()}
    assert json.loads(attrs["config"])["fixed"]["n_control"] == 6
    assert attrs["config_n_control"] == 6 and attrs["config_weights"] == "none"
    assert attrs["config_axis_stiffness"] == "list: 200000, 400000"
    assert attrs["config_max_speed"] == "none" and attrs["config_monotone"] == "false"
    assert attrs["provenance_jax_version"] == "0.1"
    assert attrs["provenance_command"] == "jboom sweep"
    assert attrs["provenance_git_revision"] == "none"


def test_xarray_reads_it_back_and_the_plot_marks_the_failed_points(written):
    path, _, _ = written
    dataset = load_sweep(path)
    assert dataset["status"].values.tolist() == [[0, 4], [0, 1]]
    assert bool(dataset["converged"][0, 0]) and not bool(dataset["converged"][1, 1])
    figure = sweep_figure(dataset, ["criterion"])
    labels = figure.axes[0].get_legend_handles_labels()[1]
    assert labels == [
        "failed, not drawn: max iterations (1)",
        "failed, not drawn: singular geometry (1)",
    ]
    # the failed cells are blank
    cells = np.ma.filled(figure.axes[0].collections[0].get_array(), np.nan)
    assert np.isnan(cells.ravel()).sum() == 2
    one = sweep_figure(dataset.isel(alpha_end=1), ["peak_rod_force"])
    lines = one.axes[0].get_lines()
    assert np.isnan(lines[0].get_ydata()).tolist() == [True, True]
    assert one.axes[0].get_legend_handles_labels()[1][1:] == [
        "failed, not drawn: max iterations (1)",
        "failed, not drawn: singular geometry (1)",
    ]
