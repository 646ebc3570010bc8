"""The measures of a motion: peaks, ranges and RMS values of the continuous solution.

`measure` computes from a motion $\\alpha(t)$ (boom mode) and the frame's solution saved on a
time grid, $(t_i, \\varphi_i, \\dot\\varphi_i)$, everything the summaries, comparison tables
and studies report: the extremes of $\\alpha$, $\\varphi$, $\\psi = \\alpha - \\varphi$ (1),
$M$ (eq. 4), $\\dot M$, $F_1$ (3), the cylinder's stroke speed
$\\dot L = a_1 a_2 \\sin\\psi\\,\\dot\\psi / L$ and power $M\\dot\\psi = F_1 \\dot L$, the
cylinder length $L$ and $\\sin\\psi$, the RMS values of
$M$, $\\dot M$, $F_1$ and of the deflection $\\varphi - \\varphi_{eq}(\\alpha)$, the residual
amplitude $A_{res}$, the overshoot of $\\alpha$ and the reversal of $\\psi$.

**Dense solution.** Between saved points $\\varphi$ is the quintic Hermite interpolant of
$\\varphi, \\dot\\varphi, \\ddot\\varphi$ at both ends of each step, with $\\ddot\\varphi$ from (2b)
at the saved state. On a step of length $h$ its error is at most
$h^6 \\max|\\varphi^{(6)}|/46080$, i.e. $(\\omega h)^6/46080$ of the amplitude of an oscillation at
$\\omega$: $2 \\cdot 10^{-8}$ at 20 saved points per period of the frame
($\\omega = \\sqrt{c l_2^2/J_2}$), which `save_points_for` gives. $\\alpha$ and its derivatives
come from the motion itself, so $M$ and $\\dot M$ are exact (eq. 4). The end values of each step
are one-sided limits (taken $10^{-11}$ of a step inside it), so that a motion whose acceleration
jumps at a saved point (the cubic baseline at $t = 0$ and $T$) is measured on each side of the
jump.

**Extremes.** For each quantity $q$ (with its time derivative $\\dot q$ in closed form) every step
where $\\dot q$ changes sign is bisected to round-off, and the extremes are taken over the steps'
ends and these roots (bracketed by bisection, then refined by a secant step on the bracket's
rates; 12 bisections where every rate is continuous, a spline of degree 5 or more, else 30).
This assumes at most one turning point of each quantity per step and turning points in at
most a quarter of the steps (the save grid resolves the frame's period; the motion varies more
slowly; a quantity with more is reported as NaN), and it finds a turning point
at a kink (where $\\dot q$ jumps through zero) as well as at a smooth root. Where a derivative of
the motion jumps between saved points (the impulse times of the input-shaped baselines), the
interpolant of $\\varphi$ is of lower order on that one step.

$\\sin\\psi$ and $L = \\sqrt{a_1^2 + a_2^2 - 2a_1a_2\\cos\\psi}$ depend on $\\psi$ alone, so their
extremes are those of $\\sin$ and $\\cos$ over $[\\psi_{min}, \\psi_{max}]$ (the range a continuous
$\\psi$ sweeps).

**RMS values.** $M$ and $\\dot M$ by the motion's own quadrature (`on_quadrature`: Gauss-Legendre
on each smooth piece of the motion, exact to round-off for a spline); the terms that depend on
$\\varphi$ by 4-point Gauss-Legendre on each step of the interpolant (error $O(h^8)$, below the
interpolant's), with $\\varphi_{eq}(\\alpha(t))$ of the deflection exact at the saved times and
cubic Hermite between them.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model.dynamics import (
    boom_torque,
    cylinder_length,
    frame_acceleration,
    residual_amplitude,
    rod_force,
    static_frame_angle,
    torque_rate,
)
from .._model.parameters import BoomParameters
from .._motion.trajectory import BoomMotion
from .frame import check_simulation, fixed_steps_for, simulate

__all__ = [
    "DenseSamples",
    "Measures",
    "dense_samples",
    "measure",
    "motion_measures",
    "save_points_for",
]

#: Where a step's end values are taken, as a fraction of the step inside it (one-sided limits).
_INSIDE = 1e-11
#: Bisection steps per turning point: the root bracketed to 2^-30 of a step, which places
#: a turning point at a kink (a rate that jumps through zero) to that fraction of a step.
_BISECTIONS = 30
#: Bisection steps where every rate is continuous (a `BoomMotion` of degree >= 5): the
#: bracket to 2^-12 of a step, whose secant root is then within about 2^-24 of a step of the
#: turning point, and the extreme within round-off of its value.
_SMOOTH_BISECTIONS = 12
#: Gauss-Legendre points per step for the RMS values of the interpolated solution.
_GAUSS_POINTS = 4


class Measures(eqx.Module):
    """The measures of one motion (SI units, radians; see the module's docstring).

    - Drive torque (eq. 4, N m): `rms_torque` $\\sqrt{\\frac1T\\int_0^T M^2 dt}$ (eq. 5),
      `peak_torque` $\\max|M|$, `torque_min`, `torque_max`; its rate (N m/s):
      `rms_torque_rate`, `peak_torque_rate` $\\max|\\dot M|$.
    - Boom angle (rad): `alpha_min`, `alpha_max`, `overshoot`: how far $\\alpha$ passes its end
      angles, $\\max(\\alpha_{max} - \\max(\\alpha_0, \\alpha_T), \\min(\\alpha_0, \\alpha_T) -
      \\alpha_{min}, 0)$.
    - Frame angle (rad): `phi_min`, `phi_max`; the deflection $\\varphi - \\varphi_{eq}(\\alpha)$:
      `deflection_rms`, `deflection_max` (its largest magnitude); `residual_amplitude`
      $A_{res}$ after the move (`jboom.residual_amplitude`).
    - Relative angle $\\psi = \\alpha - \\varphi$ (rad): `psi_min`, `psi_max`, `psi_reversal`:
      the largest retreat of $\\psi$ against the direction of its move,
      $\\max_t \\max_{t' \\le t} \\sigma(\\psi(t') - \\psi(t))$, $\\sigma = \\mathrm{sign}(\\psi(T) -
      \\psi(0))$ (0 when $\\psi$ never moves backwards); `sin_psi_min` $\\min\\sin\\psi$ (the
      cylinder's lever, eq. 3).
    - Cylinder: `length_min`, `length_max` (m); rod force (eq. 3, N): `rod_force_min`,
      `rod_force_max`, `peak_rod_force` $\\max|F_1|$, `rms_rod_force`; `peak_stroke_speed`
      $\\max|\\dot L|$ (m/s); `peak_power` $\\max|M\\dot\\psi| = \\max|F_1\\dot L|$ (W, the
      same for every mounting: virtual work).
    """

    rms_torque: jax.Array
    peak_torque: jax.Array
    torque_min: jax.Array
    torque_max: jax.Array
    rms_torque_rate: jax.Array
    peak_torque_rate: jax.Array
    alpha_min: jax.Array
    alpha_max: jax.Array
    overshoot: jax.Array
    phi_min: jax.Array
    phi_max: jax.Array
    deflection_rms: jax.Array
    deflection_max: jax.Array
    residual_amplitude: jax.Array
    psi_min: jax.Array
    psi_max: jax.Array
    psi_reversal: jax.Array
    sin_psi_min: jax.Array
    length_min: jax.Array
    length_max: jax.Array
    rod_force_min: jax.Array
    rod_force_max: jax.Array
    peak_rod_force: jax.Array
    rms_rod_force: jax.Array
    peak_stroke_speed: jax.Array
    peak_power: jax.Array


def save_points_for(params: BoomParameters, duration, points_per_period: int = 20) -> int:
    """The number of equally spaced saved times on $[0, T]$ (`jboom.simulate`'s `n_save`) at
    which `measure` resolves the frame: `points_per_period` steps per period of
    $\\omega = \\sqrt{c l_2^2/J_2}$ (concrete values; the largest over a batch), and at least 201.
    At 20 the interpolant's error is about $2 \\cdot 10^{-8}$ of the frame's oscillation
    amplitude (the module's docstring); it falls as the sixth power of the spacing."""
    return max(201, fixed_steps_for(params, duration, points_per_period) + 1)


def _derivatives_of(motion):
    """A function `(t, count) -> [alpha, alpha', ...]` (`count` of them) for `motion`: a
    `BoomMotion` in piecewise-polynomial form (one interval search for all derivatives; zero
    beyond its degree), any other motion by its own calls."""
    if isinstance(motion, BoomMotion):
        piecewise, degree = motion.piecewise(), motion.degree

        def derivatives(t, count):
            values = piecewise.derivatives(t, tuple(range(min(count, degree + 1))))
            return [*values, *(jnp.zeros_like(values[0]),) * (count - len(values))]

        return derivatives
    return lambda t, count: [motion(t, k) for k in range(count)]


def _hermite_coefficients(t, phi, phi_dot, phi_ddot_left, phi_ddot_right):
    """Monomial coefficients $c_0..c_5$ (in $s = (t - t_i)/h_i$) of the quintic on each step
    that matches $\\varphi, \\dot\\varphi, \\ddot\\varphi$ at both ends; shape `(6, N - 1)`."""
    h = jnp.diff(t)
    y0, y1 = phi[:-1], phi[1:]
    v0, v1 = phi_dot[:-1] * h, phi_dot[1:] * h
    a0, a1 = phi_ddot_left * h**2, phi_ddot_right * h**2
    dy = y1 - y0
    return jnp.stack(
        [
            y0,
            v0,
            0.5 * a0,
            10 * dy - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1,
            -15 * dy + 8 * v0 + 7 * v1 + 1.5 * a0 - a1,
            6 * dy - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1,
        ]
    )


def _polynomial(coefficients, s, derivative: int):
    """The `derivative`-th $s$-derivative of $\\sum_k c_k s^k$ (coefficients on axis 0)."""
    value = jnp.zeros_like(s)
    for k in range(coefficients.shape[0] - 1, derivative - 1, -1):
        factor = np.prod(np.arange(k - derivative + 1, k + 1))
        value = value * s + factor * coefficients[k]
    return value


class _State(eqx.Module):
    """The solution and the motion at times $t = t_i + s h_i$ (any shape, steps on the last
    axis): $\\varphi, \\dot\\varphi, \\ddot\\varphi$ of the interpolant and
    $\\alpha, \\dots, \\alpha^{(4)}$."""

    phi: jax.Array
    phi_dot: jax.Array
    phi_ddot: jax.Array
    alpha: list


def _state(derivatives, t0, h, coefficients, s) -> _State:
    return _State(
        phi=_polynomial(coefficients, s, 0),
        phi_dot=_polynomial(coefficients, s, 1) / h,
        phi_ddot=_polynomial(coefficients, s, 2) / h**2,
        alpha=derivatives(t0 + s * h, 5),
    )


def _alpha(params, x: _State):
    return x.alpha[0], x.alpha[1]


def _phi(params, x: _State):
    return x.phi, x.phi_dot


def _psi(params, x: _State):
    return x.alpha[0] - x.phi, x.alpha[1] - x.phi_dot


def _torque(params, x: _State):
    alpha, alpha_dot, alpha_ddot, alpha_dddot, _ = x.alpha
    torque = boom_torque(params, alpha, alpha_ddot)
    return torque, torque_rate(params, alpha, alpha_dot, alpha_dddot)


def _torque_rate(params, x: _State):
    alpha, alpha_dot, alpha_ddot, alpha_dddot, alpha_4 = x.alpha
    rate_dot = params.driven_inertia * alpha_4 - params.static_moment * (
        alpha_ddot * jnp.sin(alpha) + alpha_dot**2 * jnp.cos(alpha)
    )
    return torque_rate(params, alpha, alpha_dot, alpha_dddot), rate_dot


def _rod_force(params, x: _State):
    """$F_1 = M g(\\psi)$ (eq. 3), $g = L/(a_1 a_2\\sin\\psi)$, and
    $\\dot F_1 = \\dot M g + M g'(\\psi)\\dot\\psi$, $g' = 1/L - g\\cos\\psi/\\sin\\psi$."""
    torque, rate = _torque(params, x)
    psi, psi_dot = _psi(params, x)
    g = rod_force(params, jnp.ones_like(torque), psi)
    g_slope = 1 / cylinder_length(params, psi) - g * jnp.cos(psi) / jnp.sin(psi)
    return torque * g, rate * g + torque * g_slope * psi_dot


def _stroke_speed(params, x: _State):
    """$\\dot L = a_1 a_2 \\sin\\psi\\,\\dot\\psi / L$ and its rate
    $\\ddot L = (a_1 a_2 (\\cos\\psi\\,\\dot\\psi^2 + \\sin\\psi\\,\\ddot\\psi) - \\dot L^2)/L$."""
    psi, psi_dot = _psi(params, x)
    psi_ddot = x.alpha[2] - x.phi_ddot
    product = params.boom_mount * params.frame_mount
    length = cylinder_length(params, psi)
    speed = product * jnp.sin(psi) * psi_dot / length
    accel = product * (jnp.cos(psi) * psi_dot**2 + jnp.sin(psi) * psi_ddot) / length
    return speed, accel - speed**2 / length


def _power(params, x: _State):
    """The cylinder's power $M\\dot\\psi$ ($= F_1\\dot L$ by (3)) and its rate
    $\\dot M\\dot\\psi + M\\ddot\\psi$."""
    torque, rate = _torque(params, x)
    _, psi_dot = _psi(params, x)
    return torque * psi_dot, rate * psi_dot + torque * (x.alpha[2] - x.phi_ddot)


def _deflection(params, x: _State):
    """$\\varphi - \\varphi_{eq}(\\alpha)$ and its rate, with
    $\\varphi_{eq}'(\\alpha) = S\\sin\\alpha/(c l_2^2 - m_2 g\\,\\mathrm{arm}\\sin\\varphi_{eq})$
    (the implicit function theorem on the equilibrium of (2b))."""
    alpha, alpha_dot = x.alpha[0], x.alpha[1]
    phi_eq = static_frame_angle(params, alpha)
    return x.phi - phi_eq, x.phi_dot - _equilibrium_slope(params, alpha, phi_eq) * alpha_dot


def _equilibrium_slope(params, alpha, phi_eq):
    """$\\varphi_{eq}'(\\alpha)$ (see `_deflection`)."""
    k, w = params.frame_spring_stiffness, params.frame_gravity_moment
    return params.static_moment * jnp.sin(alpha) / (k - w * jnp.sin(phi_eq))


def _equilibrium_on_steps(params, derivatives, t, s):
    """$\\varphi_{eq}(\\alpha(t))$ at the normalised times `s` (shape `(m, 1)`) of every saved
    step: the cubic Hermite interpolant of its exact values and rates at the saved times.
    $\\varphi_{eq}(\\alpha(t))$ varies at the motion's pace, not the frame's: on a step $h$ the
    interpolant's error $h^4 \\max|\\tfrac{d^4}{dt^4}\\varphi_{eq}|/384$ lies far below that of
    the frame's own interpolant (module docstring)."""
    alpha, alpha_dot = derivatives(t, 2)
    phi_eq = static_frame_angle(params, alpha)
    rate = _equilibrium_slope(params, alpha, phi_eq) * alpha_dot
    h = jnp.diff(t)
    y0, y1, v0, v1 = phi_eq[:-1], phi_eq[1:], rate[:-1] * h, rate[1:] * h
    s2, s3 = s * s, s * s * s
    return (
        y0 * (2 * s3 - 3 * s2 + 1)
        + v0 * (s3 - 2 * s2 + s)
        + y1 * (3 * s2 - 2 * s3)
        + v1 * (s3 - s2)
    )


#: The quantities whose extremes are located, each as (value, rate) of a `_State`.
_QUANTITIES = {
    "psi": _psi,
    "alpha": _alpha,
    "phi": _phi,
    "torque": _torque,
    "torque_rate": _torque_rate,
    "rod_force": _rod_force,
    "stroke_speed": _stroke_speed,
    "power": _power,
    "deflection": _deflection,
}


def _capacity(n_steps: int) -> int:
    """Steps per quantity whose turning point is located: a quarter of them (and a few more),
    at least twice what a quantity oscillating with the save grid's resolution of the frame
    (20 points per period, two turning points each) needs."""
    return min(n_steps, n_steps // 4 + 8)


def _turning_points(evaluate, n_steps: int, dtype, n: int, bisections: int = _BISECTIONS):
    """Per quantity (rows) and step (columns): the values at both ends of the step and at the
    root of the quantity's rate inside it where the rate changes sign, elsewhere the left
    end's value. `evaluate(s, steps)` gives (values, rates) of the `n` quantities, quantity $q$
    at `s[q]` of the steps `steps[q]`, or every quantity at `s` of every step (`steps` None).

    The steps where a rate changes sign are gathered (at most `_capacity` per quantity: a
    quantity with more turning points than that is not resolved by the grid, and its values
    are NaN); each root is bracketed by `bisections` bisection steps and then taken where the
    secant through the bracket's rates vanishes (inside the bracket)."""
    ends = jnp.broadcast_to(jnp.asarray([_INSIDE, 1 - _INSIDE], dtype)[:, None], (2, n_steps))
    values, rates = evaluate(ends, None)
    value_left, value_right = values[:, 0], values[:, 1]
    rate_left, rate_right = rates[:, 0], rates[:, 1]
    change = jnp.sign(rate_left) * jnp.sign(rate_right) < 0

    capacity = _capacity(n_steps)
    found = jax.vmap(lambda c: jnp.nonzero(c, size=capacity, fill_value=n_steps)[0])(change)
    steps = jnp.minimum(found, n_steps - 1)
    sign = jnp.sign(jnp.take_along_axis(rate_left, steps, axis=1))

    def bisect(_, carry):
        lo, hi, rate_lo, rate_hi = carry
        mid = 0.5 * (lo + hi)
        _, rate = evaluate(mid, steps)
        same = jnp.sign(rate) == sign
        return (
            jnp.where(same, mid, lo),
            jnp.where(same, hi, mid),
            jnp.where(same, rate, rate_lo),
            jnp.where(same, rate_hi, rate),
        )

    start = (
        jnp.full(steps.shape, _INSIDE, dtype),
        jnp.full(steps.shape, 1 - _INSIDE, dtype),
        jnp.take_along_axis(rate_left, steps, axis=1),
        jnp.take_along_axis(rate_right, steps, axis=1),
    )
    lo, hi, rate_lo, rate_hi = jax.lax.fori_loop(0, bisections, bisect, start)
    gap = rate_lo - rate_hi
    secant = lo + (hi - lo) * rate_lo / jnp.where(gap != 0, gap, 1.0)
    root = jnp.where(gap != 0, jnp.clip(secant, lo, hi), 0.5 * (lo + hi))
    value_root, _ = evaluate(root, steps)
    rows = jnp.broadcast_to(jnp.arange(n)[:, None], steps.shape)
    at_roots = value_left.at[rows, found].set(value_root, mode="drop")
    unresolved = (jnp.sum(change, axis=1) > capacity)[:, None]

    def checked(x):
        return jnp.where(unresolved, jnp.nan, x)

    return checked(value_left), checked(at_roots), checked(value_right)


def _min_sin(low, high):
    """$\\min \\sin x$ over $x \\in [low, high]$: $-1$ where the interval holds
    $-\\pi/2 + 2k\\pi$, else the smaller end value."""
    k = jnp.ceil((low + 0.5 * jnp.pi) / (2 * jnp.pi))
    inside = -0.5 * jnp.pi + 2 * jnp.pi * k <= high
    return jnp.where(inside, -1.0, jnp.minimum(jnp.sin(low), jnp.sin(high)))


def _reversal(left, root, right, direction):
    """The largest retreat against `direction` of a quantity monotone between its consecutive
    step ends and turning points (`left`, `root`: per step; `right`: the last end)."""
    sequence = direction * jnp.concatenate([jnp.stack([left, root], axis=1).ravel(), right])
    return jnp.max(jax.lax.cummax(sequence) - sequence)


def _mean_square(motion, derivatives, values_fn, t, order: int = 8):
    """$\\frac1T\\int_0^T f^2 dt$ of a quantity of the motion alone, `values_fn` of
    $[\\alpha, \\dot\\alpha, \\ddot\\alpha, \\dddot\\alpha]$, by the motion's `on_quadrature`
    (else by Gauss-Legendre on the saved steps)."""
    if hasattr(motion, "on_quadrature"):
        _, weights, values = motion.on_quadrature(order, max_derivative=3)
        return jnp.sum(weights * values_fn(values) ** 2)
    nodes, weights = np.polynomial.legendre.leggauss(order)
    h = jnp.diff(t)[:, None]
    tq = t[:-1, None] + 0.5 * h * (1 + nodes)
    wq = 0.5 * h * weights / (t[-1] - t[0])
    return jnp.sum(wq * values_fn(derivatives(tq, 4)) ** 2)


def _peak(low, high):
    return jnp.maximum(-low, high)


def _interpolant(params, motion, t, phi, phi_dot):
    """The motion's derivatives (`_derivatives_of`) and the quintic Hermite coefficients of
    $\\varphi$ on each saved step (with $\\ddot\\varphi$ from (2b), one-sided at the ends)."""
    t0, h = t[:-1], jnp.diff(t)
    derivatives = _derivatives_of(motion)
    alpha, _, alpha_ddot = derivatives(jnp.stack([t0 + _INSIDE * h, t[1:] - _INSIDE * h]), 3)
    phi_ddot = frame_acceleration(
        params, jnp.stack([phi[:-1], phi[1:]]), boom_torque(params, alpha, alpha_ddot)
    )
    return derivatives, _hermite_coefficients(t, phi, phi_dot, phi_ddot[0], phi_ddot[1])


class DenseSamples(eqx.Module):
    """The continuous solution sampled at the ends and the Gauss-Legendre nodes of every saved
    step (flat arrays in time order): times `t` (s), quadrature `weight` (of
    $\\frac1T\\int_0^T \\cdot\\, dt$; zero at the step ends), $\\psi$ `psi` (rad),
    $\\dot\\psi$ `psi_dot` (rad/s) and the drive torque `torque` $M$ (N m, eq. 4)."""

    t: jax.Array
    weight: jax.Array
    psi: jax.Array
    psi_dot: jax.Array
    torque: jax.Array


@eqx.filter_jit
def dense_samples(params: BoomParameters, motion, t, phi, phi_dot, points: int = 4):
    """`DenseSamples` of the continuous solution of `measure` (the same interpolant): the step
    ends and `points` Gauss-Legendre nodes inside each step. The weights integrate a smooth
    function of the solution to $O(h^{2\\,points})$; on the grid of `save_points_for`, the
    largest of the samples of a quantity that varies on the motion's time scale $T$ is
    within about $(h/T)^2$ of its continuous maximum, $h$ the samples' spacing."""
    t, phi, phi_dot = (jnp.asarray(x, dtype=float) for x in (t, phi, phi_dot))
    t0, h = t[:-1], jnp.diff(t)
    derivatives, coefficients = _interpolant(params, motion, t, phi, phi_dot)
    nodes, weights = np.polynomial.legendre.leggauss(points)
    s = np.concatenate([[_INSIDE], 0.5 * (1 + nodes)])[:, None]
    x = _state(derivatives, t0, h, coefficients, jnp.asarray(s, t.dtype))
    step_weights = np.concatenate([[0.0], 0.5 * weights])[:, None] * h / (t[-1] - t[0])
    end = _state(derivatives, t0[-1:], h[-1:], coefficients[:, -1:], 1 - _INSIDE)

    def flat(inner, last):
        return jnp.concatenate([inner.T.ravel(), last.ravel()])

    psi, psi_dot = _psi(params, x)
    psi_end, psi_dot_end = _psi(params, end)
    torque = boom_torque(params, x.alpha[0], x.alpha[2])
    torque_end = boom_torque(params, end.alpha[0], end.alpha[2])
    return DenseSamples(
        t=flat(t0 + s * h, t[-1:]),
        weight=flat(step_weights, jnp.zeros(1, t.dtype)),
        psi=flat(psi, psi_end),
        psi_dot=flat(psi_dot, psi_dot_end),
        torque=flat(torque, torque_end),
    )


@eqx.filter_jit
def measure(params: BoomParameters, motion, t, phi, phi_dot, *, extremes=None) -> Measures:
    """The measures of `motion` (see the module's docstring) from the frame's solution saved at
    the times `t`.

    **Arguments:**
    - `params`: the `BoomParameters` of the simulation.
    - `motion`: the boom's motion $\\alpha(t)$ on $[0, T]$: a `jboom.BoomMotion` or any motion
      callable as `motion(t, derivative)` (e.g. `jboom.ShapedMotion`).
    - `t`: the saved times (s), increasing, from $0$ to $T$; `save_points_for` sizes an even
      grid that resolves the frame.
    - `phi`, `phi_dot`: $\\varphi$ (rad) and $\\dot\\varphi$ (rad/s) at `t`, e.g. from
      `jboom.simulate(params, motion, n_save=save_points_for(params, T))`.
    - `extremes` (static): the quantities whose extremes are located, a tuple of `"alpha"`,
      `"phi"`, `"psi"`, `"torque"`, `"torque_rate"`, `"rod_force"`, `"stroke_speed"`,
      `"power"`, `"deflection"` (default: all); $\\psi$'s always are. The fields that need another
      quantity's extremes are NaN (the RMS values, the residual amplitude and $\\psi$'s fields
      are always computed).

    **Returns:** a `Measures` of scalars. Pure; jitted; works under `vmap` (over parameters,
    motions and solutions alike).
    """
    t, phi, phi_dot = (jnp.asarray(x, dtype=float) for x in (t, phi, phi_dot))
    t0, h = t[:-1], jnp.diff(t)
    derivatives, coefficients = _interpolant(params, motion, t, phi, phi_dot)

    # psi first (row 0): its extremes give the cylinder's lengths and its reversal
    names = tuple(_QUANTITIES) if extremes is None else ("psi", *sorted(set(extremes) - {"psi"}))
    unknown = sorted(set(names) - set(_QUANTITIES))
    if unknown:
        raise ValueError(f"unknown quantities {unknown}; known: {list(_QUANTITIES)}")
    functions = [_QUANTITIES[name] for name in names]

    def evaluate(s, steps):
        if steps is None:  # one state for every quantity
            x = _state(derivatives, t0, h, coefficients, s)
            pairs = [f(params, x) for f in functions]
        else:
            x = _state(derivatives, t0[steps], h[steps], coefficients[:, steps], s)
            rows = [jax.tree.map(lambda a, q=q: a[q], x) for q in range(len(names))]
            pairs = [f(params, row) for f, row in zip(functions, rows, strict=True)]
        return jnp.stack([v for v, _ in pairs]), jnp.stack([r for _, r in pairs])

    smooth = isinstance(motion, BoomMotion) and motion.degree >= 5  # every rate continuous
    bisections = _SMOOTH_BISECTIONS if smooth else _BISECTIONS
    left, root, right = _turning_points(evaluate, t0.size, t.dtype, len(names), bisections)
    candidates = jnp.concatenate([left, root, right], axis=1)
    nan = jnp.full((), jnp.nan, t.dtype)
    lows, highs = jnp.min(candidates, axis=1), jnp.max(candidates, axis=1)
    low = dict.fromkeys(_QUANTITIES, nan) | dict(zip(names, lows, strict=True))
    high = dict.fromkeys(_QUANTITIES, nan) | dict(zip(names, highs, strict=True))
    row = 0  # psi
    psi_direction = jnp.sign(right[row, -1] - left[row, 0])
    reversal = _reversal(left[row], root[row], right[row, -1:], psi_direction)

    nodes, weights = np.polynomial.legendre.leggauss(_GAUSS_POINTS)
    x = _state(derivatives, t0, h, coefficients, 0.5 * (1 + nodes)[:, None])
    step_weights = 0.5 * weights[:, None] * h / (t[-1] - t[0])
    force = _rod_force(params, x)[0]
    deflection = x.phi - _equilibrium_on_steps(params, derivatives, t, 0.5 * (1 + nodes)[:, None])
    alpha_start, alpha_end = motion(t[0]), motion(t[-1])
    psi_low, psi_high = low["psi"], high["psi"]
    cos_max = -_min_sin(psi_low - 0.5 * jnp.pi, psi_high - 0.5 * jnp.pi)
    cos_min = _min_sin(psi_low + 0.5 * jnp.pi, psi_high + 0.5 * jnp.pi)
    mean_square_torque = _mean_square(
        motion, derivatives, lambda d: boom_torque(params, d[0], d[2]), t
    )
    mean_square_rate = _mean_square(
        motion, derivatives, lambda d: torque_rate(params, d[0], d[1], d[3]), t
    )
    return Measures(
        rms_torque=jnp.sqrt(mean_square_torque),
        peak_torque=_peak(low["torque"], high["torque"]),
        torque_min=low["torque"],
        torque_max=high["torque"],
        rms_torque_rate=jnp.sqrt(mean_square_rate),
        peak_torque_rate=_peak(low["torque_rate"], high["torque_rate"]),
        alpha_min=low["alpha"],
        alpha_max=high["alpha"],
        overshoot=jnp.maximum(
            jnp.maximum(
                high["alpha"] - jnp.maximum(alpha_start, alpha_end),
                jnp.minimum(alpha_start, alpha_end) - low["alpha"],
            ),
            0.0,
        ),
        phi_min=low["phi"],
        phi_max=high["phi"],
        deflection_rms=jnp.sqrt(jnp.sum(step_weights * deflection**2)),
        deflection_max=_peak(low["deflection"], high["deflection"]),
        residual_amplitude=residual_amplitude(params, alpha_end, phi[-1], phi_dot[-1]),
        psi_min=psi_low,
        psi_max=psi_high,
        psi_reversal=reversal,
        sin_psi_min=_min_sin(psi_low, psi_high),
        length_min=cylinder_length(params, jnp.arccos(jnp.clip(cos_max, -1.0, 1.0))),
        length_max=cylinder_length(params, jnp.arccos(jnp.clip(cos_min, -1.0, 1.0))),
        rod_force_min=low["rod_force"],
        rod_force_max=high["rod_force"],
        peak_rod_force=_peak(low["rod_force"], high["rod_force"]),
        rms_rod_force=jnp.sqrt(jnp.sum(step_weights * force**2)),
        peak_stroke_speed=_peak(low["stroke_speed"], high["stroke_speed"]),
        peak_power=_peak(low["power"], high["power"]),
    )


def motion_measures(params: BoomParameters, motion, *, frame_start: str = "zero") -> dict:
    """What the comparison tables report for a motion (`BoomMotion` or `ShapedMotion`), as
    Python floats: `rms_torque` (N m), `rms_torque_rate` (N m/s), `peak_torque` (N m) and
    `residual_amplitude` (deg), by `measure` from an adaptive `jboom.simulate` of (2b) started
    at `frame_start` (`"zero"` or `"equilibrium"`) on the grid of `save_points_for`; raises
    `SimulationError` if the simulation fails. For a cubic the RMS torque rate is that of the
    open interval $(0, T)$: the torque's jumps at the ends (by $6J\\Delta/T^2$) are left out,
    and the peak torque is the larger one-sided limit there."""
    n_save = save_points_for(params, motion.duration)
    sim = simulate(params, motion, frame_start=frame_start, n_save=n_save)
    check_simulation(sim)
    m = measure(params, motion, sim.t, sim.phi, sim.phi_dot)
    return {
        "rms_torque": float(m.rms_torque),
        "rms_torque_rate": float(m.rms_torque_rate),
        "peak_torque": float(m.peak_torque),
        "residual_amplitude": float(np.rad2deg(m.residual_amplitude)),
    }
