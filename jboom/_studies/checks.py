r"""The validation checks of `jboom validate`, registered in `VALIDATION_CHECKS`
(`_studies.validation`).

Each compares jboom with an independent reference at the settings and tolerances of the test
suite's comparison of the same quantity:

- **RMS optimum** (eq. 5) against `solve_bvp` on the Euler-Poisson equation (8)-(9): the
  criterion to 1e-7 relative, $\alpha(t)$ to 1e-5 rad and $M(t)$ to 1e-4 of its peak, with
  40 control points; the default 20 points to 1e-9 above the optimum (never below it).
- **Torque-rate optimum** $C_\delta$ against `solve_bvp` on the sixth-order equation (EP6):
  degree 6, 30 control points, the criterion at most 1e-6 above the optimum, $\alpha(t)$ to
  1e-5 rad, its RMS torque and RMS torque rate to 1e-5 and 1e-4.
- **Frame** against DOP853 at rtol 1e-12 (`reference.frame`): $\varphi(t)$ and
  $\dot\varphi(t)$ on 201 points to 1e-6 of their peaks; `measure`'s extremes of the
  continuous solution to 1e-4 deg and its other measures to 1e-6; the criteria's frame terms
  to 1e-8.
- **Gradients** against central finite differences: of the RMS torque over the control points
  and the parameters (1e-6), of the frame terms (1e-6), of the optimum over the duration
  (1e-5), of the frame's end angle over the stiffness (1e-5, the differences taken on DOP853).
- **Cylinder mode** against CasADi's Hermite-Simpson transcription (the `compare` extra): the
  coupled simulation of the transcription's optimum (1e-6), the optimum itself (1e-5).
"""

from __future__ import annotations

import math

import numpy as np

from .._criteria.criteria import TERMS, RMSTorque, TorqueRate, WeightedCriterion, criterion_terms
from .._model.dynamics import boom_torque
from .._model.parameters import BoomParameters
from .._motion.trajectory import BoomMotion, Manoeuvre, SplineSpace
from .._problems.boom import optimize_motion, solve_motion
from .._problems.cylinder import evaluate_cylinder_motion, optimize_cylinder_motion
from .._simulation.frame import SimulationSettings, check_simulation, fixed_steps_for, simulate
from .._simulation.measures import measure, save_points_for
from .validation import VALIDATION_CHECKS, ValidationRow, compare

#: the paper's manoeuvre (deg)
_START_DEG, _END_DEG = 45.0, 85.0


def _manoeuvre(duration, start=_START_DEG, end=_END_DEG):
    return Manoeuvre(math.radians(start), math.radians(end), duration)


def _history(quantity, case, unit, got, expected, tolerance, *, measure="scaled", scale=None):
    """The row of a history over time: the values at the largest difference, the error that
    difference over `scale` (default: the reference's peak), or absolute."""
    got, expected = np.asarray(got, dtype=float), np.asarray(expected, dtype=float)
    worst = int(np.argmax(np.abs(got - expected)))
    if measure == "scaled" and scale is None:
        scale = float(np.max(np.abs(expected)))
    return compare(
        quantity, case, got[worst], expected[worst], tolerance, unit=unit, measure=measure,
        scale=scale,
    )  # fmt: skip


# --- the RMS optimum against the Euler-Poisson BVP (8)-(9) --------------------------------------

#: (label, parameter overrides, alpha_start deg, alpha_end deg, T s): the test suite's cases
RMS_CASES = {
    "paper, T=1 s": ({}, 45.0, 85.0, 1.0),
    "paper, T=3 s": ({}, 45.0, 85.0, 3.0),
    "light payload m=300 kg, T=1 s": ({"payload_mass": 300.0}, 45.0, 85.0, 1.0),
    "paper, T=2 s": ({}, 45.0, 85.0, 2.0),
    "10->60 deg, T=1.5 s": ({}, 10.0, 60.0, 1.5),
    "lowering 80->20 deg, T=2 s": ({}, 80.0, 20.0, 2.0),
    "long boom l1=6 m, 30->70 deg, T=2.5 s": ({"boom_length": 6.0}, 30.0, 70.0, 2.5),
}
_RMS_QUICK = tuple(RMS_CASES)[:3]


