"""Monotone motion (no reverse motion): the parametrisation's image, the long-move case
(T = 5 s) that overshoots without it, and the constrained optimum against an independent
SLSQP transcription of the same problem (scipy's B-spline, quadrature and optimizer)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.interpolate
import scipy.optimize
from click.testing import CliRunner

import jboom
from jboom.cli import main
from jboom.reference.bvp import solve_rms_torque_bvp

PAPER = jboom.BoomParameters()
A0, AT = np.deg2rad(45.0), np.deg2rad(85.0)
LONG = jboom.Manoeuvre(A0, AT, 5.0)
J, S = float(PAPER.driven_inertia), float(PAPER.static_moment)


def _fine(motion, n=200_001):
    t = np.linspace(0.0, float(motion.duration), n)
    return np.asarray(motion(t)), np.asarray(motion(t, 1))


@pytest.mark.parametrize("ends", ["rest", "smooth"])
@pytest.mark.parametrize("reverse", [False, True])
def test_image_is_monotone_and_ends_are_exact(ends, reverse):
    space = jboom.SplineSpace(n_control=14, ends=ends, monotone=True)
    a0, a1 = (AT, A0) if reverse else (A0, AT)
    rng = np.random.default_rng(3)
    for _ in range(5):
        z = rng.normal(size=space.n_free)
        z[rng.integers(space.n_free)] = 0.0  # a face of the simplex: a zero increment
        c = np.asarray(space.assemble(z, a0, a1))
        steps = np.diff(c) * np.sign(a1 - a0)
        assert np.all(steps >= 0.0)
        assert np.sum(steps == 0.0) >= 2 * space.n_fixed - 2 + 1
        assert c[0] == a0 and c[-1] == a1
        motion = jboom.BoomMotion(jnp.asarray(c), jnp.asarray(2.0), space.degree)
        alpha, alpha_dot = _fine(motion, 20_001)
        assert np.all(alpha_dot * np.sign(a1 - a0) >= -1e-12)
        assert alpha.max() <= max(a0, a1) + 1e-12 and alpha.min() >= min(a0, a1) - 1e-12


def test_free_part_inverts_assemble_inside_the_simplex():
    space = jboom.SplineSpace(n_control=12, monotone=True)
    z = np.random.default_rng(0).uniform(0.2, 1.0, space.n_free)
    z = z / np.linalg.norm(z)
    c = space.assemble(z, A0, AT)
    np.testing.assert_allclose(space.free_part(c, interior_floor=0.0), z, rtol=1e-13)
    # A non-monotone input is projected strictly inside: every increment positive.
    bumpy = np.asarray(c).copy()
    bumpy[5] = bumpy[7] + 0.1
    projected = np.asarray(space.assemble(space.free_part(bumpy), A0, AT))
    assert np.all(np.diff(projected[space.n_fixed - 1 : 1 - space.n_fixed]) > 0)


def test_long_move_overshoots_without_and_never_passes_the_target_with_monotone():
    free = jboom.optimize_motion(PAPER, LONG, jboom.SplineSpace(n_control=20))
    mono = jboom.optimize_motion(PAPER, LONG, jboom.SplineSpace(n_control=20, monotone=True))
    assert bool(free.converged) and bool(mono.converged)
    alpha_free, _ = _fine(free.motion)
    alpha, alpha_dot = _fine(mono.motion)
    assert np.rad2deg(alpha_free.max() - AT) > 2.0  # the known overshoot (2.42 deg)
    assert alpha.max() <= AT + 1e-12
    assert alpha.min() >= A0 - 1e-12
    assert alpha_dot.min() >= -1e-12
    # The constrained optimum costs more than the unconstrained one, and not much more.
    assert float(free.criterion) < float(mono.criterion) < 1.01 * float(free.criterion)


def _slsqp_reference(n, degree, duration, k=2):
    """min (1/T) int (J a'' + S cos a)^2 dt over clamped B-splines with k control points fixed
    at each end and monotone control points, by scipy's SLSQP; the spline from
    `scipy.interpolate.BSpline`, the integral by numpy's Gauss-Legendre rule per interval."""
    knots = np.concatenate(
        [np.zeros(degree), np.linspace(0.0, 1.0, n - degree + 1), np.ones(degree)]
    )
    g, w = np.polynomial.legendre.leggauss(10)
    edges = np.linspace(0.0, 1.0, n - degree + 1)
    s = (0.5 * (edges[1:, None] + edges[:-1, None]) + 0.5 * np.diff(edges)[:, None] * g).ravel()
    weights = (0.5 * np.diff(edges)[:, None] * w).ravel()
    basis = scipy.interpolate.BSpline(knots, np.eye(n), degree)
    b0, b2 = basis(s), basis.derivative(2)(s) / duration**2
    fixed = np.concatenate([np.full(k, A0), np.zeros(n - 2 * k), np.full(k, AT)])

    def full(x):
        c = fixed.copy()
        c[k:-k] = x
        return c

    def fun(x):
        c = full(x)
        a = b0 @ c
        m = (J * (b2 @ c) + S * np.cos(a)) / S
        dm = (J * b2[:, k:-k] - S * np.sin(a)[:, None] * b0[:, k:-k]) / S
        return np.sum(weights * m**2), 2 * (weights * m) @ dm

    # Increments between consecutive control points from c_{k-1} = a0 to c_{n-k} = aT.
    rows = np.zeros((n - 2 * k + 1, n))
    for i in range(n - 2 * k + 1):
        rows[i, k - 1 + i], rows[i, k + i] = -1.0, 1.0
    constraint = {
        "type": "ineq",
        "fun": lambda x: rows @ full(x),
        "jac": lambda x: rows[:, k:-k],
    }
    x0 = A0 + (AT - A0) * np.linspace(0, 1, n - 2 * k + 2)[1:-1]
    done = scipy.optimize.minimize(
        fun,
        x0,
        jac=True,
        method="SLSQP",
        constraints=[constraint],
        options={"ftol": 1e-15, "maxiter": 1000},
    )
    assert done.success, done.message
    return S * np.sqrt(done.fun), full(done.x)


