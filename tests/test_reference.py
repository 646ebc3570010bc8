"""Tests of the independent numpy/scipy reference solver `jboom.reference.bvp` (eqs. 4-9 of the paper)."""

import math
import re

import numpy as np
import pytest
import sympy
from scipy.integrate import solve_ivp
from sympy.calculus.euler import euler_equations

from jboom.reference.bvp import (
    _ode,
    _ode_jacobian,
    euler_poisson_fourth_derivative,
    paper_inertia_and_static_moment,
    solve_rms_torque_bvp,
)

J_PAPER, S_PAPER = paper_inertia_and_static_moment()
A0 = math.radians(45.0)
AT = math.radians(85.0)

# Gauss-Legendre rule for the tests' own quadratures.
_GX, _GW = np.polynomial.legendre.leggauss(12)


def _composite_gauss(t_grid):
    h = np.diff(t_grid)
    mid = 0.5 * (t_grid[:-1] + t_grid[1:])
    pts = (mid[:, None] + 0.5 * h[:, None] * _GX[None, :]).ravel()
    wts = (0.5 * h[:, None] * _GW[None, :]).ravel()
    return pts, wts


def _solve(duration, a0=A0, a1=AT, inertia=J_PAPER, static_moment=S_PAPER, tol=1e-10):
    return solve_rms_torque_bvp(
        inertia=inertia,
        static_moment=static_moment,
        duration=duration,
        alpha_start=a0,
        alpha_end=a1,
        tol=tol,
    )


@pytest.fixture(scope="module")
def paper_solutions():
    return {1.0: _solve(1.0), 3.0: _solve(3.0)}


# --- 1. The paper's numbers -------------------------------------------------------------------


def test_paper_inertia_and_static_moment():
    assert paper_inertia_and_static_moment() == pytest.approx((16000.0, 41202.0), rel=1e-15)
    j, s = paper_inertia_and_static_moment(m1=300, m=300, l1=6, g=9.81)
    assert j == pytest.approx(300 * 36 / 3 + 300 * 36)
    assert s == pytest.approx((300 + 150) * 9.81 * 6)


@pytest.mark.parametrize(("duration", "expected"), [(1.0, 50442.08), (3.0, 19675.11)])
def test_paper_rms_torque(paper_solutions, duration, expected):
    sol = paper_solutions[duration]
    assert abs(sol.rms_torque - expected) < 0.006
    assert sol.max_residual <= 1e-10
    assert sol.duration == duration
    assert sol.inertia == J_PAPER and sol.static_moment == S_PAPER
    assert sol.n_nodes == sol.sol.x.size
    # The interpolant-based quadrature agrees with the RK4-propagated one.
    assert sol.rms_torque_error_estimate < 1e-12 * sol.rms_torque


@pytest.mark.parametrize("duration", [1.0, 3.0])
def test_rms_torque_matches_independent_shooting(paper_solutions, duration):
    """Single shooting on eq. (8) with DOP853 (rtol 1e-13), Newton on (a''(0), a'''(0)).

    Independent of `solve_bvp` and its interpolant, apart from the starting guess; the RMS torque
    of the shooting solution checks the reference's quadrature to far better than 1e-10.
    """
    sol = paper_solutions[duration]
    k = S_PAPER / J_PAPER

    def rhs(t, y):
        return [y[1], y[2], y[3], euler_poisson_fourth_derivative(y[0], y[1], y[2], k)]

    def shoot(z):
        return solve_ivp(
            rhs, (0.0, duration), [A0, 0.0, *z], method="DOP853", rtol=1e-13, atol=1e-13,
            dense_output=True,
        )  # fmt: skip

    def mismatch(z):
        y_end = shoot(z).y[:, -1]
        return np.array([y_end[0] - AT, y_end[1]])

    z = np.array([float(sol.alpha(0.0, 2)), float(sol.alpha(0.0, 3))])
    for _ in range(2):
        f0 = mismatch(z)
        jac = np.empty((2, 2))
        for j in range(2):
            dz = np.zeros(2)
            dz[j] = 1e-6 * max(1.0, abs(z[j]))
            jac[:, j] = (mismatch(z + dz) - f0) / dz[j]
        z = z - np.linalg.solve(jac, f0)
    ivp = shoot(z)
    assert np.all(np.abs(mismatch(z)) < 1e-11)

    pts, wts = _composite_gauss(np.unique(np.concatenate([ivp.t, np.linspace(0, duration, 201)])))
    y = ivp.sol(pts)
    rms_shoot = math.sqrt(np.sum(wts * (J_PAPER * y[2] + S_PAPER * np.cos(y[0])) ** 2) / duration)
    assert abs(sol.rms_torque - rms_shoot) < 1e-12 * rms_shoot
    assert np.max(np.abs(sol.alpha(pts) - y[0])) < 1e-10
    assert np.max(np.abs(sol.alpha(pts, 2) - y[2])) < 1e-9


