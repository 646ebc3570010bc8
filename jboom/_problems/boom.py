"""Optimal motion: minimize a criterion over the free spline control points (eq. 6 for the RMS
torque), with the end conditions (eq. 9) exact by construction.

`optimize_motion` is the entry point: it validates its input, runs the jitted optimization
(`solve_motion`, which is pure and can be vmapped), and raises a clear error if the optimizer
diverged. The numerical methods (modified Newton, preconditioned L-BFGS) are in
`jboom._optim.minimize`.

**Constraints** (`constraints=jboom.MotionConstraints(...)`, `jboom._criteria.constraints`): the
criterion's loss is minimized subject to the scaled constraints by the augmented Lagrangian of
`jboom._optim.augmented_lagrangian`, with inner L-BFGS solves preconditioned by the Hessian of the criterion's
simulation-free part plus the penalty's Gauss-Newton term. The result reports the remaining
violation; `optimize_motion` raises `OptimizationError` rather than return a motion that
violates its constraints beyond the tolerance. The zero-residual condition alone, with a
criterion without simulated terms, is solved by SQP instead (`MotionConstraints`'s default
`method="auto"`; `jboom._problems.zero_residual`: Newton-KKT steps with the criterion's exact Hessian
and the constraint's Jacobian from the frame's transition matrix;
docs/constraints.md).
"""

from __future__ import annotations

import dataclasses
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._criteria.constraints import (
    ConstraintViolation,
    MotionConstraints,
    bound_excess,
    bound_inequality,
    bound_values,
    check_feasible,
    frame_on_grid,
    residual_constraint,
)
from .._criteria.criteria import RMSTorque
from .._errors import DerivativeError, OptimizationError, ParameterError
from .._model.parameters import BoomParameters
from .._motion.trajectory import BoomMotion, Manoeuvre, SplineSpace
from .._optim.augmented_lagrangian import augmented_lagrangian
from .._optim.minimize import MinimizeSettings, Status, minimize
from .._optim.sqp import SQPSettings
from .._simulation.frame import SimulationSettings, check_frame_start, fixed_steps_for
from .gauss_newton import residual_gauss_newton, residual_only
from .zero_residual import solve_zero_residual

__all__ = [
    "OptimizationResult",
    "check_constraint_method",
    "constraint_simulation",
    "fine_excess",
    "optimize_motion",
    "solve_constrained_motion",
    "solve_motion",
]


class OptimizationResult(eqx.Module):
    """An optimized motion and how the optimizer got there.

    - `motion`: the optimal `BoomMotion`.
    - `criterion`: the criterion's value at the optimum (N m for `RMSTorque`).
    - `status`: a `jboom.Status` code; `converged` is `status == Status.CONVERGED`.
    - `iterations`, `decrement`: iterations taken and the final Newton decrement (the
      convergence measure, see `jboom.minimize`).
    - `history`: the criterion after each iteration (NaN past `iterations`).
    - `decrement_history`: the Newton decrement after each iteration.
    - `violation`: for a constrained solve, a `jboom.ConstraintViolation` (the remaining
      violation of each constraint); `None` without constraints.
    - `outer_iterations`, `multipliers`: for a constrained solve, the augmented Lagrangian's
      outer iterations and final multipliers (of the scaled constraints); else `None`.

    With `method="sqp"`, `iterations` and `outer_iterations` are the SQP iterations and
    `decrement` its final reduced Newton decrement.
    For a constrained solve `iterations` counts all inner L-BFGS iterations, `decrement` is
    NaN (the augmented Lagrangian's measure is the violation), and `history` holds only the
    final criterion.
    `converged` then means: the last inner solve converged and the scaled violation is within
    the solver's `ctol`.
    """

    motion: BoomMotion
    criterion: jax.Array
    status: jax.Array
    iterations: jax.Array
    decrement: jax.Array
    history: jax.Array
    decrement_history: jax.Array
    violation: ConstraintViolation | None = None
    outer_iterations: jax.Array | None = None
    multipliers: jax.Array | None = None

    @property
    def converged(self):
        return self.status == Status.CONVERGED