def _rms_rows(label, overrides, a0_deg, a1_deg, duration, n_control=40):
    from ..reference.bvp import solve_rms_torque_bvp

    params = BoomParameters(**overrides)
    manoeuvre = _manoeuvre(duration, a0_deg, a1_deg)
    result = optimize_motion(params, manoeuvre, SplineSpace(n_control=n_control))
    reference = solve_rms_torque_bvp(
        inertia=float(params.driven_inertia),
        static_moment=float(params.static_moment),
        duration=duration,
        alpha_start=float(manoeuvre.alpha_start),
        alpha_end=float(manoeuvre.alpha_end),
        tol=1e-10,
    )
    case = f"{label}, n={n_control}"
    t = np.linspace(0.0, duration, 2001)
    alpha = np.asarray(result.motion(t))
    torque = np.asarray(boom_torque(params, result.motion(t), result.motion(t, 2)))
    return [
        compare("RMS torque", case, result.criterion, reference.rms_torque, 1e-7, unit="N m"),
        _history("alpha(t)", case, "rad", alpha, reference.alpha(t), 1e-5, measure="absolute"),
        _history("M(t), of its peak", case, "N m", torque, reference.torque(t), 1e-4),
    ]


@VALIDATION_CHECKS.register(
    "rms-bvp", "RMS-torque optimum against solve_bvp on eq. (8)", quick=True
)
def rms_bvp() -> list[ValidationRow]:
    rows = []
    for label in _RMS_QUICK:
        rows += _rms_rows(label, *RMS_CASES[label])
    return rows


@VALIDATION_CHECKS.register(
    "rms-bvp-more", "RMS-torque optimum against solve_bvp on eq. (8): more cases"
)
def rms_bvp_more() -> list[ValidationRow]:
    rows = []
    for label, case in RMS_CASES.items():
        if label not in _RMS_QUICK:
            rows += _rms_rows(label, *case)
    return rows


@VALIDATION_CHECKS.register(
    "rms-bvp-default", "RMS-torque optimum with the default control points against solve_bvp",
    quick=True,
)  # fmt: skip
def rms_bvp_default() -> list[ValidationRow]:
    from ..reference.bvp import solve_rms_torque_bvp

    params, manoeuvre = BoomParameters(), _manoeuvre(1.0)
    space = SplineSpace()
    result = optimize_motion(params, manoeuvre, space)
    reference = solve_rms_torque_bvp(
        inertia=float(params.driven_inertia),
        static_moment=float(params.static_moment),
        duration=1.0,
        alpha_start=float(manoeuvre.alpha_start),
        alpha_end=float(manoeuvre.alpha_end),
    )
    case = f"paper, T=1 s, n={space.n_control} (default)"
    return [
        compare(
            "RMS torque above the optimum",
            case,
            result.criterion,
            reference.rms_torque,
            1e-9,
            unit="N m",
            measure="excess",
            floor=-1e-12,
        )  # fmt: skip
    ]


# --- the torque-rate optimum against the sixth-order BVP (EP6) ----------------------------------

#: (T s, delta s, ends): the test suite's cases, and the smooth-ended move of T = 1.5 s
RATE_CASES = (
    (1.0, 0.05, "smooth"),
    (1.0, 0.1, "rest"),
    (1.0, 0.05, "rest"),
    (1.0, 0.1, "smooth"),
    (1.0, 0.3, "rest"),
    (1.0, 0.3, "smooth"),
    (3.0, 0.1, "rest"),
    (3.0, 0.1, "smooth"),
    (3.0, 0.5, "rest"),
    (3.0, 0.5, "smooth"),
    (1.5, 0.05, "smooth"),
)
_RATE_QUICK = RATE_CASES[:2]


