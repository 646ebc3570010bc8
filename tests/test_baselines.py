"""Baseline motions against independent numpy formulas, scipy quadrature and solve_ivp: the
polynomials, the shaped motions, their criteria and the zero residual vibration of ZV/ZVD."""

import numpy as np
import pytest
import scipy.integrate

import jboom
from jboom._criteria.criteria import mean_square_torque, mean_square_torque_rate, residual_amplitude
from jboom._motion.baselines import BASELINES, baseline_motion, input_shaped_motion
from jboom._simulation.frame import simulate

PAPER = jboom.BoomParameters()
A0, AT = np.deg2rad(45.0), np.deg2rad(85.0)
J, S = 1600.0 + 900.0 * 16.0, (900.0 + 150.0) * 9.81 * 4.0  # paper values, by hand
J2, K = 100.0 * 4.0 / 3.0, 5e5 * 4.0
OMEGA = np.sqrt(K / J2)
SHAPES = {  # (times in half periods, amplitudes), Singer & Seering, undamped
    "cubic": ((0.0,), (1.0,)),
    "quintic": ((0.0,), (1.0,)),
    "zv": ((0.0, 1.0), (0.5, 0.5)),
    "zvd": ((0.0, 1.0, 2.0), (0.25, 0.5, 0.25)),
}


def _reference(name, T):
    """Independent numpy version: (alpha(t), alpha''(t)) as functions."""
    halves, amps = SHAPES[name]
    times = np.asarray(halves) * np.pi / OMEGA
    base = T - times[-1]
    if name == "cubic":
        p, p2 = (lambda u: 3 * u**2 - 2 * u**3), (lambda u: 6 - 12 * u)
    else:
        p, p2 = (
            (lambda u: 10 * u**3 - 15 * u**4 + 6 * u**5),
            (lambda u: 60 * u - 180 * u**2 + 120 * u**3),
        )

    def alpha(t):
        u = np.clip((np.asarray(t)[..., None] - times) / base, 0.0, 1.0)
        return A0 + (AT - A0) * np.sum(np.asarray(amps) * p(u), axis=-1)

    def alpha_ddot(t):
        u = (np.asarray(t)[..., None] - times) / base
        inside = (u > 0) & (u < 1)
        return (
            (AT - A0) * np.sum(np.asarray(amps) * np.where(inside, p2(u), 0.0), axis=-1) / base**2
        )

    return alpha, alpha_ddot


@pytest.mark.parametrize("name", BASELINES)
@pytest.mark.parametrize("T", [1.0, 3.0])
def test_motion_matches_the_formula_and_its_derivatives(name, T):
    motion = baseline_motion(name, PAPER, jboom.Manoeuvre(A0, AT, T))
    alpha, alpha_ddot = _reference(name, T)
    t = np.linspace(0.0, T, 1001)[1:-1] + 1e-4  # off the breakpoints
    np.testing.assert_allclose(np.asarray(motion(t)), alpha(t), rtol=0, atol=1e-13)
    np.testing.assert_allclose(np.asarray(motion(t, 2)), alpha_ddot(t), rtol=0, atol=1e-9)
    h = 1e-5
    fd = (alpha(t + h) - alpha(t - h)) / (2 * h)
    np.testing.assert_allclose(np.asarray(motion(t, 1)), fd, rtol=0, atol=1e-7)
    assert float(motion(0.0)) == A0 and float(motion(T)) == pytest.approx(AT, abs=1e-15)
    assert abs(float(motion(0.0, 1))) < 1e-15 and abs(float(motion(T, 1))) < 1e-15  # round-off


@pytest.mark.parametrize("name", BASELINES)
def test_criteria_match_scipy_quadrature(name):
    T = 1.0
    motion = baseline_motion(name, PAPER, jboom.Manoeuvre(A0, AT, T))
    alpha, alpha_ddot = _reference(name, T)
    breaks = np.sort(np.r_[0.0, T, np.asarray(motion.times), np.asarray(motion.times) + T])
    breaks = breaks[breaks <= T]

    def torque_square(t):
        return float((J * alpha_ddot(t) + S * np.cos(alpha(t))) ** 2)

    expected = sum(
        scipy.integrate.quad(torque_square, a, b, epsabs=0, epsrel=1e-13)[0]
        for a, b in zip(breaks[:-1], breaks[1:], strict=True)
    )
    got = float(mean_square_torque(PAPER, motion)) * T
    assert got == pytest.approx(expected, rel=1e-11)
    assert np.isfinite(float(mean_square_torque_rate(PAPER, motion)))


def _linear_residual(name, T):
    """Residual amplitude (rad) of the linearised frame J2 x'' + K x = -J alpha''(t), from rest,
    by solve_ivp (DOP853), and by the closed form |int J alpha'' e^{i w t} dt| / (J2 w)."""
    alpha, alpha_ddot = _reference(name, T)
    sol = scipy.integrate.solve_ivp(
        lambda t, y: [y[1], (-J * alpha_ddot(t) - K * y[0]) / J2],
        (0.0, T),
        [0.0, 0.0],
        method="DOP853",
        rtol=1e-12,
        atol=1e-16,
        max_step=1e-3,
    )
    x, v = sol.y[:, -1]
    simulated = np.hypot(x, v / OMEGA)
    grid = np.linspace(0.0, T, 400_001)
    f = J * alpha_ddot(grid) * np.exp(1j * OMEGA * grid)
    closed = abs(scipy.integrate.trapezoid(f, grid)) / (J2 * OMEGA)
    return simulated, closed


@pytest.mark.parametrize("T", [1.0, 3.0])
def test_zv_and_zvd_leave_no_residual_vibration_on_the_linearised_frame(T):
    quintic, quintic_closed = _linear_residual("quintic", T)
    assert quintic == pytest.approx(quintic_closed, rel=1e-6)
    for name in ("zv", "zvd"):
        simulated, closed = _linear_residual(name, T)
        assert simulated < 1e-7 * quintic
        assert closed < 1e-7 * quintic


@pytest.mark.slow
def test_full_model_residual_of_shaped_motions_is_small():
    """On the nonlinear model (gravity S cos a in the torque) the shapers leave a small
    residual: measured 1.7e-6 deg (ZV) vs 0.31 deg (quintic) for T = 1 s."""
    manoeuvre = jboom.Manoeuvre(A0, AT, 1.0)
    amplitudes = {}
    for name in ("quintic", "zv", "zvd"):
        motion = baseline_motion(name, PAPER, manoeuvre)
        sim = simulate(PAPER, motion, frame_start="equilibrium", n_save=3)
        amplitudes[name] = float(
            residual_amplitude(PAPER, motion(1.0), sim.phi[-1], sim.phi_dot[-1])
        )
    assert amplitudes["zv"] < 1e-4 * amplitudes["quintic"]
    assert amplitudes["zvd"] < 1e-4 * amplitudes["quintic"]


def test_bad_baselines_are_refused():
    with pytest.raises(jboom.ParameterError, match="shaper lasts"):
        input_shaped_motion(PAPER, jboom.Manoeuvre(A0, AT, 0.04), "zvd")
    with pytest.raises(jboom.ParameterError, match="unknown baseline"):
        baseline_motion("trapezoid", PAPER, jboom.Manoeuvre())
    with pytest.raises(jboom.ParameterError, match="shaper must be"):
        input_shaped_motion(PAPER, jboom.Manoeuvre(), "ei")