def solve_motion(
    params: BoomParameters,
    manoeuvre: Manoeuvre,
    space: SplineSpace,
    criterion=RMSTorque(),
    settings: MinimizeSettings = MinimizeSettings(),
    initial_free=None,
    constraints: MotionConstraints | None = None,
    frame_start: str = "zero",
) -> OptimizationResult:
    """The pure optimization (no checks, no exceptions): `jit`-, `vmap`- and `grad`-friendly.

    With `constraints` (a `MotionConstraints` with at least one constraint set) the problem is
    solved by the augmented Lagrangian (see `solve_constrained_motion`; `settings` is then
    unused: the constraints' `solver` holds the settings); `frame_start` is the frame's start
    (`"zero"` or `"equilibrium"`) in the constraints' simulation.

    Starts from the quintic rest-to-rest motion unless `initial_free` gives the free control
    points (for a monotone `space`, the increment parameters $z$: see `SplineSpace.free_part`).

    **Monotone motion** (`space.monotone`): the loss is minimized over the parameters $z$ of the
    monotone set (`jboom._motion.trajectory`), plus $(\\lVert z\\rVert^2 - 1)^2$ to pin their scale; the
    reported `criterion` is the criterion alone.

    A criterion whose loss needs a simulation (`criterion.needs_simulation`, e.g. a
    `WeightedCriterion` with a frame term): if its only simulated term is the residual
    vibration and its simulation has equal steps, by the modified Newton method with a
    Gauss-Newton curvature (`jboom._problems.gauss_newton`: the frame's transition matrix and a
    sensitivity quadrature give the residual's Jacobian, no reverse mode through the
    solver); otherwise by preconditioned L-BFGS, with the Hessian of its simulation-free
    `criterion.preconditioner_loss` at the start as the preconditioner: the modified Newton
    method's `jax.hessian` through the frame terms would cost a second-order sensitivity integration at every
    iterate. The frame terms' derivatives are forward sensitivities of one integration
    (`jboom.frame_measures`), so the optimal motion of such a criterion is differentiated
    implicitly as any other (below); its Hessian-vector products are forward mode over those
    sensitivities, compiled only where a derivative with respect to `params` or `manoeuvre`
    is taken.

    Derivatives with respect to `params` and `manoeuvre` (a design sensitivity) do not
    differentiate the iterations: the optimum $x^*(\\theta)$ is a root of
    $\\nabla_x f(x, \\theta) = 0$, so `_implicit_optimum` applies the implicit function
    theorem, $\\partial x^*/\\partial\\theta = -H^{-1} \\partial_\\theta \\nabla_x f$, and the
    criterion's derivative reduces to the envelope theorem's $\\partial_\\theta f(x^*, \\theta)$.
    """
    if constraints is not None and constraints.any:
        return solve_constrained_motion(
            params, manoeuvre, space, criterion, constraints, frame_start, initial_free
        )
    if initial_free is None:
        initial = space.initial_coefficients(manoeuvre.alpha_start, manoeuvre.alpha_end)
        initial_free = space.free_part(initial)

    def criterion_loss(free, params, manoeuvre):
        return criterion.loss(params, space.motion(free, manoeuvre))

    def loss_at(free, params, manoeuvre):
        # A monotone space's parameters are scale-invariant: pin the scale (see _trajectory).
        return criterion_loss(free, params, manoeuvre) + space.scale_penalty(free)

    constants = jax.lax.stop_gradient((params, manoeuvre, initial_free))
    simulated = getattr(criterion, "needs_simulation", False)
    if residual_only(criterion):
        # Residual vibration as the only simulated term: modified Newton with a Gauss-Newton
        # curvature from the frame's transition matrix and sensitivity quadrature.
        settings = dataclasses.replace(settings, method="newton")
        evaluate, derivatives = residual_gauss_newton(criterion, constants[0], constants[1], space)
        result = minimize(evaluate, constants[2], settings, derivatives=derivatives)
    else:
        hessian = None
        if simulated:
            # Other simulated terms: preconditioned L-BFGS, preconditioner from the
            # simulation-free part.
            settings = dataclasses.replace(settings, method="lbfgs")

            def preconditioner(free):
                motion = space.motion(free, constants[1])
                loss = criterion.preconditioner_loss(constants[0], motion)
                return loss + space.scale_penalty(free)

            hessian = jax.hessian(preconditioner)(constants[2])
        result = minimize(lambda x: loss_at(x, *constants[:2]), constants[2], settings, hessian)

    free = _implicit_optimum(jax.grad(loss_at))(result.x, params, manoeuvre)
    # The optimizer's last value less the scale penalty: no new evaluation of the loss,
    # which is traced only where a derivative is taken.
    value = _evaluated(criterion_loss)(
        result.value - space.scale_penalty(result.x), free, params, manoeuvre
    )
    # The history holds loss + scale penalty; the penalty is ~0 after the first Newton steps.
    return OptimizationResult(
        motion=space.motion(free, manoeuvre),
        criterion=criterion.from_loss(params, value),
        status=result.status,
        iterations=result.iterations,
        decrement=result.decrement,
        history=criterion.from_loss(constants[0], result.history_value),
        decrement_history=result.history_decrement,
    )


