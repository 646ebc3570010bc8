"""`jboom sweep` and `jboom plot`: summary, dataset, config files, bad input (clear error,
nothing written), a folder of another sweep refused, and resume after a SIGKILL."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner

import jboom
from jboom._io.dataset import load_sweep
from jboom.cli import main

# Every grid here has the same stiffest point and duration: one compiled program for all.
COMMON = ["--n-control", "12", "--chunk-size", "2", "--no-progress"]


def _sweep(*args):
    return CliRunner().invoke(main, ["sweep", *COMMON, *args])


@pytest.fixture(scope="module")
def sweep_1d(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "stiffness"
    result = _sweep("--stiffness", "2e5:8e5:3:log", "--json", "--out", str(out))
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout), out


def test_json_summary_and_dataset(sweep_1d):
    summary, out = sweep_1d
    assert summary["points"] == 3 and summary["converged"] == 3 and summary["seconds"] > 0
    assert summary["chunks"] == 2 and summary["chunks_computed"] == 2
    assert {"sweep.json", "sweep.nc", "summary.json", "provenance.json", "chunks"} <= {
        p.name for p in out.iterdir()
    }
    ds = load_sweep(out)
    np.testing.assert_allclose(ds["stiffness"].values, [2e5, 4e5, 8e5], rtol=1e-15)
    assert ds["stiffness"].attrs["spacing"] == "log"
    assert ds["criterion"].dims == ("stiffness",) and bool(ds["converged"].all())
    config = json.loads(ds.attrs["config"])
    assert config["axes"][0]["name"] == "stiffness"
    assert ds.attrs["config_hash"] == summary["config_hash"]
    assert json.loads(ds.attrs["provenance"])["packages"]["jax"]
    # the optimum does not depend on c in boom mode; it equals the single solve
    single = jboom.optimize_motion(space=jboom.SplineSpace(n_control=12))
    np.testing.assert_allclose(ds["criterion"].values, float(single.criterion), rtol=1e-9)
    # a stiffer base oscillates less
    assert np.all(np.diff(ds["residual_amplitude"].values) < 0)
    assert np.all(ds["frame_steps"].values >= 64)


def test_plot_draws_curves(sweep_1d):
    _, out = sweep_1d
    result = CliRunner().invoke(main, ["plot", str(out)])
    assert result.exit_code == 0, result.output
    assert (out / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = CliRunner().invoke(main, ["plot", str(out), "--variable", "nope"])
    assert bad.exit_code != 0 and "no variable(s) ['nope']" in bad.output


def test_a_singular_point_is_reported_failed_with_nan_rod_force(tmp_path):
    """alpha_end = -30 deg drives psi through 0 (eq. 3 singular): that point is failed, its rod
    force NaN, the summary says so, --strict exits 3 after writing the results, and the
    regular point equals its single solve."""
    out = tmp_path / "singular"
    args = ["--stiffness", "8e5", "--alpha-end=-30,85", "--out", str(out)]
    result = _sweep(*args, "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert (summary["ok"], summary["failed"]) == (1, 1)
    assert summary["failures"] == {"singular_geometry": 1}
    assert "1 of 2 points failed (1 singular_geometry)" in result.stderr
    ds = load_sweep(out)
    assert ds["status"].values.tolist() == [4, 0] and ds["geometry_ok"].values.tolist() == [0, 1]
    assert ds["psi_min"].values[0] < 0  # where the geometry fails stays visible
    assert np.isnan(ds["peak_rod_force"].values[0]) and np.isfinite(ds["peak_rod_force"][1])
    single = jboom.optimize_motion(space=jboom.SplineSpace(n_control=12))
    assert float(ds["criterion"][1]) == pytest.approx(float(single.criterion), rel=1e-9)
    strict = _sweep(*args, "--strict")
    assert strict.exit_code == 3
    assert "2 points: 1 ok, 1 failed (1 singular_geometry)" in strict.stdout


def test_resume_of_a_finished_sweep_computes_nothing(sweep_1d):
    summary, out = sweep_1d
    again = _sweep("--stiffness", "2e5:8e5:3:log", "--json", "--out", str(out))
    assert again.exit_code == 0, again.output
    second = json.loads(again.stdout)
    assert second["chunks_computed"] == 0 and second["resumed"] is True
    assert second["config_hash"] == summary["config_hash"]


def test_a_folder_of_another_sweep_is_refused_untouched(sweep_1d):
    _, out = sweep_1d
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    result = _sweep("--stiffness", "2e5:8e5:4:log", "--out", str(out))
    assert result.exit_code == 1
    assert "holds a different sweep" in result.output and "differing: ['axes']" in result.output
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


def test_config_file_two_parameters_heatmap(tmp_path):
    config = tmp_path / "grid.toml"
    config.write_text('stiffness = "2e5,8e5"\npayload_mass = [0.0, 900.0]\nalpha_end = 85.0\n')
    out = tmp_path / "grid"
    result = _sweep("--config", str(config), "--alpha-end", "80", "--json", "--out", str(out))
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["points"] == 4
    ds = load_sweep(out)
    assert ds["criterion"].dims == ("stiffness", "payload_mass")
    assert json.loads(ds.attrs["config"])["fixed"]["alpha_end"] == 80.0  # option overrides file
    single = jboom.optimize_motion(
        jboom.BoomParameters(payload_mass=0.0),
        jboom.Manoeuvre(alpha_end=np.deg2rad(80.0)),
        jboom.SplineSpace(n_control=12),
    )
    assert float(ds["criterion"].sel(stiffness=8e5, payload_mass=0.0)) == pytest.approx(
        float(single.criterion), rel=1e-9
    )
    plotted = CliRunner().invoke(main, ["plot", str(out), "--out", str(tmp_path / "h.png")])
    assert plotted.exit_code == 0 and (tmp_path / "h.png").stat().st_size > 1000


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--stiffness", ""], "stiffness: the value specification is empty"),
        (["--stiffness", "1e5:1e7"], "malformed range '1e5:1e7'"),
        (["--stiffness", "1e5:1e7:0:log"], "must be >= 1, got 0"),
        (["--stiffness", "1e5:x:4"], "range stop 'x'"),
        (["--stiffness", "-1e5,1e6"], "value -100000 N/m (point 1 of 2) is not positive"),
        (["--stiffness", "0:1e6:3"], "value 0 N/m (point 1 of 3) is not positive"),
        (["--stiffness", "10,1e6"], "at grid point {'stiffness': 10.0}"),
        (["--duration", "1,-2"], "duration: value -2 s (point 2 of 2) is not positive"),
        (["--stiffness", "1e6"], "nothing to sweep"),
        (["--stiffness", "1e5,2e5", "--chunk-size", "0"], "chunk_size must be an integer >= 1"),
    ],
)
def test_bad_input_is_a_clear_error_and_writes_nothing(tmp_path, args, needle):
    out = tmp_path / "never"
    result = CliRunner().invoke(main, ["sweep", *args, "--out", str(out)])
    assert result.exit_code == 1, result.output
    assert needle in result.output
    assert not out.exists()


@pytest.mark.slow
def test_killed_run_resumes_without_losing_or_repeating_a_point(tmp_path):
    """SIGKILL the sweep once its first chunk file is on disk, then resume it."""
    out = tmp_path / "killed"
    args = ["sweep", "--stiffness", "1e7:1e8:10:log", "--duration", "3", *COMMON]
    args += ["--out", str(out), "--json"]
    process = subprocess.Popen(
        [sys.executable, "-m", "jboom.cli", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    chunks = out / "chunks"
    deadline = time.monotonic() + 240
    while not list(chunks.glob("chunk-*.npz")):
        assert process.poll() is None, process.stderr.read().decode()[-2000:]
        assert time.monotonic() < deadline
        time.sleep(0.01)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    process.stderr.close()
    finished = sorted(p.name for p in chunks.glob("chunk-*.npz"))
    assert 1 <= len(finished) < 5, finished  # killed mid-run
    assert not (out / "sweep.nc").exists()

    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["resumed"] is True and summary["points"] == 10
    assert summary["chunks_computed"] == 5 - len(finished)
    assert not list(chunks.glob(".*.tmp"))
    ds = load_sweep(out)
    c = ds["stiffness"].values
    np.testing.assert_allclose(c, np.geomspace(1e7, 1e8, 10), rtol=1e-15)
    assert bool(ds["converged"].all()) and bool(ds["frame_ok"].all())
    # every point is its own: the residual vibration against an independent adaptive
    # simulation of that point's optimum (lost or duplicated points would not match)
    space = jboom.SplineSpace(n_control=12)
    for i in (0, 9):
        params = jboom.BoomParameters(stiffness=c[i])
        motion = jboom.BoomMotion(np.deg2rad(ds["control_points"].values[i]), 3.0, space.degree)
        sim = jboom.simulate(params, motion, n_save=3)
        end = float(jboom.static_frame_angle(params, sim.alpha[-1]))
        w = float(jboom.frame_natural_frequency(params))
        residual = np.rad2deg(np.hypot(float(sim.phi[-1]) - end, float(sim.phi_dot[-1]) / w))
        assert float(ds["residual_amplitude"][i]) == pytest.approx(residual, rel=1e-6)
