"""The sweep benchmarks run end to end in SMOKE mode (a few points, 8 control points): jboom
batched, jboom's loop and CasADi + IPOPT agree on every optimum."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _run_smoke(script: str, out: Path, tmp_path: Path) -> dict:
    """Run `experiments/SCRIPT --out OUT` with SMOKE=1 and return its `benchmark.json`."""
    env = dict(os.environ, SMOKE="1", JBOOM_NO_CACHE="1")
    done = subprocess.run(
        [sys.executable, str(ROOT / "experiments" / script), "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads((out / "benchmark.json").read_text())


@pytest.mark.slow
def test_benchmark_sweep_smoke(tmp_path):
    out = tmp_path / "bench"
    report = _run_smoke("benchmark_sweep.py", out, tmp_path)
    assert report["smoke"] and report["points"] == 2
    jboom = report["jboom"]
    assert jboom["batched"]["converged"] == 2 and jboom["loop"]["converged"] == 2
    assert jboom["max_relative_difference_batched_vs_loop"] < 1e-9
    (casadi,) = report["casadi"]
    assert casadi["success"] == 2
    # two different 8th-order integrators, 20 steps per period: the optima agree closely
    assert casadi["max_relative_difference_vs_jboom"] < 1e-8
    assert report["scaling"][0]["batch"] == 2 and report["scaling"][0]["converged"] == 2
    assert report["machine"]["casadi"] and report["machine"]["jax"]
    assert (out / "sweep_scaling.png").stat().st_size > 1000


@pytest.mark.slow
def test_benchmark_sweep_cases_smoke(tmp_path):
    """experiments/benchmark_sweep_cases.py in SMOKE mode: the rate (delta x c, smooth ends)
    and zero-residual sweeps, 4 points each, jboom's batch and CasADi + IPOPT agree on every
    optimum and both report their ratios and the batch-size row."""
    out = tmp_path / "cases"
    report = _run_smoke("benchmark_sweep_cases.py", out, tmp_path)
    assert report["smoke"] and [c["case"] for c in report["cases"]] == ["rate", "zero_residual"]
    for case in report["cases"]:
        assert case["points"] == 4 and case["jboom"]["converged"] == 4
        (casadi,) = case["casadi"]
        assert casadi["success"] == 4 and not casadi["jit"]
        assert casadi["max_relative_difference_vs_jboom"] < 1e-8
        assert set(case["throughput_ratio"]) == set(case["end_to_end_ratio"]) == {"vm"}
        (row,) = case["scaling"]
        assert row["batch"] == 4 and row["converged"] == 4
    rate, zero = report["cases"]
    assert rate["ends"] == "smooth" and "rate_weight" in rate["sweep"]
    assert zero["sweep"]["zero_residual"] and zero["casadi"][0]["max_residual_amplitude_rad"] < 1e-9
    assert "| rate | 4 |" in (out / "table.md").read_text()