def _evaluated(fun):
    """`fun(*args)` given its value: `_evaluated(fun)(value, *args)` returns `value`, and its
    derivative is that of `fun` at `args` (`value`'s own tangent is ignored)."""

    @jax.custom_jvp
    def evaluated(value, *args):
        return value

    @evaluated.defjvp
    def _evaluated_jvp(primals, tangents):
        value, *args = primals
        _, d_value = jax.jvp(fun, tuple(args), tuple(tangents[1:]))
        return value, d_value

    return evaluated


def _implicit_optimum(gradient):
    """The identity on the optimum $x^*$ whose derivative with respect to `params` and
    `manoeuvre` $\\theta$ is the implicit function theorem's, from $\\nabla_x f(x^*, \\theta) = 0$
    (`gradient(x, params, manoeuvre)`): $\\partial x^* = -H^{-1}\\,\\partial_\\theta\\nabla_x f
    \\cdot \\partial\\theta$, $H$ the Hessian by forward mode over `gradient` (through a
    simulation: forward mode over its forward sensitivities). The rule is traced only where a
    derivative is taken; the iterations themselves are never differentiated."""

    @jax.custom_jvp
    def optimum(x, params, manoeuvre):
        return x

    @optimum.defjvp
    def _optimum_jvp(primals, tangents):
        x, params, manoeuvre = primals
        dx, d_params, d_manoeuvre = tangents
        _, mixed = jax.jvp(
            lambda p, m: gradient(x, p, m), (params, manoeuvre), (d_params, d_manoeuvre)
        )
        hessian = jax.jacfwd(gradient)(x, params, manoeuvre)
        return x, dx - jnp.linalg.solve(hessian, mixed)

    return optimum


@jax.custom_jvp
def _not_differentiable(params, manoeuvre):
    """The identity on (`params`, `manoeuvre`) of a constrained optimum, whose derivative
    raises `DerivativeError` where one is traced: the solver stops their gradients, so a
    derivative through it would otherwise be zero."""
    return params, manoeuvre


@_not_differentiable.defjvp
def _not_differentiable_jvp(primals, tangents):
    raise DerivativeError(
        "the optimum of a constrained motion problem (jboom.MotionConstraints) has no "
        "derivative with respect to the parameters or the manoeuvre in jboom (its active set "
        "is not differentiated). Differentiate an unconstrained problem, or take finite "
        "differences of re-solved optima."
    )


def _preconditioner_loss(criterion):
    if getattr(criterion, "needs_simulation", False):
        return criterion.preconditioner_loss
    return criterion.loss


