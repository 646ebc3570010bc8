"""Tests of the model's parameters and equations (paper eqs. 1-4, static equilibrium, natural
frequency) against independent references: closed forms written here in NumPy, scipy's brentq
and solve_ivp, and central finite differences."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import jboom

# The paper's values, written out independently of jboom's defaults.
PAPER = dict(m1=300.0, m2=100.0, m=900.0, l1=4.0, l2=2.0, g=9.81, c=5e5, arm=2.0, phi0=0.0)


def reference_static_angle(alpha, **overrides):
    """Root of 0 = -S cos a - m2 g arm cos phi - c l2^2 (phi - phi0), by brentq."""
    v = {**PAPER, **overrides}
    S = (v["m"] + v["m1"] / 2) * v["g"] * v["l1"]
    k = v["c"] * v["l2"] ** 2
    w = v["m2"] * v["g"] * v["arm"]

    def residual(phi):
        return -S * math.cos(alpha) - w * math.cos(phi) - k * (phi - v["phi0"])

    # The residual is strictly decreasing (k > w); bracket the root generously.
    half_width = (S + w) / (k - w) + 1.0
    centre = v["phi0"]
    return brentq(
        residual,
        centre - half_width,
        centre + half_width,
        xtol=1e-16,
        rtol=4 * np.finfo(float).eps,
        maxiter=500,
    )


# --------------------------------------------------------------------------------------------
# Parameters


def test_defaults_are_the_papers():
    p = jboom.BoomParameters()
    m1, m2, m, l1, l2, g = (PAPER[k] for k in ("m1", "m2", "m", "l1", "l2", "g"))
    assert float(p.boom_inertia) == pytest.approx(m1 * l1**2 / 3, rel=1e-15)
    assert float(p.boom_inertia) == pytest.approx(1600.0, rel=1e-15)
    assert float(p.frame_inertia) == pytest.approx(m2 * l2**2 / 3, rel=1e-15)
    assert float(p.frame_inertia) == pytest.approx(133.33333333333334, rel=1e-15)
    assert float(p.driven_inertia) == pytest.approx(m1 * l1**2 / 3 + m * l1**2, rel=1e-15)
    assert float(p.driven_inertia) == pytest.approx(16000.0, rel=1e-15)
    assert float(p.static_moment) == pytest.approx((m + m1 / 2) * g * l1, rel=1e-15)
    assert float(p.static_moment) == pytest.approx(41202.0, rel=1e-15)
    assert float(p.frame_spring_stiffness) == pytest.approx(PAPER["c"] * l2**2, rel=1e-15)
    assert float(p.frame_gravity_arm) == l2
    assert float(p.frame_gravity_moment) == pytest.approx(m2 * g * l2, rel=1e-15)
    assert float(p.frame_rest_angle) == 0.0
    assert float(p.boom_mount) == 0.5
    assert float(p.frame_mount) == 1.0
    assert p.stiffness.dtype == jnp.float64


def test_overrides_are_honoured():
    p = jboom.BoomParameters(boom_inertia=2000.0, frame_inertia=150.0, frame_gravity_arm=1.0)
    assert float(p.boom_inertia) == 2000.0
    assert float(p.frame_inertia) == 150.0
    assert float(p.frame_gravity_arm) == 1.0
    assert float(p.driven_inertia) == pytest.approx(2000.0 + 900.0 * 16.0, rel=1e-15)
    assert float(p.frame_gravity_moment) == pytest.approx(100.0 * 9.81 * 1.0, rel=1e-15)
    # Overriding the masses changes the derived default inertias.
    q = jboom.BoomParameters(boom_mass=600.0, frame_length=3.0)
    assert float(q.boom_inertia) == pytest.approx(600.0 * 16.0 / 3, rel=1e-15)
    assert float(q.frame_inertia) == pytest.approx(100.0 * 9.0 / 3, rel=1e-15)
    assert float(q.frame_gravity_arm) == 3.0


POSITIVE_FIELDS = [
    "boom_mass",
    "frame_mass",
    "boom_length",
    "frame_length",
    "gravity",
    "stiffness",
    "boom_inertia",
    "frame_inertia",
    "boom_mount",
    "frame_mount",
]


@pytest.mark.parametrize("field", POSITIVE_FIELDS)
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_non_positive_values_are_rejected(field, value):
    with pytest.raises(jboom.ParameterError, match=field):
        jboom.BoomParameters(**{field: value})


@pytest.mark.parametrize(
    "field", [*POSITIVE_FIELDS, "payload_mass", "frame_rest_angle", "frame_gravity_arm"]
)
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_values_are_rejected(field, value):
    with pytest.raises(jboom.ParameterError, match=field):
        jboom.BoomParameters(**{field: value})


def test_negative_payload_and_arm_are_rejected_zero_allowed():
    with pytest.raises(jboom.ParameterError, match="payload_mass"):
        jboom.BoomParameters(payload_mass=-1.0)
    with pytest.raises(jboom.ParameterError, match="frame_gravity_arm"):
        jboom.BoomParameters(frame_gravity_arm=-0.5)
    p = jboom.BoomParameters(payload_mass=0.0)
    assert float(p.driven_inertia) == pytest.approx(1600.0, rel=1e-15)
    assert float(p.static_moment) == pytest.approx(150.0 * 9.81 * 4.0, rel=1e-15)
    assert float(jboom.BoomParameters(frame_gravity_arm=0.0).frame_gravity_moment) == 0.0


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(stiffness=100.0),  # c l2^2 = 400 < m2 g l2 = 1962
        dict(stiffness=490.0),
        # exact equality c l2^2 == m2 g arm (= 2000) is rejected too
        dict(stiffness=500.0, gravity=10.0, frame_mass=100.0, frame_length=2.0),
    ],
)
def test_too_soft_stiffness_is_rejected(kwargs):
    with pytest.raises(jboom.ParameterError, match="stiffness"):
        jboom.BoomParameters(**kwargs)


def test_just_stiff_enough_is_accepted():
    p = jboom.BoomParameters(stiffness=500.0 * (1 + 1e-9), gravity=10.0)
    assert float(p.frame_spring_stiffness) > float(p.frame_gravity_moment)


# --------------------------------------------------------------------------------------------
# Static equilibrium

ALPHAS_DEG = [-30.0, 0.0, 45.0, 60.0, 85.0, 90.0, 120.0]
STIFFNESSES = [2000.0, 1e4, 1e5, 5e5, 1e7]


@pytest.mark.parametrize("c", STIFFNESSES)
def test_static_frame_angle_matches_brentq(c):
    p = jboom.BoomParameters(stiffness=c)
    alphas = np.deg2rad(ALPHAS_DEG)
    expected = np.array([reference_static_angle(a, c=c) for a in alphas])
    # elementwise over an array of angles, and one angle at a time
    got = np.asarray(_static_angle(p, jnp.asarray(alphas)))
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-13)
    for a, e in zip(alphas, expected, strict=True):
        assert abs(float(_static_angle(p, a)) - e) <= 1e-13
    if c == 2000.0:  # very soft base: far from the linearised root
        linear = (-41202.0 * np.cos(alphas) - 1962.0) / (4 * c)
        assert np.max(np.abs(linear - expected)) > 0.1


def test_static_frame_angle_near_the_softness_limit():
    # c l2^2 = 2200 N m/rad > m2 g arm = 1962 N m: a valid, unique equilibrium
    c = 550.0
    p = jboom.BoomParameters(stiffness=c)
    alphas = np.deg2rad([30.0, 80.0])
    expected = np.array([reference_static_angle(a, c=c) for a in alphas])
    got = np.asarray(_static_angle(p, jnp.asarray(alphas)))
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-13)


def test_static_frame_angle_other_parameters():
    overrides = dict(m1=250.0, m2=150.0, m=500.0, l1=3.5, l2=1.5, g=9.8, c=3000.0, arm=0.75)
    overrides["phi0"] = 0.2
    p = jboom.BoomParameters(
        boom_mass=250.0,
        frame_mass=150.0,
        payload_mass=500.0,
        boom_length=3.5,
        frame_length=1.5,
        gravity=9.8,
        stiffness=3000.0,
        frame_gravity_arm=0.75,
        frame_rest_angle=0.2,
    )
    for a in np.deg2rad([10.0, 45.0, 80.0]):
        expected = reference_static_angle(a, **overrides)
        assert abs(float(_static_angle(p, a)) - expected) <= 1e-13


# Module-level jitted helpers: compiled once per input shape, reused by the tests.
_static_angle = jax.jit(jboom.static_frame_angle)
_grad_alpha = jax.jit(
    jax.grad(lambda c, a: jboom.static_frame_angle(jboom.BoomParameters(stiffness=c), a), argnums=1)
)
_grad_stiffness = jax.jit(
    jax.grad(lambda c, a: jboom.static_frame_angle(jboom.BoomParameters(stiffness=c), a), argnums=0)
)


@pytest.mark.parametrize("c", [2000.0, 1e5, 5e5])
@pytest.mark.parametrize("alpha_deg", [0.0, 45.0, 85.0])
def test_static_frame_angle_derivatives_match_finite_differences(c, alpha_deg):
    a = np.deg2rad(alpha_deg)
    h = 1e-5
    fd_alpha = (reference_static_angle(a + h, c=c) - reference_static_angle(a - h, c=c)) / (2 * h)
    hc = 1e-5 * c
    fd_c = (reference_static_angle(a, c=c + hc) - reference_static_angle(a, c=c - hc)) / (2 * hc)
    d_alpha = float(_grad_alpha(c, a))
    d_c = float(_grad_stiffness(c, a))
    if alpha_deg == 0.0:
        # cos is stationary at 0: the derivative in alpha vanishes
        assert abs(d_alpha) < 1e-12 and abs(fd_alpha) < 1e-9
    else:
        assert d_alpha == pytest.approx(fd_alpha, rel=1e-6)
    assert d_c == pytest.approx(fd_c, rel=1e-6)


def test_static_frame_angle_vmaps_over_a_stiffness_batch():
    cs = jnp.array([2000.0, 1e4, 1e5, 5e5, 1e7])
    a = np.deg2rad(45.0)
    via_constructor = jax.vmap(
        lambda c: jboom.static_frame_angle(jboom.BoomParameters(stiffness=c), a)
    )(cs)
    # vmap over a BoomParameters pytree whose stiffness leaf is batched
    base = jboom.BoomParameters()
    batched = eqx.tree_at(lambda p: p.stiffness, base, cs)
    axes = eqx.tree_at(
        lambda p: p.stiffness,
        jax.tree.map(lambda _: None, base),
        0,
        is_leaf=lambda x: x is None,
    )
    via_pytree = jax.vmap(jboom.static_frame_angle, in_axes=(axes, None))(batched, a)
    separate = np.array(
        [float(_static_angle(jboom.BoomParameters(stiffness=float(c)), a)) for c in cs]
    )
    expected = np.array([reference_static_angle(a, c=float(c)) for c in cs])
    np.testing.assert_allclose(np.asarray(via_constructor), separate, rtol=1e-14, atol=0)
    np.testing.assert_allclose(np.asarray(via_pytree), separate, rtol=1e-14, atol=0)
    np.testing.assert_allclose(separate, expected, rtol=0, atol=1e-13)


def test_grad_with_respect_to_the_parameter_pytree():
    # Explicit values make the inertias and the arm leaves of their own, so the cotangent
    # holds the partial derivatives with respect to them (the paper's values).
    p = jboom.BoomParameters(boom_inertia=1600.0, frame_inertia=400.0 / 3, frame_gravity_arm=2.0)
    a = np.deg2rad(60.0)
    g = jax.grad(lambda q: jboom.static_frame_angle(q, a))(p)
    assert isinstance(g, jboom.BoomParameters)
    assert all(np.isfinite(np.asarray(x)) for x in jax.tree.leaves(g))
    # compare a few leaves with central differences of the brentq root
    checks = {
        "stiffness": ("c", 5e5, 1.0),
        "payload_mass": ("m", 900.0, 1e-3),
        "boom_mass": ("m1", 300.0, 1e-3),
        "frame_gravity_arm": ("arm", 2.0, 1e-5),
        "frame_rest_angle": ("phi0", 0.0, 1e-6),
        "gravity": ("g", 9.81, 1e-5),
    }
    for field, (symbol, value, h) in checks.items():
        fd = (
            reference_static_angle(a, **{symbol: value + h})
            - reference_static_angle(a, **{symbol: value - h})
        ) / (2 * h)
        assert float(getattr(g, field)) == pytest.approx(fd, rel=1e-6), field
    # the statics do not involve the inertias
    assert float(g.frame_inertia) == 0.0
    assert float(g.boom_inertia) == 0.0


# --------------------------------------------------------------------------------------------
# Rod force, geometry


def test_rod_force_and_cylinder_length_match_eq3():
    rng = np.random.default_rng(0)
    torque = rng.uniform(-6e4, 6e4, 50)
    psi = rng.uniform(0.05, np.pi - 0.05, 50)
    for a1, a2 in [(0.5, 1.0), (0.8, 0.3), (1.2, 1.2)]:
        p = jboom.BoomParameters(boom_mount=a1, frame_mount=a2)
        length = np.sqrt(a1**2 + a2**2 - 2 * a1 * a2 * np.cos(psi))
        expected = torque * length / (a1 * a2 * np.sin(psi))
        got = np.asarray(jboom.rod_force(p, jnp.asarray(torque), jnp.asarray(psi)))
        np.testing.assert_allclose(got, expected, rtol=1e-13, atol=0)
        np.testing.assert_allclose(
            np.asarray(jboom.cylinder_length(p, jnp.asarray(psi))), length, rtol=1e-14
        )
    # the paper's case: at psi = 90 deg, F1 = M sqrt(a1^2 + a2^2) / (a1 a2)
    p = jboom.BoomParameters()
    f = float(jboom.rod_force(p, 1000.0, np.pi / 2))
    assert f == pytest.approx(1000.0 * np.sqrt(1.25) / 0.5, rel=1e-14)


def test_check_geometry_passes_for_the_papers_range():
    p = jboom.BoomParameters()
    psi = np.deg2rad(np.linspace(40.0, 90.0, 201))
    assert jboom.check_geometry(p, psi) is None
    assert jboom.check_geometry(p, psi, t=np.linspace(0.0, 1.0, 201)) is None


@pytest.mark.parametrize(
    "psi_deg", [[10.0, 1.0, -1.0, 10.0], [0.0, 30.0], [170.0, 180.0], [100.0, 179.0, 181.0]]
)
def test_check_geometry_rejects_psi_reaching_0_or_pi(psi_deg):
    p = jboom.BoomParameters()
    t = np.linspace(0.0, 1.0, len(psi_deg))
    with pytest.raises(jboom.GeometryError, match="psi"):
        jboom.check_geometry(p, np.deg2rad(psi_deg))
    with pytest.raises(jboom.GeometryError, match="t="):
        jboom.check_geometry(p, np.deg2rad(psi_deg), t=t)


def test_check_geometry_rejects_zero_cylinder_length():
    # equal mounts: the cylinder length 2 a sin(psi/2) vanishes as psi -> 0
    p = jboom.BoomParameters(boom_mount=1.0, frame_mount=1.0)
    with pytest.raises(jboom.GeometryError):
        jboom.check_geometry(p, np.array([0.5, 1e-7, 0.5]))
    # short equal mounts: sin(psi) is still above the margin but the length is not
    q = jboom.BoomParameters(boom_mount=0.1, frame_mount=0.1)
    psi = np.array([0.5, 5e-6, 0.5])
    assert np.sin(5e-6) > 1e-6 and 2 * 0.1 * np.sin(2.5e-6) < 1e-6
    with pytest.raises(jboom.GeometryError, match="cylinder length"):
        jboom.check_geometry(q, psi)
    # unequal mounts: the same angles are fine, the length stays >= |a1 - a2|
    jboom.check_geometry(jboom.BoomParameters(boom_mount=0.1, frame_mount=0.2), psi)


# --------------------------------------------------------------------------------------------
# Natural frequency


def test_frame_natural_frequency_closed_forms():
    p = jboom.BoomParameters()
    w = float(jboom.frame_natural_frequency(p))
    assert w == pytest.approx(math.sqrt(5e5 * 4.0 / (100.0 * 4.0 / 3)), rel=1e-14)
    assert w == pytest.approx(122.474487, rel=1e-8)
    assert w / (2 * math.pi) == pytest.approx(19.49, abs=5e-3)
    wc = float(jboom.frame_natural_frequency(p, "cylinder"))
    assert wc == pytest.approx(math.sqrt(2e6 / (400.0 / 3 + 1600.0 + 900.0 * 16.0)), rel=1e-14)
    with pytest.raises(ValueError, match="mode"):
        jboom.frame_natural_frequency(p, "frame")


@pytest.mark.parametrize("c", [2000.0, 5e5, 5e6])
def test_frame_natural_frequency_matches_simulated_small_oscillation(c):
    p = jboom.BoomParameters(stiffness=c, frame_gravity_arm=0.0)
    J2 = 100.0 * 2.0**2 / 3
    k = c * 2.0**2
    torque = (900.0 + 150.0) * 9.81 * 4.0 * math.cos(np.deg2rad(60.0))  # boom held at 60 deg
    phi_eq = -torque / k

    def rhs(t, y):
        return [y[1], (-torque - k * y[0]) / J2]

    def crossing(t, y):
        return y[0] - phi_eq

    crossing.direction = 1.0
    period_guess = 2 * math.pi * math.sqrt(J2 / k)
    sol = solve_ivp(
        rhs,
        (0.0, 10.5 * period_guess),
        [phi_eq - 1e-3, 0.0],
        method="DOP853",
        rtol=1e-12,
        atol=1e-15,
        events=crossing,
    )
    times = sol.t_events[0]
    assert len(times) >= 10
    period = (times[-1] - times[0]) / (len(times) - 1)
    measured = 2 * math.pi / period
    assert float(jboom.frame_natural_frequency(p)) == pytest.approx(measured, rel=1e-6)


@pytest.mark.parametrize("iterations", [6, 8])
@pytest.mark.parametrize("c", [2000.0, 5e5, 1e8])
def test_static_frame_angle_stays_converged_with_few_iterations(iterations, c):
    """Regression: once converged the iterate sits on a bracket end; the safeguard must keep
    the (round-off sized) Newton step there instead of bisecting away from the root."""
    p = jboom.BoomParameters(stiffness=c)
    for alpha in np.deg2rad([0.0, 45.0, 85.0]):
        expected = reference_static_angle(alpha, c=c)
        got = float(jboom.static_frame_angle(p, alpha, iterations=iterations))
        assert got == pytest.approx(expected, rel=1e-13, abs=1e-15)


@pytest.mark.parametrize("q", [0.2, 0.5, 0.9, 0.99, 0.999, 1 - 1e-6])
def test_static_frame_angle_default_steps_converge_up_to_the_stability_limit(q):
    """The default number of Newton steps reaches round-off over every boom angle for bases
    as soft as q = m2 g arm / (c l2^2) = 1 - 1e-6, where the root can lie within 1e-6 rad
    of a bracket end (cos(phi) near -1) and unclipped Newton steps overshoot it."""
    c = 1962.0 / (4.0 * q)  # m2 g arm = 1962 N m, l2 = 2 m
    p = jboom.BoomParameters(stiffness=c)
    alphas = np.deg2rad(np.linspace(-180.0, 180.0, 73))
    expected = np.array([reference_static_angle(a, c=c) for a in alphas])
    got = np.asarray(_static_angle(p, jnp.asarray(alphas)))
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


def test_static_frame_angle_of_an_element_does_not_depend_on_its_batch():
    """Each element stops on its own: batched with soft bases (which take more steps), an
    element's value is bit for bit its value in a batch of stiff bases of the same shape."""
    alphas = np.deg2rad(np.linspace(-60.0, 120.0, 7))
    batch = jax.jit(
        jax.vmap(lambda c: jboom.static_frame_angle(jboom.BoomParameters(stiffness=c), alphas))
    )
    with_soft = np.asarray(batch(jnp.asarray([5e5, 1962.0 / (4 * 0.99), 1e7, 1962.0 / 2])))
    stiff_only = np.asarray(batch(jnp.asarray([5e5, 1e7, 1e7, 5e5])))
    assert with_soft[0].tolist() == stiff_only[0].tolist()
    assert with_soft[2].tolist() == stiff_only[2].tolist()
    expected = [reference_static_angle(a, c=1e7) for a in alphas]
    np.testing.assert_allclose(with_soft[2], expected, rtol=0, atol=1e-13)


def test_static_frame_angle_two_steps_reach_round_off_for_the_papers_base():
    p = jboom.BoomParameters()  # q = m2 g arm / (c l2^2) ~ 1e-3
    alphas = np.deg2rad(np.linspace(-180.0, 180.0, 73))
    expected = np.array([reference_static_angle(a) for a in alphas])
    got = np.asarray(jboom.static_frame_angle(p, jnp.asarray(alphas), iterations=2))
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-15)
