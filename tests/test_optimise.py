"""The optimiser: gradients against finite differences, convergence, status codes, no retracing,
robustness in the number of control points. Agreement with the Euler-Poisson BVP is in
test_agreement.py."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jboom
from jboom._optimise import solve_motion

PAPER = jboom.BoomParameters()
EPS = np.sqrt(np.finfo(float).eps)


def _central_difference(f, x, h):
    return (f(x + h) - f(x - h)) / (2 * h)


def test_gradient_wrt_coefficients_matches_finite_differences():
    space = jboom.SplineSpace(n_control=10)
    manoeuvre = jboom.Manoeuvre()
    free0 = np.asarray(space.free_part(space.initial_coefficients(0.785, 1.48)))
    free0 = free0 + 0.02 * np.random.default_rng(0).normal(size=free0.size)

    def rms(free):
        return jboom.RMSTorque()(PAPER, space.motion(free, manoeuvre))

    grad = np.asarray(jax.grad(rms)(jnp.asarray(free0)))
    for i in range(free0.size):
        e = np.zeros_like(free0)
        e[i] = 1.0
        h = EPS * max(1.0, abs(free0[i]))
        fd = _central_difference(lambda s, e=e: float(rms(jnp.asarray(free0 + s * e))), 0.0, h)
        assert grad[i] == pytest.approx(fd, rel=1e-6, abs=1e-6 * np.max(np.abs(grad)))


@pytest.mark.parametrize(
    "field", ["payload_mass", "boom_mass", "boom_length", "gravity", "boom_inertia"]
)
def test_gradient_wrt_parameters_matches_finite_differences(field):
    space = jboom.SplineSpace(n_control=10)
    manoeuvre = jboom.Manoeuvre()
    free = space.free_part(space.initial_coefficients(0.785, 1.48))

    def rms(value):
        params = eqx.tree_at(lambda p: getattr(p, field), PAPER, value)
        return jboom.RMSTorque()(params, space.motion(free, manoeuvre))

    x0 = float(getattr(PAPER, field))
    grad = float(jax.grad(rms)(jnp.asarray(x0)))
    fd = _central_difference(lambda v: float(rms(jnp.asarray(v))), x0, 1e-6 * x0)
    assert grad == pytest.approx(fd, rel=1e-6)


def test_gradient_of_optimum_wrt_duration_matches_finite_differences():
    """Differentiating through the whole optimisation (the optimum's value) by the envelope
    theorem equals the finite difference of re-optimised values."""
    space = jboom.SplineSpace(n_control=16)

    def optimum(T):
        return solve_motion(PAPER, jboom.Manoeuvre(0.785, 1.48, T), space).criterion

    g = float(jax.grad(optimum)(jnp.asarray(1.0)))
    fd = _central_difference(lambda T: float(optimum(jnp.asarray(T))), 1.0, 1e-5)
    assert g == pytest.approx(fd, rel=1e-5)


@pytest.mark.parametrize("method", ["newton", "lbfgs"])
@pytest.mark.parametrize("n_control", [6, 12, 30, 60])
def test_converges_from_6_to_60_control_points(method, n_control):
    result = jboom.optimise_motion(
        space=jboom.SplineSpace(n_control=n_control),
        settings=jboom.MinimiseSettings(method=method),
    )
    assert bool(result.converged)
    assert int(result.iterations) <= 20
    history = np.asarray(result.history)[: int(result.iterations) + 1]
    # The criterion never increases beyond round-off, and the optimum beats the quintic start.
    assert np.all(np.diff(history) <= 1e-12 * history[0])
    assert history[-1] < history[0]


def test_iteration_cap_is_reported_not_hidden():
    result = jboom.optimise_motion(settings=jboom.MinimiseSettings(max_iterations=1, gtol=1e-30))
    assert int(result.status) in (jboom.Status.MAX_ITERATIONS, jboom.Status.STALLED)
    assert not bool(result.converged)
    assert int(result.iterations) <= 1


def test_divergence_raises():
    space = jboom.SplineSpace(n_control=8)
    bad_start = jnp.full((space.n_free,), jnp.nan)
    with pytest.raises(jboom.OptimisationError, match="diverged"):
        jboom.optimise_motion(space=space, initial_free=bad_start)


def test_minimise_reports_divergence_for_non_finite_objective():
    result = jboom.minimise(lambda x: jnp.sum(x**2) + jnp.log(x[0] - 10.0), jnp.ones(3))
    assert int(result.status) == jboom.Status.DIVERGED


def test_minimise_solves_ill_conditioned_quadratic():
    """A quadratic with condition number 1e8 (the 60-point RMS-torque problem's Hessian has
    about 2e5, growing like n^4): both methods hit the exact minimiser. (Much beyond that, the round-off of the gradient itself,
    eps * ||A|| * ||x||, keeps the Newton decrement above gtol: the optimiser then reports
    STALLED, correctly.)"""
    rng = np.random.default_rng(5)
    q, _ = np.linalg.qr(rng.normal(size=(12, 12)))
    a = q @ np.diag(np.logspace(0, 8, 12)) @ q.T
    b = rng.normal(size=12)
    x_star = np.linalg.solve(a, b)
    for method in ("newton", "lbfgs"):
        result = jboom.minimise(
            lambda x: 0.5 * x @ a @ x - b @ x,
            jnp.zeros(12),
            jboom.MinimiseSettings(method=method),
        )
        assert bool(result.converged)
        np.testing.assert_allclose(np.asarray(result.x), x_star, rtol=1e-6, atol=1e-12)


def test_second_call_does_not_retrace():
    space = jboom.SplineSpace(n_control=12)
    traced = eqx.filter_jit(eqx.debug.assert_max_traces(solve_motion, max_traces=1))
    a = traced(PAPER, jboom.Manoeuvre(0.7, 1.4, 1.0), space)
    b = traced(jboom.BoomParameters(payload_mass=500.0), jboom.Manoeuvre(0.2, 1.0, 2.0), space)
    assert float(a.criterion) != float(b.criterion)


def test_vmap_over_payload_matches_single_solves():
    space = jboom.SplineSpace(n_control=12)
    manoeuvre = jboom.Manoeuvre()
    payloads = jnp.array([300.0, 900.0, 1500.0])

    def solve(m):
        params = eqx.tree_at(lambda p: p.payload_mass, PAPER, m)
        return solve_motion(params, manoeuvre, space).criterion

    batched = np.asarray(jax.jit(jax.vmap(solve))(payloads))
    single = np.array([float(jax.jit(solve)(m)) for m in payloads])
    np.testing.assert_allclose(batched, single, rtol=1e-12)
