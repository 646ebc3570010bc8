"""`jboom.measure` against an independent scipy reference: DOP853 at rtol 1e-12 with dense
output, extremes by root finding on the rates (brentq), RMS values by Gauss-Legendre."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import jboom
from jboom.reference.frame import A0, AT, frame_reference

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
    return frame_reference(motion, 5e5, frame_start)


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
