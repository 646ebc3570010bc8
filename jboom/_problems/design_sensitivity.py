"""Sensitivities of a mounting design's optimum: the derivatives of the optimal objective
$f^*$ and of the optimal mounts $a_1^*, a_2^*$ with respect to the model parameters
$\\theta$ (by default $c, m, m_1, l_1, l_2$), by the implicit function theorem at the optimum.

**The KKT system.** `jboom.design_mounting` minimises $f(x, \\theta)$ over $x = \\log a$
subject to the scaled constraints $g(x, \\theta) \\le 0$. At the optimum $x^*$ with the
active set $A$ (held fixed) and the multipliers $\\nu \\ge 0$,

$$\\nabla_x \\mathcal L = \\nabla_x f + J_A^\\top \\nu = 0, \\qquad g_A(x^*, \\theta) = 0,
\\qquad J_A = \\partial g_A/\\partial x,$$

and differentiating both with respect to $\\theta_j$ gives the linear system

$$\\begin{pmatrix} \\nabla^2_{xx}\\mathcal L & J_A^\\top \\\\ J_A & 0 \\end{pmatrix}
\\begin{pmatrix} \\partial x^*/\\partial\\theta_j \\\\ \\partial\\nu/\\partial\\theta_j
\\end{pmatrix} = -\\begin{pmatrix} \\partial_{\\theta_j}\\nabla_x\\mathcal L \\\\
\\partial_{\\theta_j} g_A \\end{pmatrix},$$

one right-hand side per parameter ($\\nu$ from the stationarity condition at the design, in
the least-squares sense; they are the design's multipliers). At a vertex ($|A| = 2$)
$\\partial x^*/\\partial\\theta = -J_A^{-1}\\partial_\\theta g_A$: the constraints alone
place the mounts. Then $\\partial a^*/\\partial\\theta_j = a^*\\,\\partial x^*/\\partial\\theta_j$
and the objective's derivative is the chain rule on its exact value at the design
(`jboom.measure`'s continuous extremes or RMS),
$df^*/d\\theta_j = \\partial_\\theta f + \\partial_a f\\cdot\\partial a^*/\\partial\\theta_j$.

**What depends on $\\theta$.** The parameters change the drive torque $M(t)$ (eq. 4: $m$,
$m_1$, $l_1$) and the frame's deflection $\\varphi(t)$ (2b: all of them), so $\\psi$, $\\dot\\psi$,
$M$ at the samples and the range of $\\psi$ (the lengths' extremes). They are computed by a
simulation in forward mode (diffrax's `ForwardMode`), one tangent per parameter. Where the
design's motion is the optimum of a `jboom.Problem`, the motion depends on $\\theta$ too:
its control points carry their own implicit derivative (`jboom._problems.boom.solve_motion`,
$\\partial x^*_{motion}/\\partial\\theta = -H^{-1}\\partial_\\theta\\nabla f$), included here. A
motion given to `design_mounting` is held fixed.

For `"peak"` and `"speed"` the design minimises a smooth maximum of the samples; $\\partial
a^*$ is that problem's (where a constraint leaves a direction free, within the samples'
resolution of the continuous peak), and $df^*$ the exact peak's along it.

Derivatives that are not computed raise `jboom.DerivativeError` (never a zero): an active
`max_stroke_speed` (a limit at the samples, refined on the continuous peak), a robust design
over a stiffness sample, and a motion that is the optimum of a constrained problem.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import DerivativeError, OptimizationError, ParameterError
from .._simulation.frame import simulate
from .._simulation.measures import dense_samples, measure
from . import mounting

__all__ = ["PARAMETERS", "DesignSensitivities", "design_sensitivities"]

#: The parameters whose sensitivities are computed by default: name, symbol and unit.
PARAMETERS = {
    "stiffness": ("c", "N/m"),
    "payload_mass": ("m", "kg"),
    "boom_mass": ("m1", "kg"),
    "boom_length": ("l1", "m"),
    "frame_length": ("l2", "m"),
}
#: Other fields of `BoomParameters` that may be asked for.
_OTHER = {"frame_mass": ("m2", "kg"), "gravity": ("g", "m/s^2")}
#: The index in `mounting._constraints` of each constraint whose activity is differentiated.
_INDEX = {
    "a1_min": 0,
    "a2_min": 1,
    "a1_max": 2,
    "a2_max": 3,
    "min_length": 4,
    "max_length": 5,
    "max_stroke_ratio": 6,
}
#: The measure of each objective's exact value, and the extremes it needs located.
_EXACT = {
    "peak": ("peak_rod_force", ("rod_force",)),
    "rms": ("rms_rod_force", ()),
    "speed": ("peak_stroke_speed", ("stroke_speed",)),
}
#: The stationarity residual, relative to $|\nabla_x f|$, above which the design is not
#: taken as a KKT point of its active set.
_STATIONARITY = 1e-4
#: The control points of the motion re-solved at the design's parameters must be its own
#: to this (relative).
_SAME_MOTION = 1e-6


@dataclasses.dataclass(frozen=True)
class DesignSensitivities:
    """The derivatives of a `MountingDesign`'s optimum with respect to the parameters.

    - `parameters`: the `BoomParameters` fields, `symbols` and `units` of each; `values`
      their values at the design.
    - `objective`, `objective_value` $f^*$ (exact), `objective_unit`; `a1`, `a2` (m).
    - `d_objective`, `d_a1`, `d_a2`: $df^*/d\\theta$ (objective unit per parameter unit) and
      $da_k^*/d\\theta$ (m per parameter unit), one per parameter.
    - `active_constraints` and their `multipliers` $\\nu$ (of the scaled constraints, in the
      objective's unit), the active set held fixed.
    - `through_motion`: whether the motion is the optimum of the design's problem and its
      dependence on the parameters is included (else the motion is held fixed).
    """

    parameters: tuple[str, ...]
    symbols: tuple[str, ...]
    units: tuple[str, ...]
    values: tuple[float, ...]
    objective: str
    objective_value: float
    objective_unit: str
    a1: float
    a2: float
    d_objective: tuple[float, ...]
    d_a1: tuple[float, ...]
    d_a2: tuple[float, ...]
    active_constraints: tuple[str, ...]
    multipliers: tuple[float, ...]
    through_motion: bool

    def elasticities(self) -> dict[str, tuple[float, ...]]:
        """The normalised sensitivities $\\frac{\\theta}{y}\\frac{dy}{d\\theta}$ (relative change
        of $y$ per relative change of $\\theta$) of `"objective"`, `"a1"` and `"a2"`."""
        out = {}
        for key, value, slopes in (
            ("objective", self.objective_value, self.d_objective),
            ("a1", self.a1, self.d_a1),
            ("a2", self.a2, self.d_a2),
        ):
            out[key] = tuple(p / value * s for p, s in zip(self.values, slopes, strict=True))
        return out

    def summary(self) -> dict:
        """Plain JSON values (the `sensitivities` block of `jboom design --json`): per
        derivative a mapping of parameter to value, with their units."""
        elasticities = self.elasticities()

        def per(values):
            return dict(zip(self.parameters, values, strict=True))

        return {
            "parameters": {
                name: {"symbol": s, "unit": u, "value": v}
                for name, s, u, v in zip(
                    self.parameters, self.symbols, self.units, self.values, strict=True
                )
            },
            "d_objective": per(self.d_objective),
            "d_a1": per(self.d_a1),
            "d_a2": per(self.d_a2),
            "elasticity": {key: per(values) for key, values in elasticities.items()},
            "units": {
                "d_objective": {n: f"{self.objective_unit}/({u})" for n, u in self._units()},
                "d_a1": {n: f"m/({u})" for n, u in self._units()},
                "d_a2": {n: f"m/({u})" for n, u in self._units()},
                "elasticity": "(theta/y) dy/dtheta, dimensionless",
            },
            "active_constraints": list(self.active_constraints),
            "multipliers": dict(zip(self.active_constraints, self.multipliers, strict=True)),
            "through_motion": self.through_motion,
        }

    def _units(self):
        return zip(self.parameters, self.units, strict=True)


def _parameter_table(parameters) -> dict:
    known = {**PARAMETERS, **_OTHER}
    parameters = tuple(parameters)
    unknown = [p for p in parameters if p not in known]
    if unknown or not parameters or len(set(parameters)) != len(parameters):
        raise ParameterError(
            f"parameters must be distinct names among {sorted(known)}, got {list(parameters)}."
        )
    return {p: known[p] for p in parameters}


def _limits_of(design) -> mounting._Limits:
    """The design's limits in the form of `mounting._Limits`, from its constraint reports."""
    limit = {c.name: c.limit for c in design.constraints}

    def inverse(name):
        return 1.0 / limit[name] if name in limit else 0.0

    return mounting._Limits(
        log_lo=jnp.log(jnp.asarray([limit["a1_min"], limit["a2_min"]])),
        log_hi=jnp.log(jnp.asarray([limit["a1_max"], limit["a2_max"]])),
        min_length=jnp.asarray(limit.get("min_length", 0.0)),
        inv_max_length=jnp.asarray(inverse("max_length")),
        inv_max_ratio=jnp.asarray(inverse("max_stroke_ratio")),
        inv_max_speed=jnp.asarray(inverse("max_stroke_speed")),
    )


def _check(design) -> None:
    if design.robust is not None:
        raise DerivativeError(
            "the sensitivities of a robust design (a stiffness sample) are not computed: the "
            "stiffness is then a sample, not a parameter. Design at one stiffness."
        )
    if "max_stroke_speed" in design.active_constraints:
        raise DerivativeError(
            "the sensitivities of a design with an active max_stroke_speed limit are not "
            "computed (a limit at the samples, refined on the continuous peak). Take finite "
            "differences of re-solved designs, or relax the limit."
        )


def _motion_spec(design):
    """What gives the motion at other parameters: the design's problem's pieces (its optimum,
    with its implicit derivative), or the design's motion (held fixed)."""
    problem = design.problem
    if problem is None:
        return design.motion
    return (
        problem.manoeuvre(),
        problem.space(),
        problem.criterion(),
        problem.minimize_settings(),
        problem.constraints(),
        problem.frame_start,
    )


def _motion_at(spec, params):
    if not isinstance(spec, tuple):
        return spec
    from .boom import solve_motion

    manoeuvre, space, criterion, settings, constraints, frame_start = spec
    return solve_motion(
        params, manoeuvre, space, criterion, settings, None, constraints, frame_start
    ).motion


def _inputs_at(given, names, spec, frame_start, n_save, settings, theta):
    """(params, motion, t, phi, phi_dot) at the parameter values `theta` of `names`: the
    frame simulated in forward mode."""
    params = eqx.tree_at(
        lambda p: tuple(getattr(p, n) for n in names),
        given,
        tuple(theta[i] for i in range(len(names))),
    )
    motion = _motion_at(spec, params)
    sim = simulate(
        params, motion, frame_start=frame_start, n_save=n_save, settings=settings, forward=True
    )
    return params, motion, sim.t, sim.phi, sim.phi_dot


def _check_motion(design, motion) -> None:
    """The motion re-solved at the design's parameters is the design's."""
    got, expected = (np.asarray(m.coefficients) for m in (motion, design.motion))
    if got.shape != expected.shape or not np.allclose(
        got, expected, rtol=_SAME_MOTION, atol=_SAME_MOTION * np.max(np.abs(expected))
    ):
        raise OptimizationError(
            "the optimum of the design's problem, re-solved at its parameters, is not the "
            "design's motion: the problem does not describe the motion. Pass the motion to "
            "design_mounting (motion=...) to hold it fixed."
        )


def _data(inputs) -> mounting._Data:
    """The design data (`mounting._Data`, one row) of the simulated motion."""
    params, motion, t, phi, phi_dot = inputs
    base = measure(params, motion, t, phi, phi_dot, extremes=("psi",))
    s = dense_samples(params, motion, t, phi, phi_dot)
    return mounting._Data(
        params=params,
        psi=s.psi[None],
        psi_dot=s.psi_dot[None],
        torque=s.torque[None],
        weight=s.weight[None],
        cos_min=jnp.cos(base.psi_max),
        cos_max=jnp.cos(base.psi_min),
    )


@eqx.filter_jit
def _sensitivities(at, theta, x, bound, limits, active, objective: str):
    """(d a/d theta, d f*/d theta, nu, the stationarity residual, |grad f|, the KKT matrix's
    condition number, the motion) at the parameter values `theta` (see the module's
    docstring); `at`: the arguments of `_inputs_at` before `theta`; `bound`: the smooth
    maximum's bound $\\log(2N)/\\beta$ (unused for `"rms"`)."""
    eye = jnp.eye(theta.size, dtype=theta.dtype)
    inputs, d_inputs = jax.vmap(
        lambda e: jax.jvp(lambda v: _inputs_at(*at, v), (theta,), (e,)), out_axes=(None, 0)
    )(eye)
    data, d_data = jax.vmap(lambda d: jax.jvp(_data, (inputs,), (d,)), out_axes=(None, 0))(d_inputs)

    beta = None if objective == "rms" else jnp.log(2.0 * data.psi.shape[-1]) / bound

    def f(y, d):
        return mounting._objective(objective, "mean", d, jnp.exp(y), beta)

    def g(y, d):
        return mounting._constraints(d, limits, y)[active]

    grad_f = jax.grad(f)(x, data)
    jac = jax.jacfwd(g)(x, data)
    nu = jnp.linalg.lstsq(jac.T, -grad_f)[0] if active.size else jnp.zeros((0,), x.dtype)
    residual = jnp.linalg.norm(grad_f + jac.T @ nu)

    def grad_lagrangian(y, d):
        return jax.grad(f)(y, d) + jax.jacfwd(g)(y, d).T @ nu

    hessian = jax.jacfwd(grad_lagrangian)(x, data)
    k = active.size
    kkt = jnp.block([[hessian, jac.T], [jac, jnp.zeros((k, k), x.dtype)]])

    def rhs(dd):
        mixed = jax.jvp(lambda d: grad_lagrangian(x, d), (data,), (dd,))[1]
        dg = jax.jvp(lambda d: g(x, d), (data,), (dd,))[1]
        return -jnp.concatenate([mixed, dg])

    scale = jnp.concatenate([jnp.ones(2), jnp.full((k,), jnp.linalg.norm(hessian))])
    solution = jnp.linalg.solve(kkt * scale[:, None], (jax.vmap(rhs)(d_data) * scale).T)
    d_x = solution[:2].T  # (parameters, 2)
    a = jnp.exp(x)
    d_a = a * d_x
    field, extremes = _EXACT[objective]

    def exact(a, inputs):
        params, motion, t, phi, phi_dot = inputs
        mounted = mounting._mounted(params, a)
        return getattr(measure(mounted, motion, t, phi, phi_dot, extremes=extremes), field)

    d_f = jax.vmap(lambda da, di: jax.jvp(exact, (a, inputs), (da, di))[1])(d_a, d_inputs)
    condition = jnp.linalg.cond(kkt * scale[:, None])
    return d_a, d_f, nu, residual, jnp.linalg.norm(grad_f), condition, inputs[1]


def design_sensitivities(design, parameters=tuple(PARAMETERS)) -> DesignSensitivities:
    """The derivatives of the optimum of `design` (a `jboom.MountingDesign`) with respect to
    `parameters` (fields of `BoomParameters`; default $c, m, m_1, l_1, l_2$), by the
    implicit function theorem on its KKT system, the active set held fixed (see the module's
    docstring for the maths).

    Where the design's motion is the optimum of its problem (`design_mounting` without
    `motion=`), the motion's own dependence on the parameters is included; a given motion is
    held fixed.

    **Returns:** a `DesignSensitivities`. Raises `DerivativeError` for what is not
    differentiated (a robust design, an active `max_stroke_speed`, a constrained motion
    problem), `ParameterError` for an unknown parameter, `OptimizationError` where the design
    is not a regular KKT point of its active set.
    """
    table = _parameter_table(parameters)
    _check(design)
    names = tuple(table)
    given = design.given
    theta = jnp.asarray([float(getattr(given, n)) for n in names])
    settings = mounting.simulation_settings(given, design.motion.duration)
    n_save = int(np.asarray(design.simulation.t).size)
    at = (given, names, _motion_spec(design), design.frame_start, n_save, settings)
    active_names = tuple(n for n in design.active_constraints if n in _INDEX)
    active = jnp.asarray([_INDEX[n] for n in active_names], dtype=int)
    x = jnp.log(jnp.asarray([design.a1, design.a2]))
    bound = jnp.asarray(design.smoothing_bound)
    d_a, d_f, nu, residual, grad_norm, condition, motion = _sensitivities(
        at, theta, x, bound, _limits_of(design), active, design.objective
    )
    _check_motion(design, motion)
    if not np.isfinite(float(condition)) or float(condition) > 1e12:
        raise OptimizationError(
            "the design's KKT matrix is singular (condition number "
            f"{float(condition):.3g}) on its active set {list(active_names)}: the optimum is "
            "not regular, and its sensitivities are not defined."
        )
    if float(residual) > _STATIONARITY * float(grad_norm):
        raise OptimizationError(
            "the design is not a KKT point of its active set "
            f"{list(active_names)} (stationarity residual {float(residual):.3g}, gradient "
            f"{float(grad_norm):.3g}); re-solve it or check the active constraints."
        )
    d_a, d_f = np.asarray(d_a), np.asarray(d_f)
    return DesignSensitivities(
        parameters=names,
        symbols=tuple(v[0] for v in table.values()),
        units=tuple(v[1] for v in table.values()),
        values=tuple(float(v) for v in theta),
        objective=design.objective,
        objective_value=design.objective_value,
        objective_unit=mounting.OBJECTIVE_UNITS[design.objective],
        a1=design.a1,
        a2=design.a2,
        d_objective=tuple(float(v) for v in d_f),
        d_a1=tuple(float(v) for v in d_a[:, 0]),
        d_a2=tuple(float(v) for v in d_a[:, 1]),
        active_constraints=active_names,
        multipliers=tuple(float(v) for v in np.asarray(nu)),
        through_motion=design.problem is not None,
    )