# --- 2. Boundary conditions (9) and the ODE (8) -----------------------------------------------


@pytest.mark.parametrize("duration", [1.0, 3.0])
def test_boundary_conditions(paper_solutions, duration):
    sol = paper_solutions[duration]
    assert abs(sol.alpha(0.0) - A0) < 1e-9
    assert abs(sol.alpha(0.0, 1)) < 1e-9
    assert abs(sol.alpha(duration) - AT) < 1e-9
    assert abs(sol.alpha(duration, 1)) < 1e-9


@pytest.mark.parametrize("duration", [1.0, 3.0])
def test_ode_residual_by_finite_differences(paper_solutions, duration):
    sol = paper_solutions[duration]
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0.02, 0.98, 50)) * duration
    h = 1e-5 * duration
    a4_fd = (sol.alpha(t + h, 3) - sol.alpha(t - h, 3)) / (2 * h)
    a4 = sol.alpha(t, 4)
    scale = np.max(np.abs(sol.alpha(np.linspace(0, duration, 401), 4)))
    assert np.max(np.abs(a4_fd - a4)) < 1e-6 * scale

    # The residual of (8) written in the paper's form, with M_cr = 2 S.
    k = S_PAPER / J_PAPER
    a, a1, a2 = sol.alpha(t), sol.alpha(t, 1), sol.alpha(t, 2)
    m_cr = 2 * S_PAPER
    residual = (
        a4_fd
        - a2 * m_cr / J_PAPER * np.sin(a)
        - a1**2 / 2 * m_cr / J_PAPER * np.cos(a)
        - 0.25 * (m_cr / J_PAPER) ** 2 * np.sin(a) * np.cos(a)
    )
    assert np.max(np.abs(residual)) < 1e-6 * max(scale, k**2)


@pytest.mark.parametrize("duration", [1.0, 3.0])
def test_torque_and_torque_rate(paper_solutions, duration):
    sol = paper_solutions[duration]
    t = np.linspace(0.05, 0.95, 37) * duration
    torque = J_PAPER * sol.alpha(t, 2) + S_PAPER * np.cos(sol.alpha(t))
    np.testing.assert_allclose(sol.torque(t), torque, rtol=1e-13, atol=1e-9)
    h = 1e-5 * duration
    rate_fd = (sol.torque(t + h) - sol.torque(t - h)) / (2 * h)
    rate = sol.torque_rate(t)
    np.testing.assert_allclose(rate, rate_fd, rtol=0, atol=1e-6 * np.max(np.abs(rate)))
    # Scalars and shapes.
    assert np.shape(sol.torque(0.5 * duration)) == ()
    assert sol.alpha(np.zeros((2, 3))).shape == (2, 3)
    # At rest at the ends the torque is the holding torque plus the inertial part J a''.
    assert sol.torque(0.0) == pytest.approx(J_PAPER * sol.alpha(0.0, 2) + S_PAPER * math.cos(A0))


# --- 3. Eq. (8) is the Euler-Poisson equation of (6) ------------------------------------------


