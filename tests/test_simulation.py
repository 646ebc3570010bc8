"""Tests of the boom-angle-mode simulation (paper eqs. 1-4 with diffrax) against an independent
scipy reference: eq. (2b) driven by -M(t), with M(t) from eq. (4) on a scipy BSpline built from
the same control points, integrated by solve_ivp's DOP853 at tight tolerances."""

import functools
import math

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import BSpline
from scipy.optimize import brentq

import jboom
from jboom._motion.bspline import clamped_knots
from jboom._simulation.frame import integrate_frame

# The paper's values, written out independently of jboom's defaults.
M1, M2, M, L1, L2, G, C, ARM, PHI0 = 300.0, 100.0, 900.0, 4.0, 2.0, 9.81, 5e5, 2.0, 0.0
J1 = M1 * L1**2 / 3
J2 = M2 * L2**2 / 3
J = J1 + M * L1**2
S = (M + M1 / 2) * G * L1
W = M2 * G * ARM
A1, A2 = 0.5, 1.0

N_CONTROL = 12
DEGREE = 5
N_SAVE = 201
SPACE = jboom.SplineSpace(n_control=N_CONTROL, degree=DEGREE)
ALPHA0, ALPHAT = np.deg2rad(45.0), np.deg2rad(85.0)


# --------------------------------------------------------------------------------------------
# Independent references


def reference_equilibrium(alpha, c=C):
    k = c * L2**2
    return brentq(
        lambda phi: -S * math.cos(alpha) - W * math.cos(phi) - k * (phi - PHI0),
        -10.0,
        10.0,
        xtol=1e-16,
        rtol=4 * np.finfo(float).eps,
        maxiter=500,
    )


def reference_spline(coefficients, duration):
    """alpha(t), alpha'(t), alpha''(t) from scipy's BSpline on [0, 1], time normalised by T."""
    coefficients = np.asarray(coefficients, dtype=float)
    knots = clamped_knots(len(coefficients), DEGREE)
    spline = BSpline(knots, coefficients, DEGREE)
    d1, d2 = spline.derivative(1), spline.derivative(2)

    def alpha(t):
        return spline(t / duration)

    def alpha_dot(t):
        return d1(t / duration) / duration

    def alpha_ddot(t):
        return d2(t / duration) / duration**2

    return alpha, alpha_dot, alpha_ddot


def reference_frame(coefficients, duration, frame_start, ts, c=C):
    """(phi, phi_dot) on `ts` from eq. (2b) driven by -M(t), M from eq. (4)."""
    alpha, _, alpha_ddot = reference_spline(coefficients, duration)
    k = c * L2**2

    def rhs(t, y):
        torque = J * alpha_ddot(t) + S * math.cos(alpha(t))
        return [y[1], (-torque - W * math.cos(y[0]) - k * (y[0] - PHI0)) / J2]

    phi_start = PHI0 if frame_start == "zero" else reference_equilibrium(coefficients[0], c)
    sol = solve_ivp(
        rhs,
        (0.0, duration),
        [phi_start, 0.0],
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        t_eval=ts,
    )
    assert sol.success
    return sol.y[0], sol.y[1]


# --------------------------------------------------------------------------------------------
# Jitted helpers, compiled once per static configuration and reused


@functools.partial(jax.jit, static_argnames=("frame_start",))
def _simulate(params, motion, frame_start):
    return jboom.simulate(params, motion, frame_start=frame_start, n_save=N_SAVE)


@jax.jit
def _phi_end(stiffness, motion):
    params = jboom.BoomParameters(stiffness=stiffness)
    return jboom.simulate(params, motion, frame_start="zero", n_save=N_SAVE).phi[-1]


_grad_phi_end = jax.jit(jax.grad(_phi_end))


@jax.jit
def _simulate_batch(stiffnesses, motion):
    def one(c):
        sim = jboom.simulate(jboom.BoomParameters(stiffness=c), motion, n_save=N_SAVE)
        return sim.phi, sim.phi_dot

    return jax.vmap(one)(stiffnesses)


@jax.jit
def _hold(params, torque, phi_start, ts):
    """The frame under a constant torque, via integrate_frame."""
    sol = integrate_frame(
        params,
        lambda t: torque,
        (phi_start, jnp.zeros_like(phi_start)),
        ts[0],
        ts[-1],
        ts,
    )
    return sol.ys, sol.result == diffrax.RESULTS.successful


def random_free(seed):
    rng = np.random.default_rng(seed)
    base = np.sort(rng.uniform(0.0, 1.0, SPACE.n_free))
    return ALPHA0 + (ALPHAT - ALPHA0) * base + rng.normal(0.0, 0.05, SPACE.n_free)


