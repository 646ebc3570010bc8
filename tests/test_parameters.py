"""`BoomParameters`' derived quantities ($J_1 = m_1 l_1^2/3$, $J_2 = m_2 l_2^2/3$, the frame's
gravity arm $= l_2$) follow their inputs: `jax.grad` gives total derivatives (against central
finite differences of rebuilt parameters), `eqx.tree_at` and `jax.vmap` see them change, and an
explicit override stays fixed."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jboom

# Central differences with the relative step eps^(1/3), which balances their truncation error
# (h^2) against rounding (eps/h): some derivatives here are hundreds of times smaller than
# f/x, where the step sqrt(eps) leaves rounding errors near 1e-6 relative.
STEP = np.cbrt(np.finfo(float).eps)
INPUTS = ["boom_length", "boom_mass", "frame_length", "frame_mass"]
MANOEUVRE = jboom.Manoeuvre(np.deg2rad(45.0), np.deg2rad(85.0), 1.0)
SPACE = jboom.SplineSpace(n_control=10)
# A fixed-step simulation is a smooth function of the parameters (an adaptive controller's
# accepted steps would make it piecewise smooth at the level of its tolerance).
SETTINGS = jboom.SimulationSettings(fixed_steps=200)


def _motion():
    free = SPACE.free_part(SPACE.initial_coefficients(MANOEUVRE.alpha_start, MANOEUVRE.alpha_end))
    free = free + 0.02 * np.random.default_rng(0).normal(size=free.shape)
    return SPACE.motion(jnp.asarray(free), MANOEUVRE)


MOTION = _motion()


def rms_torque(params):
    return jboom.RMSTorque()(params, MOTION)


def residual_after_move(params):
    """The frame's residual vibration after the move: simulated (2b), then $A_{res}$."""
    sim = jboom.simulate(params, MOTION, frame_start="equilibrium", n_save=2, settings=SETTINGS)
    return jboom.residual_amplitude(params, sim.alpha[-1], sim.phi[-1], sim.phi_dot[-1])


def cylinder_frequency(params):
    return jboom.frame_natural_frequency(params, "cylinder")


def _total_derivative_check(quantity, field, **fixed):
    """`jax.grad` of `quantity` with respect to the input `field` equals the central finite
    difference of `quantity` at rebuilt parameters (the derived values recomputed)."""
    x0 = float(getattr(jboom.BoomParameters(**fixed), field))

    def of(value):
        return quantity(jboom.BoomParameters(**{field: value}, **fixed))

    h = STEP * x0
    fd = (float(of(x0 + h)) - float(of(x0 - h))) / (2 * h)
    params = jboom.BoomParameters(**fixed)
    grad = getattr(jax.grad(quantity)(params), field)
    assert float(grad) == pytest.approx(fd, rel=1e-6), field
    # The same through eqx.tree_at on the leaf.
    grad_leaf = jax.grad(lambda v: quantity(eqx.tree_at(lambda p: getattr(p, field), params, v)))
    assert float(grad_leaf(jnp.asarray(x0))) == pytest.approx(fd, rel=1e-6), field
    return float(grad)


@pytest.mark.parametrize("field", ["boom_length", "boom_mass"])
def test_rms_torque_total_derivatives(field):
    _total_derivative_check(rms_torque, field)


def test_rms_torque_derivative_in_boom_length_includes_the_inertia():
    """$dM_{rms}/dl_1$ is the partial derivative at fixed $J_1$ plus
    $\\partial M_{rms}/\\partial J_1 \\cdot 2 m_1 l_1/3$, and the two differ."""
    p = jboom.BoomParameters()
    total = float(jax.grad(rms_torque)(p).boom_length)
    fixed = jboom.BoomParameters(boom_inertia=p.boom_inertia)
    partial = jax.grad(rms_torque)(fixed)
    chain = float(partial.boom_length) + float(partial.boom_inertia) * 2 * 300.0 * 4.0 / 3
    assert total == pytest.approx(chain, rel=1e-12)
    assert abs(total - float(partial.boom_length)) > 0.05 * abs(total)


@pytest.mark.slow
@pytest.mark.parametrize("field", INPUTS)
def test_residual_vibration_total_derivatives(field):
    _total_derivative_check(residual_after_move, field)


@pytest.mark.parametrize("field", INPUTS)
def test_cylinder_mode_frequency_total_derivatives(field):
    _total_derivative_check(cylinder_frequency, field)


