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
$\\delta y(T) = \\Phi(T)\\int_0^T \\Phi^{-1} b\\,\\delta M\\,dt$ (`_sensitivity_residual`), by the
same equal Dopri8 steps as the loss: the continuous sensitivity integrated to the simulation's
accuracy, not the derivative of the discrete simulation itself, from which it differs by
2e-10 to 9e-10 relative (c = 1e5 to 1e7, T = 1 s, 20 control points, against `jax.jacfwd`
through `frame_end_forward`). It costs about half of forward mode's $n$ tangents (1.3 against
2.5 ms a lane for a batch of 64, 552 steps), and reverse mode would take two checkpointed
backward passes of several forward solves each. The gradient's error of that order moves the
optimum's criterion only at second order. The curvature leaves out $2 w \\sum_k r_k \\nabla^2 r_k$,
which vanishes with the residual: the modified Newton method of `jboom.minimise` then
converges linearly at a rate of order $\\lVert r\\rVert$ (fast where the optimum leaves a small
residual, the case the weight is for). The optimum is the same as L-BFGS's with reverse-mode
gradients (to 1e-10 in the criterion; tests/test_gauss_newton.py).
"""

from __future__ import annotations

import diffrax
import jax
import jax.numpy as jnp

from . import _bspline
from ._constraints import residual_constraint
from ._dynamics import boom_torque, frame_acceleration, frame_natural_frequency
from ._parameters import BoomParameters
from ._simulation import frame_initial_angle
from ._trajectory import Manoeuvre, SplineSpace
from ._zero_residual import _fixed_steps, frame_end_forward

__all__ = ["residual_only", "residual_gauss_newton"]


def _sensitivity_residual(x, criterion, params, manoeuvre, space):
    """$r(x)$ and its $2 \\times n$ Jacobian from one integration of the frame, its transition
    matrix $\\Phi$ and the sensitivity quadrature
    $Q(t) = \\int_0^t \\Phi^{-1} b\\, \\partial M/\\partial c\\, d\\tau$ over the control points $c$
    ($\\delta y(T) = \\Phi(T) Q(T)\\, \\partial c/\\partial x$; see
    `jboom._zero_residual.frame_end_transition` for the tangent equation). $Q$ never enters the
    vector field, so the unrolled solver's stage combinations for it are dead code that XLA
    removes: the cost is that of the frame and $\\Phi$ plus the quadrature's integrand."""
    settings = criterion.simulation
    motion = space.motion(x, manoeuvre)
    duration = manoeuvre.duration
    dc_dx = jax.jacfwd(lambda y: space.motion(y, manoeuvre).coefficients)(x)
    basis = jnp.asarray(_bspline.taylor_matrix(space.n_control, space.degree))  # (K, p+1, n)
    n_intervals, order = basis.shape[0], basis.shape[1]
    curve = motion.piecewise()
    slope = jax.grad(frame_acceleration, argnums=1)
    gain = jax.grad(frame_acceleration, argnums=2)

    def field(t, y, args):
        phi, phi_dot, transition, _ = y
        s = t / duration
        index = jnp.clip(jnp.floor(s * n_intervals).astype(int), 0, n_intervals - 1)
        u = s - index / n_intervals
        rows = basis[index]
        b0 = jnp.zeros(rows.shape[1:], rows.dtype)
        b2 = jnp.zeros(rows.shape[1:], rows.dtype)
        for k in range(order - 1, -1, -1):
            b0 = b0 * u + rows[k]
        for k in range(order - 1, 1, -1):
            b2 = b2 * u + k * (k - 1) * rows[k]
        alpha, alpha_ddot = curve.derivatives(t, (0, 2))
        torque = boom_torque(params, alpha, alpha_ddot)
        d_torque = (
            params.driven_inertia * b2 / duration**2 - params.static_moment * jnp.sin(alpha) * b0
        )
        g = gain(params, phi, torque)
        inverse_b = jnp.stack([-transition[0, 1] * g, transition[0, 0] * g])
        return (
            phi_dot,
            frame_acceleration(params, phi, torque),
            jnp.stack([transition[1], slope(params, phi, torque) * transition[0]]),
            inverse_b[:, None] * d_torque[None, :],
        )

    phi0 = frame_initial_angle(params, motion(0.0), criterion.frame_start)
    zero = jnp.zeros_like(phi0)
    y0 = (phi0, zero, jnp.eye(2, dtype=phi0.dtype), jnp.zeros((2, space.n_control), phi0.dtype))
    sol = _fixed_steps(field, y0, duration, settings, diffrax.SaveAt(t1=True))
    phi, phi_dot, transition, quadrature = (leaf[-1] for leaf in sol.ys)
    nan = jnp.where(sol.result == diffrax.RESULTS.successful, 0.0, jnp.nan)
    r = residual_constraint(params, motion(duration), phi, phi_dot) + nan
    d = params.static_moment / params.frame_spring_stiffness
    omega = frame_natural_frequency(params, "boom")
    d_end = transition @ quadrature @ dc_dx
    return r, jnp.stack([d_end[0] / d, d_end[1] / (omega * d)]) + nan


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
        # A failed simulation makes the residual NaN: the optimiser reports DIVERGED.
        r = residual_constraint(params, motion(duration), phi, phi_dot)
        return r + jnp.where(ok, 0.0, jnp.nan)

    def value(x):
        return simulation_free(x) + weight * jnp.sum(residual(x) ** 2)

    def derivatives(x):
        r, jacobian = _sensitivity_residual(x, criterion, params, manoeuvre, space)
        gradient = jax.grad(simulation_free)(x) + 2 * weight * jacobian.T @ r
        curvature = jax.hessian(simulation_free)(x) + 2 * weight * jacobian.T @ jacobian
        return gradient, curvature

    return value, derivatives