def _rate_rows(duration, delta, ends):
    from ..reference.bvp import solve_torque_rate_bvp

    params, manoeuvre = BoomParameters(), _manoeuvre(duration)
    space = SplineSpace(n_control=30, degree=6, ends=ends)
    result = optimize_motion(params, manoeuvre, space, TorqueRate(delta))
    reference = solve_torque_rate_bvp(
        inertia=float(params.driven_inertia),
        static_moment=float(params.static_moment),
        duration=duration,
        alpha_start=float(manoeuvre.alpha_start),
        alpha_end=float(manoeuvre.alpha_end),
        rate_weight=delta,
        ends=ends,
        tol=1e-9,
    )
    case = f"T={duration:g} s, delta={delta:g} s, {ends} ends, degree 6, n=30"
    t = np.linspace(0.0, duration, 801)
    parts = WeightedCriterion({"torque": 1.0, "torque_rate": 1.0}).terms(params, result.motion)
    return [
        compare(
            "C_delta above the optimum", case, result.criterion, reference.criterion, 1e-6,
            unit="N m", measure="excess", floor=-1e-9,
        ),
        _history(
            "alpha(t)", case, "rad", result.motion(t), reference.alpha(t), 1e-5,
            measure="absolute",
        ),
        compare("RMS torque", case, parts["torque"], reference.rms_torque, 1e-5, unit="N m"),
        compare(
            "RMS torque rate", case, parts["torque_rate"], reference.rms_torque_rate, 1e-4,
            unit="N m/s",
        ),
    ]  # fmt: skip


@VALIDATION_CHECKS.register(
    "torque-rate-bvp", "torque-rate optimum against solve_bvp on eq. (EP6)", quick=True
)
def torque_rate_bvp() -> list[ValidationRow]:
    return [row for case in _RATE_QUICK for row in _rate_rows(*case)]


@VALIDATION_CHECKS.register(
    "torque-rate-bvp-more", "torque-rate optimum against solve_bvp on eq. (EP6): more cases"
)
def torque_rate_bvp_more() -> list[ValidationRow]:
    return [row for case in RATE_CASES if case not in _RATE_QUICK for row in _rate_rows(*case)]


# --- the frame against solve_ivp (DOP853, rtol 1e-12) --------------------------------------------


def _test_motion(kind: str, duration: float):
    """The test suite's motions of 12 control points: the quintic, or one of random interior
    control points (`"random7"`, seed 7)."""
    space = SplineSpace(n_control=12)
    manoeuvre = _manoeuvre(duration)
    a0, a1 = float(manoeuvre.alpha_start), float(manoeuvre.alpha_end)
    if kind == "quintic":
        free = space.free_part(space.initial_coefficients(a0, a1))
    else:
        rng = np.random.default_rng(int(kind.removeprefix("random")))
        base = np.sort(rng.uniform(0.0, 1.0, space.n_free))
        free = a0 + (a1 - a0) * base + rng.normal(0.0, 0.05, space.n_free)
    return space.motion(np.asarray(free), manoeuvre)


def _wiggled_free(space: SplineSpace, manoeuvre):
    """Free control points of `space` near the straight start, wiggled so that the motion
    overshoots its end and reverses a little."""
    free = space.free_part(space.initial_coefficients(manoeuvre.alpha_start, manoeuvre.alpha_end))
    return np.asarray(free + 0.03 * np.sin(1.7 * np.arange(space.n_free)))


def _wiggled_motion(duration: float, n_control: int = 14):
    """A motion of `n_control` control points that overshoots its end and reverses a little."""
    space = SplineSpace(n_control=n_control)
    manoeuvre = _manoeuvre(duration)
    return space.motion(_wiggled_free(space, manoeuvre), manoeuvre)


#: (motion, T s, frame start) of the frame histories
FRAME_CASES = (
    ("quintic", 1.0, "zero"),
    ("random7", 3.0, "equilibrium"),
    ("quintic", 3.0, "equilibrium"),
    ("random7", 1.0, "zero"),
    ("random11", 1.0, "equilibrium"),
    ("random11", 3.0, "zero"),
)


def _frame_rows(kind, duration, frame_start):
    from ..reference.frame import solve_frame_ivp

    motion = _test_motion(kind, duration)
    sim = simulate(BoomParameters(), motion, frame_start=frame_start, n_save=201)
    check_simulation(sim)
    reference = solve_frame_ivp(motion, 5e5, frame_start)
    ts = np.asarray(sim.t)
    case = f"{kind} motion, T={duration:g} s, frame from {frame_start}, 201 points"
    return [
        _history("phi(t), of its peak", case, "rad", sim.phi, reference.phi(ts), 1e-6),
        _history(
            "phi_dot(t), of its peak", case, "rad/s", sim.phi_dot, reference.phi_dot(ts), 1e-6
        ),
    ]


