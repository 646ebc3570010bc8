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
from jboom._criteria.constraints import frame_on_grid, residual_constraint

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
    free = jboom.optimize_motion(params, manoeuvre, space)
    free_x = np.asarray(space.free_part(free.motion.coefficients))
    assert ref.residual_amplitude(free_x) > 0.05  # the unconstrained optimum violates it

    result = jboom.optimize_motion(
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
        jboom.optimize_motion(
            constraints=jboom.MotionConstraints(zero_residual=True), frame_start="rest"
        )
    criterion = jboom.WeightedCriterion({"torque": 1.0, "residual": 1.0}, frame_start="zero")
    with pytest.raises(jboom.ParameterError, match="contradicts"):
        jboom.optimize_motion(criterion=criterion, frame_start="equilibrium")
    with pytest.raises(jboom.ParameterError, match="MotionConstraints"):
        jboom.optimize_motion(constraints={"zero_residual": True})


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
    if done.status == 8:
        # SLSQP's line search can stall at the round-off of its ftol ("positive directional
        # derivative") next to the optimum; scipy's trust-region interior-point method then
        # finishes the solve from there, to its own first-order optimality test.
        done = scipy.optimize.minimize(
            ref.loss,
            done.x,
            jac=True,
            method="trust-constr",
            constraints=constraints,
            options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 2000},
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
    free = jboom.optimize_motion(params, manoeuvre, space)
    result = jboom.optimize_motion(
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
    free = jboom.optimize_motion(params, manoeuvre, space)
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
    result = jboom.optimize_motion(
        params, manoeuvre, space, constraints=jboom.MotionConstraints(max_rod_force=bound)
    )
    assert bool(result.converged)
    expected, _ = _slsqp_rod_force_bound(Reference(5e5, 1.0, "zero", n=12), 201, bound)
    assert float(result.criterion) > float(free.criterion) * (1 + 1e-4)  # the bound binds
    np.testing.assert_allclose(float(result.criterion), expected, rtol=1e-7)


@pytest.mark.slow
def test_monotone_zero_residual_long_move_satisfies_kkt_of_the_reference():
    """Long move (T = 5 s, paper values), monotone and ending without residual vibration, by
    the default method (SQP, started from the free optimum projected onto the monotone set).
    Without monotone the optimum overshoots 85 deg; with it the motion never passes it, and the
    reference certifies the optimum: the frame's end condition holds by DOP853 and the
    Karush-Kuhn-Tucker conditions hold with the reference's gradient and constraint Jacobian,
    multipliers $\\mu \\ge 0$ on the active increments (non-negative least squares)."""
    params, duration, n = jboom.BoomParameters(), 5.0, 30
    manoeuvre = jboom.Manoeuvre(A0, AT, duration)
    constraints = jboom.MotionConstraints(zero_residual=True)
    space = jboom.SplineSpace(n_control=n, monotone=True)
    free = jboom.optimize_motion(params, manoeuvre, jboom.SplineSpace(n_control=n))
    result = jboom.optimize_motion(params, manoeuvre, space, constraints=constraints)
    assert constraints.resolved_method(jboom.RMSTorque()) == "sqp"
    assert bool(result.converged)
    assert np.max(np.asarray(free.motion.coefficients)) > AT + np.deg2rad(1.0)
    c = np.asarray(result.motion.coefficients)
    increments = np.diff(c[1:-1])  # from c_{k-1} = alpha_0 to c_{n-k} = alpha_T
    assert np.all(increments >= 0.0)
    active = increments <= 1e-12 * (AT - A0)
    assert 1 <= active.sum() < increments.size  # the monotone constraint binds

    ref = Reference(float(params.stiffness), duration, "zero", n=n)
    x = c[2:-2]
    value, jac = ref.constraint(x)
    assert ref.residual_amplitude(x) <= 1e-9
    _, grad = ref.loss(x)
    m = x.size
    d_increments = np.eye(m + 1, m) - np.eye(m + 1, m, k=-1)  # d increments / d x
    # grad + jac^T lambda - D_active^T mu = 0 over (lambda free, mu >= 0)
    system = np.concatenate([jac.T, -d_increments[active].T], axis=1)
    lower = np.concatenate([np.full(2, -np.inf), np.zeros(active.sum())])
    fit = scipy.optimize.lsq_linear(system, -grad, bounds=(lower, np.inf), tol=1e-15)
    assert np.linalg.norm(system @ fit.x + grad) <= 1e-6 * np.linalg.norm(grad)
    assert np.all(fit.x[2:] > 0)  # strict complementarity on every active increment


@pytest.mark.slow
def test_vmapped_bounded_solve_over_stiffness():
    """`solve_motion` with a torque bound and the zero-residual condition (the augmented
    Lagrangian: `"auto"` takes it once a bound is set) vmapped over three stiffness values,
    T = 1 s. In every lane the bound binds and holds, checked on a fine grid by scipy's
    B-spline and the torque written from eq. (4); the frame ends at rest in equilibrium by the
    reference's DOP853 integration; and the lane equals its own single solve."""
    stiffness = np.array([1e5, 3e5, 1e6])
    bound = 84000.0  # the free optimum's peak |M| is 104489 N m
    space = jboom.SplineSpace(n_control=20)
    manoeuvre = jboom.Manoeuvre(A0, AT, 1.0)
    steps = jboom.fixed_steps_for(jboom.BoomParameters(stiffness=stiffness), 1.0, 40)
    steps = space.n_intervals * -(-steps // space.n_intervals)
    constraints = jboom.MotionConstraints(
        zero_residual=True,
        max_torque=bound,
        simulation=jboom.SimulationSettings(fixed_steps=steps),
    )
    assert constraints.resolved_method(jboom.RMSTorque()) == "augmented_lagrangian"

    def solve(params):
        return jboom.solve_motion(params, manoeuvre, space, constraints=constraints)

    batch = jboom.broadcast_batch(jboom.BoomParameters(stiffness=stiffness))
    batched = jax.jit(jax.vmap(solve))(batch)
    single = jax.jit(solve)

    def peak_torque(ref, coefficients, n):
        s = np.linspace(0.0, 1.0, n)
        a, a2 = ref.basis(s) @ coefficients, ref.basis2(s) @ coefficients
        return np.max(np.abs(J * a2 + S * np.cos(a)))

    for lane, c in enumerate(stiffness):
        assert bool(batched.converged[lane])
        coefficients = np.asarray(batched.motion.coefficients[lane])
        ref = Reference(c, 1.0, "zero")
        assert ref.residual_amplitude(coefficients[2:-2]) <= 1e-9
        # The bound binds and holds on the constraint grid, where it is imposed ...
        on_grid = peak_torque(ref, coefficients, constraints.n_grid)
        assert bound * (1 - 1e-6) <= on_grid <= bound * (1 + 1e-9)
        # ... and between its points |M| exceeds it a little (measured: up to 98 N m, 0.12 %).
        assert peak_torque(ref, coefficients, 20001) <= bound * 1.005
        alone = single(jboom.BoomParameters(stiffness=c))
        np.testing.assert_allclose(
            float(batched.criterion[lane]), float(alone.criterion), rtol=1e-10
        )
