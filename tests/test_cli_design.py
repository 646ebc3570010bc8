"""`jboom design`: the JSON summary, the output folder, a config file, and bad input (a clear
error, exit != 0, nothing written)."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from jboom.cli import main

KEYS = {
    "a1",
    "a2",
    "peak_force",
    "rms_force",
    "peak_power",
    "peak_stroke_speed",
    "cylinder_length_min",
    "cylinder_length_max",
    "stroke_ratio",
    "active_constraints",
    "converged",
    "iterations",
}


@pytest.fixture(scope="module")
def design_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("design")
    config = folder / "case.toml"
    config.write_text("objective = 'rms'\nmax_length = 1.2\na1_bounds = [0.3, 1.5]\n")
    out = folder / "out"
    args = ["design", "--config", str(config), "--n-control", "8", "--json", "--out", str(out)]
    args.append("--sensitivities")
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout), out


@pytest.mark.slow
def test_the_summary_and_the_folder(design_run):
    summary, out = design_run
    assert KEYS <= set(summary)
    assert summary["converged"] is True and summary["objective"] == "rms"
    assert summary["active_constraints"] == ["max_length"]
    assert summary["cylinder_length_max"] == pytest.approx(1.2, rel=1e-9)
    assert 0.3 <= summary["a1"] <= 1.5
    names = {p.name for p in out.iterdir()}
    assert {"summary.json", "config.json", "provenance.json", "arrays.npz", "mounting.png"} <= names
    assert (out / "sensitivities.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    config = json.loads((out / "config.json").read_text())
    assert config["objective"] == "rms" and config["a1_bounds"] == [0.3, 1.5]
    assert config["n_control"] == 8
    arrays = np.load(out / "arrays.npz")
    np.testing.assert_allclose(arrays["mounts"][0], [summary["a1"], summary["a2"]])
    np.testing.assert_allclose(arrays["mounts"][1], [0.5, 1.0])
    # the power is the same at both mountings: F1 L' = M psi'
    np.testing.assert_allclose(arrays["rod_force"] * arrays["stroke_speed"], arrays["power"])
    np.testing.assert_allclose(
        arrays["rod_force_given"] * arrays["stroke_speed_given"], arrays["power"]
    )
    assert np.max(np.abs(arrays["power"])) <= summary["peak_power"] * (1 + 1e-12)
    assert (out / "mounting.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = CliRunner().invoke(
        main,
        ["design", "--config", str(out / "config.json"), "--json", "--out", str(out), "--no-plots"],
    )
    assert again.exit_code == 0, again.output
    assert json.loads(again.stdout)["a1"] == pytest.approx(summary["a1"], rel=1e-9)


@pytest.mark.slow
def test_the_sensitivities_block(design_run):
    """`--sensitivities`: the derivatives of the optimum per parameter with their units, the
    elasticities; the config repeats the flag (the chart: in the folder's test)."""
    summary, out = design_run
    block = summary["sensitivities"]
    names = ["stiffness", "payload_mass", "boom_mass", "boom_length", "frame_length"]
    assert list(block["parameters"]) == names and block["through_motion"] is True
    assert block["active_constraints"] == ["max_length"]
    assert block["units"]["d_objective"]["stiffness"] == "N/(N/m)"
    assert block["units"]["d_a1"]["payload_mass"] == "m/(kg)"
    for name in names:
        value = block["parameters"][name]["value"]
        for key, y in (("d_objective", summary["objective_value"]), ("d_a1", summary["a1"])):
            elasticity = block["elasticity"]["objective" if key == "d_objective" else "a1"]
            assert elasticity[name] == pytest.approx(value / y * block[key][name], rel=1e-12)
    # a longer boom needs more force at the same lengths
    assert block["d_objective"]["boom_length"] > 0
    assert json.loads((out / "config.json").read_text())["sensitivities"] is True
    assert "sensitivities" in json.loads((out / "summary.json").read_text())


BAD = [
    (["--a1-bounds", "1", "0.5"], "a1_bounds: LO=1 m must be below HI=0.5 m"),
    (["--a2-bounds", "0", "1"], "a2_bounds must be"),
    (["--max-stroke-ratio", "1"], "max_stroke_ratio must be"),
    (["--min-length", "1.5", "--max-length", "1"], "min_length=1.5 m must be below"),
    (["--objective", "power"], "Invalid value for '--objective'"),
    (["--mode", "cylinder"], "mounting design takes a boom-mode motion"),
]


@pytest.mark.parametrize("args,message", BAD)
def test_bad_input_writes_nothing(tmp_path, args, message):
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["design", *args, "--out", str(out)])
    assert result.exit_code != 0
    assert message in result.output
    assert not out.exists()


def test_a_design_key_is_not_a_problem_key(tmp_path):
    config = tmp_path / "case.json"
    config.write_text(json.dumps({"max_length": 1.2}))
    result = CliRunner().invoke(
        main, ["optimize", "--config", str(config), "--out", str(tmp_path / "out")]
    )
    assert result.exit_code != 0
    assert "'max_length' is a setting of the mounting design (jboom design)" in result.output
