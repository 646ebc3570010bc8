"""Equality-constrained SQP (`jboom._optim.sqp`) against scipy's SLSQP on analytic problems, and the
zero-residual boom problem solved by it (`jboom._problems.zero_residual`) against the augmented
Lagrangian and independent references: scipy's SLSQP with DOP853 variational equations
(`test_constraints.Reference`) and the converged CasADi + IPOPT optimum
(docs/cylinder-mode.md). The boom optima are `heavy` (minutes: they compile both solvers)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize
from test_constraints import Reference

import jboom
from jboom._criteria.constraints import residual_constraint
from jboom._optim.sqp import SQPSettings, sqp
from jboom._problems.zero_residual import (
    frame_end_forward,
    frame_end_transition,
    solve_zero_residual,
)

A0, AT = np.deg2rad(45.0), np.deg2rad(85.0)


def _slsqp(f, c, x0):
    out = scipy.optimize.minimize(
        lambda x: float(f(jnp.asarray(x))),
        x0,
        jac=lambda x: np.asarray(jax.grad(f)(jnp.asarray(x))),
        method="SLSQP",
        constraints=[
            {
                "type": "eq",
                "fun": lambda x: np.asarray(c(jnp.asarray(x))),
                "jac": lambda x: np.asarray(jax.jacfwd(c)(jnp.asarray(x))),
            }
        ],
        options={"ftol": 1e-15, "maxiter": 500},
    )
    assert out.success, out.message
    return out


def test_known_answer_matches_slsqp():
    # min (x0 - 2)^2 + 2 (x1 + 1)^2 + x0 x1  s.t.  x0^2 + x1 = 1.
    def f(x):
        return (x[0] - 2) ** 2 + 2 * (x[1] + 1) ** 2 + x[0] * x[1]

    def c(x):
        return jnp.stack([x[0] ** 2 + x[1] - 1])

    out = jax.jit(lambda x0: sqp(f, c, x0, SQPSettings(gtol=1e-10, ctol=1e-12)))(jnp.zeros(2))
    ref = _slsqp(f, c, np.zeros(2))
    assert int(out.status) == jboom.Status.CONVERGED
    assert float(out.violation) <= 1e-12
    np.testing.assert_allclose(out.x, ref.x, rtol=1e-7)
    np.testing.assert_allclose(out.value, ref.fun, rtol=1e-12)
    # Stationarity of the Lagrangian with the reported multipliers.
    assert float(out.kkt_residual) <= 1e-8


@pytest.mark.slow
def test_curved_constraints_match_slsqp():
    """Rosenbrock in 4 variables on a sphere and a bilinear surface (nonconvex objective,
    curved constraints: the SR1 curvature, the l1 line search and the second-order correction
    are all exercised)."""

    def f(x):
        return jnp.sum(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2)

    def c(x):
        return jnp.stack([x @ x - 2.0, x[0] * x[1] - 0.3 * x[2]])

    x0 = np.full(4, 0.5)
    out = jax.jit(lambda y: sqp(f, c, y))(jnp.asarray(x0))
    ref = _slsqp(f, c, x0)
    assert int(out.status) == jboom.Status.CONVERGED
    assert float(out.violation) <= 1e-9
    np.testing.assert_allclose(out.x, ref.x, rtol=1e-6)
    np.testing.assert_allclose(out.value, ref.fun, rtol=1e-10)


@pytest.mark.slow
def test_vmap_lanes_match_single_solves():
    """Two starting points batched: each lane converges to its own solve's point (a finished
    lane stops changing while the other iterates)."""

    def f(x):
        return (x[0] - 2) ** 2 + 2 * (x[1] + 1) ** 2 + x[0] * x[1]

    def c(x):
        return jnp.stack([x[0] ** 2 + x[1] - 1])

    starts = jnp.asarray([[0.0, 0.0], [3.0, -4.0]])
    batched = jax.jit(jax.vmap(lambda x0: sqp(f, c, x0)))(starts)
    for lane, x0 in enumerate(starts):
        single = sqp(f, c, x0)
        assert int(batched.status[lane]) == jboom.Status.CONVERGED
        assert int(batched.iterations[lane]) == int(single.iterations)
        np.testing.assert_allclose(batched.x[lane], single.x, rtol=1e-12)


@pytest.mark.slow
def test_iteration_cap_reports_status_and_violation():
    def f(x):
        return jnp.sum(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2)

    def c(x):
        return jnp.stack([x @ x - 2.0])

    out = sqp(f, c, jnp.full(4, 0.5), SQPSettings(max_iterations=1))
    assert int(out.status) == jboom.Status.MAX_ITERATIONS
    assert int(out.iterations) == 1
    np.testing.assert_allclose(out.violation, abs(float(c(out.x)[0])), rtol=1e-12)


def test_nonfinite_constraint_is_diverged():
    out = sqp(lambda x: x @ x, lambda x: jnp.stack([jnp.log(x[0] - 5.0)]), jnp.zeros(3))
    assert int(out.status) == jboom.Status.DIVERGED


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("max_iterations", 0, "max_iterations must be an integer >= 1, got 0"),
        ("gtol", 0.0, "gtol must be positive, got 0.0"),
        ("ctol", -1.0, "ctol must be positive, got -1.0"),
        ("armijo", 0.7, r"armijo must be in \(0, 0.5\), got 0.7"),
    ],
)
def test_bad_settings_are_parameter_errors(field, value, message):
    with pytest.raises(jboom.ParameterError, match=message):
        SQPSettings(**{field: value})


def test_forward_frame_needs_fixed_steps():
    space = jboom.SplineSpace(n_control=8)
    manoeuvre = jboom.Manoeuvre(A0, AT, 1.0)
    motion = space.motion(space.free_part(space.initial_coefficients(A0, AT)), manoeuvre)
    with pytest.raises(jboom.ParameterError, match="fixed_steps"):
        frame_end_forward(jboom.BoomParameters(), motion, "zero", jboom.SimulationSettings())


def _steps(params, duration, space):
    steps = jboom.fixed_steps_for(params, duration, steps_per_period=40)
    return jboom.SimulationSettings(fixed_steps=space.n_intervals * -(-steps // space.n_intervals))


@pytest.mark.slow
@pytest.mark.parametrize("jacobian", ["forward", "transition"])
def test_constraint_jacobian_matches_dop853(jacobian):
    """The constraint and its Jacobian, by forward mode and by the transition matrix, against
    the DOP853 variational equations (soft base, 8.7 Hz: 0.58 frame periods per knot
    interval, the coarsest resolution of these tests)."""
    params = jboom.BoomParameters(stiffness=1e5)
    manoeuvre = jboom.Manoeuvre(A0, AT, 1.0)
    space = jboom.SplineSpace(n_control=20)
    settings = _steps(params, 1.0, space)
    ref = Reference(1e5, 1.0, "equilibrium")

    def constraint(free):
        motion = space.motion(free, manoeuvre)
        if jacobian == "forward":
            phi, phi_dot, _ = frame_end_forward(params, motion, "equilibrium", settings)
        else:
            phi, phi_dot = frame_end_transition(
                free, params, manoeuvre, space, "equilibrium", settings
            )
        return residual_constraint(params, motion(1.0), phi, phi_dot)

    x = np.asarray(space.free_part(space.initial_coefficients(A0, AT)))
    x = x + 0.01 * np.sin(np.arange(space.n_free))
    expected, expected_jac = ref.constraint(x)
    value, jac = jax.jit(lambda y: (constraint(y), jax.jacfwd(constraint)(y)))(jnp.asarray(x))
    np.testing.assert_allclose(value, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(jac, expected_jac, rtol=0, atol=1e-8 * np.abs(expected_jac).max())


def _both(params, duration, n_control):
    """(SQP result, criterion), (augmented Lagrangian OptimizationResult) for the
    zero-residual problem, frame from equilibrium, RMS torque."""
    manoeuvre = jboom.Manoeuvre(A0, AT, duration)
    space = jboom.SplineSpace(n_control=n_control)
    criterion = jboom.RMSTorque()
    simulation = _steps(params, duration, space)

    @jax.jit
    def solve(params, manoeuvre):
        free, out = solve_zero_residual(
            params, manoeuvre, space, criterion, "equilibrium", simulation
        )
        return out, criterion.from_loss(params, out.value)

    ours, value = solve(params, manoeuvre)
    al = jboom.optimize_motion(
        params,
        manoeuvre,
        space,
        constraints=jboom.MotionConstraints(
            zero_residual=True, simulation=simulation, method="augmented_lagrangian"
        ),
        frame_start="equilibrium",
    )
    return ours, float(value), al


@pytest.mark.heavy
def test_zero_residual_paper_values_match_al_and_casadi():
    """Paper values, T = 1 s, 60 control points: the SQP optimum equals the augmented
    Lagrangian's and the converged CasADi + IPOPT optimum of the continuous problem
    (50442.1220823 N m, docs/cylinder-mode.md; this spline is 6.9e-9 above it) to 1e-7."""
    ours, value, al = _both(jboom.BoomParameters(), 1.0, 60)
    assert int(ours.status) == jboom.Status.CONVERGED
    assert float(ours.violation) <= 1e-9
    np.testing.assert_allclose(value, float(al.criterion), rtol=1e-7)
    np.testing.assert_allclose(value, 50442.1220823, rtol=1e-7)


@pytest.mark.heavy
def test_zero_residual_soft_base_matches_al_and_slsqp():
    """Soft base c = 1e5, T = 1 s, 20 control points, where the end condition binds (+0.60 %
    over the unconstrained optimum): the SQP optimum equals the augmented Lagrangian's and
    the SLSQP + DOP853 reference on the same spline (50746.765758148 N m, measured by
    `test_constraints.Reference`, docs/constraints.md) to 1e-7; by the reference's own
    integration the SQP motion ends with A_res below 1e-9 rad."""
    params = jboom.BoomParameters(stiffness=1e5)
    ours, value, al = _both(params, 1.0, 20)
    assert int(ours.status) == jboom.Status.CONVERGED
    assert float(ours.violation) <= 1e-9
    np.testing.assert_allclose(value, float(al.criterion), rtol=1e-7)
    np.testing.assert_allclose(value, 50746.765758148, rtol=1e-7)
    ref = Reference(1e5, 1.0, "equilibrium")
    assert ref.residual_amplitude(np.asarray(ours.x)) <= 1e-9


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"zero_residual": True, "method": "newton"}, "method must be one of"),
        ({"zero_residual": False, "method": "sqp"}, "zero-residual condition alone"),
        ({"zero_residual": True, "max_speed": 1.0, "method": "sqp"}, "use method='augmented"),
    ],
)
def test_sqp_method_bad_input_is_a_parameter_error(kwargs, message):
    with pytest.raises(jboom.ParameterError, match=message):
        jboom.MotionConstraints(**kwargs)


def test_sqp_method_refuses_a_simulated_criterion():
    criterion = jboom.WeightedCriterion(
        {"torque": 1.0, "deflection": 1.0}, frame_start="equilibrium"
    )
    constraints = jboom.MotionConstraints(zero_residual=True, method="sqp")
    with pytest.raises(jboom.ParameterError, match="without a simulated term"):
        jboom.optimize_motion(criterion=criterion, constraints=constraints)


@pytest.mark.heavy
def test_optimize_motion_with_sqp_matches_slsqp():
    """The public route, `MotionConstraints(method="sqp")`: soft base, T = 1 s, 20 control
    points, against the SLSQP + DOP853 reference on the same spline (docs/constraints.md)."""
    params = jboom.BoomParameters(stiffness=1e5)
    out = jboom.optimize_motion(
        params,
        jboom.Manoeuvre(A0, AT, 1.0),
        jboom.SplineSpace(n_control=20),
        constraints=jboom.MotionConstraints(zero_residual=True, method="sqp"),
        frame_start="equilibrium",
    )
    assert out.converged
    np.testing.assert_allclose(float(out.criterion), 50746.765758148, rtol=1e-7)
    assert float(out.violation.residual_relative) <= 1e-9
    ref = Reference(1e5, 1.0, "equilibrium")
    free = jboom.SplineSpace(n_control=20).free_part(out.motion.coefficients)
    assert ref.residual_amplitude(np.asarray(free)) <= 1e-9


@pytest.mark.heavy
def test_benchmark_zero_residual_smoke(tmp_path):
    """experiments/benchmark_zero_residual.py end to end in SMOKE mode (it compiles both
    jboom solvers: a minute or two on two cores)."""
    pytest.importorskip("casadi")
    import json

    from test_experiments import _run

    out = tmp_path / "bench"
    _run("benchmark_zero_residual.py", "--out", str(out), tmp_path=tmp_path)
    report = json.loads((out / "benchmark.json").read_text())
    case = report["cases"][0]["jboom"]
    for name in ("sqp", "sqp_forward", "sqp_duhamel", "al"):
        assert case[name]["status"] == jboom.Status.CONVERGED
        assert case[name]["violation"] <= 1e-9
    assert abs(case["sqp_minus_al_relative"]) <= 1e-7
    assert [g["n_intervals"] for g in report["cases"][0]["casadi"]] == [50, 100]


@pytest.mark.slow
def test_vmapped_zero_residual_solve_over_stiffness_equals_single_solves():
    """`solve_motion` with the zero-residual condition (SQP by `method="auto"`) vmapped over
    three stiffness values: every lane converges, ends at rest in equilibrium, equals its own
    single solve with the same settings, and the optimum depends on the stiffness."""
    stiffness = np.array([1e5, 3e5, 1e6])
    space = jboom.SplineSpace(n_control=12)
    manoeuvre = jboom.Manoeuvre(np.deg2rad(45.0), np.deg2rad(85.0), 1.0)
    steps = jboom.fixed_steps_for(jboom.BoomParameters(stiffness=stiffness), 1.0, 40)
    steps = space.n_intervals * -(-steps // space.n_intervals)
    constraints = jboom.MotionConstraints(
        zero_residual=True, simulation=jboom.SimulationSettings(fixed_steps=steps)
    )
    assert constraints.resolved_method(jboom.RMSTorque()) == "sqp"

    def solve(params):
        return jboom.solve_motion(
            params,
            manoeuvre,
            space,
            constraints=constraints,
            frame_start="equilibrium",
        )

    batch = jboom.broadcast_batch(jboom.BoomParameters(stiffness=stiffness))
    batched = jax.jit(jax.vmap(solve))(batch)
    single = jax.jit(solve)
    for lane, c in enumerate(stiffness):
        alone = single(jboom.BoomParameters(stiffness=c))
        assert bool(batched.converged[lane]) and bool(alone.converged)
        assert float(batched.violation.residual_amplitude[lane]) <= 1e-9
        np.testing.assert_allclose(
            float(batched.criterion[lane]), float(alone.criterion), rtol=1e-12
        )
    assert float(batched.criterion[0]) > float(batched.criterion[2]) * (1 + 1e-4)
