"""The accuracy contract of `jboom optimize`: the number of control points chosen from
`rtol`, the reported error estimates against independent references (scipy's `solve_bvp` on
the Euler-Poisson equations, `jboom.reference.bvp`; `solve_ivp` DOP853 for the frame),
and bad input."""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.interpolate import BSpline

import jboom
from jboom._problems.schema import RTOL_FLOOR
from jboom._studies import refine
from jboom.cli import main
from jboom.reference.bvp import solve_rms_torque_bvp, solve_torque_rate_bvp
from jboom.reference.frame import solve_frame_ivp as dense  # DOP853's dense solution of (2b)

J, S = 16000.0, 41202.0
ENDS = dict(alpha_start=math.radians(45.0), alpha_end=math.radians(85.0))


def _rms_reference(duration):
    return solve_rms_torque_bvp(inertia=J, static_moment=S, duration=duration, tol=1e-10, **ENDS)


def _rate_reference(duration, delta, ends):
    return solve_torque_rate_bvp(
        inertia=J,
        static_moment=S,
        duration=duration,
        rate_weight=delta,
        ends=ends,
        tol=1e-10,
        **ENDS,
    )


def _reference_torque(reference, t):
    return J * reference.alpha(t, 2) + S * np.cos(reference.alpha(t))


def _true_curve_errors(run, reference):
    """max |x - x_ref| / max |x_ref| for alpha and the torque on the run's saved grid."""
    sim = run.simulation
    t = np.asarray(sim.t)
    alpha_ref, torque_ref = reference.alpha(t), _reference_torque(reference, t)
    return {
        "alpha": np.max(np.abs(sim.alpha - alpha_ref)) / np.max(np.abs(alpha_ref)),
        "torque": np.max(np.abs(sim.torque - torque_ref)) / np.max(np.abs(torque_ref)),
    }


def _within_three(estimate, true):
    """The estimate bounds the true error within a factor of 3."""
    assert true <= estimate <= 3 * true, (estimate, true)


# -- bad input (no solve) ---------------------------------------------------------------------


@pytest.mark.parametrize("rtol", [0.0, -1e-8, math.inf])
def test_rtol_must_be_positive_and_finite(rtol):
    with pytest.raises(jboom.ParameterError, match="rtol"):
        jboom.Problem(rtol=rtol)


@pytest.mark.parametrize("name", ["rtol", "curve_rtol"])
def test_a_tolerance_below_the_float64_floor_names_the_floor(name):
    with pytest.raises(jboom.ParameterError, match=f"floor is {RTOL_FLOOR:g}"):
        jboom.Problem(**{name: RTOL_FLOOR / 10})
    assert jboom.Problem(**{name: RTOL_FLOOR}).to_dict()[name] == RTOL_FLOOR


def test_cli_refuses_an_unreachable_tolerance_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["optimize", "--rtol", "1e-14", "--out", str(out)])
    assert result.exit_code != 0
    assert "1e-11" in result.output and not out.exists()


def test_n_control_above_the_cap_is_refused():
    with pytest.raises(jboom.ParameterError, match="max_n_control"):
        jboom.Problem(n_control=60, max_n_control=50)


def test_n_control_is_automatic_by_default_and_fixed_when_given():
    assert jboom.Problem().n_control is None
    assert jboom.Problem().space().n_control == 20
    assert jboom.Problem(n_control=12).space().n_control == 12


# -- the estimator's pieces -------------------------------------------------------------------


def test_the_check_space_holds_the_coarse_spline_exactly():
    """Knot insertion into twice the intervals, against scipy's BSpline of both vectors."""
    rng = np.random.default_rng(0)
    n, p = 20, 5
    fine_n = refine.refined_count(n, p)
    assert fine_n - p == 2 * (n - p)
    c = rng.standard_normal(n)
    coarse = jboom.BoomMotion(np.asarray(c), np.asarray(1.0), p)
    lifted = np.asarray(refine.embedded(coarse, fine_n).coefficients)

    def spline(coefficients):
        k = coefficients.size - p
        knots = np.r_[np.zeros(p + 1), np.arange(1, k) / k, np.ones(p + 1)]
        return BSpline(knots, coefficients, p)

    x = np.linspace(0.0, 1.0, 2001)
    for d in range(4):
        a = spline(c).derivative(d)(x)
        np.testing.assert_allclose(
            spline(lifted).derivative(d)(x), a, atol=1e-11 * np.max(np.abs(a))
        )


@pytest.mark.parametrize("order", [1.6, 2.0, 4.0, 8.0])
def test_the_estimate_bounds_an_algebraic_error_within_three(order):
    """Nested levels with e_K = A K^-q: 1.5 (C_K - C_2K) lies in [e_K, 3 e_K] for q >= 1.6."""
    best, a = 100.0, 1e-3
    for intervals in (15, 30, 60):
        coarse, fine = best + a * intervals**-order, best + a * (2 * intervals) ** -order
        _within_three(refine.criterion_error(coarse, fine), (coarse - best) / best)