def test_euler_poisson_equation_matches_sympy():
    t = sympy.Symbol("t")
    jj, ss = sympy.symbols("J S", positive=True)
    a = sympy.Function("a")(t)
    lagrangian = (jj * a.diff(t, 2) + ss * sympy.cos(a)) ** 2
    (eq,) = euler_equations(lagrangian, a, t)
    expr = eq.lhs - eq.rhs

    # Replace a and its derivatives by plain symbols (highest order first).
    d = sympy.symbols("a0:5")
    for n in range(4, 0, -1):
        expr = expr.subs(a.diff(t, n), d[n])
    expr = expr.subs(a, d[0])

    k = ss / jj
    ours = d[4] - (
        2 * k * d[2] * sympy.sin(d[0])
        + k * d[1] ** 2 * sympy.cos(d[0])
        + k**2 * sympy.sin(d[0]) * sympy.cos(d[0])
    )
    # Symbolically: the sympy Euler-Poisson expression is 2 J^2 times the solver's form of (8).
    assert sympy.simplify(sympy.expand(expr - 2 * jj**2 * ours)) == 0

    # Numerically at random states: the fourth derivative solved from sympy's equation equals the
    # function the solver integrates.
    a4_sympy = sympy.lambdify((d[0], d[1], d[2], jj, ss), sympy.solve(expr, d[4])[0], "numpy")
    rng = np.random.default_rng(1)
    for _ in range(20):
        a0, a1, a2 = rng.uniform(-3, 3, 3)
        jv, sv = rng.uniform(0.5, 5.0, 2) * np.array([1e4, 1e4])
        ours_num = euler_poisson_fourth_derivative(a0, a1, a2, sv / jv)
        assert ours_num == pytest.approx(a4_sympy(a0, a1, a2, jv, sv), rel=1e-12, abs=1e-12)
        # The scaled first-order system uses the same expression.
        y = np.array([[a0], [a1], [a2], [0.3]])
        assert _ode(None, y, sv / jv)[3, 0] == pytest.approx(ours_num, rel=1e-14, abs=1e-14)


def test_analytic_jacobian_matches_finite_differences():
    rng = np.random.default_rng(2)
    y = rng.uniform(-2, 2, (4, 7))
    for ratio in (0.3, 1.0):
        jac = _ode_jacobian(None, y, ratio)
        h = 1e-7
        for j in range(4):
            dy = np.zeros_like(y)
            dy[j] = h
            fd = (_ode(None, y + dy, ratio) - _ode(None, y - dy, ratio)) / (2 * h)
            np.testing.assert_allclose(jac[:, j, :], fd, rtol=1e-7, atol=1e-7)


# --- 4. Self-convergence, other cases ---------------------------------------------------------

_J_LIGHT, _S_LIGHT = paper_inertia_and_static_moment(m=300.0)
_J_LONG, _S_LONG = paper_inertia_and_static_moment(l1=6.0)
_CASES = {
    "paper-1s": dict(duration=1.0),
    "paper-3s": dict(duration=3.0),
    "paper-2s": dict(duration=2.0),
    "10-to-60deg-1s": dict(duration=1.0, a0=math.radians(10.0), a1=math.radians(60.0)),
    "light-payload-1.5s": dict(duration=1.5, inertia=_J_LIGHT, static_moment=_S_LIGHT),
    "long-boom-2s": dict(duration=2.0, inertia=_J_LONG, static_moment=_S_LONG),
    "lowering-80-to-20deg-2s": dict(duration=2.0, a0=math.radians(80.0), a1=math.radians(20.0)),
    "long-move-8s": dict(duration=8.0),
}


@pytest.mark.parametrize("case", list(_CASES))
def test_self_convergence(case):
    kwargs = _CASES[case]
    coarse = _solve(tol=1e-8, **kwargs)
    fine = _solve(tol=1e-10, **kwargs)
    assert fine.n_nodes > coarse.n_nodes
    assert abs(coarse.rms_torque - fine.rms_torque) < 1e-8 * fine.rms_torque
    assert fine.rms_torque_error_estimate < 1e-11 * fine.rms_torque
    duration = kwargs["duration"]
    a0 = kwargs.get("a0", A0)
    a1 = kwargs.get("a1", AT)
    assert abs(fine.alpha(0.0) - a0) < 1e-9 and abs(fine.alpha(duration) - a1) < 1e-9
    assert abs(fine.alpha(0.0, 1)) < 1e-9 and abs(fine.alpha(duration, 1)) < 1e-9


def test_long_move_overshoots_target():
    """Design notes / paper: for T >= 4 s the unconstrained optimum overshoots and comes back."""
    sol = _solve(4.0)
    t = np.linspace(0, 4.0, 2001)
    assert np.max(sol.alpha(t)) > AT + math.radians(0.5)
    short = _solve(3.0, tol=1e-8)
    assert np.max(short.alpha(np.linspace(0, 3.0, 2001))) <= AT + 1e-9


# --- 5. Optimality against admissible variations ----------------------------------------------


def _criterion(alpha, alpha_ddot, t_grid):
    pts, wts = _composite_gauss(t_grid)
    return float(np.sum(wts * (J_PAPER * alpha_ddot(pts) + S_PAPER * np.cos(alpha(pts))) ** 2))


