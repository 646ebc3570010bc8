"""`jboom.design_sensitivities` against central differences of re-solved designs (a given
motion, and the optimal motion of a problem); the optimal motion's implicit derivative for a
criterion with a frame term against central differences of re-solved optima; and the
derivatives that are not computed raise `jboom.DerivativeError`, never return zero."""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jboom
from jboom._problems.boom import solve_motion
from jboom.reference.frame import A0, AT

SPACE = jboom.SplineSpace(n_control=10)
PARAMETERS = ("stiffness", "payload_mass", "boom_mass", "boom_length", "frame_length")
RELATIVE = 1e-5  # implicit derivatives against central differences of re-solved optima


def _motion():
    return SPACE.motion(
        SPACE.free_part(SPACE.initial_coefficients(A0, AT)), jboom.Manoeuvre(A0, AT, 1.0)
    )


def _with(params, name, value):
    return eqx.tree_at(lambda p: getattr(p, name), params, jnp.asarray(value))


def _step(params, name):
    """The central difference's step: 1e-3 of the value, 1e-4 for the stiffness, so that the
    design's save grid (`save_points_for`, from the frame's frequency) is the same at both
    points."""
    value = float(getattr(params, name))
    h = (1e-4 if name == "stiffness" else 1e-3) * value
    grids = {jboom.save_points_for(_with(params, name, value + s), 1.0) for s in (h, 0.0, -h)}
    assert len(grids) == 1
    return h


def _central(solve, params, name):
    """(d f*, d a1*, d a2*) / d parameter by central differences of `solve(params)`."""
    h = _step(params, name)
    value = float(getattr(params, name))
    plus, minus = (solve(_with(params, name, value + s)) for s in (h, -h))
    return [
        (getattr(plus, k) - getattr(minus, k)) / (2 * h) for k in ("objective_value", "a1", "a2")
    ]


def _compare(sensitivities, solve, params, names):
    for k, name in enumerate(sensitivities.parameters):
        if name not in names:
            continue
        expected = _central(solve, params, name)
        got = [sensitivities.d_objective[k], sensitivities.d_a1[k], sensitivities.d_a2[k]]
        for label, g, e in zip(("f*", "a1*", "a2*"), got, expected, strict=True):
            assert g == pytest.approx(e, rel=RELATIVE), (name, label)