@VALIDATION_CHECKS.register(
    "frame-ivp", "the frame's phi(t) against solve_ivp (DOP853, rtol 1e-12)", quick=True
)
def frame_ivp() -> list[ValidationRow]:
    return [row for case in FRAME_CASES[:2] for row in _frame_rows(*case)]


@VALIDATION_CHECKS.register(
    "frame-ivp-more", "the frame's phi(t) against solve_ivp (DOP853, rtol 1e-12): more cases"
)
def frame_ivp_more() -> list[ValidationRow]:
    return [row for case in FRAME_CASES[2:] for row in _frame_rows(*case)]


#: the measures compared (angles in deg to 1e-4 deg, the others to 1e-6 relative)
MEASURED_ANGLES = ("phi_min", "phi_max", "psi_min", "psi_max", "overshoot")
MEASURED_VALUES = (
    "rms_torque",
    "peak_torque",
    "peak_torque_rate",
    "deflection_max",
    "residual_amplitude",
    "peak_rod_force",
    "rms_rod_force",
)
_UNITS = {
    "rms_torque": "N m",
    "peak_torque": "N m",
    "peak_torque_rate": "N m/s",
    "deflection_max": "rad",
    "residual_amplitude": "rad",
    "peak_rod_force": "N",
    "rms_rod_force": "N",
}


def _measure_rows(duration, frame_start):
    from ..reference.frame import frame_reference

    params = BoomParameters()
    motion = _wiggled_motion(duration)
    sim = simulate(
        params, motion, frame_start=frame_start, n_save=save_points_for(params, duration)
    )
    check_simulation(sim)
    got = measure(params, motion, sim.t, sim.phi, sim.phi_dot)
    expected = frame_reference(motion, 5e5, frame_start, MEASURED_ANGLES + MEASURED_VALUES)
    case = f"overshooting motion, T={duration:g} s, frame from {frame_start}"
    rows = [
        compare(
            name, case, math.degrees(float(getattr(got, name))), math.degrees(expected[name]),
            1e-4, unit="deg", measure="absolute",
        )
        for name in MEASURED_ANGLES
    ]  # fmt: skip
    return rows + [
        compare(name, case, getattr(got, name), expected[name], 1e-6, unit=_UNITS[name])
        for name in MEASURED_VALUES
    ]


@VALIDATION_CHECKS.register(
    "measures-ivp", "measure (continuous extremes) against solve_ivp + brentq", quick=True
)
def measures_ivp() -> list[ValidationRow]:
    return _measure_rows(1.0, "zero")


@VALIDATION_CHECKS.register("measures-ivp-more", "measure against solve_ivp + brentq: more cases")
def measures_ivp_more() -> list[ValidationRow]:
    cases = ((1.0, "equilibrium"), (3.0, "zero"), (3.0, "equilibrium"))
    return [row for case in cases for row in _measure_rows(*case)]


@VALIDATION_CHECKS.register(
    "frame-terms-ivp", "the criteria's frame terms against solve_ivp (DOP853, rtol 1e-12)"
)
def frame_terms_ivp() -> list[ValidationRow]:
    import equinox as eqx

    from ..reference.frame import frame_reference

    params = BoomParameters()
    motion = _wiggled_motion(1.0, n_control=12)
    names = {"deflection": "deflection_rms", "rms_rod_force": "rms_rod_force",
             "residual": "residual_amplitude"}  # fmt: skip
    units = {"deflection": "rad", "rms_rod_force": "N", "residual": "rad"}
    rows = []
    for frame_start in ("zero", "equilibrium"):
        got = eqx.filter_jit(criterion_terms)(params, motion, frame_start=frame_start)
        expected = frame_reference(motion, 5e5, frame_start, tuple(names.values()))
        case = f"12 control points, T=1 s, frame from {frame_start}"
        rows += [
            compare(f"{term} term", case, got[term], expected[name], 1e-8, unit=units[term])
            for term, name in names.items()
        ]
    return rows


# --- gradients against central finite differences ----------------------------------------------


def _gradient_row(quantity, case, gradient, differences, tolerance, floor_scale=None):
    """The worst component of a gradient against its finite differences: the error
    $|g_i - d_i| / \\max(|d_i|, s)$, with $s$ = `floor_scale` (default: no floor)."""
    g, d = np.atleast_1d(np.asarray(gradient, float)), np.atleast_1d(np.asarray(differences, float))
    floor = 0.0 if floor_scale is None else floor_scale
    errors = np.abs(g - d) / np.maximum(np.abs(d), floor)
    worst = int(np.argmax(errors))
    return compare(
        quantity, case, g[worst], d[worst], tolerance, measure="scaled",
        scale=max(abs(d[worst]), floor),
    )  # fmt: skip


