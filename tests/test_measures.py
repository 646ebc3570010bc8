"""`jboom.measure` against an independent scipy reference: DOP853 at rtol 1e-12 with dense
output, extremes by root finding on the rates (brentq), RMS values by Gauss-Legendre."""

import math

import jax.numpy as jnp
import numpy as np
import pytest
from scipy_frame import A0, A1, A2, AT, dense, extremes, mean, turning_values

import jboom

PAPER = jboom.BoomParameters()
SPACE = jboom.SplineSpace(n_control=14)
ANGLE = math.radians(1e-4)  # 1e-4 deg
RELATIVE = 1e-6


def _motion(T):
    """A spline motion of the paper's manoeuvre that overshoots and reverses a little."""
    free = SPACE.free_part(SPACE.initial_coefficients(A0, AT))
    free = free + 0.03 * jnp.sin(1.7 * jnp.arange(SPACE.n_free))
    return SPACE.motion(free, jboom.Manoeuvre(A0, AT, T))


def _expected(motion, frame_start):
    d = dense(motion, 5e5, frame_start)
    T = d.T

    def length(q):
        return np.sqrt(A1**2 + A2**2 - 2 * A1 * A2 * np.cos(q))

    alpha = extremes(d.alpha, lambda t: d.alpha(t, 1), T)
    phi = extremes(d.phi, d.phi_dot, T)
    psi = extremes(d.psi, lambda t: d.alpha(t, 1) - d.phi_dot(t), T)
    torque = extremes(d.torque, d.torque_rate, T)
    rate = extremes(d.torque_rate, None, T)
    force = extremes(d.rod_force, None, T)
    deflection = extremes(d.deflection, None, T)
    forward = np.sign(d.psi(T) - d.psi(0.0)) * turning_values(
        d.psi, lambda t: d.alpha(t, 1) - d.phi_dot(t), T
    )
    phi_t, phi_dot_t = d.end

    def psi_dot(t):
        return d.alpha(t, 1) - d.phi_dot(t)

    speed = extremes(lambda t: A1 * A2 * np.sin(d.psi(t)) * psi_dot(t) / length(d.psi(t)), None, T)
    power = extremes(lambda t: d.torque(t) * psi_dot(t), None, T)
    return {
        "peak_stroke_speed": max(-speed[0], speed[1]),
        "peak_power": max(-power[0], power[1]),
        "rms_torque": math.sqrt(mean(lambda t: d.torque(t) ** 2, T)),
        "peak_torque": max(-torque[0], torque[1]),
        "torque_min": torque[0],
        "torque_max": torque[1],
        "rms_torque_rate": math.sqrt(mean(lambda t: d.torque_rate(t) ** 2, T)),
        "peak_torque_rate": max(-rate[0], rate[1]),
        "overshoot": max(alpha[1] - AT, A0 - alpha[0], 0.0),
        "deflection_rms": math.sqrt(mean(lambda t: d.deflection(t) ** 2, T)),
        "deflection_max": max(-deflection[0], deflection[1]),
        "residual_amplitude": math.hypot(phi_t - d.phi_eq(AT), phi_dot_t / d.omega),
        "sin_psi_min": min(math.sin(psi[0]), math.sin(psi[1])),  # psi stays in (0, pi)
        "length_min": length(psi[0]),
        "length_max": length(psi[1]),
        "rod_force_min": force[0],
        "rod_force_max": force[1],
        "peak_rod_force": max(-force[0], force[1]),
        "rms_rod_force": math.sqrt(mean(lambda t: d.rod_force(t) ** 2, T)),
        # angles (rad): to 1e-4 deg
        "alpha_min": alpha[0],
        "alpha_max": alpha[1],
        "phi_min": phi[0],
        "phi_max": phi[1],
        "psi_min": psi[0],
        "psi_max": psi[1],
        "psi_reversal": float(np.max(np.maximum.accumulate(forward) - forward)),
    }


ANGLES = (
    "alpha_min",
    "alpha_max",
    "phi_min",
    "phi_max",
    "psi_min",
    "psi_max",
    "overshoot",
    "psi_reversal",
)


SLOW = pytest.mark.slow  # a few seconds each: a simulation compiled per grid and frame start


@pytest.mark.parametrize(
    "T,frame_start",
    [
        (1.0, "zero"),
        pytest.param(1.0, "equilibrium", marks=SLOW),
        pytest.param(3.0, "zero", marks=SLOW),
        pytest.param(3.0, "equilibrium", marks=SLOW),
    ],
)
def test_measures_match_the_scipy_reference(T, frame_start):
    motion = _motion(T)
    n_save = jboom.save_points_for(PAPER, T)
    sim = jboom.simulate(PAPER, motion, frame_start=frame_start, n_save=n_save)
    got = jboom.measure(PAPER, motion, sim.t, sim.phi, sim.phi_dot)
    expected = _expected(motion, frame_start)
    for name, value in expected.items():
        if name in ANGLES or name in ("deflection_max", "residual_amplitude"):
            assert float(getattr(got, name)) == pytest.approx(value, abs=ANGLE), name
        if name not in ANGLES:
            assert float(getattr(got, name)) == pytest.approx(value, rel=RELATIVE), name
    assert float(got.overshoot) > 0 and float(got.psi_reversal) > 0  # the motion turns back


@pytest.mark.slow
def test_one_sided_ends_of_a_torque_jump():
    """The cubic baseline's acceleration jumps at t = 0 and T (grid points): the peak torque is
    the limit from inside the move, J 6 Delta/T^2 + S cos(alpha_0)."""
    T = 1.0
    motion = jboom.cubic_motion(jboom.Manoeuvre(A0, AT, T))
    sim = jboom.simulate(PAPER, motion, n_save=jboom.save_points_for(PAPER, T))
    got = jboom.measure(PAPER, motion, sim.t, sim.phi, sim.phi_dot)
    J, S = float(PAPER.driven_inertia), float(PAPER.static_moment)
    start = J * 6 * (AT - A0) / T**2 + S * math.cos(A0)
    end = -J * 6 * (AT - A0) / T**2 + S * math.cos(AT)
    assert float(got.torque_max) == pytest.approx(max(start, end), rel=1e-9)
    assert float(got.torque_min) == pytest.approx(min(start, end), rel=1e-9)
    assert float(got.overshoot) == 0.0 and float(got.alpha_max) == pytest.approx(AT, abs=1e-12)


def test_save_points_resolve_the_frame():
    """20 points per period of sqrt(c l2^2/J2), at least 201."""
    omega = math.sqrt(5e5 * 4.0 / (100.0 * 4.0 / 3.0))
    assert jboom.save_points_for(PAPER, 3.0) == math.ceil(20 * 3.0 * omega / (2 * math.pi)) + 1
    assert jboom.save_points_for(PAPER, 0.1) == 201


def test_reversal_is_the_largest_backward_travel():
    from jboom._simulation.measures import _reversal

    # forward 0 -> 10, back to 7 (3 deg), forward to 20, back to 18 (2 deg), on to 30: step
    # ends 0, 7, 18 and turning points 10, 20, 30 (the last step without one)
    left, root, right = np.array([0.0, 7.0, 18.0]), np.array([10.0, 20.0, 30.0]), np.array([30.0])
    assert float(_reversal(left, root, right, 1.0)) == pytest.approx(3.0, rel=1e-12)
    assert float(_reversal(-left, -root, -right, -1.0)) == pytest.approx(3.0, rel=1e-12)
    assert float(_reversal(left, left, right, 1.0)) == 0.0
