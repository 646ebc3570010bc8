"""Cylinder mode: the coupled simulation against scipy's DOP853, its gradients against finite
differences, the augmented Lagrangian on a problem with a known answer, and the CasADi/IPOPT
transcription (the independent reference of the optimal-control problem)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import BSpline
from scipy.optimize import brentq

import jboom
from jboom._motion.bspline import clamped_knots
from jboom._optim.augmented_lagrangian import ConstrainedSettings, augmented_lagrangian
from jboom._optim.minimize import MinimizeSettings
from jboom._problems.cylinder import (
    cylinder_end_angles,
    cylinder_measures,
    evaluate_cylinder_motion,
    fit_command,
    held_frame_angle,
    simulate_cylinder,
)

PAPER = dict(m1=300.0, m2=100.0, m=900.0, l1=4.0, l2=2.0, g=9.81)


def _constants(c):
    J = PAPER["m1"] * PAPER["l1"] ** 2 / 3 + PAPER["m"] * PAPER["l1"] ** 2
    J2 = PAPER["m2"] * PAPER["l2"] ** 2 / 3
    S = (PAPER["m"] + PAPER["m1"] / 2) * PAPER["g"] * PAPER["l1"]
    w = PAPER["m2"] * PAPER["g"] * PAPER["l2"]
    return J, J2, S, w, c * PAPER["l2"] ** 2


def _reference(coefficients, T, c, ts):
    """The coupled ODE written from the equations in numpy/scipy, integrated by DOP853."""
    J, J2, S, w, k = _constants(c)
    spline = BSpline(clamped_knots(len(coefficients), 5), np.asarray(coefficients), 5)
    d2 = spline.derivative(2)

    def held(psi):
        def r(phi):
            return -S * np.cos(psi + phi) - w * np.cos(phi) - k * phi

        return brentq(r, -1, 1, xtol=1e-16)

    def rhs(t, y):
        psi, u = spline(t / T), d2(t / T) / T**2
        phi, phi_dot, _ = y
        spring = w * np.cos(phi) + k * phi
        phi_ddot = (-J * u - S * np.cos(psi + phi) - spring) / (J2 + J)
        torque = -J2 * phi_ddot - spring
        return [phi_dot, phi_ddot, torque**2 / T]

    y0 = [held(float(spline(0.0))), 0.0, 0.0]
    sol = solve_ivp(rhs, (0, T), y0, method="DOP853", rtol=1e-13, atol=1e-15, t_eval=ts)
    return sol.y


def _quintic_psi(params, manoeuvre, n=20):
    space = jboom.SplineSpace(n_control=n)
    psi0, psiT = cylinder_end_angles(params, manoeuvre)
    coefficients = space.initial_coefficients(psi0, psiT)
    # A wiggle so that the test does not only see the quintic.
    wiggle = 0.02 * jnp.sin(jnp.arange(n) * 1.3) * (jnp.arange(n) > 1) * (jnp.arange(n) < n - 2)
    return jboom.BoomMotion(coefficients + wiggle, manoeuvre.duration, 5)


@pytest.mark.slow
@pytest.mark.parametrize("duration", [1.0, 3.0])
def test_simulation_matches_dop853(duration):
    params = jboom.BoomParameters()
    psi = _quintic_psi(params, jboom.Manoeuvre(duration=duration))
    sim = simulate_cylinder(params, psi, n_save=11)
    phi, phi_dot, q = _reference(psi.coefficients, duration, 5e5, np.asarray(sim.t))
    # Errors relative to the signal's size (phi crosses zero): 1e-8 of its maximum.
    np.testing.assert_allclose(sim.phi, phi, rtol=0, atol=1e-8 * np.max(np.abs(phi)))
    np.testing.assert_allclose(sim.phi_dot, phi_dot, rtol=0, atol=1e-8 * np.max(np.abs(phi_dot)))
    np.testing.assert_allclose(sim.rms_torque, np.sqrt(q[-1]), rtol=1e-9)


@pytest.mark.slow
def test_equilibrium_is_a_fixed_point():
    params = jboom.BoomParameters()
    psi0, _ = cylinder_end_angles(params, jboom.Manoeuvre())
    still = jboom.BoomMotion(jnp.full(8, psi0), jnp.asarray(1.0), 5)
    sim = simulate_cylinder(params, still, n_save=5)
    phi_eq = float(jboom.static_frame_angle(params, np.deg2rad(45.0)))
    np.testing.assert_allclose(sim.phi, phi_eq, rtol=1e-12)
    np.testing.assert_allclose(sim.alpha, np.deg2rad(45.0), rtol=1e-12)
    _, _, S, _, _ = _constants(5e5)
    np.testing.assert_allclose(sim.torque, S * np.cos(np.deg2rad(45.0)), rtol=1e-10)
    assert float(sim.residual_amplitude) < 1e-12


def test_held_equilibrium_matches_brentq():
    params = jboom.BoomParameters(stiffness=2e5)
    J, J2, S, w, k = _constants(2e5)
    for psi in (0.3, 0.9, 1.4):
        ref = brentq(
            lambda p, psi=psi: -S * np.cos(psi + p) - w * np.cos(p) - k * p,
            -1,
            1,
            xtol=1e-16,
            rtol=4 * np.finfo(float).eps,
        )
        np.testing.assert_allclose(held_frame_angle(params, psi), ref, rtol=1e-13)


@pytest.mark.slow
def test_gradients_match_finite_differences():
    """Reverse mode through the coupled simulation: the mean-square torque and the frame's end
    state as functions of the command's control points, against central differences."""
    params = jboom.BoomParameters()
    manoeuvre = jboom.Manoeuvre(duration=1.0)
    space = jboom.SplineSpace(n_control=12)
    settings = jboom.SimulationSettings(rtol=1e-12, atol=1e-14)
    psi0, psiT = cylinder_end_angles(params, manoeuvre)
    x0 = space.free_part(space.initial_coefficients(psi0, psiT))
    x = x0 + 0.01 * jnp.cos(jnp.arange(x0.size))
    direction = jnp.sin(1.0 + jnp.arange(x0.size))
    eps = np.sqrt(np.finfo(float).eps) * 1.0
    S, d = params.static_moment, params.static_moment / params.frame_spring_stiffness

    def values(y):
        psi = jboom.BoomMotion(space.assemble(y, psi0, psiT), manoeuvre.duration, 5)
        m = cylinder_measures(params, psi, settings)
        return jnp.stack([m.mean_square_torque / S**2, m.phi_end / d, m.phi_dot_end / d])

    analytic = jax.jit(jax.jacrev(values))(x) @ direction
    f = jax.jit(values)
    fd = (f(x + eps * direction) - f(x - eps * direction)) / (2 * eps)
    np.testing.assert_allclose(analytic, fd, rtol=1e-5)