def test_monotone_optimum_matches_an_independent_slsqp_transcription():
    n = 20  # the space of the long-move test: one compilation for both
    expected, coefficients = _slsqp_reference(n, 5, 5.0)
    result = jboom.optimize_motion(PAPER, LONG, jboom.SplineSpace(n_control=n, monotone=True))
    assert bool(result.converged)
    assert float(result.criterion) == pytest.approx(expected, rel=1e-9)
    np.testing.assert_allclose(np.asarray(result.motion.coefficients), coefficients, atol=2e-5)
    # The constraint is active: several increments at the end are (numerically) zero.
    assert np.sum(np.diff(coefficients[1:-1]) < 1e-8) >= 1


@pytest.mark.slow
def test_monotone_optimum_is_above_the_bvp_and_converges_in_n():
    """The unconstrained Euler-Poisson optimum is a lower bound; the monotone optimum decreases
    towards the constrained value as n grows (nested spaces are not guaranteed for uniform
    knots, so only the bound and a shrinking spread are asserted)."""
    bvp = solve_rms_torque_bvp(
        inertia=J, static_moment=S, duration=5.0, alpha_start=A0, alpha_end=AT
    )
    values = []
    for n in (12, 24, 48):
        r = jboom.optimize_motion(PAPER, LONG, jboom.SplineSpace(n_control=n, monotone=True))
        assert bool(r.converged)
        values.append(float(r.criterion))
    assert all(v > bvp.rms_torque for v in values)
    assert abs(values[2] - values[1]) < 0.1 * abs(values[1] - values[0])


def test_inactive_constraint_changes_nothing():
    """For T = 1 s the unconstrained optimum is already monotone: both give the BVP value."""
    manoeuvre = jboom.Manoeuvre(A0, AT, 1.0)
    mono = jboom.optimize_motion(PAPER, manoeuvre, jboom.SplineSpace(monotone=True))
    bvp = solve_rms_torque_bvp(
        inertia=J, static_moment=S, duration=1.0, alpha_start=A0, alpha_end=AT
    )
    assert bool(mono.converged)
    assert float(mono.criterion) == pytest.approx(bvp.rms_torque, rel=1e-8)


def test_gradient_in_z_matches_finite_differences():
    space = jboom.SplineSpace(n_control=10, monotone=True)
    z0 = np.asarray(space.free_part(space.initial_coefficients(A0, AT)))

    def rms(z):
        return jboom.RMSTorque()(PAPER, space.motion(z, LONG))

    grad = np.asarray(jax.grad(rms)(jnp.asarray(z0)))
    h = np.sqrt(np.finfo(float).eps)
    for i in range(z0.size):
        e = np.zeros_like(z0)
        e[i] = h
        fd = (float(rms(jnp.asarray(z0 + e))) - float(rms(jnp.asarray(z0 - e)))) / (2 * h)
        assert grad[i] == pytest.approx(fd, rel=1e-6, abs=1e-6 * np.max(np.abs(grad)))


def test_smooth_ends_monotone_long_move():
    space = jboom.SplineSpace(n_control=20, ends="smooth", monotone=True)
    result = jboom.optimize_motion(PAPER, LONG, space, jboom.TorqueRate(0.05))
    assert bool(result.converged)
    alpha, alpha_dot = _fine(result.motion)
    assert alpha.max() <= AT + 1e-12 and alpha_dot.min() >= -1e-12


def test_monotone_must_be_a_bool():
    with pytest.raises(jboom.ParameterError, match="monotone"):
        jboom.SplineSpace(monotone="yes")


@pytest.mark.slow
def test_cli_monotone(tmp_path):
    """Without --monotone the same case overshoots by 2.42 deg (test above, through the API)."""
    runner = CliRunner()
    args = ["optimize", "--duration", "5", "--no-plots", "--json", "--n-control", "16"]
    out = runner.invoke(main, [*args, "--out", str(tmp_path / "a"), "--monotone"])
    assert out.exit_code == 0, out.output
    summary = json.loads(out.output.strip().splitlines()[-1])
    assert summary["monotone"] is True
    assert summary["overshoot"] <= 1e-10  # degrees; round-off of the sampled motion
    assert summary["alpha_max"] <= 85.0 + 1e-10
    config = json.loads((tmp_path / "a" / "config.json").read_text())
    assert config["monotone"] is True
