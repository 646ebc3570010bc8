"""Derivatives for a criterion whose only simulated term is the residual vibration: the gradient
(to the simulation's accuracy) and a Gauss-Newton curvature, both without reverse mode through
the solver.

A `WeightedCriterion` whose simulated term is `residual` alone has the loss

$$f(x) = f_0(x) + w\\,\\lVert r(x)\\rVert^2, \\qquad
r = \\Big(\\frac{\\varphi(T) - \\varphi_{eq}(\\alpha_T)}{d},\\;
\\frac{\\dot\\varphi(T)}{\\omega d}\\Big),\\quad d = S/c,$$

($\\lVert r\\rVert = A_{res}/d$; $f_0$ the simulation-free torque terms, `TERMS`). With $J$ the
$2 \\times n$ Jacobian of $r$ over the free control points,

$$\\nabla f = \\nabla f_0 + 2 w J^\\top r, \\qquad
H \\approx \\nabla^2 f_0 + 2 w J^\\top J .$$

$\\nabla^2 f_0$ is exact (no simulation). $J$ comes from one integration of the frame with
its transition matrix $\\Phi$ and the sensitivity quadrature over the control points,
$\\delta y(T) = \\Phi(T)\\int_0^T \\Phi^{-1} b\\,\\delta M\\,dt$ (`jboom._problems.zero_residual.residual_and_jacobian`), by the
same equal Dopri8 steps as the loss: the continuous sensitivity integrated to the simulation's
accuracy, not the derivative of the discrete simulation itself, from which it differs by
2e-10 to 9e-10 relative (c = 1e5 to 1e7, T = 1 s, 20 control points, against `jax.jacfwd`
through `frame_end_forward`; `experiments/benchmark_solver.py` compares its cost with forward
mode's $n$ tangents); reverse mode would take two checkpointed backward passes of several
forward solves each. The gradient's error of that order moves the
optimum's criterion only at second order. The curvature leaves out $2 w \\sum_k r_k \\nabla^2 r_k$,
which vanishes with the residual: the modified Newton method of `jboom.minimize` then
converges linearly at a rate of order $\\lVert r\\rVert$ (fast where the optimum leaves a small
residual, the case the weight is for). The optimum is the same as L-BFGS's with reverse-mode
gradients (to 1e-10 in the criterion; tests/test_gauss_newton.py).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .._criteria.constraints import residual_constraint
from .._model.parameters import BoomParameters
from .._motion.trajectory import Manoeuvre, SplineSpace
from .._simulation.sensitivities import frame_end_forward
from .zero_residual import residual_and_jacobian

__all__ = ["residual_only", "residual_gauss_newton"]


def residual_only(criterion) -> bool:
    """Whether `criterion`'s only simulated term is `residual` and its simulation has equal
    steps (what `residual_gauss_newton` needs)."""
    simulated = getattr(criterion, "simulated_terms", ())
    fixed = getattr(getattr(criterion, "simulation", None), "fixed_steps", None)
    return tuple(simulated) == ("residual",) and fixed is not None


def residual_gauss_newton(
    criterion, params: BoomParameters, manoeuvre: Manoeuvre, space: SplineSpace
):
    """`(value, derivatives)` of the loss `criterion.loss(params, space.motion(x, manoeuvre))`
    plus the space's scale penalty, for `jboom.minimize(fun=value, derivatives=derivatives)`:
    `value(x)` needs one frame simulation (two states, end state only), `derivatives(x)`
    returns the gradient and the Gauss-Newton curvature (see the module's docstring).
    Both run in forward mode only (`jax.grad` of `value` fails: use the criterion's `loss`).
    `params` and `manoeuvre` are constants (no derivative flows to them)."""
    weight = criterion.weights["residual"]
    settings = criterion.simulation
    frame_start = criterion.frame_start
    duration = manoeuvre.duration

    def simulation_free(x):
        motion = space.motion(x, manoeuvre)
        return criterion.simulation_free_loss(params, motion) + space.scale_penalty(x)

    def residual(x):
        motion = space.motion(x, manoeuvre)
        phi, phi_dot, ok = frame_end_forward(params, motion, frame_start, settings)
        # A failed simulation makes the residual NaN: the optimizer reports DIVERGED.
        r = residual_constraint(params, motion(duration), phi, phi_dot)
        return r + jnp.where(ok, 0.0, jnp.nan)

    def value(x):
        return simulation_free(x) + weight * jnp.sum(residual(x) ** 2)

    def residual_jacobian(x):
        if settings.solver == "duhamel":
            # No time stepping: two reverse passes through the vectorised end state.
            r, pullback = jax.vjp(residual, x)
            return r, jax.vmap(lambda e: pullback(e)[0])(jnp.eye(2, dtype=r.dtype))
        return residual_and_jacobian(x, params, manoeuvre, space, frame_start, settings)

    def derivatives(x):
        r, jacobian = residual_jacobian(x)
        gradient = jax.grad(simulation_free)(x) + 2 * weight * jacobian.T @ r
        curvature = jax.hessian(simulation_free)(x) + 2 * weight * jacobian.T @ jacobian
        return gradient, curvature

    return value, derivatives