def test_fit_command_matches_lstsq_with_scipy_basis():
    """The command fit is the least-squares spline with fixed end control points: the same
    problem solved by numpy's lstsq on scipy's B-spline design matrix."""
    n, T = 30, 2.0
    t = np.linspace(0.0, T, 400)
    y = 0.8 + 0.5 * np.sin(t) ** 2 + 1e-3 * np.sin(40 * t)
    a, b = 0.8, 0.8 + 0.5 * np.sin(T) ** 2
    fitted = fit_command(t, y, T, n, a, b, 2)
    basis = BSpline.design_matrix(t / T, clamped_knots(n, 5), 5).toarray()
    fixed = np.zeros(n)
    fixed[:2], fixed[-2:] = a, b
    free, *_ = np.linalg.lstsq(basis[:, 2:-2], y - basis @ fixed, rcond=None)
    np.testing.assert_allclose(np.asarray(fitted.coefficients)[2:-2], free, rtol=0, atol=1e-10)
    np.testing.assert_allclose(np.asarray(fitted.coefficients)[[0, 1, -2, -1]], [a, a, b, b])


def test_augmented_lagrangian_known_answer():
    # min (x0 - 2)^2 + 2 (x1 + 1)^2 + x0 x1  s.t.  x0^2 + x1 = 1; optimum by scipy's SLSQP.
    from scipy.optimize import minimize

    def f(x):
        return (x[0] - 2) ** 2 + 2 * (x[1] + 1) ** 2 + x[0] * x[1]

    def c(x):
        return jnp.stack([x[0] ** 2 + x[1] - 1])

    settings = ConstrainedSettings(inner=MinimizeSettings(method="newton"), ctol=1e-12)
    out = augmented_lagrangian(f, c, jnp.zeros(2), settings)
    ref = minimize(
        lambda x: f(x),
        np.zeros(2),
        constraints={"type": "eq", "fun": lambda x: x[0] ** 2 + x[1] - 1},
        method="SLSQP",
        options={"ftol": 1e-15},
    )
    assert int(out.status) == jboom.Status.CONVERGED
    assert float(out.violation) <= 1e-12
    np.testing.assert_allclose(out.x, ref.x, rtol=1e-6)


