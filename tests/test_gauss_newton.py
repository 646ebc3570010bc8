"""The residual-vibration criterion by modified Newton with a Gauss-Newton curvature
(`jboom._problems.gauss_newton`): its gradient against finite differences, its optimum against L-BFGS
with reverse-mode gradients, and the optimum's criterion and stationarity against an
independent scipy (DOP853) evaluation."""

import dataclasses
import math

import equinox as eqx
import jax
import numpy as np
import pytest

import jboom
import jboom._problems.boom as optimize_module
from jboom._problems.gauss_newton import residual_gauss_newton, residual_only
from jboom.reference.frame import frame_reference

SPACE = jboom.SplineSpace(n_control=10)
STIFFNESS = 5e5
WEIGHTS = {"torque": 1.0, "residual": 1.0}


def _criterion(weights=WEIGHTS):
    steps = jboom.fixed_steps_for(jboom.BoomParameters(stiffness=STIFFNESS), 1.0)
    return jboom.WeightedCriterion(weights, simulation=jboom.SimulationSettings(fixed_steps=steps))


def _start():
    man = jboom.Manoeuvre()
    return SPACE.free_part(SPACE.initial_coefficients(man.alpha_start, man.alpha_end))


def test_which_criteria_take_the_gauss_newton_path():
    assert residual_only(_criterion())
    assert residual_only(_criterion({"torque": 1.0, "torque_rate": 0.1, "residual": 2.0}))
    assert not residual_only(_criterion({"torque": 1.0, "deflection": 1.0}))
    assert not residual_only(_criterion({"torque": 1.0, "residual": 1.0, "deflection": 1.0}))
    assert not residual_only(jboom.WeightedCriterion(WEIGHTS))  # adaptive steps
    assert not residual_only(jboom.RMSTorque())


@pytest.mark.slow
def test_gradient_matches_finite_differences():
    params, man = jboom.BoomParameters(stiffness=STIFFNESS), jboom.Manoeuvre()
    value, derivatives = residual_gauss_newton(_criterion(), params, man, SPACE)
    x = _start() + 0.01 * np.sin(np.arange(_start().size))  # away from any symmetry
    gradient, curvature = jax.jit(derivatives)(x)
    value = jax.jit(value)
    h = 1e-6
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = h
        fd = (float(value(x + e)) - float(value(x - e))) / (2 * h)
        assert float(gradient[i]) == pytest.approx(fd, rel=1e-6, abs=1e-8 * np.abs(gradient).max())
    curvature = np.asarray(curvature)
    np.testing.assert_allclose(curvature, curvature.T, rtol=0, atol=1e-12 * np.abs(curvature).max())
    assert np.all(np.linalg.eigvalsh(curvature) > 0)  # positive definite


@pytest.fixture(scope="module")
def optima(monkeypatch_module):
    params, man = jboom.BoomParameters(stiffness=STIFFNESS), jboom.Manoeuvre()
    settings = jboom.MinimizeSettings(gtol=1e-8)
    newton = eqx.filter_jit(jboom.solve_motion)(params, man, SPACE, _criterion(), settings)
    monkeypatch_module.setattr(optimize_module, "residual_only", lambda criterion: False)
    lbfgs = eqx.filter_jit(jboom.solve_motion)(
        params, man, SPACE, _criterion(), dataclasses.replace(settings, gtol=1e-7)
    )
    return newton, lbfgs


@pytest.fixture(scope="module")
def monkeypatch_module():
    patch = pytest.MonkeyPatch()
    yield patch
    patch.undo()


@pytest.mark.slow
def test_same_optimum_as_lbfgs_with_reverse_mode_gradients(optima):
    newton, lbfgs = optima
    assert bool(newton.converged) and bool(lbfgs.converged)
    assert int(newton.iterations) < int(lbfgs.iterations)
    assert float(newton.criterion) == pytest.approx(float(lbfgs.criterion), rel=1e-10)
    np.testing.assert_allclose(
        newton.motion.coefficients, lbfgs.motion.coefficients, rtol=0, atol=1e-6
    )


def _scipy_loss(free):
    """The loss from the scipy reference: $(M_{rms}/S)^2 + (A_{res}/d)^2$, $d = S/(c l_2^2)$."""
    man = jboom.Manoeuvre()
    motion = SPACE.motion(np.asarray(free), man)
    ref = frame_reference(motion, STIFFNESS, "zero", ("rms_torque", "residual_amplitude"))
    S = float(jboom.BoomParameters().static_moment)
    d = S / (STIFFNESS * 2.0**2)
    return (ref["rms_torque"] / S) ** 2 + (ref["residual_amplitude"] / d) ** 2


@pytest.mark.slow
def test_optimum_agrees_with_scipy_and_is_stationary(optima):
    newton, _ = optima
    x = np.asarray(SPACE.free_part(newton.motion.coefficients))
    S = float(jboom.BoomParameters().static_moment)
    assert float(newton.criterion) == pytest.approx(S * math.sqrt(_scipy_loss(x)), rel=1e-8)
    # stationarity: the scipy loss's directional derivatives at the optimum are round-off
    # against those at the quintic start
    rng = np.random.default_rng(0)
    h = 1e-5
    for _ in range(2):
        d = rng.standard_normal(x.size)
        d /= np.linalg.norm(d)
        at_optimum = (_scipy_loss(x + h * d) - _scipy_loss(x - h * d)) / (2 * h)
        start = np.asarray(_start())
        at_start = (_scipy_loss(start + h * d) - _scipy_loss(start - h * d)) / (2 * h)
        assert abs(at_optimum) < 1e-4 * abs(at_start)


@pytest.mark.slow
def test_monotone_curvature_on_a_face_matches_the_loss():
    """On a face of the monotone set ($z_j = 0$, a zero increment) the control points are
    stationary in $z_j$, so the loss's second derivative along $z_j$ is the first-order term
    $\\nabla_c f \\cdot \\partial^2 c/\\partial z_j^2$ alone: the curvature must hold the
    residual's share of it (the multiplier of an active constraint $d_j \\ge 0$), checked
    against a central second difference of the loss itself."""
    space = jboom.SplineSpace(n_control=10, monotone=True)
    params, man = jboom.BoomParameters(stiffness=STIFFNESS), jboom.Manoeuvre()
    criterion = _criterion({"torque": 1.0, "residual": 100.0})
    value, derivatives = residual_gauss_newton(criterion, params, man, space)
    start = space.free_part(space.initial_coefficients(man.alpha_start, man.alpha_end))
    j = 2
    x = np.asarray(start).copy()
    x[j] = 0.0
    _, curvature = jax.jit(derivatives)(x)
    value = jax.jit(value)
    h = 1e-3
    e = np.zeros(x.size)
    e[j] = h
    second = (float(value(x + e)) - 2 * float(value(x)) + float(value(x - e))) / h**2
    # the loss without the residual term, for the size of the residual's share
    _, free_only = residual_gauss_newton(
        _criterion({"torque": 1.0, "residual": 1e-12}), params, man, space
    )
    torque_share = float(jax.jit(free_only)(x)[1][j, j])
    assert abs(second - torque_share) > 0.1 * abs(second)  # the residual's share matters
    assert float(curvature[j, j]) == pytest.approx(second, rel=1e-5)