def _central(f, x, h):
    return (f(x + h) - f(x - h)) / (2 * h)


@VALIDATION_CHECKS.register(
    "gradient-rms", "gradients of the RMS torque against central differences", quick=True
)
def gradient_rms() -> list[ValidationRow]:
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    params = BoomParameters()
    space = SplineSpace(n_control=10)
    manoeuvre = Manoeuvre()
    free0 = np.asarray(space.free_part(space.initial_coefficients(0.785, 1.48)))
    free0 = free0 + 0.02 * np.random.default_rng(0).normal(size=free0.size)

    @jax.jit
    def rms(free):
        return RMSTorque()(params, space.motion(free, manoeuvre))

    gradient = np.asarray(jax.grad(rms)(jnp.asarray(free0)))
    eps = math.sqrt(np.finfo(float).eps)
    differences = np.empty_like(free0)
    for i in range(free0.size):
        step = np.zeros_like(free0)
        step[i] = eps * max(1.0, abs(free0[i]))
        differences[i] = (float(rms(free0 + step)) - float(rms(free0 - step))) / (2 * step[i])
    rows = [
        _gradient_row(
            f"dM_rms/dx (worst of {free0.size} control points)", "n=10, perturbed quintic, T=1 s",
            gradient, differences, 1e-6, floor_scale=float(np.max(np.abs(gradient))),
        )
    ]  # fmt: skip
    free = space.free_part(space.initial_coefficients(0.785, 1.48))

    @eqx.filter_jit
    def by_field(value, field):
        base = BoomParameters(boom_inertia=1600.0) if field == "boom_inertia" else params
        changed = eqx.tree_at(lambda p: getattr(p, field), base, value)
        return RMSTorque()(changed, space.motion(free, manoeuvre))

    for field in ("payload_mass", "boom_mass", "boom_length", "gravity", "boom_inertia"):
        base = BoomParameters(boom_inertia=1600.0) if field == "boom_inertia" else params
        x0 = float(getattr(base, field))
        value = float(jax.grad(by_field)(jnp.asarray(x0), field))
        fd = _central(lambda v, field=field: float(by_field(jnp.asarray(v), field)), x0, 1e-6 * x0)
        rows.append(compare(f"dM_rms/d {field}", "n=10, quintic, T=1 s", value, fd, 1e-6))
    return rows


@VALIDATION_CHECKS.register(
    "gradient-frame-terms", "gradients of the frame terms against central differences"
)
def gradient_frame_terms() -> list[ValidationRow]:
    import jax
    import jax.numpy as jnp

    params = BoomParameters()
    space = SplineSpace(n_control=12)
    manoeuvre = _manoeuvre(1.0)
    free = _wiggled_free(space, manoeuvre)
    terms = [name for name, (_, simulated) in TERMS.items() if simulated]
    fixed = SimulationSettings(fixed_steps=fixed_steps_for(params, 1.0))
    criterion = WeightedCriterion(dict.fromkeys(terms, 1.0), simulation=fixed)

    @jax.jit
    def squares(x):
        values = criterion.normalised_squares(params, space.motion(x, manoeuvre))
        return jnp.stack([values[name] for name in terms])

    jacobian = np.asarray(jax.jit(jax.jacrev(squares))(free))
    rng = np.random.default_rng(1)
    h = 1e-5
    rows = []
    for k in range(2):
        v = rng.normal(size=free.size)
        fd = (np.asarray(squares(free + h * v)) - np.asarray(squares(free - h * v))) / (2 * h)
        for i, name in enumerate(terms):
            scale = 1e-3 * float(np.linalg.norm(jacobian[i]))  # abs 1e-9 |J_i| over rel 1e-6
            rows.append(
                _gradient_row(
                    f"d({name} term)^2 along v{k + 1}", "n=12, equal steps, T=1 s",
                    jacobian[i] @ v, fd[i], 1e-6, floor_scale=scale,
                )
            )  # fmt: skip
    return rows