@pytest.mark.slow
def test_open_loop_at_other_stiffness_matches_dop853():
    design = jboom.BoomParameters()
    psi = _quintic_psi(design, jboom.Manoeuvre(duration=1.0))
    stiff = jboom.BoomParameters(stiffness=1.5e6)
    sim = evaluate_cylinder_motion(psi, stiff, alpha_end=np.deg2rad(85.0), n_save=11)
    phi, phi_dot, q = _reference(psi.coefficients, 1.0, 1.5e6, np.asarray(sim.t))
    np.testing.assert_allclose(sim.phi, phi, rtol=0, atol=1e-8 * np.max(np.abs(phi)))
    np.testing.assert_allclose(sim.rms_torque, np.sqrt(q[-1]), rtol=1e-9)
    # The boom misses the target by the difference of the frame's deflections, at least.
    assert abs(float(sim.alpha_end_error)) > 1e-4


def test_bad_input_is_a_parameter_error():
    params = jboom.BoomParameters()
    psi = jboom.BoomMotion(jnp.linspace(0.8, 1.4, 8), jnp.asarray(-1.0), 5)
    with pytest.raises(jboom.ParameterError, match="duration T = -1 s"):
        evaluate_cylinder_motion(psi, params)
    soft = jboom.BoomParameters(stiffness=5e3)  # k = 2e4 < S + w
    ok = jboom.BoomMotion(jnp.linspace(0.8, 1.4, 8), jnp.asarray(1.0), 5)
    with pytest.raises(jboom.ParameterError, match="c=5000 N/m"):
        evaluate_cylinder_motion(ok, soft)
    with pytest.raises(jboom.ParameterError, match="must be a jboom.BoomMotion"):
        evaluate_cylinder_motion(np.zeros(3), params)


# The independent reference: CasADi/IPOPT Hermite-Simpson collocation -----------------------

#: Converged optima of the cylinder-mode problem (docs/cylinder-mode.md, refinement to
#: N = 3200 in float64; the last refinement changed them by 3e-12, 5e-10 and 1.2e-10 relative).
CONVERGED = {(1.0, 5e5): 50442.1220823, (3.0, 5e5): 19675.3909160, (1.0, 1e5): 50503.8836874}
BOOM_MODE_T1 = 50442.08  # the Euler-Poisson optimum without the terminal condition (design notes)


def test_transcription_converges_and_prices_the_terminal_condition():
    pytest.importorskip("casadi")
    from jboom.reference.transcription import refine_transcription

    params = jboom.BoomParameters()
    study = refine_transcription(params, np.deg2rad(45.0), np.deg2rad(85.0), 1.0, (200, 400))
    assert study.succeeded
    # Errors measured in the refinement study: 4.5e-3 N m (N = 200) and 5.9e-5 N m (N = 400).
    assert abs(study.values[0] - CONVERGED[1.0, 5e5]) < 1e-2
    assert abs(study.values[1] - CONVERGED[1.0, 5e5]) < 1e-4
    # The terminal rest costs torque: above the boom-mode optimum, which has no such condition.
    assert study.values[1] > BOOM_MODE_T1 + 0.03


