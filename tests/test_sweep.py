"""Batched optimization: every lane equals the same problem solved alone; the frame's measures
agree with an independent adaptive simulation; sharding over 4 (host) devices changes nothing."""

import json
import os
import subprocess
import sys
import textwrap

import equinox as eqx
import jax
import numpy as np
import pytest

import jboom
from jboom._errors import ParameterError
from jboom._studies.batch import (
    FrameSettings,
    broadcast_batch,
    frame_steps,
    solve_batch,
    solve_point,
)

# Lanes that differ in stiffness, payload, boom length and duration at once.
LANES = dict(
    stiffness=np.array([2e5, 5e5, 1e6, 3e5, 8e5]),
    payload_mass=np.array([900.0, 0.0, 450.0, 700.0, 900.0]),
    boom_length=np.array([4.0, 4.0, 3.5, 4.5, 4.0]),
)
DURATIONS = np.array([1.0, 1.5, 1.0, 2.0, 3.0])
SPACE = jboom.SplineSpace(n_control=12)
FRAME = FrameSettings(max_steps=2048, n_save=5)


def _lane(i):
    params = jboom.BoomParameters(**{k: v[i] for k, v in LANES.items()})
    return params, jboom.Manoeuvre(duration=DURATIONS[i])


@pytest.fixture(scope="module")
def batched():
    params = broadcast_batch(jboom.BoomParameters(**LANES))
    manoeuvre = broadcast_batch(jboom.Manoeuvre(duration=DURATIONS))
    assert int(np.max(frame_steps(params, manoeuvre.duration, FRAME))) <= FRAME.max_steps
    return solve_batch(params, manoeuvre, space=SPACE, frame=FRAME)


def test_each_lane_equals_its_single_optimization(batched):
    assert np.all(np.asarray(batched.converged))
    for i in range(len(DURATIONS)):
        single = jboom.optimize_motion(*_lane(i), SPACE)
        assert bool(single.converged)
        assert float(batched.criterion[i]) == pytest.approx(float(single.criterion), rel=1e-9)
        np.testing.assert_allclose(
            batched.coefficients[i], single.motion.coefficients, rtol=0, atol=1e-9
        )


@pytest.mark.slow
def test_each_lane_equals_its_single_point_solve(batched):
    single_point = eqx.filter_jit(solve_point)
    for i in (0, 4):
        params, manoeuvre = _lane(i)
        alone = single_point(params, manoeuvre, SPACE, jboom.RMSTorque(), frame=FRAME)
        for name in ("criterion", "phi_min", "phi_max", "phi_deviation_rms", "residual_amplitude"):
            assert float(getattr(batched, name)[i]) == pytest.approx(
                float(getattr(alone, name)), rel=1e-9
            ), name
        assert int(batched.frame_steps[i]) == int(alone.frame_steps)


@pytest.mark.slow
def test_frame_measures_agree_with_adaptive_simulation(batched):
    """Independent reference: jboom.simulate (adaptive Dopri8, rtol 1e-10) on a fine grid."""
    assert np.all(np.asarray(batched.frame_ok)) and np.all(np.asarray(batched.geometry_ok))
    for i in (1, 4):
        params, manoeuvre = _lane(i)
        motion = jboom.BoomMotion(batched.coefficients[i], manoeuvre.duration, SPACE.degree)
        sim = jboom.simulate(params, motion, n_save=20001)
        phi = np.asarray(sim.phi)
        eq = np.asarray(jboom.static_frame_angle(params, sim.alpha))
        w = float(jboom.frame_natural_frequency(params))
        end = float(jboom.static_frame_angle(params, sim.alpha[-1]))
        residual = np.hypot(phi[-1] - end, float(sim.phi_dot[-1]) / w)
        assert float(batched.residual_amplitude[i]) == pytest.approx(residual, rel=1e-6)
        deviation = np.sqrt(np.trapezoid((phi - eq) ** 2, sim.t) / float(sim.t[-1]))
        assert float(batched.phi_deviation_rms[i]) == pytest.approx(deviation, rel=1e-3)
        scale = np.max(np.abs(phi))
        assert abs(float(batched.phi_min[i]) - phi.min()) < 1e-3 * scale
        assert abs(float(batched.phi_max[i]) - phi.max()) < 1e-3 * scale
        force = np.max(np.abs(np.asarray(sim.rod_force)))
        assert float(batched.peak_rod_force[i]) == pytest.approx(force, rel=1e-5)
        # the saved trajectories: alpha at t/T = 0, 1/4, ..., 1
        np.testing.assert_allclose(
            batched.alpha[i], np.asarray(motion(np.linspace(0, 1, 5) * DURATIONS[i])), atol=1e-12
        )


