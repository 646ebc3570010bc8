"""Derivatives for a criterion whose only simulated term is the residual vibration: the exact
gradient and a Gauss-Newton curvature, both without reverse mode through the solver.

A `WeightedCriterion` whose simulated term is `residual` alone has the loss

$$f(x) = f_0(x) + w\\,\\lVert r(x)\\rVert^2, \\qquad
r = \\Big(\\frac{\\varphi(T) - \\varphi_{eq}(\\alpha_T)}{d},\\;
\\frac{\\dot\\varphi(T)}{\\omega d}\\Big),\\quad d = S/c,$$

($\\lVert r\\rVert = A_{res}/d$; $f_0$ the simulation-free torque terms, `TERMS`). With $J$ the
$2 \\times n$ Jacobian of $r$ over the free control points,

$$\\nabla f = \\nabla f_0 + 2 w J^\\top r, \\qquad
H \\approx \\nabla^2 f_0 + 2 w J^\\top J .$$

$\\nabla^2 f_0$ is exact (no simulation); $J$ comes from forward mode through the frame's
simulation (`jboom._zero_residual.frame_end_forward`: diffrax's `ForwardMode`, the $n$ tangents
of the control points pushed through one integration of the two states with equal steps, about
six times the cost of the plain simulation), where reverse mode would take two checkpointed
backward passes of several forward solves each. (The transition-matrix Jacobian of the SQP,
`frame_end_transition`, costs about as much here and its quadrature assumes knot intervals
short against the frame's period, which a stiff base breaks.) The curvature leaves out $2 w \\sum_k r_k \\nabla^2 r_k$,
which vanishes with the residual: the modified Newton method of `jboom.minimise` then
converges linearly at a rate of order $\\lVert r\\rVert$ (fast where the optimum leaves a small
residual, the case the weight is for). The convergence test uses the exact gradient, so the
optimum is the same as L-BFGS's with reverse-mode gradients (tests/test_gauss_newton.py).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._constraints import residual_constraint
from ._parameters import BoomParameters
from ._trajectory import Manoeuvre, SplineSpace
from ._zero_residual import frame_end_forward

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
    plus the space's scale penalty, for `jboom.minimise(fun=value, derivatives=derivatives)`:
    `value(x)` needs one frame simulation (two states, end state only), `derivatives(x)`
    returns the exact gradient and the Gauss-Newton curvature (see the module's docstring).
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
        # A failed simulation makes the residual NaN: the optimiser reports DIVERGED.
        r = residual_constraint(params, motion(duration), phi, phi_dot)
        return r + jnp.where(ok, 0.0, jnp.nan)

    def value(x):
        return simulation_free(x) + weight * jnp.sum(residual(x) ** 2)

    def derivatives(x):
        # jacfwd, not linearize: a while loop cannot be split into its primal and tangent
        # parts, so linearize would run the simulation once per direction.
        jacobian, r = jax.jacfwd(lambda y: (residual(y),) * 2, has_aux=True)(x)
        gradient = jax.grad(simulation_free)(x) + 2 * weight * jacobian.T @ r
        curvature = jax.hessian(simulation_free)(x) + 2 * weight * jacobian.T @ jacobian
        return gradient, curvature

    return value, derivatives