def solve_constrained_motion(
    params: BoomParameters,
    manoeuvre: Manoeuvre,
    space: SplineSpace,
    criterion,
    constraints: MotionConstraints,
    frame_start: str = "zero",
    initial_free=None,
) -> OptimizationResult:
    """The pure constrained optimization (no checks, no exceptions; `jit`/`vmap`-friendly):
    minimize `criterion.loss` over the free control points subject to `constraints`, by
    `jboom._optim.augmented_lagrangian.augmented_lagrangian` with the constraints' `solver` settings.

    Inner solves: L-BFGS preconditioned by the Hessian (at each inner start) of the
    criterion's simulation-free part (`criterion.loss`, or `criterion.preconditioner_loss`
    for a criterion with simulated terms) plus $\\mu\\,C^\\top C$, $C$ the Jacobian of the
    scaled constraints. The frame simulation of the zero-residual constraint uses
    `constraints.simulation` (adaptive `SimulationSettings()` if `None`).

    The optimal motion carries no implicit derivative with respect to `params` and
    `manoeuvre`: asking for one (`jax.jvp`, `jax.grad`, ...) raises `jboom.DerivativeError`
    when it is traced, never a zero derivative (differentiate the reported value by the
    envelope theorem instead: $\\partial_\\theta(f + \\lambda^\\top c)$ at the optimum).
    """
    params, manoeuvre = _not_differentiable(params, manoeuvre)
    simulation = constraints.simulation or SimulationSettings()
    if constraints.resolved_method(criterion) == "sqp":
        return _solve_sqp(
            params, manoeuvre, space, criterion, constraints, frame_start, initial_free
        )
    if initial_free is None:
        initial = space.initial_coefficients(manoeuvre.alpha_start, manoeuvre.alpha_end)
        initial_free = space.free_part(initial)
    params, manoeuvre, x0 = jax.lax.stop_gradient((params, manoeuvre, jnp.asarray(initial_free)))
    duration = manoeuvre.duration
    precondition = _preconditioner_loss(criterion)

    def motion_of(free):
        return space.motion(free, manoeuvre)

    def loss(free):
        return criterion.loss(params, motion_of(free)) + space.scale_penalty(free)

    def hessian(free):
        def cheap(y):
            return precondition(params, motion_of(y)) + space.scale_penalty(y)

        return jax.hessian(cheap)(free)

    grid = jnp.linspace(0.0, 1.0, constraints.n_grid) * duration
    bounded_force = constraints.max_rod_force is not None
    ts = grid if bounded_force else jnp.reshape(duration, (1,))

    def frame(free):
        """(phi, phi_dot) on `ts` (NaN if the simulation failed), or None if not needed."""
        if not constraints.needs_simulation:
            return None
        phi, phi_dot, ok = frame_on_grid(params, motion_of(free), ts, frame_start, simulation)
        # A failed simulation makes the constraints NaN: the solver reports DIVERGED.
        nan = jnp.where(ok, 0.0, jnp.nan)
        return phi + nan, phi_dot + nan

    def equality_of(free, y):
        if not constraints.zero_residual:
            return jnp.zeros((0,), x0.dtype)
        motion = motion_of(free)
        return residual_constraint(params, motion(duration), y[0][-1], y[1][-1])

    def values_of(free, y):
        phi = y[0] if bounded_force else None
        return bound_values(params, motion_of(free), grid, phi)

    def equality(free):
        return equality_of(free, frame(free))

    def inequality(free):
        return bound_inequality(constraints, values_of(free, frame(free)))

    def inequality_jacobian(free):
        # For the preconditioner only: the rod force's dependence on phi is dropped (phi is
        # the frame's small deflection), which keeps the simulation out of the Jacobian.
        y = jax.lax.stop_gradient(frame(free)) if bounded_force else None
        return jax.jacrev(lambda z: bound_inequality(constraints, values_of(z, y)))(free)

    has_bounds = bool(constraints.bounds)
    out = augmented_lagrangian(
        loss,
        equality,
        x0,
        constraints.solver,
        hessian,
        inequality=inequality if has_bounds else None,
        inequality_jacobian=inequality_jacobian if has_bounds else None,
    )
    y = frame(out.x)
    c = equality_of(out.x, y)
    excess = bound_excess(constraints, values_of(out.x, y) if has_bounds else {})
    d = params.static_moment / params.frame_spring_stiffness
    relative = jnp.linalg.norm(c) if constraints.zero_residual else jnp.zeros((), x0.dtype)
    nan = jnp.full((), jnp.nan, x0.dtype)
    violation = ConstraintViolation(
        residual_amplitude=relative * d,
        residual_relative=relative,
        speed=excess["speed"],
        torque=excess["torque"],
        rod_force=excess["rod_force"],
        speed_fine=nan,
        torque_fine=nan,
        rod_force_fine=nan,
        scaled=out.violation,
    )
    value = criterion.loss(params, motion_of(out.x))
    criterion_value = criterion.from_loss(params, value)
    return OptimizationResult(
        motion=motion_of(out.x),
        criterion=criterion_value,
        status=out.status,
        iterations=out.inner_iterations,
        decrement=jnp.full((), jnp.nan, x0.dtype),
        history=jnp.reshape(criterion_value, (1,)),
        decrement_history=jnp.full((1,), jnp.nan, x0.dtype),
        violation=violation,
        outer_iterations=out.outer_iterations,
        multipliers=out.multipliers,
    )


