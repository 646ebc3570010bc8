r"""Motions users compare the optimum with: point-to-point polynomials and input-shaped motions.

All are rest-to-rest motions $\alpha(t)$ from $\alpha_0$ to $\alpha_T$ on $[0, T]$, written as
$$\alpha(t) = \alpha_0 + \Delta \sum_i A_i\,P\!\Big(\frac{t - t_i}{T_b}\Big),\qquad
\Delta = \alpha_T - \alpha_0,\quad \sum_i A_i = 1,$$
with $P$ the unit profile clamped to $P = 0$ before 0 and $P = 1$ after 1:

- **cubic**: $P(u) = 3u^2 - 2u^3$ (one impulse, $T_b = T$): $\dot\alpha = 0$ at the ends but
  $\ddot\alpha$ jumps from 0 to $6\Delta/T^2$, so the torque jumps at the start and the end;
- **quintic**: $P(u) = 10u^3 - 15u^4 + 6u^5$ ($\ddot\alpha = 0$ at the ends too: the optimizer's
  default start);
- **ZV / ZVD input shaping** (Singer & Seering): the quintic of duration $T_b = T - L$ convolved
  with the shaper's impulses, so the whole move still takes $T$. For the undamped frame of
  natural frequency $\omega$ and half period $\tau = \pi/\omega$: ZV has $A = (\frac12, \frac12)$
  at $t = (0, \tau)$ ($L = \tau$); ZVD has $A = (\frac14, \frac12, \frac14)$ at $(0, \tau, 2\tau)$
  ($L = 2\tau$), which also zeroes the derivative of the residual in $\omega$ (robust to a
  frequency error). The shaper's transfer function $H(s) = \sum_i A_i e^{-s t_i}$ vanishes at
  $s = i\omega$, so any *linear* response to $\alpha$ leaves no vibration at $\omega$ after the
  move. Default $\omega = \sqrt{c l_2^2/J_2}$, the frame's frequency with the boom held
  (`frame_natural_frequency(params, "boom")`).

In boom mode the frame is driven by $-M = -(J\ddot\alpha + S\cos\alpha)$: the inertial part
$J\ddot\alpha$ is linear in $\alpha$ and is cancelled exactly; the gravity part $S\cos\alpha$ is not
(a shifted sum of motions is not a shifted sum of their cosines), and the frame's own gravity
term shifts its frequency slightly, so on the full model ZV/ZVD leave a small, nonzero residual
(`docs/baselines.md` tabulates it).

The motions are `eqx.Module`s with the interface the criteria and `simulate` use
(`__call__(t, derivative)`, `duration`, `on_quadrature`), so
`jboom.RMSTorque()(params, motion)`, `simulate(params, motion)` etc. accept them.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError
from .._model.dynamics import frame_natural_frequency
from .._model.parameters import BoomParameters
from .._validation import concrete_or_none
from .trajectory import Manoeuvre

__all__ = [
    "BASELINES",
    "ShapedMotion",
    "baseline_motion",
    "cubic_motion",
    "input_shaped_motion",
    "quintic_motion",
]

#: Unit profiles' polynomial coefficients (highest power first, for `jnp.polyval`).
_PROFILES = {
    3: np.array([-2.0, 3.0, 0.0, 0.0]),
    5: np.array([6.0, -15.0, 10.0, 0.0, 0.0, 0.0]),
}

#: Shaper impulses for an undamped mode: times in half periods, amplitudes.
SHAPERS = {
    "zv": ((0.0, 1.0), (0.5, 0.5)),
    "zvd": ((0.0, 1.0, 2.0), (0.25, 0.5, 0.25)),
}

#: Names accepted by `baseline_motion`.
BASELINES = ("cubic", "quintic", "zv", "zvd")


class ShapedMotion(eqx.Module):
    """$\\alpha(t) = \\alpha_0 + \\Delta\\sum_i A_i P((t - t_i)/T_b)$ on $[0, T]$ (module docstring).

    - `alpha_start`, `alpha_end` (rad), `duration` $T$ (s), `base_duration` $T_b$ (s);
    - `times` $t_i$ (s) and `amplitudes` $A_i$ of the impulses;
    - `profile_degree`: 3 (cubic $P$) or 5 (quintic $P$), static;
    - `n_sub`: sub-intervals of each smooth piece for `on_quadrature`, static.
    """

    alpha_start: jax.Array
    alpha_end: jax.Array
    duration: jax.Array
    base_duration: jax.Array
    times: jax.Array
    amplitudes: jax.Array
    profile_degree: int = eqx.field(static=True, default=5)
    n_sub: int = eqx.field(static=True, default=8)

    def __call__(self, t, derivative: int = 0):
        """$\\alpha^{(k)}(t)$ (rad/s$^k$) at times `t` (s)."""
        t = jnp.asarray(t)
        u = (t[..., None] - self.times) / self.base_duration
        coefficients = jnp.asarray(_PROFILES[self.profile_degree])
        for _ in range(derivative):
            coefficients = jnp.polyder(coefficients)
        inside = jnp.polyval(coefficients, jnp.clip(u, 0.0, 1.0))
        if derivative == 0:
            value = jnp.where(u >= 1.0, 1.0, jnp.where(u <= 0.0, 0.0, inside))
        else:
            value = jnp.where((u > 0.0) & (u < 1.0), inside, 0.0)
            value = value / self.base_duration**derivative
        shaped = jnp.sum(self.amplitudes * value, axis=-1)
        delta = self.alpha_end - self.alpha_start
        return (self.alpha_start if derivative == 0 else 0.0) + delta * shaped

    def breakpoints(self):
        """Sorted ends of the smooth pieces in $[0, T]$ (s): $0, T$ and every $t_i$, $t_i + T_b$."""
        points = jnp.concatenate(
            [
                jnp.stack([jnp.zeros_like(self.duration), self.duration]),
                self.times,
                self.times + self.base_duration,
            ]
        )
        return jnp.sort(jnp.clip(points, 0.0, self.duration))

    def on_quadrature(self, order: int = 8, max_derivative: int = 3):
        """As `BoomMotion.on_quadrature`: times $t_q$, weights $w_q$ ($\\sum_q w_q f(t_q)
        \\approx \\frac1T\\int_0^T f\\,dt$) and $[\\alpha, \\dot\\alpha, \\dots]$ at $t_q$, by
        Gauss-Legendre with `order` points on `n_sub` equal parts of each smooth piece (on
        which $\\alpha$ is a polynomial)."""
        edges = self.breakpoints()
        g, w = np.polynomial.legendre.leggauss(order)
        fractions = np.linspace(0.0, 1.0, self.n_sub + 1)
        left, width = edges[:-1], jnp.diff(edges)
        sub_left = left[:, None] + width[:, None] * fractions[:-1]
        sub_width = width[:, None] / self.n_sub
        t = (sub_left[..., None] + 0.5 * sub_width[..., None] * (1.0 + g)).ravel()
        weights = (
            jnp.broadcast_to(0.5 * sub_width[..., None] * w, sub_left.shape + w.shape)
        ).ravel()
        weights = weights / self.duration
        derivatives = [self(t, k) for k in range(max_derivative + 1)]
        return t, weights, derivatives


def _motion(manoeuvre: Manoeuvre, base_duration, times, amplitudes, degree):
    return ShapedMotion(
        alpha_start=manoeuvre.alpha_start,
        alpha_end=manoeuvre.alpha_end,
        duration=manoeuvre.duration,
        base_duration=jnp.asarray(base_duration, dtype=float),
        times=jnp.asarray(times, dtype=float),
        amplitudes=jnp.asarray(amplitudes, dtype=float),
        profile_degree=degree,
    )


def cubic_motion(manoeuvre: Manoeuvre) -> ShapedMotion:
    """$\\alpha_0 + \\Delta(3s^2 - 2s^3)$, $s = t/T$: rest ends, a torque jump at both."""
    return _motion(manoeuvre, manoeuvre.duration, [0.0], [1.0], 3)


def quintic_motion(manoeuvre: Manoeuvre) -> ShapedMotion:
    """$\\alpha_0 + \\Delta(10s^3 - 15s^4 + 6s^5)$, $s = t/T$: rest ends with $\\ddot\\alpha = 0$."""
    return _motion(manoeuvre, manoeuvre.duration, [0.0], [1.0], 5)


def input_shaped_motion(
    params: BoomParameters, manoeuvre: Manoeuvre, shaper: str = "zv", frequency=None
) -> ShapedMotion:
    """The quintic of duration $T - L$ shaped by a ZV (`"zv"`) or ZVD (`"zvd"`) shaper tuned to
    `frequency` $\\omega$ (rad/s; default $\\sqrt{c l_2^2/J_2}$), so that the move takes $T$.

    Raises `ParameterError` for an unknown shaper, or when the shaper is at least as long as
    the move ($L = \\pi/\\omega$ for ZV, $2\\pi/\\omega$ for ZVD)."""
    if shaper not in ("zv", "zvd"):
        raise ParameterError(f"shaper must be 'zv' or 'zvd', got {shaper!r}.")
    omega = frame_natural_frequency(params, "boom") if frequency is None else frequency
    omega = jnp.asarray(omega, dtype=float)
    half_periods, amplitudes = SHAPERS[shaper]
    half = jnp.pi / omega
    times = jnp.asarray(half_periods) * half
    length = times[-1]
    base = manoeuvre.duration - length
    b, T, L = concrete_or_none(base), concrete_or_none(manoeuvre.duration), concrete_or_none(length)
    if b is not None and not np.all(b > 0):
        raise ParameterError(
            f"the {shaper.upper()} shaper lasts {float(np.max(L)):.4g} s, not less than the move "
            f"(T = {float(np.min(T)):.4g} s): give a longer move or a higher frequency."
        )
    return _motion(manoeuvre, base, times, amplitudes, 5)


def baseline_motion(name: str, params: BoomParameters, manoeuvre: Manoeuvre) -> ShapedMotion:
    """One of `BASELINES` by name: `"cubic"`, `"quintic"`, `"zv"`, `"zvd"`."""
    if name == "cubic":
        return cubic_motion(manoeuvre)
    if name == "quintic":
        return quintic_motion(manoeuvre)
    if name in ("zv", "zvd"):
        return input_shaped_motion(params, manoeuvre, name)
    raise ParameterError(f"unknown baseline {name!r}; choose one of {BASELINES}.")