@VALIDATION_CHECKS.register(
    "gradient-optimum", "derivative of the optimum over T against re-optimized differences"
)
def gradient_optimum() -> list[ValidationRow]:
    import jax
    import jax.numpy as jnp

    params = BoomParameters()
    space = SplineSpace(n_control=16)

    def optimum(duration):
        return solve_motion(params, Manoeuvre(0.785, 1.48, duration), space).criterion

    value = float(jax.grad(optimum)(jnp.asarray(1.0)))
    fd = _central(lambda T: float(optimum(jnp.asarray(T))), 1.0, 1e-5)
    return [compare("dM_rms*/dT", "n=16, T=1 s", value, fd, 1e-5, unit="N m/s")]


@VALIDATION_CHECKS.register(
    "gradient-stiffness", "d phi(T)/dc against central differences of solve_ivp"
)
def gradient_stiffness() -> list[ValidationRow]:
    import jax
    import jax.numpy as jnp

    from ..reference.frame import solve_frame_ivp

    motion = _test_motion("quintic", 1.0)

    @jax.jit
    def phi_end(stiffness):
        params = BoomParameters(stiffness=stiffness)
        return simulate(params, motion, frame_start="zero", n_save=201).phi[-1]

    c = 5e5
    value = float(jax.grad(phi_end)(jnp.asarray(c)))
    h = 1e-5 * c
    fd = (solve_frame_ivp(motion, c + h).end[0] - solve_frame_ivp(motion, c - h).end[0]) / (2 * h)
    return [compare("d phi(T)/dc", "quintic, n=12, T=1 s, c=5e5 N/m", value, fd, 1e-5,
                    unit="rad m/N")]  # fmt: skip


# --- cylinder mode against CasADi's transcription ------------------------------------------------


@VALIDATION_CHECKS.register(
    "cylinder-simulation",
    "cylinder mode's coupled simulation of the CasADi optimum's psi(t)",
    requires=("casadi",),
)
def cylinder_simulation() -> list[ValidationRow]:
    import jax.numpy as jnp

    from .._motion.bspline import design_matrix
    from ..reference.transcription import solve_transcription

    params = BoomParameters()
    a0, a1 = math.radians(_START_DEG), math.radians(_END_DEG)
    reference = solve_transcription(params, a0, a1, 1.0, 400)
    n = 200
    space = SplineSpace(n_control=n)
    basis = design_matrix(reference.t, n, 5)
    psi0, psi1 = reference.psi[0], reference.psi[-1]
    fixed = np.zeros(n)
    fixed[:2], fixed[-2:] = psi0, psi1
    free, *_ = np.linalg.lstsq(basis[:, 2:-2], reference.psi - basis @ fixed, rcond=None)
    psi = BoomMotion(space.assemble(free, psi0, psi1), jnp.asarray(1.0), 5)
    sim = evaluate_cylinder_motion(psi, params, alpha_end=a1)
    d = float(params.static_moment / params.frame_spring_stiffness)
    case = "paper, T=1 s, N=400 fitted by 200 control points"
    return [
        compare("RMS torque", case, sim.rms_torque, reference.rms_torque, 1e-6, unit="N m"),
        compare(
            "residual amplitude over S/k", case, float(sim.residual_amplitude) / d, 0.0, 1e-4,
            measure="absolute",
        ),
    ]  # fmt: skip


@VALIDATION_CHECKS.register(
    "cylinder-optimum",
    "cylinder-mode optimum against CasADi's refined transcription (Richardson)",
    requires=("casadi",),
)
def cylinder_optimum() -> list[ValidationRow]:
    from ..reference.transcription import refine_transcription

    params = BoomParameters()
    manoeuvre = _manoeuvre(1.0)
    study = refine_transcription(
        params, float(manoeuvre.alpha_start), float(manoeuvre.alpha_end), 1.0, (200, 400, 800)
    )
    if not study.succeeded:
        raise RuntimeError("the transcription's refinement did not succeed")
    result = optimize_cylinder_motion(params, manoeuvre, SplineSpace(n_control=60))
    case = "paper, T=1 s, n=60; N=200, 400, 800 extrapolated"
    return [
        compare("RMS torque", case, result.criterion, study.extrapolated, 1e-5, unit="N m"),
        compare("terminal-rest violation", case, result.violation, 0.0, 1e-9, measure="absolute"),
    ]