def _solve_sqp(params, manoeuvre, space, criterion, constraints, frame_start, initial_free):
    """`solve_constrained_motion` for `method="sqp"` (the zero-residual condition alone, by
    `jboom._problems.zero_residual.solve_zero_residual`; `constraints.simulation` must have
    `fixed_steps`, as `optimize_motion` sets)."""
    settings = SQPSettings(ctol=constraints.solver.ctol, gtol=constraints.solver.inner.gtol)
    params, manoeuvre = jax.lax.stop_gradient((params, manoeuvre))
    free, out = solve_zero_residual(
        params,
        manoeuvre,
        space,
        criterion,
        frame_start,
        constraints.simulation,
        settings,
        initial_free,
    )
    motion = space.motion(free, manoeuvre)
    d = params.static_moment / params.frame_spring_stiffness
    zero, nan = jnp.zeros((), free.dtype), jnp.full((), jnp.nan, free.dtype)
    violation = ConstraintViolation(
        residual_amplitude=out.violation * d,
        residual_relative=out.violation,
        speed=zero,
        torque=zero,
        rod_force=zero,
        speed_fine=nan,
        torque_fine=nan,
        rod_force_fine=nan,
        scaled=out.violation,
    )
    value = criterion.from_loss(params, criterion.loss(params, motion))
    return OptimizationResult(
        motion=motion,
        criterion=value,
        status=out.status,
        iterations=out.iterations,
        decrement=out.decrement,
        history=jnp.reshape(value, (1,)),
        decrement_history=jnp.reshape(out.decrement, (1,)),
        violation=violation,
        outer_iterations=out.iterations,
        multipliers=out.multipliers,
    )


def check_constraint_method(constraints: MotionConstraints, criterion) -> None:
    """Raise `ParameterError` where `constraints.method` cannot solve with `criterion`: SQP
    needs a criterion without a simulated term (its exact Hessian)."""
    if constraints.method == "sqp" and getattr(criterion, "needs_simulation", False):
        raise ParameterError(
            "constraints with method='sqp' need a criterion without a simulated term "
            f"(its exact Hessian), got {criterion!r}; use method='augmented_lagrangian'."
        )


