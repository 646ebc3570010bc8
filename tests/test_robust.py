"""Robust criterion (mean / smooth worst case over a stiffness sample, vmapped inside the loss)
against single evaluations and finite differences, and the open-loop response of a motion at
other stiffness values against scipy's DOP853."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jboom
from jboom._studies.robust import with_stiffness
from jboom.reference.frame import frame_reference

ROOT = Path(__file__).resolve().parent.parent
A0, AT = math.radians(45.0), math.radians(85.0)
SPACE = jboom.SplineSpace(n_control=10)
MANOEUVRE = jboom.Manoeuvre(A0, AT, 1.0)
#: the measures that `open_loop_response` reports
OPEN_LOOP = (
    "rms_torque",
    "deflection_rms",
    "deflection_max",
    "residual_amplitude",
    "peak_rod_force",
    "phi_min",
)
SAMPLE = np.array([1e4, 3e4, 1e5])
FIXED = jboom.SimulationSettings(
    fixed_steps=jboom.fixed_steps_for(jboom.BoomParameters(stiffness=SAMPLE.max()), 1.0)
)
BASE = jboom.WeightedCriterion(
    {"torque": 1.0, "deflection": 0.5, "residual": 2.0},
    frame_start="equilibrium",
    simulation=FIXED,
)


def _free(wiggle=0.03):
    free = SPACE.free_part(SPACE.initial_coefficients(A0, AT))
    return free + wiggle * jnp.sin(1.7 * jnp.arange(SPACE.n_free))


@pytest.mark.slow
@pytest.mark.parametrize("aggregate", ["mean", pytest.param("worst", marks=pytest.mark.slow)])
def test_robust_loss_matches_single_evaluations(aggregate):
    robust = jboom.RobustCriterion(BASE, SAMPLE, aggregate, sharpness=50.0)
    motion = SPACE.motion(_free(), MANOEUVRE)
    params = jboom.BoomParameters(stiffness=7e7)  # ignored: the sample sets c
    got = float(eqx.filter_jit(robust.loss)(params, motion))
    single = eqx.filter_jit(BASE.loss)
    losses = np.array([float(single(jboom.BoomParameters(stiffness=c), motion)) for c in SAMPLE])
    assert np.ptp(losses) > 1e-3 * losses.max()  # the sample really differs
    if aggregate == "mean":
        assert got == pytest.approx(losses.mean(), rel=1e-12)
    else:
        top = losses.max()
        expected = top * np.sum((losses / top) ** 50.0) ** (1 / 50.0)
        assert got == pytest.approx(expected, rel=1e-12)
        assert top <= got <= top * SAMPLE.size ** (1 / 50.0)
    assert float(robust(params, motion)) == pytest.approx(
        float(BASE.from_loss(params, got)), rel=1e-12
    )


def test_weighted_mean_uses_the_probabilities():
    robust = jboom.RobustCriterion(BASE, SAMPLE, probability=[2.0, 1.0, 1.0])
    losses = jnp.array([1.0, 2.0, 6.0])
    assert float(robust.aggregate_losses(losses)) == pytest.approx(2.5, rel=1e-15)


@pytest.mark.slow
@pytest.mark.parametrize("aggregate", ["mean", pytest.param("worst", marks=pytest.mark.slow)])
def test_robust_gradient_matches_finite_differences(aggregate):
    robust = jboom.RobustCriterion(BASE, SAMPLE, aggregate, sharpness=50.0)
    params = jboom.BoomParameters()

    @jax.jit
    def loss(x):
        return robust.loss(params, SPACE.motion(x, MANOEUVRE))

    free = _free()
    gradient = np.asarray(jax.jit(jax.grad(loss))(free))
    rng = np.random.default_rng(4)
    h = 1e-5
    for _ in range(2):
        v = rng.normal(size=free.size)
        fd = (float(loss(free + h * v)) - float(loss(free - h * v))) / (2 * h)
        assert gradient @ v == pytest.approx(fd, rel=1e-6, abs=1e-9 * np.linalg.norm(gradient))


@pytest.mark.parametrize(
    "frame_start", [pytest.param("zero", marks=pytest.mark.slow), "equilibrium"]
)
@pytest.mark.slow
def test_open_loop_response_matches_scipy(frame_start):
    motion = SPACE.motion(_free(), MANOEUVRE)
    stiffness = np.array([5e4, 5e5])  # steps and the 2001-point grid sized from 5e5
    got = jboom.open_loop_response(
        jboom.BoomParameters(), motion, stiffness, frame_start=frame_start, min_samples=2001
    )
    assert np.all(np.asarray(got.succeeded))
    np.testing.assert_array_equal(np.asarray(got.stiffness), stiffness)
    for i, c in enumerate(stiffness):
        expected = frame_reference(motion, c, frame_start, OPEN_LOOP)
        for name, value in expected.items():
            assert float(getattr(got, name)[i]) == pytest.approx(value, rel=1e-8), (name, c)


def test_bad_input_is_refused():
    with pytest.raises(jboom.ParameterError, match="positive"):
        jboom.RobustCriterion(BASE, [1e5, -1.0])
    with pytest.raises(jboom.ParameterError, match="1-D"):
        jboom.RobustCriterion(BASE, 1e5)
    with pytest.raises(jboom.ParameterError, match="aggregate"):
        jboom.RobustCriterion(BASE, SAMPLE, "median")
    with pytest.raises(jboom.ParameterError, match="probability"):
        jboom.RobustCriterion(BASE, SAMPLE, probability=[1.0, 1.0])
    motion = SPACE.motion(_free(), MANOEUVRE)
    with pytest.raises(jboom.ParameterError, match="positive"):
        jboom.open_loop_response(jboom.BoomParameters(), motion, [1e5, 0.0])
    with pytest.raises(jboom.ParameterError, match="too soft"):
        jboom.open_loop_response(jboom.BoomParameters(), motion, [10.0])


def test_with_stiffness_replaces_only_the_stiffness():
    params = jboom.BoomParameters(payload_mass=450.0)
    changed = with_stiffness(params, 2e6)
    assert float(changed.stiffness) == 2e6
    assert float(changed.payload_mass) == 450.0
    assert float(changed.frame_spring_stiffness) == pytest.approx(8e6, rel=1e-15)


@pytest.mark.slow  # about 2 min: two L-BFGS optimizations through the vmapped simulation
def test_robust_optimum_beats_the_nominal_over_the_sample():
    """The mean-robust optimum has a lower sample mean than the nominal optimum at c0, and the
    nominal a lower loss at c0 than the robust one (each evaluated by single solves)."""
    c0 = 3e4
    settings = jboom.MinimizeSettings(gtol=1e-6)
    params = jboom.BoomParameters(stiffness=c0)
    nominal = jboom.optimize_motion(params, MANOEUVRE, SPACE, BASE, settings)
    robust = jboom.optimize_motion(
        params, MANOEUVRE, SPACE, jboom.RobustCriterion(BASE, SAMPLE), settings
    )
    assert bool(nominal.converged) and bool(robust.converged)
    single = eqx.filter_jit(BASE.loss)

    def losses(motion):
        return np.array([float(single(jboom.BoomParameters(stiffness=c), motion)) for c in SAMPLE])

    assert losses(robust.motion).mean() < losses(nominal.motion).mean()
    assert float(single(params, nominal.motion)) <= float(single(params, robust.motion))


def _run(script, tmp_path):
    env = dict(os.environ, SMOKE="1", JBOOM_NO_CACHE="1")
    out = tmp_path / script.removesuffix(".py")
    done = subprocess.run(
        [sys.executable, str(ROOT / "experiments" / script), "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr
    assert json.loads((out / "config.json").read_text())["smoke"] is True
    assert "git_revision" in json.loads((out / "provenance.json").read_text())
    return out, json.loads((out / "results.json").read_text())


@pytest.mark.slow  # about 1.5 min (compiles L-BFGS through the simulation)
def test_stiffness_study_smoke(tmp_path):
    out, results = _run("stiffness_study.py", tmp_path)
    assert {p.name for p in out.glob("stiffness_*.png")} == {
        "stiffness_criteria.png",
        "stiffness_trajectories.png",
    }
    for start in ("zero", "equilibrium"):
        row = results[f"a_{start}"]
        assert row["all_converged"]
        assert row["criterion_spread_over_c"] < 1e-9  # boom mode: the optimum ignores c
        assert row["residual_open_loop_vs_batch_max_rel"] < 1e-6
    assert all(all(row["converged"]) for row in results["b"])


@pytest.mark.slow  # about 2 min
def test_robust_motion_smoke(tmp_path):
    out, results = _run("robust_motion.py", tmp_path)
    assert (out / "robust_open_loop.png").exists()
    motions = results["motions"]
    assert set(motions) == {"rms_torque", "nominal", "robust_mean"}
    assert all(m["all_succeeded"] for m in motions.values())
    # boom mode: the drive torque does not depend on the real stiffness
    assert all(m["rms_torque_spread_over_c"] < 1e-9 * m["rms_torque_N_m"] for m in motions.values())
    for m in motions.values():
        cylinder = m["cylinder_mode"]
        # the quasi-static command psi = alpha - phi_eq(alpha) is resolved by its spline
        assert cylinder["command_fit_error_rad"] < 1e-8
        # cylinder mode: the torque does depend on the real stiffness
        low, high = cylinder["rms_torque_range_in_design_range_N_m"]
        assert high - low > 1e-3 * low
