"""The comprehensive (torque-rate) criterion against its sixth-order Euler-Poisson problem.

The Euler-Poisson equation is derived here with sympy's `euler_equations` and compared with the
numpy form in `jboom.reference.bvp`, whose `solve_bvp` solution is the reference for the optimizer.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import sympy
from sympy.calculus.euler import euler_equations

import jboom
from jboom._criteria.criteria import TorqueRate, WeightedCriterion, torque_rate
from jboom.reference.bvp import solve_torque_rate_bvp, torque_rate_sixth_derivative

PAPER = jboom.BoomParameters()
J, S = 16000.0, 41202.0
A0, AT = math.radians(45.0), math.radians(85.0)

# (T s, delta s) for both end conditions.
CASES = [(1.0, 0.05), (1.0, 0.1), (1.0, 0.3), (3.0, 0.1), (3.0, 0.5)]


def _symbolic_problem():
    t, j, s, d = sympy.symbols("t J S delta", positive=True)
    a = sympy.Function("a")(t)
    torque = j * a.diff(t, 2) + s * sympy.cos(a)
    rate = torque.diff(t)
    lagrangian = torque**2 + d**2 * rate**2
    return t, j, s, d, a, lagrangian


def test_sixth_order_euler_poisson_matches_sympy():
    t, j, s, d, a, lagrangian = _symbolic_problem()
    (equation,) = euler_equations(lagrangian, [a], t)
    derivatives = [a.diff(t, k) for k in range(7)]
    symbols = sympy.symbols("y0:7")
    expr = equation.lhs
    for k in reversed(range(7)):  # highest derivative first, so a(t) is replaced last
        expr = expr.subs(derivatives[k], symbols[k])
    sixth = sympy.solve(expr, symbols[6])
    assert len(sixth) == 1
    fn = sympy.lambdify((*symbols[:6], j, s, d), sixth[0], "numpy")
    rng = np.random.default_rng(0)
    for _ in range(20):
        y = rng.normal(size=6)
        jj, ss, dd = rng.uniform(0.5, 2.0, size=3)
        expected = fn(*y, jj, ss, dd)
        got = torque_rate_sixth_derivative(*y[:5], ss / jj, dd)
        assert got == pytest.approx(expected, rel=1e-10, abs=1e-10 * abs(expected))


def test_natural_boundary_condition_of_rest_ends():
    """With alpha, alpha' fixed and alpha'' free, the boundary term's coefficient of
    delta alpha'' is dL/da''' = 2 delta^2 J Mdot: it must vanish, and with a' = 0 that is
    a''' = 0 (the condition `solve_torque_rate_bvp(ends="rest")` imposes)."""
    t, j, s, d, a, lagrangian = _symbolic_problem()
    y = sympy.symbols("y0:4")
    expr = lagrangian
    for k in reversed(range(4)):
        expr = expr.subs(a.diff(t, k), y[k])
    conjugate = sympy.diff(expr, y[3])
    assert sympy.simplify(conjugate.subs(y[1], 0) - 2 * d**2 * j**2 * y[3]) == 0


@pytest.fixture(scope="module")
def references():
    return {
        (T, delta, ends): solve_torque_rate_bvp(
            inertia=J,
            static_moment=S,
            duration=T,
            alpha_start=A0,
            alpha_end=AT,
            rate_weight=delta,
            ends=ends,
            tol=1e-9,
        )
        for T, delta in CASES
        for ends in ("rest", "smooth")
    }


@pytest.mark.parametrize("ends", ["rest", "smooth"])
@pytest.mark.parametrize("T,delta", CASES)
def test_optimum_matches_sixth_order_bvp(references, T, delta, ends):
    reference = references[(T, delta, ends)]
    space = jboom.SplineSpace(n_control=30, degree=6, ends=ends)
    result = jboom.optimize_motion(PAPER, jboom.Manoeuvre(A0, AT, T), space, TorqueRate(delta))
    assert bool(result.converged)
    relative = (float(result.criterion) - reference.criterion) / reference.criterion
    # The spline space is a subset of the admissible motions: never below the optimum.
    assert -1e-9 < relative < 1e-6, f"relative error {relative:.2e}"
    t = np.linspace(0.0, T, 801)
    alpha_error = np.max(np.abs(np.asarray(result.motion(t)) - reference.alpha(t)))
    assert alpha_error < 1e-5
    # The value splits into its two parts as the reference's does.
    motion = result.motion
    parts = WeightedCriterion({"torque": 1.0, "torque_rate": 1.0}).terms(PAPER, motion)
    assert float(parts["torque"]) == pytest.approx(reference.rms_torque, rel=1e-5)
    assert float(parts["torque_rate"]) == pytest.approx(reference.rms_torque_rate, rel=1e-4)


def test_reference_satisfies_its_end_conditions(references):
    for (T, _, ends), ref in references.items():
        for t in (0.0, T):
            assert abs(ref.alpha(t, 1)) < 1e-9
            assert abs(ref.alpha(t, 3 if ends == "rest" else 2)) < 1e-9 / ref.time_unit**3
        assert ref.alpha(0.0) == pytest.approx(A0, abs=1e-12)
        assert ref.alpha(T) == pytest.approx(AT, abs=1e-12)


@pytest.mark.parametrize("ends", [pytest.param("rest", marks=pytest.mark.slow), "smooth"])
def test_spline_convergence_in_control_points_and_degree(references, ends):
    """Degree 6 converges much faster than degree 5 (the optimum's M' is smooth); both from
    above. (Measured, smooth ends, T = 1 s, delta = 0.05 s: degree 5 gives 8.5e-6, 4.5e-7,
    6.5e-8 at n = 20, 30, 40; degree 6 gives 2.6e-7, 6.1e-9, 5.1e-10.)"""
    T, delta = 1.0, 0.05
    reference = references[(T, delta, ends)].criterion
    sizes = (16, 32)
    errors = {}
    for degree in (5, 6):
        for n in sizes:
            space = jboom.SplineSpace(n_control=n, degree=degree, ends=ends)
            result = jboom.optimize_motion(
                PAPER, jboom.Manoeuvre(A0, AT, T), space, TorqueRate(delta)
            )
            errors[degree, n] = (float(result.criterion) - reference) / reference
    for degree in (5, 6):
        assert errors[degree, sizes[0]] > 10 * errors[degree, sizes[1]] > -1e-8
    assert errors[6, 32] < 1e-8
    assert all(errors[6, n] < errors[5, n] / 10 for n in sizes)


def test_torque_rate_is_the_time_derivative_of_the_torque():
    space = jboom.SplineSpace(n_control=12, degree=6)
    manoeuvre = jboom.Manoeuvre(duration=1.3)
    free = space.free_part(space.initial_coefficients(A0, AT)) + 0.05 * jnp.sin(
        jnp.arange(space.n_free)
    )
    motion = space.motion(free, manoeuvre)
    t = np.linspace(0.05, 1.25, 9)
    h = 1e-5

    def torque(t):
        return np.asarray(jboom.boom_torque(PAPER, motion(t), motion(t, 2)))

    fd = (torque(t + h) - torque(t - h)) / (2 * h)
    got = np.asarray(torque_rate(PAPER, motion(t), motion(t, 1), motion(t, 3)))
    np.testing.assert_allclose(got, fd, rtol=1e-7, atol=1e-7 * np.max(np.abs(fd)))


def test_zero_rate_weight_is_the_rms_torque():
    space = jboom.SplineSpace(n_control=10)
    free = space.free_part(space.initial_coefficients(A0, AT)) + 0.01
    motion = space.motion(free, jboom.Manoeuvre())
    assert float(TorqueRate(0.0)(PAPER, motion)) == pytest.approx(
        float(jboom.RMSTorque()(PAPER, motion)), rel=1e-14
    )


def test_rate_weight_is_a_batchable_array():
    space = jboom.SplineSpace(n_control=16, degree=6)
    manoeuvre = jboom.Manoeuvre()
    deltas = jnp.array([0.05, 0.1, 0.3])

    def solve(delta):
        return jboom.solve_motion(PAPER, manoeuvre, space, TorqueRate(delta)).criterion

    batched = np.asarray(jax.jit(jax.vmap(solve))(deltas))
    single = np.array([float(jax.jit(solve)(d)) for d in deltas])
    np.testing.assert_allclose(batched, single, rtol=1e-12)
    assert np.all(np.diff(batched) > 0)


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf")])
def test_bad_rate_weight_is_a_parameter_error(bad):
    with pytest.raises(jboom.ParameterError, match="rate_weight"):
        TorqueRate(bad)
    with pytest.raises(jboom.ParameterError, match="rate_weight"):
        WeightedCriterion({"torque": 1.0}, rate_weight=bad)


def test_reference_rejects_bad_input():
    kwargs = dict(inertia=J, static_moment=S, duration=1.0, alpha_start=A0, alpha_end=AT)
    with pytest.raises(ValueError, match="rate_weight"):
        solve_torque_rate_bvp(**kwargs, rate_weight=0.0)
    with pytest.raises(ValueError, match="ends"):
        solve_torque_rate_bvp(**kwargs, rate_weight=0.1, ends="free")