def make_motion(kind, duration):
    manoeuvre = jboom.Manoeuvre(ALPHA0, ALPHAT, duration)
    if kind == "quintic":
        coefficients = SPACE.initial_coefficients(manoeuvre.alpha_start, manoeuvre.alpha_end)
        free = SPACE.free_part(coefficients)
    else:
        free = jnp.asarray(random_free(int(kind.removeprefix("random"))))
    return SPACE.motion(free, manoeuvre)


# --------------------------------------------------------------------------------------------
# Simulation against scipy


@pytest.mark.parametrize("frame_start", ["zero", "equilibrium"])
@pytest.mark.parametrize("duration", [1.0, 3.0])
@pytest.mark.parametrize("kind", ["quintic", "random7", "random11"])
def test_simulate_matches_scipy(kind, duration, frame_start):
    params = jboom.BoomParameters()
    motion = make_motion(kind, duration)
    sim = _simulate(params, motion, frame_start)
    jboom.check_simulation(sim)
    ts = np.linspace(0.0, duration, N_SAVE)
    np.testing.assert_allclose(np.asarray(sim.t), ts, rtol=0, atol=1e-14)
    coefficients = np.asarray(motion.coefficients)
    phi_ref, phi_dot_ref = reference_frame(coefficients, duration, frame_start, ts)

    err_phi = np.max(np.abs(np.asarray(sim.phi) - phi_ref)) / np.max(np.abs(phi_ref))
    err_dot = np.max(np.abs(np.asarray(sim.phi_dot) - phi_dot_ref)) / np.max(np.abs(phi_dot_ref))
    assert err_phi < 1e-6, err_phi
    assert err_dot < 1e-6, err_dot

    # boom motion and torque, eq. (4), on the scipy spline
    alpha, alpha_dot, alpha_ddot = reference_spline(coefficients, duration)
    np.testing.assert_allclose(np.asarray(sim.alpha), alpha(ts), rtol=0, atol=1e-13)
    np.testing.assert_allclose(np.asarray(sim.alpha_dot), alpha_dot(ts), rtol=0, atol=1e-11)
    np.testing.assert_allclose(np.asarray(sim.alpha_ddot), alpha_ddot(ts), rtol=0, atol=1e-9)
    torque_ref = J * alpha_ddot(ts) + S * np.cos(alpha(ts))
    np.testing.assert_allclose(
        np.asarray(sim.torque), torque_ref, rtol=0, atol=1e-10 * np.max(np.abs(torque_ref))
    )
    # initial state
    phi_start = PHI0 if frame_start == "zero" else reference_equilibrium(ALPHA0)
    assert abs(float(sim.phi[0]) - phi_start) < 1e-13
    assert float(sim.phi_dot[0]) == 0.0
    # the frame really oscillates (the comparison is not vacuous)
    assert np.max(np.abs(phi_ref)) > 1e-3


def test_kinematics_and_rod_force_on_the_grid():
    params = jboom.BoomParameters()
    duration = 1.0
    motion = make_motion("quintic", duration)
    sim = _simulate(params, motion, "equilibrium")
    ts = np.asarray(sim.t)
    alpha, _, alpha_ddot = reference_spline(np.asarray(motion.coefficients), duration)
    phi = np.asarray(sim.phi)
    # eq. (1): psi = alpha - phi
    psi_ref = alpha(ts) - phi
    np.testing.assert_allclose(np.asarray(sim.psi), psi_ref, rtol=0, atol=1e-13)
    # eq. (3) with the torque of eq. (4)
    torque_ref = J * alpha_ddot(ts) + S * np.cos(alpha(ts))
    length = np.sqrt(A1**2 + A2**2 - 2 * A1 * A2 * np.cos(psi_ref))
    force_ref = torque_ref * length / (A1 * A2 * np.sin(psi_ref))
    np.testing.assert_allclose(np.asarray(sim.rod_force), force_ref, rtol=1e-9, atol=0)
    assert np.max(np.abs(force_ref)) > 1e4
    jboom.check_geometry(params, sim.psi, sim.t)


# --------------------------------------------------------------------------------------------
# Conservation, fixed point


def reference_energy(phi, phi_dot):
    return 0.5 * J2 * phi_dot**2 + W * np.sin(phi) + 0.5 * C * L2**2 * (phi - PHI0) ** 2


