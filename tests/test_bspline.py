"""The B-spline and the motion against scipy.interpolate.BSpline (an independent implementation)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.interpolate

import jboom
from jboom._motion import bspline as _bspline

CASES = [(6, 5), (7, 3), (20, 5), (33, 4), (60, 5), (12, 7)]


@pytest.mark.parametrize("n,p", CASES)
def test_evaluate_matches_scipy(n, p):
    rng = np.random.default_rng(n * 10 + p)
    c = rng.normal(size=n)
    knots = _bspline.clamped_knots(n, p)
    reference = scipy.interpolate.BSpline(knots, c, p)
    x = np.concatenate([np.linspace(0, 1, 201), rng.uniform(size=100), knots])
    for d in range(min(p, 3) + 1):
        expected = reference(x, nu=d)
        scale = np.max(np.abs(expected))
        got = np.asarray(jax.jit(lambda c, x, d=d: _bspline.evaluate(c, x, p, d))(c, x))
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-10 * scale)
        matrix = _bspline.design_matrix(x, n, p, d)
        np.testing.assert_allclose(matrix @ c, expected, rtol=0, atol=1e-10 * scale)


@pytest.mark.parametrize("n,p", CASES)
def test_piecewise_form_matches_scipy(n, p):
    """The Taylor (piecewise-polynomial) form, every derivative 0..p, inside and at the knots."""
    rng = np.random.default_rng(n * 10 + p + 1)
    c = rng.normal(size=n)
    knots = _bspline.clamped_knots(n, p)
    reference = scipy.interpolate.BSpline(knots, c, p)
    x = np.concatenate([np.linspace(0, 1, 201), rng.uniform(size=100), knots])
    taylor = jnp.asarray(_bspline.taylor_matrix(n, p) @ c)
    for d in range(p + 1):
        expected = reference(x, nu=d)
        scale = np.max(np.abs(expected))
        got = np.asarray(jax.jit(lambda x, d=d: _bspline.evaluate_piecewise(taylor, x, d))(x))
        # At an interior knot the p-th derivative jumps; both sides take the right limit.
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-10 * scale)


def test_piecewise_motion_equals_the_motion_in_time():
    space = jboom.SplineSpace(n_control=17, degree=5)
    manoeuvre = jboom.Manoeuvre(np.deg2rad(20.0), np.deg2rad(75.0), 2.5)
    motion = space.motion(np.random.default_rng(3).normal(size=space.n_free), manoeuvre)
    piecewise = motion.piecewise()
    t = np.linspace(0.0, 2.5, 157)
    for d in range(4):
        expected = np.asarray(motion(t, d))
        np.testing.assert_allclose(
            np.asarray(piecewise(t, d)), expected, rtol=0, atol=1e-11 * np.max(np.abs(expected))
        )


def test_knots_are_clamped_and_uniform():
    knots = _bspline.clamped_knots(10, 3)
    np.testing.assert_array_equal(knots[:4], 0)
    np.testing.assert_array_equal(knots[-4:], 1)
    np.testing.assert_allclose(np.diff(knots[3:-3]), 1 / 7)


def test_gauss_legendre_integrates_polynomials_per_interval():
    x, w = _bspline.gauss_legendre_nodes(5, 4)
    assert np.isclose(w.sum(), 1.0)
    # Exact for degree 7 on each interval: integral of x^7 over [0, 1] is 1/8.
    assert np.isclose(np.sum(w * x**7), 1 / 8, rtol=1e-14)


@pytest.mark.parametrize("ends", ["rest", "smooth"])
def test_motion_end_conditions_are_exact(ends):
    space = jboom.SplineSpace(n_control=14, degree=5, ends=ends)
    manoeuvre = jboom.Manoeuvre(np.deg2rad(30.0), np.deg2rad(70.0), 2.5)
    free = np.random.default_rng(1).normal(size=space.n_free)
    motion = space.motion(free, manoeuvre)
    T = 2.5
    assert float(motion(0.0)) == pytest.approx(np.deg2rad(30.0), abs=1e-15)
    assert float(motion(T)) == pytest.approx(np.deg2rad(70.0), abs=1e-15)
    for t in (0.0, T):
        assert abs(float(motion(t, 1))) < 1e-12
        if ends == "smooth":
            assert abs(float(motion(t, 2))) < 1e-10
    # Rest ends alone leave the acceleration free.
    if ends == "rest":
        assert abs(float(motion(0.0, 2))) > 1e-3


def test_motion_time_scaling_matches_scipy():
    space = jboom.SplineSpace(n_control=10, degree=5)
    manoeuvre = jboom.Manoeuvre(0.2, 1.1, 3.0)
    free = np.random.default_rng(2).normal(size=space.n_free)
    motion = space.motion(free, manoeuvre)
    knots = _bspline.clamped_knots(10, 5) * 3.0
    reference = scipy.interpolate.BSpline(knots, np.asarray(motion.coefficients), 5)
    t = np.linspace(0, 3.0, 77)
    for d in range(4):
        np.testing.assert_allclose(
            np.asarray(motion(t, d)), reference(t, nu=d), rtol=1e-10, atol=1e-12
        )


def test_quintic_start_is_exact_for_degree_five():
    space = jboom.SplineSpace(n_control=9, degree=5)
    coefficients = space.initial_coefficients(0.5, 1.5)
    motion = jboom.BoomMotion(coefficients, jnp.asarray(2.0), 5)
    t = np.linspace(0, 2.0, 41)
    s = t / 2.0
    expected = 0.5 + (10 * s**3 - 15 * s**4 + 6 * s**5)
    np.testing.assert_allclose(np.asarray(motion(t)), expected, atol=1e-13)


def test_quadrature_matches_scipy_integral():
    """A realistic motion (the quintic start, perturbed): order 8 is exact to round-off."""
    space = jboom.SplineSpace(n_control=12)
    manoeuvre = jboom.Manoeuvre(0.1, 0.9, 1.7)
    start = space.free_part(space.initial_coefficients(0.1, 0.9))
    free = start + 0.05 * np.random.default_rng(3).normal(size=space.n_free)
    motion = space.motion(free, manoeuvre)
    t, w, (a, _, add, _) = motion.on_quadrature(8)
    knots = _bspline.clamped_knots(12, 5) * 1.7
    spline = scipy.interpolate.BSpline(knots, np.asarray(motion.coefficients), 5)
    expected = (
        scipy.integrate.quad(
            lambda t: (spline(t, 2) + np.cos(spline(t))) ** 2,
            0,
            1.7,
            points=knots[6:-6],
            limit=500,
            epsabs=0,
            epsrel=1e-13,
        )[0]
        / 1.7
    )
    got = float(jnp.sum(w * (add + jnp.cos(a)) ** 2))
    assert got == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(n_control=5, degree=5),
        dict(n_control=4, degree=3),
        dict(n_control=6, degree=5, ends="smooth"),
        dict(n_control=10, degree=2),
        dict(n_control=10, ends="clamped"),
        dict(n_control=10, quadrature_order=1),
    ],
)
def test_bad_spline_space_is_refused(kwargs):
    with pytest.raises(jboom.ParameterError):
        jboom.SplineSpace(**kwargs)


def test_bad_manoeuvre_is_refused():
    with pytest.raises(jboom.ParameterError, match="duration"):
        jboom.Manoeuvre(0.1, 0.5, 0.0)
    with pytest.raises(jboom.ParameterError, match="duration"):
        jboom.Manoeuvre(0.1, 0.5, -1.0)
    with pytest.raises(jboom.ParameterError, match="equal"):
        jboom.Manoeuvre(0.5, 0.5, 1.0)
    with pytest.raises(jboom.ParameterError, match="finite"):
        jboom.Manoeuvre(np.nan, 0.5, 1.0)