CASES = {
    # the longest length active, the shape free along it: the KKT system with one multiplier
    "rms-max-length": ("rms", {"max_length": 1.2}, PARAMETERS),
    # a vertex of two length limits: the constraints place the mounts, the exact peak follows
    "peak-lengths": ("peak", {"min_length": 0.7, "max_length": 1.2}, PARAMETERS),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_the_sensitivities_match_re_solved_designs(case):
    objective, limits, names = CASES[case]
    motion = _motion()
    design = jboom.design_mounting(motion=motion, objective=objective, **limits)
    sensitivities = jboom.design_sensitivities(design)
    assert sensitivities.parameters == PARAMETERS and not sensitivities.through_motion
    assert set(sensitivities.active_constraints) == set(limits)
    # the multipliers from the stationarity condition are the design's (as d f*/d limit)
    reports = {r.name: r for r in design.constraints}
    if case == "rms-max-length":
        nu = sensitivities.multipliers[0]
        expected = -nu / limits["max_length"]  # g = L_max / q - 1 at L_max = q
        assert reports["max_length"].multiplier == pytest.approx(expected, rel=1e-6)

    def solve(params):
        return jboom.design_mounting(motion=motion, params=params, objective=objective, **limits)

    _compare(sensitivities, solve, design.given, names)
    elasticities = sensitivities.elasticities()
    assert elasticities["a1"][0] == pytest.approx(
        sensitivities.d_a1[0] * 5e5 / sensitivities.a1, rel=1e-12
    )


@pytest.mark.slow
def test_the_sensitivities_include_the_optimal_motion():
    """The motion is the optimum of the problem (RMS torque): its dependence on the
    parameters is part of the design's."""
    problem = jboom.Problem(n_control=10)
    limits = {"max_length": 1.2}
    design = jboom.design_mounting(problem, objective="rms", **limits)
    names = ("stiffness", "payload_mass", "boom_length")
    sensitivities = jboom.design_sensitivities(design, names)
    assert sensitivities.through_motion
    held = jboom.design_sensitivities(dataclasses.replace(design, problem=None), names)
    # the motion's own derivative changes the design's (the torque optimum moves with l1)
    assert abs(held.d_a1[2] / sensitivities.d_a1[2] - 1) > 1e-3

    def solve(params):
        return jboom.design_mounting(problem, params=params, objective="rms", **limits)

    _compare(sensitivities, solve, design.given, names)


@pytest.mark.slow
def test_the_optimal_motion_with_a_frame_term_has_its_derivative():
    """d(control points)/dc and d(criterion)/dc of the optimum of a criterion with the RMS
    rod force (a simulated term) are non-zero and match central differences of re-solved
    optima, Richardson-extrapolated (the optimum varies fast with c: the differences' error is
    about 800 (h/c)^2 relative)."""
    problem = jboom.Problem(weights={"rms_rod_force": 1.0}, n_control=8, gtol=1e-8)
    params, manoeuvre, space = problem.parameters(), problem.manoeuvre(), problem.space()
    criterion, settings = problem.criterion(), problem.minimize_settings()

    @jax.jit
    def optimum(c):
        result = solve_motion(
            _with(params, "stiffness", c),
            manoeuvre,
            space,
            criterion,
            settings,
            frame_start=problem.frame_start,
        )
        free = space.free_part(result.motion.coefficients)
        return free, result.criterion, result.status

    c = float(params.stiffness)
    d_free, d_value = jax.jit(jax.jacfwd(lambda s: optimum(s)[:2]))(jnp.asarray(c))

    def central(h):
        (fp, vp, sp), (fm, vm, sm) = optimum(c + h), optimum(c - h)
        assert int(sp) == int(sm) == jboom.Status.CONVERGED
        return (np.asarray(fp) - np.asarray(fm)) / (2 * h), (float(vp) - float(vm)) / (2 * h)

    h = 2e-3 * c
    (f1, v1), (f2, v2) = central(h), central(h / 2)
    free_fd, value_fd = (4 * f2 - f1) / 3, (4 * v2 - v1) / 3
    assert np.min(np.abs(np.asarray(d_free))) > 1e-9
    np.testing.assert_allclose(d_free, free_fd, rtol=1e-4)
    assert float(d_value) == pytest.approx(value_fd, rel=1e-4)


def test_a_constrained_motion_optimum_refuses_a_derivative():
    """The constrained solvers stop the parameters' gradients: a derivative raises when it
    is traced instead of coming out zero (forward and reverse mode)."""
    params, manoeuvre = jboom.BoomParameters(), jboom.Manoeuvre()
    space = jboom.SplineSpace(n_control=8)
    constraints = jboom.MotionConstraints(zero_residual=True)

    def optimum(c):
        result = solve_motion(
            _with(params, "stiffness", c), manoeuvre, space, constraints=constraints
        )
        return result.motion.coefficients

    for transform in (jax.jacfwd, jax.jacrev):
        with pytest.raises(jboom.DerivativeError, match="constrained motion problem"):
            transform(optimum)(jnp.asarray(5e5))


@pytest.mark.slow
def test_what_is_not_differentiated_raises():
    design = jboom.design_mounting(motion=_motion(), objective="rms", max_length=1.2)
    robust = dataclasses.replace(design, robust="mean")
    with pytest.raises(jboom.DerivativeError, match="robust design"):
        jboom.design_sensitivities(robust)
    speed = jboom.MountingConstraint("max_stroke_speed", 2.0, 2.0, 0.0, True, 1.0)
    limited = dataclasses.replace(design, constraints=(*design.constraints, speed))
    with pytest.raises(jboom.DerivativeError, match="max_stroke_speed"):
        jboom.design_sensitivities(limited)
    with pytest.raises(jboom.ParameterError, match="parameters must be distinct names"):
        jboom.design_sensitivities(design, ("stiffness", "damping"))
    constrained = jboom.Problem(n_control=8, zero_residual=True)
    with pytest.raises(jboom.DerivativeError, match="constrained motion problem"):
        jboom.design_sensitivities(dataclasses.replace(design, problem=constrained))