def test_an_override_stays_fixed():
    p = jboom.BoomParameters(boom_inertia=2000.0, frame_inertia=150.0, frame_gravity_arm=1.0)
    q = eqx.tree_at(
        lambda p: (p.boom_length, p.boom_mass, p.frame_length, p.frame_mass),
        p,
        (5.0, 1.0, 3.0, 7.0),
    )
    assert (float(q.boom_inertia), float(q.frame_inertia), float(q.frame_gravity_arm)) == (
        2000.0,
        150.0,
        1.0,
    )
    # The derivatives of the overridden values are with respect to their own leaves alone.
    g = jax.grad(lambda p: p.frame_inertia + p.boom_inertia + p.frame_gravity_arm)(p)
    assert [float(getattr(g, f)) for f in INPUTS] == [0.0] * 4
    assert (float(g.boom_inertia), float(g.frame_inertia), float(g.frame_gravity_arm)) == (
        1.0,
        1.0,
        1.0,
    )
    # An override can itself be replaced by tree_at.
    r = eqx.tree_at(lambda p: p.boom_inertia, p, jnp.asarray(2500.0))
    assert float(r.boom_inertia) == 2500.0


def test_tree_at_on_an_input_changes_the_derived_values():
    p = eqx.tree_at(lambda p: (p.boom_length, p.frame_length), jboom.BoomParameters(), (5.0, 3.0))
    assert float(p.boom_inertia) == pytest.approx(300.0 * 25.0 / 3, rel=1e-15)
    assert float(p.frame_inertia) == pytest.approx(100.0 * 9.0 / 3, rel=1e-15)
    assert float(p.frame_gravity_arm) == 3.0
    assert float(p.driven_inertia) == pytest.approx(300.0 * 25.0 / 3 + 900.0 * 25.0, rel=1e-15)


def _derived(p):
    return jnp.stack([p.boom_inertia, p.frame_inertia, p.frame_gravity_arm])


@pytest.mark.parametrize("overrides", [False, True])
def test_vmap_over_a_batch(overrides):
    lengths = np.array([3.0, 4.0, 5.0])
    extra = (
        dict(boom_inertia=[1e3, 2e3, 3e3], frame_inertia=150.0, frame_gravity_arm=1.0)
        if overrides
        else {}
    )
    batch = jboom.broadcast_batch(jboom.BoomParameters(boom_length=lengths, **extra))
    assert jax.tree.structure(batch) == jax.tree.structure(jboom.BoomParameters(**extra))
    derived = np.asarray(jax.vmap(_derived)(batch))
    if overrides:
        expected = np.array([[1e3, 150.0, 1.0], [2e3, 150.0, 1.0], [3e3, 150.0, 1.0]])
    else:
        expected = np.array([[300.0 * l**2 / 3, 100.0 * 4.0 / 3, 2.0] for l in lengths])
    np.testing.assert_allclose(derived, expected, rtol=1e-15)
    # Lane i of the batched criterion equals the criterion of lane i alone.
    batched = jax.vmap(rms_torque)(batch)
    lanes = [rms_torque(jax.tree.map(lambda x, i=i: x[i], batch)) for i in range(lengths.size)]
    np.testing.assert_allclose(np.asarray(batched), np.asarray(lanes), rtol=1e-14)
    # Per-lane gradients with respect to l1 are total derivatives too.
    grads = jax.vmap(jax.grad(rms_torque))(batch).boom_length
    for i, length in enumerate(lengths):
        single = jboom.BoomParameters(
            boom_length=length,
            **{k: np.asarray(v)[i] if np.ndim(v) else v for k, v in extra.items()},
        )
        assert float(grads[i]) == pytest.approx(
            float(jax.grad(rms_torque)(single).boom_length), rel=1e-12
        )


def test_overrides_are_validated_and_derived_values_are_not_leaves():
    with pytest.raises(jboom.ParameterError, match="boom_inertia"):
        jboom.BoomParameters(boom_inertia=-1.0)
    with pytest.raises(jboom.ParameterError, match="frame_gravity_arm"):
        jboom.BoomParameters(frame_gravity_arm=-1.0)
    # the stability check uses the effective arm (derived l2, or the override)
    with pytest.raises(jboom.ParameterError, match="too soft"):
        jboom.BoomParameters(stiffness=490.0)
    jboom.BoomParameters(stiffness=490.0, frame_gravity_arm=0.1)
    n_inputs = len(jax.tree.leaves(jboom.BoomParameters()))
    assert len(jax.tree.leaves(jboom.BoomParameters(boom_inertia=1.0))) == n_inputs + 1
