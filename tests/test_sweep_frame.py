"""Batched optimization of a stiffness-dependent (frame-simulating) criterion: every lane equals
the same problem solved alone, on one device and sharded over 4 host devices, and each optimum's
criterion agrees with an independent scipy evaluation (DOP853 simulation of the frame)."""

import json
import math
import os
import subprocess
import sys
import textwrap

import equinox as eqx
import jax
import numpy as np
import pytest

import jboom
from jboom._studies.batch import FrameSettings, broadcast_batch, solve_batch, solve_point
from jboom.reference.frame import frame_reference

pytestmark = pytest.mark.slow  # each compiled program takes about a minute on this CPU

STIFFNESS = np.array([2e5, 5e5, 1.2e6])
SPACE = jboom.SplineSpace(n_control=10)
SETTINGS = jboom.MinimizeSettings(gtol=1e-6)  # as `jboom optimize` for simulated terms
FRAME = FrameSettings(max_steps=1024)
WEIGHTS = {"torque": 1.0, "residual": 1.0}


def _criterion():
    # one static step count for the batch, sized for its stiffest lane
    params = jboom.BoomParameters(stiffness=STIFFNESS)
    steps = jboom.fixed_steps_for(params, 1.0)
    return jboom.WeightedCriterion(WEIGHTS, simulation=jboom.SimulationSettings(fixed_steps=steps))


@pytest.fixture(scope="module")
def batched():
    params = broadcast_batch(jboom.BoomParameters(stiffness=STIFFNESS))
    manoeuvre = broadcast_batch(jboom.Manoeuvre(), STIFFNESS.size)
    assert _criterion().needs_simulation
    return solve_batch(params, manoeuvre, SPACE, _criterion(), SETTINGS, FRAME)


def test_each_lane_equals_its_single_solve(batched):
    assert np.all(np.asarray(batched.converged))
    single = eqx.filter_jit(solve_point)
    for i, c in enumerate(STIFFNESS):
        alone = single(
            jboom.BoomParameters(stiffness=c),
            jboom.Manoeuvre(),
            SPACE,
            _criterion(),
            SETTINGS,
            FRAME,
        )
        assert bool(alone.converged)
        assert float(batched.criterion[i]) == pytest.approx(float(alone.criterion), rel=1e-9)
        assert float(batched.residual_amplitude[i]) == pytest.approx(
            float(alone.residual_amplitude), rel=1e-9
        )
        np.testing.assert_allclose(batched.coefficients[i], alone.coefficients, rtol=0, atol=1e-9)


def _scipy_criterion(coefficients, stiffness):
    """$\\sqrt{M_{ck}^2 + (K A_{res})^2}$, `WeightedCriterion({"torque": 1, "residual": 1})`
    (its residual term is $A_{res}$ over the scale $S/K$, $K = c l_2^2$), and $A_{res}$, from
    the scipy reference."""
    motion = jboom.BoomMotion(np.asarray(coefficients), 1.0, SPACE.degree)  # a container
    ref = frame_reference(motion, stiffness, "zero", ("rms_torque", "residual_amplitude"))
    K = stiffness * 2.0**2
    residual = ref["residual_amplitude"]
    return math.hypot(ref["rms_torque"], K * residual), residual


def test_criterion_at_each_optimum_agrees_with_scipy(batched):
    for i, c in enumerate(STIFFNESS):
        value, residual = _scipy_criterion(batched.coefficients[i], c)
        assert float(batched.criterion[i]) == pytest.approx(value, rel=1e-8)
        assert float(batched.residual_amplitude[i]) == pytest.approx(residual, rel=1e-6)


def test_the_optimum_depends_on_the_stiffness(batched):
    """With a frame term the optimal motion changes with c (unlike the RMS torque's)."""
    coefficients = np.asarray(batched.coefficients)
    assert np.max(np.abs(coefficients[0] - coefficients[-1])) > 1e-4


SHARDED = textwrap.dedent(
    """
    import json
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import jboom
    from jboom._studies.batch import FrameSettings, broadcast_batch, solve_batch
    assert jax.device_count() == 4, jax.devices()
    stiffness = np.array(json.loads(input()))
    params = jboom.BoomParameters(stiffness=stiffness)
    steps = jboom.fixed_steps_for(params, 1.0)
    criterion = jboom.WeightedCriterion(
        {"torque": 1.0, "residual": 1.0}, simulation=jboom.SimulationSettings(fixed_steps=steps)
    )
    r = solve_batch(
        broadcast_batch(params),
        broadcast_batch(jboom.Manoeuvre(), stiffness.size),
        jboom.SplineSpace(n_control=10),
        criterion,
        jboom.MinimizeSettings(gtol=1e-6),
        FrameSettings(max_steps=1024),
    )
    print(json.dumps([np.asarray(r.criterion).tolist(), np.asarray(r.status).tolist()]))
    """
)


def test_sharded_over_four_devices_matches_one_device(batched):
    """3 lanes, padded to 4, over 4 host devices (in a subprocess): the same as on one."""
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=4"
    env = dict(os.environ, XLA_FLAGS=flags.strip())  # keep the compile flags of conftest.py
    run = subprocess.run(
        [sys.executable, "-c", SHARDED],
        input=json.dumps(STIFFNESS.tolist()),
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    criterion, status = json.loads(run.stdout.strip().splitlines()[-1])
    assert status == [0] * STIFFNESS.size
    np.testing.assert_allclose(criterion, np.asarray(batched.criterion), rtol=1e-12)
    assert jax.device_count() == 1  # this process is untouched


def test_cli_sweep_with_a_residual_weight(tmp_path):
    """`jboom sweep --weight residual=1`: the grid's criterion is the frame-dependent one (its
    simulation sized for the stiffest point), every point converges, and each optimum's
    criterion agrees with the scipy evaluation."""
    from click.testing import CliRunner

    from jboom._io.dataset import load_sweep
    from jboom.cli import main

    out = tmp_path / "weighted"
    grid = ",".join(f"{c:g}" for c in STIFFNESS)
    args = ["sweep", "--stiffness", grid, "--n-control", "10", "--no-progress", "--out", str(out)]
    result = CliRunner().invoke(main, [*args, "--weight", "residual=1", "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["points"] == 3 and summary["converged"] == 3
    ds = load_sweep(out)
    assert ds.attrs["criterion_name"] == "weighted: torque=1, residual=1"
    for i, c in enumerate(STIFFNESS):
        coefficients = np.deg2rad(ds["control_points"].values[i])
        value, residual = _scipy_criterion(coefficients, c)
        assert float(ds["criterion"].values[i]) == pytest.approx(value, rel=1e-8)
        assert np.deg2rad(float(ds["residual_amplitude"].values[i])) == pytest.approx(
            residual, rel=1e-6
        )
    # a different weight is a different sweep: refused, nothing touched
    again = CliRunner().invoke(main, [*args, "--weight", "residual=2"])
    assert again.exit_code != 0 and "different sweep" in again.output