def test_the_next_level_follows_the_observed_order():
    errors = {"criterion": (1e-4, 1e-8, 6.0)}
    assert refine.next_intervals(15, errors, None) == math.ceil(15 * (2e4) ** (1 / 6))
    # observed order 4 between 15 and 30 intervals
    errors = {"criterion": (1e-4 / 16, 1e-8, 6.0)}
    previous = {"criterion": (15, 1e-4)}
    assert refine.next_intervals(30, errors, previous) == math.ceil(30 * (2 * 6.25e2) ** 0.25)
    # a quantity within its tolerance asks only for the next nested level
    assert refine.next_intervals(30, {"criterion": (1e-9, 1e-8, 6.0)}, None) == 60


# -- runs against the references --------------------------------------------------------------


@pytest.fixture(scope="module")
def paper_run():
    return jboom.optimize(jboom.Problem())


@pytest.mark.slow
def test_the_paper_case_needs_one_check_solve(paper_run):
    s = paper_run.summary
    assert (s["n_control"], s["check_n_control"], s["n_control_choice"]) == (20, 35, "auto")
    reference = _rms_reference(1.0)
    assert abs(s["rms_torque"] - reference.rms_torque) / reference.rms_torque < 1e-8
    assert s["discretisation_error"] <= s["rtol"] == 1e-8
    assert max(s["trajectory_errors"].values()) <= s["curve_rtol"]
    assert s["trajectories_within_tolerance"] is True
    # the estimates of the curves that the reference resolves bound their true errors
    true = _true_curve_errors(paper_run, reference)
    _within_three(s["trajectory_errors"]["torque"], true["torque"])


@pytest.mark.slow
def test_the_simulation_error_bounds_the_frames_error(paper_run):
    """The reported phi against DOP853 at rtol 1e-12 for the same motion."""
    s, sim = paper_run.summary, paper_run.simulation
    reference = dense(paper_run.result.motion, 5e5, "zero")
    t = np.asarray(sim.t)
    phi = reference.phi(t)
    true = np.max(np.abs(sim.phi - phi)) / np.ptp(phi)
    assert s["simulation_error"] <= s["rtol"]
    _within_three(s["simulation_error"], true)


@pytest.mark.slow
def test_peak_torque_at_three_seconds_meets_1e_6_with_defaults():
    run = jboom.optimize(jboom.Problem(duration=3.0))
    s = run.summary
    reference = _rms_reference(3.0)
    t = np.linspace(0.0, 3.0, 30001)
    peak = np.max(np.abs(_reference_torque(reference, t)))
    assert abs(s["peak_torque"] - peak) / peak < 1e-6
    true = _true_curve_errors(run, reference)
    _within_three(s["trajectory_errors"]["torque"], true["torque"])
    assert s["n_control"] > 20 and s["trajectories_within_tolerance"] is True


@pytest.mark.slow
def test_a_given_n_control_is_kept_and_its_estimates_bound_the_errors():
    """T = 3 s with the former default of 20 points: peak torque 1.9e-5 off."""
    run = jboom.optimize(jboom.Problem(duration=3.0, n_control=20))
    s = run.summary
    assert (s["n_control"], s["n_control_choice"]) == (20, "fixed")
    assert s["trajectories_within_tolerance"] is False
    reference = _rms_reference(3.0)
    true = _true_curve_errors(run, reference)
    for name in ("alpha", "torque"):
        _within_three(s["trajectory_errors"][name], true[name])
    criterion_error = (s["criterion"] - reference.rms_torque) / reference.rms_torque
    _within_three(s["discretisation_error"], criterion_error)


@pytest.mark.slow
def test_torque_rate_with_smooth_ends_fixed_n_estimate_bounds_the_error():
    problem = jboom.Problem(duration=1.5, rate_weight=0.05, ends="smooth", n_control=20)
    s = jboom.optimize(problem).summary
    reference = _rate_reference(1.5, 0.05, "smooth")
    true = (s["criterion"] - reference.criterion) / reference.criterion
    assert 1e-5 < true < 1e-4  # 20 points do not resolve the boundary layers
    _within_three(s["discretisation_error"], true)


@pytest.mark.slow
def test_torque_rate_with_smooth_ends_meets_1e_6_with_defaults():
    problem = jboom.Problem(duration=1.5, rate_weight=0.05, ends="smooth")
    s = jboom.optimize(problem).summary
    reference = _rate_reference(1.5, 0.05, "smooth")
    true = abs(s["criterion"] - reference.criterion) / reference.criterion
    assert true < 1e-6
    assert s["discretisation_error"] <= s["rtol"]
    assert s["n_control"] > 20 and s["check_n_control"] <= s["max_n_control"] == 200


@pytest.mark.slow
def test_a_tolerance_the_cap_cannot_meet_fails_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    args = ["optimize", "--rate-weight", "0.05", "--ends", "smooth", "--duration", "1.5"]
    args += ["--max-n-control", "25", "--no-plots", "--out", str(out)]
    result = CliRunner().invoke(main, args)
    assert result.exit_code != 0
    assert "max_n_control = 25" in result.output and "estimate" in result.output
    assert not out.exists()


@pytest.mark.slow
def test_the_json_reports_the_accuracy_keys(tmp_path):
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["optimize", "--json", "--no-plots", "--out", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    for key in ("n_control", "discretisation_error", "trajectory_errors", "simulation_error"):
        assert key in summary
    assert set(summary["trajectory_errors"]) == {"alpha", "torque", "phi", "rod_force"}
