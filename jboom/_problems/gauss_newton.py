"""Derivatives for a criterion whose only simulated term is the residual vibration: the gradient
(to the simulation's accuracy) and a Gauss-Newton curvature, both without reverse mode through
the solver.

A `WeightedCriterion` whose simulated term is `residual` alone has the loss

$$f(x) = f_0(x) + w\\,\\lVert r(x)\\rVert^2, \\qquad
r = \\Big(\\frac{\\varphi(T) - \\varphi_{eq}(\\alpha_T)}{d},\\;
\\frac{\\dot\\varphi(T)}{\\omega d}\\Big),\\quad d = S/c,$$

($\\lVert r\\rVert = A_{res}/d$; $f_0$ the simulation-free torque terms, `TERMS`). The
residual is linearised in the spline's control points $c(x)$ (all of them, `n_control`), not
in the free vector $x$: with $J_c$ the $2 \\times$ `n_control` Jacobian of $r$ over $c$ at the
iterate $x_0$, the model

$$m(x) = f_0(x) + w\\,\\lVert r(x_0) + J_c\\,(c(x) - c(x_0))\\rVert^2$$

has the loss's gradient at $x_0$, $\\nabla f = \\nabla f_0 + 2 w A^\\top J_c^\\top r$
($A = \\partial c/\\partial x$), and its Hessian is the generalised Gauss-Newton curvature

$$H = \\nabla^2 f_0 + 2 w A^\\top J_c^\\top J_c A
+ 2 w \\sum_i (J_c^\\top r)_i\\,\\nabla^2 c_i(x) .$$

Where $c$ is linear in $x$ (the free control points) the last term vanishes and $H$ is the
plain Gauss-Newton $\\nabla^2 f_0 + 2 w J^\\top J$. In a monotone space
($c$ quadratic in the parameters $z$) it is the active constraints' curvature: on a face
$z_j = 0$, $\\partial c/\\partial z_j = 0$ and the loss's curvature in $z_j$ is that term
alone (the residual's share of the multiplier of $d_j \\ge 0$, docs/monotone.md), without
which Newton's steps on the face are wrong and it converges slowly.

$\\nabla^2 f_0$ is exact (no simulation). $J_c$ comes from one integration of the frame with
its transition matrix $\\Phi$ and the sensitivity quadrature over the control points,
$\\delta y(T) = \\Phi(T)\\int_0^T \\Phi^{-1} b\\,\\delta M\\,dt$
(`jboom._problems.zero_residual.residual_sensitivity`), by the
same equal Dopri8 steps as the loss: the continuous sensitivity integrated to the simulation's
accuracy, not the derivative of the discrete simulation itself, from which it differs by
2e-10 to 9e-10 relative (c = 1e5 to 1e7, T = 1 s, 20 control points, against `jax.jacfwd`
through `frame_end_forward`; `experiments/benchmark_solver.py` compares its cost with forward
mode's $n$ tangents); reverse mode would take two checkpointed backward passes of several
forward solves each. The gradient's error of that order moves the
optimum's criterion only at second order. The curvature leaves out $2 w \\sum_k r_k A^\\top \\nabla_c^2 r_k A$,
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
from .._motion.trajectory import BoomMotion, Manoeuvre, SplineSpace
from .._simulation.sensitivities import frame_end_forward
from .zero_residual import residual_sensitivity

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

    def residual_of(motion):
        phi, phi_dot, ok = frame_end_forward(params, motion, frame_start, settings)
        # A failed simulation makes the residual NaN: the optimizer reports DIVERGED.
        r = residual_constraint(params, motion(duration), phi, phi_dot)
        return r + jnp.where(ok, 0.0, jnp.nan)

    def value(x):
        return simulation_free(x) + weight * jnp.sum(residual_of(space.motion(x, manoeuvre)) ** 2)

    def residual_sensitivity_at(coefficients):
        """$r$ and its Jacobian over the control points of the motion with `coefficients`."""
        if settings.solver == "duhamel":
            # No time stepping: two reverse passes through the vectorised end state.
            r, pullback = jax.vjp(
                lambda c: residual_of(BoomMotion(c, duration, space.degree)), coefficients
            )
            return r, jax.vmap(lambda e: pullback(e)[0])(jnp.eye(2, dtype=r.dtype))
        motion = BoomMotion(coefficients, duration, space.degree)
        return residual_sensitivity(params, motion, frame_start, settings)

    def derivatives(x):
        coefficients = space.motion(x, manoeuvre).coefficients
        r, jacobian = residual_sensitivity_at(coefficients)

        def model(y):
            # The residual linear in the control points: its gradient at x is the loss's,
            # its Hessian the generalised Gauss-Newton curvature.
            change = space.motion(y, manoeuvre).coefficients - coefficients
            return simulation_free(y) + weight * jnp.sum((r + jacobian @ change) ** 2)

        return jax.grad(model)(x), jax.hessian(model)(x)

    return value, derivatives
