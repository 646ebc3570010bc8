"""The sweep benchmark runs end to end in SMOKE mode (2 points, 8 control points): jboom
batched, jboom's loop and CasADi + IPOPT agree on every optimum."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_benchmark_sweep_smoke(tmp_path):
    out = tmp_path / "bench"
    env = dict(os.environ, SMOKE="1", JBOOM_NO_CACHE="1")
    done = subprocess.run(
        [sys.executable, str(ROOT / "experiments" / "benchmark_sweep.py"), "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads((out / "benchmark.json").read_text())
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