@pytest.mark.parametrize("duration", [1.0, 3.0])
def test_optimum_beats_admissible_variations(paper_solutions, duration):
    """I(a + eps v) > I(a) for v = sin^2(pi s) sin(k pi s), s = t/T (v, v' vanish at both ends)."""
    sol = paper_solutions[duration]
    t_grid = np.linspace(0.0, duration, 401)
    i0 = _criterion(sol.alpha, lambda t: sol.alpha(t, 2), t_grid)
    assert math.sqrt(i0 / duration) == pytest.approx(sol.rms_torque, rel=1e-12)
    w = math.pi / duration

    for k in (1, 2, 3, 4):

        def v(t, k=k):
            u = w * t
            return np.sin(u) ** 2 * np.sin(k * u)

        def v_ddot(t, k=k):
            u = w * t
            g2 = (
                2 * np.cos(2 * u) * np.sin(k * u)
                + 2 * k * np.sin(2 * u) * np.cos(k * u)
                - k**2 * np.sin(u) ** 2 * np.sin(k * u)
            )
            return w**2 * g2

        def criterion(eps, v=v, v_ddot=v_ddot):
            return _criterion(
                lambda t: sol.alpha(t) + eps * v(t),
                lambda t: sol.alpha(t, 2) + eps * v_ddot(t),
                t_grid,
            )

        values = {eps: criterion(eps) for eps in (-2e-3, -1e-3, 1e-3, 2e-3, -1e-2, 1e-2)}
        assert all(value > i0 for value in values.values())
        # Stationarity: the first variation (central differences, Richardson-extrapolated to
        # remove the cubic term) is negligible: the best step along v, -I'/I'', is below 1e-11 rad.
        d1 = (values[1e-3] - values[-1e-3]) / 2e-3
        d2 = (values[2e-3] - values[-2e-3]) / 4e-3
        first = (4 * d1 - d2) / 3
        second = (values[1e-3] + values[-1e-3] - 2 * i0) / 1e-6
        assert second > 0
        assert abs(first / second) < 1e-11


def test_optimum_beats_quintic_initial_guess(paper_solutions):
    d = AT - A0
    for duration, sol in paper_solutions.items():

        def quintic(t, duration=duration):
            s = t / duration
            return A0 + d * (10 * s**3 - 15 * s**4 + 6 * s**5)

        def quintic_ddot(t, duration=duration):
            s = t / duration
            return d * (60 * s - 180 * s**2 + 120 * s**3) / duration**2

        i_q = _criterion(quintic, quintic_ddot, np.linspace(0, duration, 201))
        assert math.sqrt(i_q / duration) > sol.rms_torque


# --- 6. Bad input -----------------------------------------------------------------------------

_GOOD = dict(inertia=J_PAPER, static_moment=S_PAPER, duration=1.0, alpha_start=A0, alpha_end=AT)


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("inertia", 0.0),
        ("inertia", -16000.0),
        ("inertia", float("nan")),
        ("static_moment", 0.0),
        ("static_moment", float("inf")),
        ("duration", -1.0),
        ("duration", 0.0),
        ("duration", float("nan")),
        ("alpha_start", float("nan")),
        ("alpha_end", float("-inf")),
        ("tol", 0.0),
        ("tol", float("nan")),
        ("n_initial_nodes", 2),
        ("max_nodes", 10),
        ("duration", "1.0"),
        ("inertia", True),
    ],
)
def test_bad_input_raises_value_error(name, value):
    kwargs = dict(_GOOD, **{name: value})
    with pytest.raises(ValueError, match=re.escape(name)) as excinfo:
        solve_rms_torque_bvp(**kwargs)
    assert repr(value) in str(excinfo.value)


def test_solver_failure_raises_runtime_error():
    with pytest.raises(RuntimeError, match="solve_bvp failed") as excinfo:
        solve_rms_torque_bvp(**_GOOD, tol=1e-10, max_nodes=300)
    assert "maximum number of mesh nodes" in str(excinfo.value)
    assert "max rms residual" in str(excinfo.value)


def test_evaluation_outside_the_move_or_bad_derivative(paper_solutions):
    sol = paper_solutions[1.0]
    with pytest.raises(ValueError, match="t must lie"):
        sol.alpha(1.1)
    with pytest.raises(ValueError, match="t must lie"):
        sol.torque(np.array([0.5, -0.1]))
    with pytest.raises(ValueError, match="derivative"):
        sol.alpha(0.5, 5)