def test_transcription_refuses_float32_parameters():
    pytest.importorskip("casadi")
    from jboom.reference.transcription import solve_transcription

    class Float32Parameters:
        def __getattr__(self, name):
            return np.float32(getattr(jboom.BoomParameters(), name))

    with pytest.raises(ValueError, match="float64"):
        solve_transcription(Float32Parameters(), 0.8, 1.4, 1.0, 20)


@pytest.mark.slow
def test_jboom_simulation_of_the_transcription_optimum():
    """jboom's coupled simulation of the collocation's psi(t) reproduces its RMS torque and
    ends at rest in equilibrium (two independent codes agreeing on the same motion)."""
    pytest.importorskip("casadi")
    from jboom.reference.transcription import solve_transcription

    params = jboom.BoomParameters()
    ref = solve_transcription(params, np.deg2rad(45.0), np.deg2rad(85.0), 1.0, 400)
    n = 200
    space = jboom.SplineSpace(n_control=n)
    basis = jboom._motion.bspline.design_matrix(ref.t, n, 5)
    psi0, psiT = ref.psi[0], ref.psi[-1]
    fixed = np.zeros(n)
    fixed[:2], fixed[-2:] = psi0, psiT
    free, *_ = np.linalg.lstsq(basis[:, 2:-2], ref.psi - basis @ fixed, rcond=None)
    psi = jboom.BoomMotion(space.assemble(free, psi0, psiT), jnp.asarray(1.0), 5)
    sim = evaluate_cylinder_motion(psi, params, alpha_end=np.deg2rad(85.0))
    np.testing.assert_allclose(float(sim.rms_torque), ref.rms_torque, rtol=1e-6)
    d = float(params.static_moment / params.frame_spring_stiffness)
    assert float(sim.residual_amplitude) < 1e-4 * d


# The cylinder-mode optimum (jboom.optimize_cylinder_motion) against the reference ----------


def _check_round_trip(result, params):
    """`_check_round_trip_motion`, and the executed command's RMS torque is the criterion."""
    _check_round_trip_motion(result, params)
    np.testing.assert_allclose(float(result.check.rms_torque), float(result.criterion), rtol=1e-8)


def _check_round_trip_motion(result, params):
    """The command psi, run open-loop through the coupled simulation, reproduces the boom
    motion and the torque of the optimum and leaves the frame at rest in equilibrium."""
    d = float(params.static_moment / params.frame_spring_stiffness)
    check = result.check
    assert float(result.command_error) < 1e-7
    assert float(result.alpha_error) < 1e-8
    assert abs(float(check.alpha_end_error)) < 1e-8
    assert float(check.residual_amplitude) < 1e-6 * d
    np.testing.assert_allclose(float(check.rms_torque), float(result.rms_torque), rtol=1e-8)
    np.testing.assert_allclose(check.psi, result.simulation.psi, rtol=0, atol=1e-7)


@pytest.mark.heavy
@pytest.mark.parametrize(
    ("duration", "stiffness", "n_control"),
    [(1.0, 5e5, 60), (3.0, 5e5, None), (1.0, 1e5, None)],
)
def test_cylinder_optimum_matches_casadi(duration, stiffness, n_control):
    """The criterion of the cylinder-mode optimum against the converged CasADi/IPOPT value
    (1e-5 relative, the issue's bar; measured 7e-9 for T = 1 s); the terminal condition holds
    and the command round-trips through the coupled simulation. c = 1e5 is a soft base where
    the terminal condition binds: its price is 62 N m there, 0.044 N m at c = 5e5."""
    params = jboom.BoomParameters(stiffness=stiffness)
    manoeuvre = jboom.Manoeuvre(np.deg2rad(45.0), np.deg2rad(85.0), duration)
    space = None if n_control is None else jboom.SplineSpace(n_control=n_control)
    result = jboom.optimize_cylinder_motion(params, manoeuvre, space)
    reference = CONVERGED[duration, stiffness]
    assert bool(result.converged)
    assert float(result.violation) <= 1e-9
    np.testing.assert_allclose(float(result.criterion), reference, rtol=1e-5)
    # A feasible motion cannot beat the optimum (up to the reference's own error, < 1e-9).
    assert float(result.criterion) > reference * (1 - 1e-9)
    _check_round_trip(result, params)


