"""Frame-dependent criterion terms (deflection, residual vibration, rod force) against
independent scipy references, their gradients against finite differences, the hold phase
against the closed-form residual amplitude, and the weighted criterion in the optimizer."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import BSpline

import jboom
from jboom._criteria.criteria import TERMS, WeightedCriterion, criterion_terms, residual_amplitude

PAPER = jboom.BoomParameters()
SPACE = jboom.SplineSpace(n_control=12)
A0, AT = math.radians(45.0), math.radians(85.0)
FRAME_TERMS = [name for name, (_, simulated) in TERMS.items() if simulated]
FIXED = jboom.SimulationSettings(fixed_steps=jboom.fixed_steps_for(PAPER, 1.0))


def _motion(duration=1.0, wiggle=0.03):
    free = SPACE.free_part(SPACE.initial_coefficients(A0, AT))
    free = free + wiggle * jnp.sin(1.7 * jnp.arange(SPACE.n_free))
    return free, SPACE.motion(free, jboom.Manoeuvre(A0, AT, duration))


# --- scipy reference (the paper's values written out; no jboom numerics) ------------------------
J, S = 16000.0, 41202.0
K, W, J2 = 5e5 * 2.0**2, 100.0 * 9.81 * 2.0, 100.0 * 2.0**2 / 3
A1, A2 = 0.5, 1.0


def _phi_eq(alpha):
    """Root of -S cos(alpha) - W cos(phi) - K phi = 0 by Newton from the linear guess."""
    phi = (-S * np.cos(alpha) - W) / K
    for _ in range(30):
        phi = phi - (-S * np.cos(alpha) - W * np.cos(phi) - K * phi) / (W * np.sin(phi) - K)
    return phi


def _scipy_measures(motion, frame_start):
    c = np.asarray(motion.coefficients)
    p, n, T = motion.degree, c.size, float(motion.duration)
    knots = np.concatenate([np.zeros(p + 1), np.arange(1, n - p) / (n - p), np.ones(p + 1)])
    spline = BSpline(knots, c, p)
    d2 = spline.derivative(2)

    def alpha(t):
        return spline(t / T)

    def torque(t):
        return J * d2(t / T) / T**2 + S * np.cos(alpha(t))

    def rhs(t, y):
        return [y[1], (-torque(t) - W * np.cos(y[0]) - K * y[0]) / J2]

    phi0 = _phi_eq(A0) if frame_start == "equilibrium" else 0.0
    sol = solve_ivp(rhs, (0, T), [phi0, 0.0], method="DOP853", rtol=1e-12, atol=1e-14,
                    dense_output=True)  # fmt: skip
    x, w = np.polynomial.legendre.leggauss(10)
    edges = np.linspace(0, T, 801)
    t = (0.5 * (edges[1:] + edges[:-1])[:, None] + 0.5 * np.diff(edges)[:, None] * x).ravel()
    weights = (0.5 * np.diff(edges)[:, None] * w).ravel() / T
    phi = sol.sol(t)[0]
    psi = alpha(t) - phi
    length = np.sqrt(A1**2 + A2**2 - 2 * A1 * A2 * np.cos(psi))
    force = torque(t) * length / (A1 * A2 * np.sin(psi))
    phi_t, phi_dot_t = sol.y[:, -1]
    return {
        "deflection": math.sqrt(np.sum(weights * (phi - _phi_eq(alpha(t))) ** 2)),
        "rms_rod_force": math.sqrt(np.sum(weights * force**2)),
        "residual": math.hypot(phi_t - _phi_eq(AT), phi_dot_t / math.sqrt(K / J2)),
    }


@pytest.mark.parametrize("frame_start", ["zero", "equilibrium"])
def test_frame_terms_match_scipy(frame_start):
    _, motion = _motion()
    got = eqx.filter_jit(criterion_terms)(PAPER, motion, frame_start=frame_start)
    expected = _scipy_measures(motion, frame_start)
    for name, value in expected.items():
        assert float(got[name]) == pytest.approx(value, rel=1e-8), name
    # The smooth maximum lies within its documented bound above the grid maximum.
    sim = jboom.simulate(PAPER, motion, frame_start=frame_start, n_save=201)
    grid_max = float(np.max(np.abs(np.asarray(sim.rod_force))))
    scale = S * math.hypot(A1, A2) / (A1 * A2)
    peak = float(got["peak_rod_force"])
    assert grid_max <= peak * (1 + 1e-12) <= grid_max + scale * math.log(2 * 201) / 100.0


@pytest.mark.slow
def test_frame_term_gradients_match_finite_differences():
    """Reverse mode (the transposed rule of the forward sensitivities; equal steps, so the loss
    is a smooth function of the control points) against central differences, for every
    simulated term; forward mode gives the same Jacobian."""
    free, _ = _motion()
    manoeuvre = jboom.Manoeuvre(A0, AT, 1.0)
    criterion = WeightedCriterion(dict.fromkeys(FRAME_TERMS, 1.0), simulation=FIXED)

    @jax.jit
    def squares(x):
        terms = criterion.normalised_squares(PAPER, SPACE.motion(x, manoeuvre))
        return jnp.stack([terms[name] for name in FRAME_TERMS])

    jacobian = np.asarray(jax.jit(jax.jacrev(squares))(free))
    forward = np.asarray(jax.jit(jax.jacfwd(squares))(free))
    np.testing.assert_allclose(forward, jacobian, rtol=1e-12, atol=1e-12 * np.abs(jacobian).max())
    rng = np.random.default_rng(1)
    h = 1e-5
    for _ in range(2):
        v = rng.normal(size=free.size)
        fd = (np.asarray(squares(free + h * v)) - np.asarray(squares(free - h * v))) / (2 * h)
        for i, name in enumerate(FRAME_TERMS):
            scale = np.linalg.norm(jacobian[i])
            assert jacobian[i] @ v == pytest.approx(fd[i], rel=1e-6, abs=1e-9 * scale), name


@pytest.mark.slow
def test_frame_term_design_derivative_matches_finite_differences():
    """The frame terms' derivative with respect to the stiffness (a design sensitivity: forward
    mode through the same simulation) against central differences."""
    _, motion = _motion()
    criterion = WeightedCriterion(dict.fromkeys(FRAME_TERMS, 1.0), simulation=FIXED)

    @jax.jit
    def squares(stiffness):
        terms = criterion.normalised_squares(jboom.BoomParameters(stiffness=stiffness), motion)
        return jnp.stack([terms[name] for name in FRAME_TERMS])

    c, h = 5e5, 5e5 * 1e-5
    derivative = np.asarray(jax.jit(jax.jacfwd(squares))(c))
    fd = (np.asarray(squares(c + h)) - np.asarray(squares(c - h))) / (2 * h)
    np.testing.assert_allclose(derivative, fd, rtol=1e-6)


@pytest.mark.slow
def test_optimum_of_a_frame_term_has_its_implicit_derivative():
    """d x*/d c of an optimum with a frame term (implicit function theorem through the forward
    sensitivities) against central differences of re-solved optima."""
    space = jboom.SplineSpace(n_control=8)
    manoeuvre = jboom.Manoeuvre(A0, AT, 1.0)
    criterion = WeightedCriterion({"torque": 1.0, "deflection": 1.0}, simulation=FIXED)
    settings = jboom.MinimizeSettings(gtol=1e-12, max_iterations=400)

    @jax.jit
    def optimum(stiffness):
        params = jboom.BoomParameters(stiffness=stiffness)
        result = jboom.solve_motion(params, manoeuvre, space, criterion, settings)
        return result.motion.coefficients

    c, h = 5e5, 5e5 * 1e-4
    derivative = np.asarray(jax.jit(jax.jacfwd(optimum))(c))
    fd = (np.asarray(optimum(c + h)) - np.asarray(optimum(c - h))) / (2 * h)
    assert np.abs(derivative).max() > 0
    np.testing.assert_allclose(derivative, fd, rtol=0, atol=1e-4 * np.abs(fd).max())


@pytest.mark.slow
def test_closed_form_residual_amplitude_matches_simulated_hold():
    """After a smooth optimum (small oscillation), the simulated free oscillation in the hold
    phase has the closed-form amplitude A_res (the boom held still by the static torque)."""
    result = jboom.optimize_motion(PAPER, jboom.Manoeuvre(A0, AT, 1.0))
    n_save, n_hold = 201, 8001
    sim = jboom.simulate(
        PAPER, result.motion, frame_start="equilibrium", n_save=n_save, hold=0.5, n_hold=n_hold
    )
    assert bool(sim.succeeded)
    assert np.asarray(sim.t).shape == (n_save + n_hold,)
    i = n_save - 1
    closed = float(residual_amplitude(PAPER, AT, sim.phi[i], sim.phi_dot[i]))
    hold = np.asarray(sim.phi)[n_save:] - float(jboom.static_frame_angle(PAPER, AT))
    simulated = float(np.max(np.abs(hold)))
    assert closed < 5e-3  # rad: a small oscillation
    assert simulated == pytest.approx(closed, rel=1e-4)
    # The hold phase holds the boom still with the static torque.
    np.testing.assert_allclose(np.asarray(sim.alpha)[n_save:], AT, rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.asarray(sim.torque)[n_save:], S * math.cos(AT), rtol=1e-12)


@pytest.mark.slow
def test_residual_penalty_drives_the_residual_vibration_down():
    """Weighting the residual amplitude removes the vibration left after the optimum of the
    RMS torque at almost no cost in RMS torque (L-BFGS through the simulation)."""
    manoeuvre = jboom.Manoeuvre(A0, AT, 1.0)
    plain = jboom.optimize_motion(PAPER, manoeuvre, SPACE)
    criterion = WeightedCriterion(
        {"torque": 1.0, "residual": 100.0}, frame_start="equilibrium", simulation=FIXED
    )
    result = jboom.optimize_motion(
        PAPER, manoeuvre, SPACE, criterion, jboom.MinimizeSettings(gtol=1e-6)
    )
    assert bool(result.converged)
    terms = eqx.filter_jit(criterion_terms)
    before = terms(PAPER, plain.motion, frame_start="equilibrium")
    after = terms(PAPER, result.motion, frame_start="equilibrium")
    assert float(after["residual"]) < 1e-2 * float(before["residual"])
    assert float(after["torque"]) < 1.001 * float(before["torque"])
    assert float(result.criterion) <= float(plain.criterion) * math.sqrt(
        1 + 100 * (float(before["residual"]) * K / S) ** 2
    )


@pytest.mark.parametrize(
    "weights,needle",
    [
        ({"torque": 1.0, "vibration": 1.0}, "vibration"),
        ({"torque": -1.0}, "weight of 'torque'"),
        ({"residual": float("nan")}, "weight of 'residual'"),
        ({}, "at least one term"),
    ],
)
def test_bad_weights_are_parameter_errors(weights, needle):
    with pytest.raises(jboom.ParameterError, match=needle):
        WeightedCriterion(weights)


def test_bad_settings_are_parameter_errors():
    with pytest.raises(jboom.ParameterError, match="frame_start"):
        WeightedCriterion({"residual": 1.0}, frame_start="rest")
    with pytest.raises(jboom.ParameterError, match="sharpness"):
        WeightedCriterion({"peak_rod_force": 1.0}, sharpness=0.0)
