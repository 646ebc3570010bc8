"""The optimizer: gradients against finite differences, convergence, status codes, no retracing,
robustness in the number of control points. Agreement with the Euler-Poisson BVP is in
test_agreement.py."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jboom
from jboom._problems.boom import solve_motion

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

    # J1 is derived from m1 and l1 unless set: setting it makes it a leaf that tree_at replaces
    # (and the derivatives with respect to m1 and l1 are then the total ones through J1).
    base = jboom.BoomParameters(boom_inertia=1600.0) if field == "boom_inertia" else PAPER

    def rms(value):
        params = eqx.tree_at(lambda p: getattr(p, field), base, value)
        return jboom.RMSTorque()(params, space.motion(free, manoeuvre))

    x0 = float(getattr(base, field))
    grad = float(jax.grad(rms)(jnp.asarray(x0)))
    fd = _central_difference(lambda v: float(rms(jnp.asarray(v))), x0, 1e-6 * x0)
    assert grad == pytest.approx(fd, rel=1e-6)


@pytest.mark.slow
def test_gradient_of_optimum_wrt_duration_matches_finite_differences():
    """Differentiating through the whole optimization (the optimum's value) by the envelope
    theorem equals the finite difference of re-optimized values."""
    space = jboom.SplineSpace(n_control=16)

    def optimum(T):
        return solve_motion(PAPER, jboom.Manoeuvre(0.785, 1.48, T), space).criterion

    g = float(jax.grad(optimum)(jnp.asarray(1.0)))
    fd = _central_difference(lambda T: float(optimum(jnp.asarray(T))), 1.0, 1e-5)
    assert g == pytest.approx(fd, rel=1e-5)


@pytest.mark.parametrize("method", ["newton", "lbfgs"])
@pytest.mark.parametrize("n_control", [6, 12, 30, 60])
def test_converges_from_6_to_60_control_points(method, n_control):
    result = jboom.optimize_motion(
        space=jboom.SplineSpace(n_control=n_control),
        settings=jboom.MinimizeSettings(method=method),
    )
    assert bool(result.converged)
    assert int(result.iterations) <= 20
    history = np.asarray(result.history)[: int(result.iterations) + 1]
    # The criterion never increases beyond round-off, and the optimum beats the quintic start.
    assert np.all(np.diff(history) <= 1e-12 * history[0])
    assert history[-1] < history[0]


def test_iteration_cap_is_reported_not_hidden():
    result = jboom.optimize_motion(settings=jboom.MinimizeSettings(max_iterations=1, gtol=1e-30))
    assert int(result.status) in (jboom.Status.MAX_ITERATIONS, jboom.Status.STALLED)
    assert not bool(result.converged)
    assert int(result.iterations) <= 1


def test_divergence_raises():
    space = jboom.SplineSpace(n_control=8)
    bad_start = jnp.full((space.n_free,), jnp.nan)
    with pytest.raises(jboom.OptimizationError, match="diverged"):
        jboom.optimize_motion(space=space, initial_free=bad_start)


def test_minimize_reports_divergence_for_non_finite_objective():
    result = jboom.minimize(lambda x: jnp.sum(x**2) + jnp.log(x[0] - 10.0), jnp.ones(3))
    assert int(result.status) == jboom.Status.DIVERGED


@pytest.mark.slow
def test_minimize_solves_ill_conditioned_quadratic():
    """A quadratic with condition number 1e8 (the 60-point RMS-torque problem's Hessian has
    about 2e5, growing like n^4): both methods hit the exact minimizer. (Much beyond that, the round-off of the gradient itself,
    eps * ||A|| * ||x||, keeps the Newton decrement above gtol: the optimizer then reports
    STALLED, correctly.)"""
    rng = np.random.default_rng(5)
    q, _ = np.linalg.qr(rng.normal(size=(12, 12)))
    a = q @ np.diag(np.logspace(0, 8, 12)) @ q.T
    b = rng.normal(size=12)
    x_star = np.linalg.solve(a, b)
    for method in ("newton", "lbfgs"):
        result = jboom.minimize(
            lambda x: 0.5 * x @ a @ x - b @ x,
            jnp.zeros(12),
            jboom.MinimizeSettings(method=method),
        )
        assert bool(result.converged)
        np.testing.assert_allclose(np.asarray(result.x), x_star, rtol=1e-6, atol=1e-12)


def test_newton_step_by_cholesky_or_floored_eigendecomposition():
    """The modified Newton step: the exact step (numpy's solve) where H is positive definite,
    and where it is indefinite the step with the eigenvalues' magnitudes (numpy's eigh), a
    descent direction; a nearly singular H (condition 1e14 > 1/floor) takes the floored
    eigendecomposition."""
    from jboom._optim.minimize import newton_direction

    rng = np.random.default_rng(7)
    q, _ = np.linalg.qr(rng.normal(size=(8, 8)))
    g = rng.normal(size=8)
    definite = q @ np.diag(np.logspace(0, 4, 8)) @ q.T
    np.testing.assert_allclose(
        newton_direction(jnp.asarray(definite), g, 1e-12),
        -np.linalg.solve(definite, g),
        rtol=1e-10,
    )
    eigenvalues = np.array([-3.0, -1.0, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0])
    indefinite = q @ np.diag(eigenvalues) @ q.T
    step = np.asarray(newton_direction(jnp.asarray(indefinite), g, 1e-12))
    expected = -q @ ((q.T @ g) / np.abs(eigenvalues))
    np.testing.assert_allclose(step, expected, rtol=1e-10)
    assert g @ step < 0
    # Positive definite, but one eigenvalue below the floor: floored to 1e-12 (the others are
    # resolved to about eps / 1e-9 = 2e-7 relative, hence the tolerance).
    eigenvalues = np.array([1e-14, 1e-9, 1e-7, 1e-5, 1e-3, 1e-2, 1e-1, 1.0])
    singular = q @ np.diag(eigenvalues) @ q.T
    floored = np.maximum(eigenvalues, 1e-12)
    np.testing.assert_allclose(
        newton_direction(jnp.asarray(singular), g, 1e-12),
        -q @ ((q.T @ g) / floored),
        rtol=1e-5,
    )


def test_newton_converged_by_the_last_hessian_reports_its_decrement():
    """The Hessian is computed only while the decrement with the last one exceeds gtol: on
    a quadratic, one step reaches the minimizer and the second iterate's test reuses the
    Hessian (the decrement is then at round-off)."""
    a = np.diag([1.0, 10.0, 100.0])
    b = np.array([1.0, -2.0, 3.0])
    result = jboom.minimize(lambda x: 0.5 * x @ a @ x - b @ x, jnp.zeros(3))
    assert bool(result.converged) and int(result.iterations) == 1
    assert float(result.decrement) < 1e-12
    np.testing.assert_allclose(np.asarray(result.x), np.linalg.solve(a, b), rtol=1e-14)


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