def test_cylinder_optimizer_bad_input():
    params = jboom.BoomParameters()
    with pytest.raises(jboom.ParameterError, match="zero_residual=True"):
        jboom.optimize_cylinder_motion(params, constraints=jboom.MotionConstraints())
    with pytest.raises(jboom.ParameterError, match="c=5000 N/m"):
        jboom.optimize_cylinder_motion(jboom.BoomParameters(stiffness=5e3))
    with pytest.raises(jboom.ParameterError, match="intervals_per_period"):
        jboom.optimize_cylinder_motion(params, intervals_per_period=1)


#: The torque-rate criterion's cylinder-mode optimum, delta = 0.01 s, T = 1 s, paper values:
#: CasADi at N = 800, Richardson from N = 400 and 800 with the observed order 4.5 (the N = 1600
#: solve stops at IPOPT's acceptable level); uncertainty about 1e-4 N m (docs/cylinder-mode.md).
CONVERGED_RATE_T1 = 50470.4906


@pytest.mark.heavy
def test_cylinder_torque_rate_optimum_matches_casadi():
    params = jboom.BoomParameters()
    manoeuvre = jboom.Manoeuvre(np.deg2rad(45.0), np.deg2rad(85.0), 1.0)
    result = jboom.optimize_cylinder_motion(params, manoeuvre, criterion=jboom.TorqueRate(0.01))
    assert bool(result.converged)
    assert float(result.violation) <= 1e-9
    np.testing.assert_allclose(float(result.criterion), CONVERGED_RATE_T1, rtol=1e-5)
    _check_round_trip_motion(result, params)


#: Cylinder mode, torque rate delta = 0.1 s with smooth ends, T = 3 s, paper values: CasADi +
#: IPOPT (jboom.reference.transcription, Hermite-Simpson in psi with its second derivative a state) at
#: N = 200, 400, 800, 1600 gave 20386.81372, 20386.85857, 20386.85995, 20386.85981 N m
#: (session 3): converged to about 1.4e-4 N m (7e-9 relative).
CONVERGED_RATE_T3_SMOOTH = 20386.85981


@pytest.mark.heavy
def test_cylinder_torque_rate_smooth_ends_long_move_matches_casadi():
    """Measured: jboom 20386.86263 N m with 196 control points, 1.4e-7 above the converged
    CasADi value (a spline cannot beat the optimum)."""
    params = jboom.BoomParameters()
    manoeuvre = jboom.Manoeuvre(np.deg2rad(45.0), np.deg2rad(85.0), 3.0)
    space = jboom.SplineSpace(n_control=196, ends="smooth")
    result = jboom.optimize_cylinder_motion(params, manoeuvre, space, jboom.TorqueRate(0.1))
    assert bool(result.converged)
    assert float(result.violation) <= 1e-9
    np.testing.assert_allclose(float(result.criterion), CONVERGED_RATE_T3_SMOOTH, rtol=1e-5)
    assert float(result.criterion) > CONVERGED_RATE_T3_SMOOTH * (1 - 1e-8)
    _check_round_trip_motion(result, params)