@pytest.mark.slow
def test_undriven_frame_conserves_energy():
    params = jboom.BoomParameters()
    ts = jnp.linspace(0.0, 2.0, 401)
    e0 = reference_energy(0.05, 0.0)
    tight = jboom.SimulationSettings(rtol=1e-13, atol=1e-15)
    sol = integrate_frame(
        params, torque_fn=lambda t: 0.0, y0=(0.05, 0.0), t0=0.0, t1=2.0, ts=ts, settings=tight
    )
    assert bool(sol.result == diffrax.RESULTS.successful)
    phi, phi_dot = (np.asarray(x) for x in sol.ys)
    energy = np.asarray(jboom.frame_energy(params, sol.ys[0], sol.ys[1]))
    np.testing.assert_allclose(energy, reference_energy(phi, phi_dot), rtol=1e-13)
    drift = np.max(np.abs(energy - e0)) / abs(e0)
    assert drift < 1e-9, drift
    # the frame oscillates through many periods (about 19.5 Hz) over the 2 s
    crossings = np.sum(np.diff(np.sign(phi_dot)) != 0)
    assert crossings > 60
    # Default settings (rtol=1e-10): the drift on the saved grid is about 1.5e-8, dominated by
    # Dopri8's dense-output interpolation onto `ts` (about 1.3e-9 at the solver's own steps).
    (phi_d, phi_dot_d), ok = _hold(params, 0.0, jnp.asarray(0.05), ts)
    assert bool(ok)
    drift_default = np.max(np.abs(reference_energy(np.asarray(phi_d), np.asarray(phi_dot_d)) - e0))
    assert drift_default / abs(e0) < 1e-7, drift_default / abs(e0)


@pytest.mark.parametrize("alpha_deg", [45.0, 85.0])
def test_static_equilibrium_is_a_fixed_point(alpha_deg):
    params = jboom.BoomParameters()
    alpha = np.deg2rad(alpha_deg)
    phi_eq = reference_equilibrium(alpha)
    ts = jnp.linspace(0.0, 1.0, 401)
    (phi, phi_dot), ok = _hold(params, S * math.cos(alpha), jnp.asarray(phi_eq), ts)
    assert bool(ok)
    assert np.max(np.abs(np.asarray(phi) - phi_eq)) < 1e-12
    assert np.max(np.abs(np.asarray(phi_dot))) < 1e-9
    # the same through simulate: a boom held still at alpha, frame started at equilibrium
    still = jboom.BoomMotion(jnp.full(N_CONTROL, alpha), jnp.asarray(1.0, dtype=float), DEGREE)
    sim = _simulate(params, still, "equilibrium")
    jboom.check_simulation(sim)
    assert np.max(np.abs(np.asarray(sim.phi) - phi_eq)) < 1e-12
    np.testing.assert_allclose(np.asarray(sim.torque), S * math.cos(alpha), rtol=1e-14)


@pytest.mark.slow
def test_step_limit_is_reported():
    params = jboom.BoomParameters()
    settings = jboom.SimulationSettings(max_steps=10)
    sim = jboom.simulate(params, make_motion("quintic", 1.0), n_save=11, settings=settings)
    with pytest.raises(jboom.SimulationError, match="max_steps"):
        jboom.check_simulation(sim, settings)


# --------------------------------------------------------------------------------------------
# Differentiation and batching


@pytest.mark.slow
def test_gradient_in_stiffness_matches_finite_difference_of_scipy():
    duration = 1.0
    motion = make_motion("quintic", duration)
    grad = float(_grad_phi_end(jnp.asarray(C), motion))
    coefficients = np.asarray(motion.coefficients)
    # central difference: truncation error ~ 2e-8 relative at h = 1e-5 c (4.5e-6 at 1e-4 c)
    h = 1e-5 * C
    ts = np.array([0.0, duration])
    plus = reference_frame(coefficients, duration, "zero", ts, c=C + h)[0][-1]
    minus = reference_frame(coefficients, duration, "zero", ts, c=C - h)[0][-1]
    fd = (plus - minus) / (2 * h)
    assert grad == pytest.approx(fd, rel=1e-5)
    assert abs(fd) > 1e-10


@pytest.mark.slow
def test_vmap_over_stiffness_equals_separate_calls():
    stiffnesses = jnp.array([2e5, 5e5, 1e6])
    motion = make_motion("quintic", 1.0)
    phi_b, phi_dot_b = _simulate_batch(stiffnesses, motion)
    for i, c in enumerate(stiffnesses):
        sim = _simulate(jboom.BoomParameters(stiffness=c), motion, "zero")
        phi, phi_dot = np.asarray(sim.phi), np.asarray(sim.phi_dot)
        np.testing.assert_allclose(
            np.asarray(phi_b[i]), phi, rtol=0, atol=1e-10 * np.max(np.abs(phi))
        )
        np.testing.assert_allclose(
            np.asarray(phi_dot_b[i]), phi_dot, rtol=0, atol=1e-10 * np.max(np.abs(phi_dot))
        )
    # the lanes differ (different stiffness, different oscillation)
    assert np.max(np.abs(np.asarray(phi_b[0] - phi_b[2]))) > 1e-3
