"""The baselines table, the comprehensive-criterion study and the criteria benchmark run end to
end in SMOKE mode."""

import json

import pytest
from test_experiments import _run


@pytest.mark.slow
def test_baselines_table_smoke(tmp_path):
    out = tmp_path / "baselines"
    _run("baselines_table.py", "--out", str(out), tmp_path=tmp_path)
    rows = json.loads((out / "baselines.json").read_text())
    names = {r["motion"] for r in rows}
    assert {"cubic", "quintic", "zv", "zvd", "optimum: RMS torque"} <= names
    by_name = {r["motion"]: r for r in rows}
    # The RMS-torque optimum has the least RMS torque; the shapers nearly no residual.
    assert all(by_name["optimum: RMS torque"]["rms_torque"] <= r["rms_torque"] for r in rows)
    assert by_name["zv"]["residual_amplitude"] < 1e-3 * by_name["quintic"]["residual_amplitude"]
    assert json.loads((out / "config.json").read_text())["smoke"] is True
    assert "git_revision" in json.loads((out / "provenance.json").read_text())


@pytest.mark.slow
def test_comprehensive_study_smoke(tmp_path):
    out = tmp_path / "study"
    _run("comprehensive_study.py", "--out", str(out), tmp_path=tmp_path)
    study = json.loads((out / "study.json").read_text())
    rows = study["delta_sweep"]
    assert {r["ends"] for r in rows} == {"rest", "smooth"}
    for ends in ("rest", "smooth"):
        sel = sorted((r for r in rows if r["ends"] == ends), key=lambda r: r["delta_s"])
        # A larger delta trades RMS torque for a lower torque rate.
        assert sel[-1]["rms_torque_rate"] < sel[0]["rms_torque_rate"]
        assert sel[-1]["rms_torque"] >= sel[0]["rms_torque"]
    price = study["residual_price"][0]
    assert price["residual_zero_residual_deg"] < price["residual_free_deg"]
    for name in (
        "comprehensive_delta.png",
        "comprehensive_tradeoff.png",
        "comprehensive_price.png",
    ):
        assert (out / name).stat().st_size > 1000
    assert json.loads((out / "config.json").read_text())["smoke"] is True


@pytest.mark.slow
def test_benchmark_criteria_smoke(tmp_path):
    """experiments/benchmark_criteria.py: jboom and CasADi + IPOPT reach the same optimum of
    each case (the torque rate and torque + residual, small spline) and both converge."""
    pytest.importorskip("casadi")
    out = tmp_path / "bench"
    _run("benchmark_criteria.py", "--out", str(out), tmp_path=tmp_path)
    report = json.loads((out / "benchmark.json").read_text())
    assert len(report["cases"]) == 2
    for case in report["cases"]:
        assert case["jboom_converged"] and case["casadi_vm_success"]
        assert case["relative_difference"] < 1e-8
    # The simulated case also runs jboom with the Duhamel end state: the same optimum.
    simulated = report["cases"][1]
    assert simulated["jboom_duhamel_converged"]
    assert simulated["relative_difference_duhamel"] < 1e-8
    # The anatomy times the first case's problem: its minimize takes the same iterations.
    assert report["newton_anatomy"]["iterations"] == report["cases"][0]["jboom_iterations"]
