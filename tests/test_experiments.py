"""Every experiment script runs end to end in SMOKE mode (small sizes)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _run(script, *args, tmp_path):
    env = dict(os.environ, SMOKE="1", JBOOM_NO_CACHE="1")
    done = subprocess.run(
        [sys.executable, str(ROOT / "experiments" / script), *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    return done


@pytest.mark.slow
def test_paper_figures_smoke(tmp_path):
    out = tmp_path / "figures"
    _run("paper_figures.py", "--out", str(out), tmp_path=tmp_path)
    for n in range(2, 9):
        assert any(p.name.startswith(f"fig{n}_") and p.suffix == ".png" for p in out.iterdir())
    agreement = json.loads((out / "agreement.json").read_text())
    assert [row["duration_s"] for row in agreement] == [1.0, 3.0]
    for row in agreement:
        # SMOKE uses 12 control points and a loose BVP; still a close match.
        assert row["rms_relative_error"] < 1e-6
        assert row["optimizer_converged"]
    config = json.loads((out / "config.json").read_text())
    assert config["smoke"] is True
    assert "git_revision" in json.loads((out / "provenance.json").read_text())


@pytest.mark.slow
def test_benchmark_smoke(tmp_path):
    out = tmp_path / "bench"
    _run("benchmark_optimize.py", "--out", str(out), tmp_path=tmp_path)
    report = json.loads((out / "benchmark.json").read_text())
    assert {c["duration_s"] for c in report["cases"]} == {1.0, 3.0}


@pytest.mark.slow
def test_benchmark_compile_smoke(tmp_path):
    """experiments/benchmark_compile.py in SMOKE mode: a row for every part of the torque and
    the residual, each compiled and run in its own process."""
    out = tmp_path / "compile.json"
    _run(
        "benchmark_compile.py",
        "--terms",
        "torque,residual",
        "--parts",
        "value_and_grad,solve_motion",
        "--out",
        str(out),
        tmp_path=tmp_path,
    )
    report = json.loads(out.read_text())
    assert [(r["term"], r["part"]) for r in report["rows"]] == [
        ("torque", "value_and_grad"),
        ("torque", "solve_motion"),
        ("residual", "value_and_grad"),
        ("residual", "solve_motion"),
    ]
    assert all(r["compile_seconds"] > 0 and r["run_seconds"] > 0 for r in report["rows"])


@pytest.mark.slow
def test_convergence_study_smoke(tmp_path):
    """experiments/convergence_study.py in SMOKE mode: errors fall with n for every criterion,
    the spline optima lie above their references, and the figure is written."""
    out = tmp_path / "convergence"
    _run("convergence_study.py", "--out", str(out), tmp_path=tmp_path)
    report = json.loads((out / "convergence.json").read_text())
    assert [row["label"].split(",")[0] for row in report["series"]] == [
        "RMS torque",
        "RMS torque",
        "torque rate",
        "torque + residual",
    ]
    for row in report["series"]:
        errors = row["criterion_error"]
        assert all(e > -1e-12 for e in errors), row["label"]
        assert errors[0] > errors[-1] and row["criterion_order"] > 1, row["label"]
        assert row["peak_torque_error"][0] > row["peak_torque_error"][-1], row["label"]
    assert (out / "convergence.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow  # the quick validation, about 40 s on two cores
def test_validation_table_quick(tmp_path):
    out = tmp_path / "validation"
    _run("validation_table.py", "--quick", "--out", str(out), tmp_path=tmp_path)
    report = json.loads((out / "validation.json").read_text())
    assert report["passed"] and report["quick"] and report["rows"]
    table = (out / "table.md").read_text()
    assert table.startswith("<!-- validation:begin -->") and table.count("| pass |") == len(
        report["rows"]
    )


@pytest.mark.slow  # compiles the design solve: about a minute on two cores
def test_mounting_figures_smoke(tmp_path):
    """experiments/mounting_figures.py in SMOKE mode: the two figures, and an optimum with
    both length limits active whose peak rod force is below that of the paper's mountings
    that meet the limits."""
    out = tmp_path / "mounting"
    _run("mounting_figures.py", "--out", str(out), tmp_path=tmp_path)
    assert {"mounting_fig8.png", "mounting_map.png"} <= {p.name for p in out.iterdir()}
    (summary,) = json.loads((out / "results.json").read_text())
    assert summary["converged"]
    assert set(summary["active_constraints"]) == {"min_length", "max_length"}
    assert summary["peak_force"] < summary["fig8_0.5_1"]["peak_force"]  # Fig. 8a meets them


@pytest.mark.slow  # compiles the design solve and its forward-mode sensitivities
def test_design_sensitivity_smoke(tmp_path):
    """experiments/design_sensitivity.py in SMOKE mode: a chart per design, the derivatives
    per parameter, and the vertex design's mounts placed by its two active limits."""
    out = tmp_path / "sensitivity"
    _run("design_sensitivity.py", "--out", str(out), tmp_path=tmp_path)
    names = {p.name for p in out.iterdir()}
    assert {"mounting_sensitivities_rms.png", "mounting_sensitivities_peak.png"} <= names
    rms, peak = json.loads((out / "results.json").read_text())
    assert rms["active_constraints"] == ["max_length"]
    assert set(peak["active_constraints"]) == {"min_length", "max_length"}
    for summary in (rms, peak):
        assert summary["through_motion"] is True
        assert set(summary["d_objective"]) == {"stiffness", "payload_mass"}


@pytest.mark.slow  # the sequential design and the co-design's compiles: about two minutes
def test_codesign_table_smoke(tmp_path):
    """experiments/codesign_table.py in SMOKE mode: one row whose co-design is no worse than
    the sequential design."""
    out = tmp_path / "codesign"
    _run("codesign_table.py", "--out", str(out), tmp_path=tmp_path)
    (row,) = json.loads((out / "benchmark.json").read_text())["rows"]
    assert row["converged"] and 0 <= row["gain"] < 1
    assert row["codesign"] <= row["sequential"]
    assert (out / "table.md").read_text().count("\n") == 2
