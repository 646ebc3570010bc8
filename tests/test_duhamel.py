"""The frame's end state by variation of constants (`SimulationSettings(solver="duhamel")`,
`jboom._simulation.duhamel`) against independent references: scipy's DOP853 on (2b) and its variational
equations at rtol 1e-13 (`test_constraints.Reference`), and the optimum of the torque +
residual criterion against that reference's gradient; its bad input."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_constraints import Reference

import jboom
from jboom._criteria.constraints import residual_constraint
from jboom._problems.zero_residual import frame_end_forward
from jboom._simulation.duhamel import frame_end_duhamel, panels_for
from jboom._simulation.frame import frame_initial_angle
from jboom.reference.frame import frame_reference

A0, AT = np.deg2rad(45.0), np.deg2rad(85.0)


def _setup(stiffness, duration):
    params = jboom.BoomParameters(stiffness=stiffness)
    manoeuvre = jboom.Manoeuvre(A0, AT, duration)
    space = jboom.SplineSpace(n_control=20)
    settings = jboom.SimulationSettings(
        solver="duhamel", fixed_steps=jboom.fixed_steps_for(params, duration)
    )
    return params, manoeuvre, space, settings


def _perturbed_quintic(space):
    x = np.asarray(space.free_part(space.initial_coefficients(A0, AT)))
    return x + 0.01 * np.sin(np.arange(space.n_free))


@pytest.mark.parametrize(
    "stiffness, duration, frame_start",
    [(1e5, 1.0, "zero"), (5e5, 1.0, "equilibrium"), (5e5, 3.0, "zero")],
)
def test_constraint_and_jacobian_match_dop853(stiffness, duration, frame_start):
    """The scaled residual $(\\varphi(T) - \\varphi_{eq}, \\dot\\varphi(T)/\\omega)/d$ and its
    Jacobian (reverse mode through the Picard iteration) against DOP853 and its variational
    equations, to 1e-10 (in units of the static deflection d) and 1e-8 of the Jacobian."""
    params, manoeuvre, space, settings = _setup(stiffness, duration)
    ref = Reference(stiffness, duration, frame_start)
    x = _perturbed_quintic(space)

    def constraint(free):
        motion = space.motion(free, manoeuvre)
        phi, phi_dot, ok = frame_end_forward(params, motion, frame_start, settings)
        return residual_constraint(params, motion(duration), phi, phi_dot), ok

    (value, ok), jac = jax.jit(
        lambda y: (constraint(y), jax.jacrev(lambda z: constraint(z)[0])(y))
    )(jnp.asarray(x))
    expected, expected_jac = ref.constraint(x)
    assert bool(ok)
    np.testing.assert_allclose(value, expected, rtol=0, atol=1e-10)
    np.testing.assert_allclose(jac, expected_jac, rtol=0, atol=1e-8 * np.abs(expected_jac).max())


def test_end_state_is_converged_in_the_panels_and_iterations():
    """Twice the nodes per panel and more Picard iterations change the end state by round-off
    only (the discretisation, not the reference, limits the agreement above)."""
    params, manoeuvre, space, settings = _setup(1e5, 3.0)
    motion = space.motion(jnp.asarray(_perturbed_quintic(space)), manoeuvre)
    panels = panels_for(settings.fixed_steps, space.n_intervals)
    base = np.array(frame_end_duhamel(params, motion, 0.0, panels)[:2])
    finer = np.array(frame_end_duhamel(params, motion, 0.0, 2 * panels, iterations=16)[:2])
    d = float(params.static_moment / params.frame_spring_stiffness)
    omega = float(jboom.frame_natural_frequency(params))
    np.testing.assert_allclose(base / [d, d * omega], finer / [d, d * omega], rtol=0, atol=1e-12)


def test_too_few_picard_iterations_are_reported():
    params, manoeuvre, space, settings = _setup(1e5, 3.0)
    motion = space.motion(jnp.asarray(_perturbed_quintic(space)), manoeuvre)
    panels = panels_for(settings.fixed_steps, space.n_intervals)
    assert not bool(frame_end_duhamel(params, motion, 0.0, panels, iterations=1)[2])
    assert bool(frame_end_duhamel(params, motion, 0.0, panels)[2])


@pytest.mark.slow
def test_vmapped_over_stiffness_equals_single_lanes():
    stiffness = jnp.array([1e5, 5e5, 2e6])
    params = jboom.BoomParameters(stiffness=stiffness)
    _, manoeuvre, space, _ = _setup(1e5, 1.0)
    settings = jboom.SimulationSettings(
        solver="duhamel", fixed_steps=jboom.fixed_steps_for(params, 1.0)
    )
    motion = space.motion(jnp.asarray(_perturbed_quintic(space)), manoeuvre)

    def end(p):
        phi0 = frame_initial_angle(p, motion(0.0), "equilibrium")
        return jnp.stack(frame_end_forward(p, motion, "equilibrium", settings)[:2]), phi0

    batched, _ = jax.vmap(end)(jboom.broadcast_batch(params))
    for i, c in enumerate(np.asarray(stiffness)):
        single, _ = end(jboom.BoomParameters(stiffness=float(c)))
        np.testing.assert_allclose(batched[i], single, rtol=1e-13, atol=1e-16)


@pytest.mark.slow
def test_torque_plus_residual_optimum_is_stationary_for_the_reference():
    """`solve_motion` of RMS torque + residual vibration with the Duhamel end state (Newton
    with the Gauss-Newton curvature): the reference (DOP853 variational equations) gives the
    same criterion to 1e-10 and a gradient of the loss at most 1e-6 of the torque term's at
    the optimum (stationary), and the dopri8 path the same optimum to 1e-9."""
    params, manoeuvre, space, settings = _setup(5e5, 1.0)
    results = {}
    for solver in ("duhamel", "dopri8"):
        simulation = jboom.SimulationSettings(solver=solver, fixed_steps=settings.fixed_steps)
        criterion = jboom.WeightedCriterion({"torque": 1.0, "residual": 1.0}, simulation=simulation)
        results[solver] = jax.jit(lambda p, m, c=criterion: jboom.solve_motion(p, m, space, c))(
            params, manoeuvre
        )
    result = results["duhamel"]
    assert bool(result.converged)
    x = np.asarray(space.free_part(result.motion.coefficients))
    ref = Reference(5e5, 1.0, "zero")
    loss, loss_grad = ref.loss(x)
    c, c_jac = ref.constraint(x)
    total = loss + c @ c
    gradient = loss_grad + 2 * c_jac.T @ c
    static_moment = float(params.static_moment)
    np.testing.assert_allclose(float(result.criterion), static_moment * np.sqrt(total), rtol=1e-10)
    assert np.linalg.norm(gradient) <= 1e-6 * np.linalg.norm(loss_grad)
    np.testing.assert_allclose(
        float(result.criterion), float(results["dopri8"].criterion), rtol=1e-9
    )


def test_duhamel_needs_fixed_steps():
    with pytest.raises(jboom.ParameterError, match="fixed_steps"):
        jboom.SimulationSettings(solver="duhamel")


def test_unknown_solver_lists_duhamel():
    with pytest.raises(jboom.ParameterError, match="duhamel"):
        jboom.SimulationSettings(solver="euler")


@pytest.mark.parametrize("use", ["simulate", "deflection term"])
def test_duhamel_refuses_what_needs_the_frame_history(use):
    params, manoeuvre, space, settings = _setup(5e5, 1.0)
    motion = space.motion(jnp.asarray(_perturbed_quintic(space)), manoeuvre)
    with pytest.raises(jboom.ParameterError, match="end state"):
        if use == "simulate":
            jboom.simulate(params, motion, settings=settings)
        else:
            criterion = jboom.WeightedCriterion(
                {"torque": 1.0, "deflection": 1.0}, simulation=settings
            )
            criterion.loss(params, motion)


@pytest.mark.slow  # about 30 s: compiles both SQP solves
def test_zero_residual_sqp_with_duhamel_satisfies_kkt_of_the_reference():
    """The zero-residual condition by SQP with the Duhamel end state (constraint Jacobian by
    reverse mode): the scipy reference (DOP853 at rtol 1e-13) finds the frame at rest in
    equilibrium (scaled residual below 1e-9) and the reference gradient of the RMS torque in
    the span of the constraint's Jacobian (KKT) to 1e-6; the default SQP (Dopri8 steps, the
    transition matrix) has the same optimum to 1e-9."""
    params, manoeuvre, space, settings = _setup(5e5, 1.0)
    results = {}
    for name, simulation in (("duhamel", settings), ("dopri8", None)):
        constraints = jboom.MotionConstraints(zero_residual=True, simulation=simulation)
        results[name] = jboom.optimize_motion(
            params, manoeuvre, space, constraints=constraints, frame_start="equilibrium"
        )
    x = np.asarray(space.free_part(results["duhamel"].motion.coefficients))
    ref = Reference(5e5, 1.0, "equilibrium")
    value, jac = ref.constraint(x)
    assert np.linalg.norm(value) < 1e-9
    _, gradient = ref.loss(x)
    multipliers, *_ = np.linalg.lstsq(jac.T, -gradient, rcond=None)
    assert np.linalg.norm(gradient + jac.T @ multipliers) <= 1e-6 * np.linalg.norm(gradient)
    np.testing.assert_allclose(
        float(results["duhamel"].criterion), float(results["dopri8"].criterion), rtol=1e-9
    )


def test_sweep_config_passes_the_frame_solver():
    """A sweep's fixed `frame_solver = "duhamel"` reaches the criterion of every point (and a
    criterion it does not apply to is refused, as for `jboom optimize`)."""
    from jboom._studies.sweep import sweep_config_from_mapping

    config = sweep_config_from_mapping(
        {"stiffness": "1e5:1e6:3", "weights": {"residual": 1.0}, "frame_solver": "duhamel"}
    )
    assert config.criterion().simulation.solver == "duhamel"
    with pytest.raises(jboom.ParameterError, match="duhamel"):
        sweep_config_from_mapping(
            {"stiffness": "1e5:1e6:3", "weights": {"deflection": 1.0}, "frame_solver": "duhamel"}
        ).base()


@pytest.mark.slow  # about a minute: the batch's final measures compile diffrax's simulation
def test_vmapped_sweep_with_duhamel_matches_the_scipy_reference():
    """`solve_batch` of torque + residual with the Duhamel end state over three stiffness
    values: every lane converges, and its criterion $S\\sqrt{(M_{rms}/S)^2 +
    (A_{res}/d)^2}$ agrees with scipy's DOP853 evaluation of its own optimum to 1e-9."""
    from jboom._studies.batch import FrameSettings, broadcast_batch, solve_batch

    stiffness = np.array([2e5, 5e5, 1.2e6])
    space = jboom.SplineSpace(n_control=10)
    steps = jboom.fixed_steps_for(jboom.BoomParameters(stiffness=stiffness), 1.0)
    criterion = jboom.WeightedCriterion(
        {"torque": 1.0, "residual": 1.0},
        simulation=jboom.SimulationSettings(solver="duhamel", fixed_steps=steps),
    )
    batched = solve_batch(
        broadcast_batch(jboom.BoomParameters(stiffness=stiffness)),
        broadcast_batch(jboom.Manoeuvre(), stiffness.size),
        space,
        criterion,
        jboom.MinimizeSettings(gtol=1e-6),
        FrameSettings(max_steps=1024),
    )
    assert np.all(np.asarray(batched.converged))
    s = float(jboom.BoomParameters().static_moment)
    for i, c in enumerate(stiffness):
        motion = jboom.BoomMotion(jnp.asarray(batched.coefficients[i]), 1.0, space.degree)
        ref = frame_reference(motion, c, "zero", ("rms_torque", "residual_amplitude"))
        d = s / (4.0 * c)
        expected = s * np.hypot(ref["rms_torque"] / s, ref["residual_amplitude"] / d)
        assert float(batched.criterion[i]) == pytest.approx(expected, rel=1e-9)


