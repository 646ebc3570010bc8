"""jboom's optimum against the paper's method: the Euler-Poisson BVP (8)-(9) solved
independently with scipy's solve_bvp (jboom/_reference.py, numpy/scipy only).

Targets (issue 2): the optimal RMS torque to 1e-7 relative, the optimal alpha(t) to 1e-5 rad,
for T = 1 s and 3 s with the paper's values and for other durations, angles, payloads, lengths.
"""

import numpy as np
import pytest

import jboom
from jboom.reference.bvp import solve_rms_torque_bvp

# (label, parameter overrides, alpha_start deg, alpha_end deg, T s)
CASES = [
    ("paper T=1", {}, 45.0, 85.0, 1.0),
    ("paper T=3", {}, 45.0, 85.0, 3.0),
    ("paper T=2", {}, 45.0, 85.0, 2.0),
    ("10 -> 60 deg, T=1.5", {}, 10.0, 60.0, 1.5),
    ("lowering 80 -> 20 deg", {}, 80.0, 20.0, 2.0),
    ("light payload m=300", {"payload_mass": 300.0}, 45.0, 85.0, 1.0),
    ("long boom l1=6", {"boom_length": 6.0}, 30.0, 70.0, 2.5),
]
N_CONTROL = 40


def _solve(overrides, a0_deg, a1_deg, T):
    params = jboom.BoomParameters(**overrides)
    a0, a1 = np.deg2rad(a0_deg), np.deg2rad(a1_deg)
    result = jboom.optimize_motion(
        params, jboom.Manoeuvre(a0, a1, T), jboom.SplineSpace(n_control=N_CONTROL)
    )
    reference = solve_rms_torque_bvp(
        inertia=float(params.driven_inertia),
        static_moment=float(params.static_moment),
        duration=T,
        alpha_start=a0,
        alpha_end=a1,
        tol=1e-10,
    )
    return result, reference


@pytest.mark.parametrize("label,overrides,a0,a1,T", CASES, ids=[c[0] for c in CASES])
def test_optimum_matches_euler_poisson_bvp(label, overrides, a0, a1, T):
    result, reference = _solve(overrides, a0, a1, T)
    assert bool(result.converged)
    relative = abs(float(result.criterion) - reference.rms_torque) / reference.rms_torque
    assert relative < 1e-7, f"{label}: RMS torque relative error {relative:.2e}"
    t = np.linspace(0.0, T, 2001)
    alpha_error = np.max(np.abs(np.asarray(result.motion(t)) - reference.alpha(t)))
    assert alpha_error < 1e-5, f"{label}: max |alpha error| {alpha_error:.2e} rad"
    # The torque history (what drives the frame) agrees too.
    torque = np.asarray(
        jboom.boom_torque(jboom.BoomParameters(**overrides), result.motion(t), result.motion(t, 2))
    )
    scale = np.max(np.abs(reference.torque(t)))
    assert np.max(np.abs(torque - reference.torque(t))) < 1e-4 * scale


def test_design_notes_numbers():
    """The design notes' reproducible numbers: 50442.08 N m (T = 1 s), 19675.11 N m (3 s)."""
    for T, expected in ((1.0, 50442.08), (3.0, 19675.11)):
        result = jboom.optimize_motion(manoeuvre=jboom.Manoeuvre(duration=T))
        assert float(result.criterion) == pytest.approx(expected, abs=0.006)


@pytest.mark.parametrize("n_control", [8, 12, 20, 40])
def test_error_falls_with_the_number_of_control_points(n_control):
    """Spline convergence: the criterion approaches the BVP's from above (the spline space is a
    subset of admissible motions), quickly."""
    params = jboom.BoomParameters()
    manoeuvre = jboom.Manoeuvre(duration=1.0)
    result = jboom.optimize_motion(params, manoeuvre, jboom.SplineSpace(n_control=n_control))
    reference = solve_rms_torque_bvp(
        inertia=16000.0,
        static_moment=41202.0,
        duration=1.0,
        alpha_start=float(manoeuvre.alpha_start),
        alpha_end=float(manoeuvre.alpha_end),
    )
    excess = (float(result.criterion) - reference.rms_torque) / reference.rms_torque
    assert excess > -1e-12  # never below the true optimum
    bound = {8: 1e-5, 12: 1e-7, 20: 1e-9, 40: 1e-10}[n_control]
    assert excess < bound