def constraint_simulation(params: BoomParameters, duration, space: SplineSpace):
    """The `SimulationSettings` of the constraints' frame simulation when
    `MotionConstraints.simulation` is `None`: equal Dopri8 steps, 40 per frame period
    (`jboom.fixed_steps_for`; for a batch, sized for its stiffest point and longest duration),
    rounded up to a whole number per knot interval of `space` (the torque's higher
    derivatives jump at the knots, which costs a step that straddles one its order)."""
    steps = fixed_steps_for(params, duration, steps_per_period=40)
    steps = space.n_intervals * -(-steps // space.n_intervals)
    return SimulationSettings(fixed_steps=steps)


_solve_motion_jit = eqx.filter_jit(solve_motion)


def optimize_motion(
    params: BoomParameters | None = None,
    manoeuvre: Manoeuvre | None = None,
    space: SplineSpace | None = None,
    criterion=None,
    settings: MinimizeSettings | None = None,
    initial_free=None,
    *,
    constraints: MotionConstraints | None = None,
    frame_start: str | None = None,
) -> OptimizationResult:
    """Optimize the boom's motion for `criterion` (default: RMS torque, eq. 5), optionally
    subject to `constraints`.

    **Arguments:**
    - `params`: a `BoomParameters` (default: the paper's values).
    - `manoeuvre`: a `Manoeuvre` (default: 45 deg to 85 deg in 1 s).
    - `space`: a `SplineSpace` (default: 20 control points, degree 5, rest ends).
    - `criterion`: default `RMSTorque()`.
    - `settings`: a `MinimizeSettings` (iteration cap, tolerance).
    - `initial_free`: optional starting free control points.
    - `constraints`: a `jboom.MotionConstraints` (e.g. `MotionConstraints(zero_residual=True)`
      for the frame at rest in equilibrium at $T$), or `None`.
    - `frame_start`: the frame's start in the constraints' simulation, `"zero"` (the paper's
      $\\varphi(0) = \\varphi_0$) or `"equilibrium"`. Default: the criterion's own
      `frame_start` if it has one, else `"zero"`; a value that contradicts the criterion's is
      a `ParameterError`.

    **Returns:** an `OptimizationResult`. Raises `OptimizationError` if the optimizer diverged
    (non-finite criterion). Without constraints, a run that hits the iteration cap is
    returned with `converged == False`. With constraints, a run that does not converge (the
    violation above the solver's `ctol`, or the last inner solve unconverged) raises
    `OptimizationError` naming the remaining violation: a violating motion is never returned
    as if it were feasible.
    """
    params = BoomParameters() if params is None else params
    manoeuvre = Manoeuvre() if manoeuvre is None else manoeuvre
    space = SplineSpace() if space is None else space
    criterion = RMSTorque() if criterion is None else criterion
    settings = MinimizeSettings() if settings is None else settings
    own_start = getattr(criterion, "frame_start", None)
    if frame_start is None:
        frame_start = own_start or "zero"
    check_frame_start(frame_start)
    if own_start is not None and own_start != frame_start:
        raise ParameterError(
            f"frame_start={frame_start!r} contradicts the criterion's frame_start="
            f"{own_start!r}; give the same start to both (or leave frame_start out)."
        )
    if constraints is not None and not isinstance(constraints, MotionConstraints):
        raise ParameterError(
            f"constraints must be a jboom.MotionConstraints or None, got {constraints!r}."
        )
    if constraints is not None and constraints.any:
        check_feasible(params, manoeuvre, constraints)
        check_constraint_method(constraints, criterion)
    if constraints is not None and constraints.any and constraints.simulation is None:
        constraints = dataclasses.replace(
            constraints, simulation=constraint_simulation(params, manoeuvre.duration, space)
        )
    if not jax.config.jax_enable_x64:
        warnings.warn(
            "jboom is running in float32 (jax_enable_x64 is off): results will be accurate to "
            "about 1e-4 at best. Call jax.config.update('jax_enable_x64', True) first.",
            stacklevel=2,
        )
    result = _solve_motion_jit(
        params, manoeuvre, space, criterion, settings, initial_free, constraints, frame_start
    )
    status = int(result.status)
    if status == Status.DIVERGED:
        raise OptimizationError(
            f"the optimizer diverged after {int(result.iterations)} iterations (the criterion "
            "or its gradient became non-finite). Check the parameters, or use fewer control "
            "points or a different starting motion."
        )
    if not np.all(np.isfinite(np.asarray(result.motion.coefficients))):
        raise OptimizationError("the optimizer returned non-finite control points.")
    if result.violation is None:
        return result
    v = result.violation
    if status != Status.CONVERGED:
        raise OptimizationError(
            "the constrained optimizer did not reach a feasible, converged motion after "
            f"{int(result.outer_iterations)} outer iterations (scaled violation "
            f"{float(v.scaled):.3g}, ctol {constraints.solver.ctol:g}): "
            f"{_describe(v)}. The constraints may be infeasible for this duration and "
            "spline; loosen them, lengthen the move or add control points."
        )
    fine = _fine_check(params, result.motion, constraints, frame_start)
    result = dataclasses.replace(
        result,
        violation=dataclasses.replace(
            v,
            speed_fine=fine["speed"],
            torque_fine=fine["torque"],
            rod_force_fine=fine["rod_force"],
        ),
    )
    for name, bound in constraints.bounds.items():
        if float(fine[name]) > constraints.fine_tolerance * float(bound):
            raise OptimizationError(
                f"the optimal motion meets its {name} bound on the {constraints.n_grid}-point "
                f"constraint grid but exceeds it by {float(fine[name]):.3g} "
                f"({float(fine[name]) / float(bound):.2g} relative, above fine_tolerance "
                f"{constraints.fine_tolerance:g}) between grid points; use a larger n_grid."
            )
    return result


def _describe(v: ConstraintViolation) -> str:
    return (
        f"residual amplitude {float(v.residual_amplitude):.3g} rad "
        f"({float(v.residual_relative):.3g} static deflections), excess speed "
        f"{float(v.speed):.3g} rad/s, torque {float(v.torque):.3g} N m, rod force "
        f"{float(v.rod_force):.3g} N"
    )


def _fine_check(params, motion, constraints: MotionConstraints, frame_start) -> dict:
    """Excess over each bound on a grid ten times finer than the constraint grid, the frame
    by the adaptive default simulation (see `jboom._criteria.constraints`)."""
    if not constraints.bounds:
        zero = jnp.zeros(())
        return {"speed": zero, "torque": zero, "rod_force": zero}
    return _fine_excess(params, motion, constraints, frame_start)


def fine_excess(params, motion, constraints: MotionConstraints, frame_start: str) -> dict:
    """The largest excess over each bound (`bound_excess`: 0 within, or unbounded) on a grid
    ten times finer than the constraint grid, the frame by the adaptive default simulation:
    `optimize_motion`'s check between the grid points. Pure (`vmap`-friendly)."""
    n = 10 * (constraints.n_grid - 1) + 1
    ts = jnp.linspace(0.0, 1.0, n) * motion.duration
    phi = None
    if constraints.max_rod_force is not None:
        phi, _, ok = frame_on_grid(params, motion, ts, frame_start, SimulationSettings())
        phi = phi + jnp.where(ok, 0.0, jnp.nan)
    return bound_excess(constraints, bound_values(params, motion, ts, phi))


_fine_excess = eqx.filter_jit(fine_excess)