def test_step_count_follows_the_natural_frequency():
    params = jboom.BoomParameters(stiffness=np.array([1e4, 5e5, 1e8]))
    n = np.asarray(frame_steps(params, 3.0, FrameSettings(steps_per_period=16, min_steps=64)))
    w = np.sqrt(np.array([1e4, 5e5, 1e8]) * 4 / (100 * 4 / 3))
    np.testing.assert_array_equal(n, np.maximum(64, np.ceil(16 * w * 3 / (2 * np.pi))))


def test_batch_shapes_are_checked():
    params = jboom.BoomParameters(stiffness=np.array([1e5, 2e5]))
    with pytest.raises(ParameterError, match="same leading axis"):
        solve_batch(params, broadcast_batch(jboom.Manoeuvre(), 2))
    with pytest.raises(ParameterError, match="steps_per_period"):
        FrameSettings(steps_per_period=0)


SHARDED = textwrap.dedent(
    """
    import json
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import jboom
    from jboom._studies.batch import FrameSettings, broadcast_batch, solve_batch
    assert jax.device_count() == 4, jax.devices()
    lanes = json.loads(input())
    manoeuvre = broadcast_batch(jboom.Manoeuvre(duration=np.array(lanes.pop("duration"))))
    params = broadcast_batch(jboom.BoomParameters(**{k: np.array(v) for k, v in lanes.items()}))
    frame = FrameSettings(max_steps=2048, n_save=5)
    r = solve_batch(params, manoeuvre, space=jboom.SplineSpace(n_control=12), frame=frame)
    print(json.dumps([np.asarray(r.criterion).tolist(), np.asarray(r.residual_amplitude).tolist()]))
    """
)


@pytest.mark.slow
def test_sharded_over_four_devices_matches_one_device(batched):
    """5 lanes, padded to 8, over 4 host devices (in a subprocess): the same as on one."""
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=4"
    env = dict(os.environ, XLA_FLAGS=flags.strip())  # keep the compile flags of conftest.py
    lanes = {k: v.tolist() for k, v in LANES.items()}
    lanes["duration"] = DURATIONS.tolist()
    run = subprocess.run(
        [sys.executable, "-c", SHARDED],
        input=json.dumps(lanes),
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    four = np.array(json.loads(run.stdout.strip().splitlines()[-1]))
    one = np.array([np.asarray(batched.criterion), np.asarray(batched.residual_amplitude)])
    np.testing.assert_allclose(four, one, rtol=1e-12)
    assert jax.device_count() == 1  # this process is untouched


@pytest.mark.slow
def test_point_measures_match_the_dense_reference():
    """The measures a sweep's point reports are those of the continuous solution: against
    scipy's DOP853 (rtol 1e-12, dense output, extremes by root finding:
    `jboom.reference.frame`), angles to 1e-4 deg and the rest to 1e-6 relative, for two
    stiffnesses at the paper's other values."""
    from jboom.reference.frame import frame_reference

    stiffness = np.array([2e5, 8e5])
    params, manoeuvre = broadcast_batch(
        (jboom.BoomParameters(stiffness=stiffness), jboom.Manoeuvre(duration=1.0))
    )
    frame = FrameSettings(max_steps=2048, n_grid=1001)
    batch = solve_batch(params, manoeuvre, SPACE, jboom.RMSTorque(), frame=frame)
    angles = ("phi_min", "phi_max", "psi_min", "psi_max")
    values = ("peak_torque", "peak_rod_force", "rms_rod_force", "residual_amplitude")
    for i, c in enumerate(stiffness):
        motion = jboom.BoomMotion(batch.coefficients[i], 1.0, SPACE.degree)
        expected = frame_reference(motion, c, "zero")
        for name in angles:
            assert abs(float(getattr(batch, name)[i]) - expected[name]) < np.deg2rad(1e-4), name
        for name in values:
            assert float(getattr(batch, name)[i]) == pytest.approx(expected[name], rel=1e-6)
        deflection = float(batch.phi_deviation_rms[i])
        assert deflection == pytest.approx(expected["deflection_rms"], rel=1e-6)