@pytest.mark.heavy
def test_benchmark_cylinder_smoke(tmp_path):
    """experiments/benchmark_cylinder.py end to end in SMOKE mode (slow: it compiles the
    constrained solver once, about a minute on two cores)."""
    pytest.importorskip("casadi")
    import json

    from test_experiments import _run

    out = tmp_path / "bench"
    _run("benchmark_cylinder.py", "--out", str(out), tmp_path=tmp_path)
    report = json.loads((out / "benchmark.json").read_text())
    case = report["cases"][0]
    assert case["jboom"]["rel_error"] < 1e-5  # 40 control points: 2e-6
    assert case["jboom"]["violation"] <= 1e-9
    assert [g["n_intervals"] for g in case["casadi"]] == [50, 100]
    assert report["machine"]["jax"] and report["casadi_version"]


def test_cylinder_reference_smoke(tmp_path):
    """experiments/cylinder_reference.py (the refinement study of the docs) in SMOKE mode."""
    pytest.importorskip("casadi")
    import json

    from test_experiments import _run

    out = tmp_path / "reference"
    _run("cylinder_reference.py", "--out", str(out), tmp_path=tmp_path)
    report = json.loads((out / "reference.json").read_text())
    (case,) = report["cases"]
    assert case["n_intervals"] == [50, 100] and case["succeeded"]
    # N = 100 is 1.7e-5 from the converged value (the docs' table).
    assert abs(case["values"][-1] - CONVERGED[1.0, 5e5]) < 2e-5 * CONVERGED[1.0, 5e5]


@pytest.mark.heavy
def test_cylinder_figures_smoke(tmp_path):
    """experiments/cylinder_figures.py in SMOKE mode: jboom's optimum and the CasADi one agree
    (40 control points against N = 100: both within 2e-5 of the converged value)."""
    pytest.importorskip("casadi")
    import json

    from test_experiments import _run

    out = tmp_path / "figures"
    _run("cylinder_figures.py", "--out", str(out), tmp_path=tmp_path)
    (row,) = json.loads((out / "results.json").read_text())
    for value in (row["criterion"], row["casadi_criterion"]):
        assert abs(value - CONVERGED[1.0, 5e5]) < 2e-5 * CONVERGED[1.0, 5e5]
    assert (out / "cylinder_optimum.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_monotone_long_move_never_passes_the_target():
    """Long move (T = 5 s, paper values) in cylinder mode. Without `monotone` the optimal boom
    angle overshoots 85 deg by more than 2 deg; with it the boom's angle alpha = psi + phi never
    passes 85 deg: exactly for the optimized spline (convex hull), and for the command psi(t)
    run open-loop through scipy's DOP853 (`_reference`) to within the command's fitting error.
    The cylinder itself (psi) does reverse: it absorbs the frame's oscillation."""
    params = jboom.BoomParameters()
    manoeuvre = jboom.Manoeuvre(np.deg2rad(45.0), np.deg2rad(85.0), 5.0)
    target = float(manoeuvre.alpha_end)
    free = jboom.optimize_cylinder_motion(params, manoeuvre)
    n = int(free.motion.n_control)
    space = jboom.SplineSpace(n_control=n, monotone=True)
    mono = jboom.optimize_cylinder_motion(params, manoeuvre, space)
    assert bool(free.converged) and bool(mono.converged)
    assert float(mono.residual_amplitude) <= 1e-9
    t = np.linspace(0.0, 5.0, 50_001)
    assert np.rad2deg(np.max(np.asarray(free.motion(t))) - target) > 2.0
    alpha = np.asarray(mono.motion(t))
    assert alpha.max() <= target + 1e-12
    assert np.min(np.asarray(mono.motion(t, 1))) >= -1e-12
    assert float(free.criterion) < float(mono.criterion) < 1.01 * float(free.criterion)

    ts = np.linspace(0.0, 5.0, 5_001)
    psi = np.asarray(mono.psi(ts))
    phi, _, _ = _reference(np.asarray(mono.psi.coefficients), 5.0, 5e5, ts)
    fitting = float(mono.command_error)
    assert fitting <= 1e-8
    assert np.max(psi + phi) <= target + 10 * fitting
    assert np.max(np.maximum.accumulate(psi) - psi) > np.deg2rad(0.1)  # the cylinder reverses