def test_picard_iterations_are_sized_from_the_parameters():
    """`picard_iterations_for`: 5 for the paper's case (3 reach round-off there), more for a
    soft base, where that many converge to DOP853's end state; a base too soft for the
    method is refused with the fix named."""
    from jboom._simulation.duhamel import MAX_PICARD_ITERATIONS, picard_iterations_for
    from jboom._simulation.frame import equal_step_settings

    assert picard_iterations_for(jboom.BoomParameters(), 1.0) == 5
    params, manoeuvre, space, _ = _setup(2e4, 1.0)
    settings = equal_step_settings(params, 1.0, jboom.fixed_steps_for(params, 1.0), "duhamel")
    assert 8 < settings.picard_iterations <= MAX_PICARD_ITERATIONS
    x = _perturbed_quintic(space)

    def constraint(free):
        motion = space.motion(free, manoeuvre)
        phi, phi_dot, ok = frame_end_forward(params, motion, "zero", settings)
        return residual_constraint(params, motion(1.0), phi, phi_dot), ok

    value, ok = jax.jit(constraint)(jnp.asarray(x))
    assert bool(ok)
    expected, _ = Reference(2e4, 1.0, "zero").constraint(x)
    np.testing.assert_allclose(value, expected, rtol=0, atol=1e-10)
    with pytest.raises(jboom.ParameterError, match="too strong.*dopri8"):
        equal_step_settings(jboom.BoomParameters(stiffness=3000.0), 10.0, 500, "duhamel")


def test_picard_iterations_setting_is_checked():
    with pytest.raises(jboom.ParameterError, match="picard_iterations"):
        jboom.SimulationSettings(solver="duhamel", fixed_steps=100, picard_iterations=0)


def test_long_moves_chain_the_panels_by_cumsum_the_same(monkeypatch):
    """Beyond `_MATRIX_CUMSUM_LIMIT` panels the running sum is `jnp.cumsum`: the same end
    state to round-off."""
    import jboom._simulation.duhamel as duhamel

    params, manoeuvre, space, settings = _setup(5e5, 1.0)
    motion = space.motion(jnp.asarray(_perturbed_quintic(space)), manoeuvre)
    panels = panels_for(settings.fixed_steps, space.n_intervals)
    by_matrix = np.array(frame_end_duhamel(params, motion, 0.0, panels)[:2])
    monkeypatch.setattr(duhamel, "_MATRIX_CUMSUM_LIMIT", 0)
    by_cumsum = np.array(frame_end_duhamel(params, motion, 0.0, panels)[:2])
    np.testing.assert_allclose(by_cumsum, by_matrix, rtol=1e-13, atol=1e-16)
