"""Constrained boom-mode motion (`jboom.MotionConstraints`): the zero-residual end condition
against an independent solution of the same constrained problem (scipy's B-spline, Gauss-Legendre
quadrature, the frame and its sensitivities to the control points integrated by DOP853, and
SLSQP), its constraint and gradient against that integration, and bad input."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.interpolate
import scipy.optimize

import jboom
from jboom._constraints import frame_on_grid, residual_constraint

A0, AT = np.deg2rad(45.0), np.deg2rad(85.0)
M1, M2, M, L1, L2, G = 300.0, 100.0, 900.0, 4.0, 2.0, 9.81
J = M1 * L1**2 / 3 + M * L1**2
S = (M + M1 / 2) * G * L1
J2 = M2 * L2**2 / 3
W = M2 * G * L2


class Reference:
    """The boom-mode problem written again from the equations: the spline from
    `scipy.interpolate.BSpline`, the mean square torque by numpy's Gauss-Legendre rule on each
    knot interval, (2b) and its variational equations (the sensitivities of
    $(\\varphi, \\dot\\varphi)$ to the free control points) by `solve_ivp(DOP853)` at rtol 1e-13."""

    def __init__(self, stiffness, duration, frame_start, n=20, degree=5, k=2):
        self.T, self.n, self.k, self.degree = duration, n, k, degree
        self.kk = stiffness * L2**2
        self.d = S / self.kk
        self.omega = np.sqrt(self.kk / J2)
        knots = np.concatenate(
            [np.zeros(degree), np.linspace(0.0, 1.0, n - degree + 1), np.ones(degree)]
        )
        self.basis = scipy.interpolate.BSpline(knots, np.eye(n), degree)
        self.basis2 = self.basis.derivative(2)
        g, w = np.polynomial.legendre.leggauss(10)
        edges = np.linspace(0.0, 1.0, n - degree + 1)
        mid, half = 0.5 * (edges[1:, None] + edges[:-1, None]), 0.5 * np.diff(edges)[:, None]
        s = (mid + half * g).ravel()
        self.weights = (half * w).ravel()
        self.b0, self.b2 = self.basis(s), self.basis2(s) / duration**2
        self.fixed = np.concatenate([np.full(k, A0), np.zeros(n - 2 * k), np.full(k, AT)])
        self.phi_start = 0.0 if frame_start == "zero" else self.equilibrium(A0)
        self.phi_target = self.equilibrium(AT)
        self._cache = {}

    def equilibrium(self, alpha):
        def r(phi):
            return -S * np.cos(alpha) - W * np.cos(phi) - self.kk * phi

        return scipy.optimize.brentq(r, -1.0, 1.0, xtol=1e-16)

    def full(self, x):
        c = self.fixed.copy()
        c[self.k : -self.k] = x
        return c

    def loss(self, x):
        """Mean square torque / S^2 and its gradient."""
        c, k = self.full(x), self.k
        a = self.b0 @ c
        m = (J * (self.b2 @ c) + S * np.cos(a)) / S
        dm = (J * self.b2[:, k:-k] - S * np.sin(a)[:, None] * self.b0[:, k:-k]) / S
        return np.sum(self.weights * m**2), 2 * (self.weights * m) @ dm

    def variational(self, x, dense=False):
        """`solve_ivp(DOP853)` of (2b) with the sensitivities of $(\\varphi, \\dot\\varphi)$
        to the free control points `x` (states: phi, phi', d phi / dx, d phi' / dx)."""
        c, k, nf, T = self.full(x), self.k, self.n - 2 * self.k, self.T

        def rhs(t, y):
            u = np.array([t / T])
            b0, b2 = self.basis(u)[0], self.basis2(u)[0] / T**2
            a = b0 @ c
            torque = J * (b2 @ c) + S * np.cos(a)
            d_torque = J * b2[k:-k] - S * np.sin(a) * b0[k:-k]
            phi, phi_dot, sens, sens_dot = y[0], y[1], y[2 : 2 + nf], y[2 + nf :]
            phi_ddot = (-torque - W * np.cos(phi) - self.kk * phi) / J2
            sens_ddot = (-d_torque + W * np.sin(phi) * sens - self.kk * sens) / J2
            return np.concatenate([[phi_dot, phi_ddot], sens_dot, sens_ddot])

        y0 = np.zeros(2 + 2 * nf)
        y0[0] = self.phi_start
        return scipy.integrate.solve_ivp(
            rhs, (0.0, T), y0, method="DOP853", rtol=1e-13, atol=1e-15, dense_output=dense
        )

    def frame(self, x):
        """(phi(T), phi'(T)) and their Jacobian in the free control points."""
        key = np.asarray(x).tobytes()
        if key not in self._cache:
            nf = self.n - 2 * self.k
            y = self.variational(x).y[:, -1]
            self._cache[key] = (y[:2], np.stack([y[2 : 2 + nf], y[2 + nf :]]))
        return self._cache[key]

    def constraint(self, x):
        (phi, phi_dot), jac = self.frame(x)
        value = np.array([(phi - self.phi_target) / self.d, phi_dot / (self.omega * self.d)])
        return value, jac / np.array([[self.d], [self.omega * self.d]])

    def residual_amplitude(self, x):
        return float(np.linalg.norm(self.constraint(x)[0]) * self.d)

    def solve(self, x0):
        done = scipy.optimize.minimize(
            self.loss,
            x0,
            jac=True,
            method="SLSQP",
            constraints=[
                {
                    "type": "eq",
                    "fun": lambda x: self.constraint(x)[0],
                    "jac": lambda x: self.constraint(x)[1],
                }
            ],
            options={"ftol": 1e-13, "maxiter": 500},
        )
        assert done.success, done.message
        return S * np.sqrt(done.fun), done.x


def _quintic_free(space):
    return np.asarray(space.free_part(space.initial_coefficients(A0, AT)))


@pytest.mark.slow
@pytest.mark.parametrize("frame_start", ["zero", "equilibrium"])
def test_residual_constraint_and_gradient_match_dop853(frame_start):
    params = jboom.BoomParameters(stiffness=1e5)
    manoeuvre = jboom.Manoeuvre(A0, AT, 1.0)
    space = jboom.SplineSpace(n_control=20)
    ref = Reference(1e5, 1.0, frame_start)
    settings = jboom.SimulationSettings(fixed_steps=15 * 24)  # 40 per period, on the knots

    def constraint(free):
        motion = space.motion(free, manoeuvre)
        phi, phi_dot, _ = frame_on_grid(params, motion, jnp.ones(1), frame_start, settings)
        return residual_constraint(params, motion(1.0), phi[-1], phi_dot[-1])

    x = _quintic_free(space) + 0.01 * np.sin(np.arange(space.n_free))
    expected, expected_jac = ref.constraint(x)
    value, jac = jax.jit(lambda y: (constraint(y), jax.jacrev(constraint)(y)))(jnp.asarray(x))
    np.testing.assert_allclose(value, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(jac, expected_jac, rtol=0, atol=1e-8 * np.abs(expected_jac).max())


@pytest.mark.heavy
@pytest.mark.parametrize("method", ["augmented_lagrangian", "sqp"])
@pytest.mark.parametrize(("duration", "frame_start"), [(1.0, "zero"), (3.0, "equilibrium")])
def test_zero_residual_optimum_matches_slsqp(duration, frame_start, method):
    """Soft base (c = 1e5), where the end condition binds: the unconstrained optimum leaves
    the frame oscillating with more than 0.05 rad; the constrained optimum has the reference's
    criterion to 1e-7 and (by the reference's own integration) A_res below 1e-9 rad. (The
    other two combinations, measured once, are in docs/constraints.md: the reference's SLSQP
    takes 100-150 iterations of 2-5 s each there.)"""
    params = jboom.BoomParameters(stiffness=1e5)
    manoeuvre = jboom.Manoeuvre(A0, AT, duration)
    space = jboom.SplineSpace(n_control=20)
    ref = Reference(1e5, duration, frame_start)
    free = jboom.optimise_motion(params, manoeuvre, space)
    free_x = np.asarray(space.free_part(free.motion.coefficients))
    assert ref.residual_amplitude(free_x) > 0.05  # the unconstrained optimum violates it

    result = jboom.optimise_motion(
        params,
        manoeuvre,
        space,
        constraints=jboom.MotionConstraints(zero_residual=True, method=method),
        frame_start=frame_start,
    )
    assert bool(result.converged)
    x = np.asarray(space.free_part(result.motion.coefficients))
    assert ref.residual_amplitude(x) <= 1e-9
    assert float(result.violation.residual_amplitude) <= 1e-9
    # SLSQP starts from the unconstrained optimum (from the quintic it ran out of 200
    # iterations at T = 1 s); where it starts does not change the optimum it converges to.
    expected, _ = ref.solve(free_x)
    np.testing.assert_allclose(float(result.criterion), expected, rtol=1e-7)
    assert float(result.criterion) > float(free.criterion) * (1 + 1e-4)


def test_bad_constraint_input():
    with pytest.raises(jboom.ParameterError, match="zero_residual"):
        jboom.MotionConstraints(zero_residual="yes")
    with pytest.raises(jboom.ParameterError, match="frame_start"):
        jboom.optimise_motion(
            constraints=jboom.MotionConstraints(zero_residual=True), frame_start="rest"
        )
    criterion = jboom.WeightedCriterion({"torque": 1.0, "residual": 1.0}, frame_start="zero")
    with pytest.raises(jboom.ParameterError, match="contradicts"):
        jboom.optimise_motion(criterion=criterion, frame_start="equilibrium")
    with pytest.raises(jboom.ParameterError, match="MotionConstraints"):
        jboom.optimise_motion(constraints={"zero_residual": True})


def _slsqp_from_quintic(ref, constraints, maxiter):
    """SLSQP on the reference's loss under `constraints`, from the quintic's control points:
    the optimal criterion (N m) and free control points."""
    space = jboom.SplineSpace(n_control=ref.n)
    done = scipy.optimize.minimize(
        ref.loss,
        _quintic_free(space),
        jac=True,
        method="SLSQP",
        constraints=constraints,
        options={"ftol": 1e-13, "maxiter": maxiter},
    )
    assert done.success, done.message
    return S * np.sqrt(done.fun), done.x


def _slsqp_bounds(ref, n_grid, max_speed=None, max_torque=None):
    """The same bounds on the same grid, from scipy's B-spline, by SLSQP (analytic
    Jacobians)."""
    k, T = ref.k, ref.T
    s = np.linspace(0.0, 1.0, n_grid)
    b0, b1 = ref.basis(s), ref.basis.derivative(1)(s) / T
    b2 = ref.basis2(s) / T**2
    constraints = []
    if max_speed is not None:
        for sign in (1.0, -1.0):
            constraints.append(
                {
                    "type": "ineq",
                    "fun": lambda x, sg=sign: 1.0 - sg * (b1 @ ref.full(x)) / max_speed,
                    "jac": lambda x, sg=sign: -sg * b1[:, k:-k] / max_speed,
                }
            )
    if max_torque is not None:

        def torque(x):
            c = ref.full(x)
            a = b0 @ c
            value = J * (b2 @ c) + S * np.cos(a)
            return value, J * b2[:, k:-k] - S * np.sin(a)[:, None] * b0[:, k:-k]

        for sign in (1.0, -1.0):
            constraints.append(
                {
                    "type": "ineq",
                    "fun": lambda x, sg=sign: 1.0 - sg * torque(x)[0] / max_torque,
                    "jac": lambda x, sg=sign: -sg * torque(x)[1] / max_torque,
                }
            )
    return _slsqp_from_quintic(ref, constraints, maxiter=500)


@pytest.mark.slow
@pytest.mark.parametrize(
    "bounds", [{"max_speed": np.deg2rad(50.0)}, {"max_torque": 84000.0}], ids=["speed", "torque"]
)
def test_speed_and_torque_bounds_match_slsqp(bounds):
    """Paper values, T = 1 s (unconstrained peaks: 58.8 deg/s, 104489 N m): each bound binds."""
    params, manoeuvre = jboom.BoomParameters(), jboom.Manoeuvre(A0, AT, 1.0)
    space = jboom.SplineSpace(n_control=20)
    free = jboom.optimise_motion(params, manoeuvre, space)
    result = jboom.optimise_motion(
        params, manoeuvre, space, constraints=jboom.MotionConstraints(**bounds)
    )
    assert bool(result.converged)
    expected, _ = _slsqp_bounds(Reference(5e5, 1.0, "zero"), 201, **bounds)
    np.testing.assert_allclose(float(result.criterion), expected, rtol=1e-7)
    assert float(result.criterion) > float(free.criterion) * (1 + 1e-4)
    t = np.linspace(0.0, 1.0, 20001)
    motion = result.motion
    if "max_speed" in bounds:
        peak, bound = np.max(np.abs(np.asarray(motion(t, 1)))), bounds["max_speed"]
    else:
        torque = jboom.boom_torque(params, motion(t), motion(t, 2))
        peak, bound = np.max(np.abs(np.asarray(torque))), bounds["max_torque"]
    assert bound * (1 - 1e-6) <= peak <= bound * (1 + 1e-4)  # binds; between-grid excess small


A1, A2 = 0.5, 1.0  # the default mounts (m)


def _slsqp_rod_force_bound(ref, n_grid, max_rod_force):
    """The rod-force bound |F1(t_i)| <= F on the same grid by SLSQP, F1 from eq. (3) with
    psi = alpha - phi, phi and its sensitivities to the free control points from the DOP853
    variational equations (dense output at rtol 1e-13): nothing of jboom's numerics."""
    k, T, nf = ref.k, ref.T, ref.n - 2 * ref.k
    s = np.linspace(0.0, 1.0, n_grid)
    b0, b2 = ref.basis(s), ref.basis2(s) / T**2
    cache = {}

    def force(x):
        key = np.asarray(x).tobytes()
        if key in cache:
            return cache[key]
        c = ref.full(x)
        y = ref.variational(x, dense=True).sol(s * T)
        phi, d_phi = y[0], y[2 : 2 + nf].T
        a = b0 @ c
        torque = J * (b2 @ c) + S * np.cos(a)
        d_torque = J * b2[:, k:-k] - S * np.sin(a)[:, None] * b0[:, k:-k]
        psi = a - phi
        d_psi = b0[:, k:-k] - d_phi
        length = np.sqrt(A1**2 + A2**2 - 2 * A1 * A2 * np.cos(psi))
        g = length / (A1 * A2 * np.sin(psi))
        dg = (A1 * A2 * np.sin(psi) / length) / (A1 * A2 * np.sin(psi)) - g / np.tan(psi)
        value = torque * g
        jac = d_torque * g[:, None] + (torque * dg)[:, None] * d_psi
        cache[key] = (value, jac)
        return value, jac

    constraints = [
        {
            "type": "ineq",
            "fun": lambda x, sg=sign: 1.0 - sg * force(x)[0] / max_rod_force,
            "jac": lambda x, sg=sign: -sg * force(x)[1] / max_rod_force,
        }
        for sign in (1.0, -1.0)
    ]
    return _slsqp_from_quintic(ref, constraints, maxiter=300)


@pytest.mark.heavy
def test_rod_force_bound_matches_slsqp():
    """Paper values, T = 1 s, 12 control points, the frame from phi = 0: a rod-force bound
    10 % under the unconstrained optimum's peak binds, and jboom's constrained optimum (PHR
    augmented Lagrangian through the diffrax simulation) agrees with SLSQP's."""
    params, manoeuvre = jboom.BoomParameters(), jboom.Manoeuvre(A0, AT, 1.0)
    space = jboom.SplineSpace(n_control=12)
    free = jboom.optimise_motion(params, manoeuvre, space)
    t = jnp.linspace(0.0, 1.0, 201)
    phi, _, _ = frame_on_grid(params, free.motion, t, "zero", jboom.SimulationSettings())
    peak = float(
        jnp.max(
            jnp.abs(
                jboom.rod_force(
                    params,
                    jboom.boom_torque(params, free.motion(t), free.motion(t, 2)),
                    free.motion(t) - phi,
                )
            )
        )
    )
    bound = 0.9 * peak
    result = jboom.optimise_motion(
        params, manoeuvre, space, constraints=jboom.MotionConstraints(max_rod_force=bound)
    )
    assert bool(result.converged)
    expected, _ = _slsqp_rod_force_bound(Reference(5e5, 1.0, "zero", n=12), 201, bound)
    assert float(result.criterion) > float(free.criterion) * (1 + 1e-4)  # the bound binds
    np.testing.assert_allclose(float(result.criterion), expected, rtol=1e-7)
