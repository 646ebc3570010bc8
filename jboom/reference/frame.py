r"""An independent reference for the frame's response to a B-spline motion in boom mode: the
paper's values written out, the base stiffness $c$ varied, NumPy and SciPy only (no JAX, no
jboom numerics).

## The problem

The boom's angle is the clamped B-spline $\alpha(t) = A(t/T)$ of the motion's control points
(`scipy.interpolate.BSpline` on the uniform clamped knots). Its drive torque is eq. (4),
$M = J\ddot\alpha + S\cos\alpha$, and the frame obeys eq. (2b) driven by $-M$:

$$
J_2\ddot\varphi = -M(t) - w\cos\varphi - k\varphi, \qquad k = c\,l_2^2,\; w = m_2 g\,\mathrm{arm},
$$

with $J = 16000$ kg m², $S = 41202$ N m, $J_2 = 400/3$ kg m², $w = 1962$ N m, rod anchors
$a_1 = 0.5$ m and $a_2 = 1$ m. The frame starts at rest at $\varphi = 0$ (`"zero"`) or at its
static angle $\varphi_{eq}(\alpha(0))$ (`"equilibrium"`), the root of
$-S\cos\alpha - w\cos\varphi - k\varphi = 0$ by Newton's method.

## Numerical method

`scipy.integrate.solve_ivp` with DOP853 at `rtol=1e-12`, `atol=1e-14`, and its dense output.
Extremes are those of the continuous solution: the roots of each quantity's rate between the
sign changes on a fine grid (`scipy.optimize.brentq`), with the ends. Mean values are
composite 10-point Gauss-Legendre quadratures on equal intervals.
"""

from __future__ import annotations

import math
import types

import numpy as np

__all__ = ["continuous_extremes", "frame_reference", "solve_frame_ivp", "turning_values"]

#: the paper's manoeuvre: 45 deg -> 85 deg (rad)
A0, AT = math.radians(45.0), math.radians(85.0)
#: J, S, w, J2 and the rod's anchors a1, a2 of the paper's values (SI)
J, S, W, J2, A1, A2 = 16000.0, 41202.0, 100.0 * 9.81 * 2.0, 100.0 * 4.0 / 3, 0.5, 1.0


def _static_angle(alpha, k):
    """phi_eq(alpha): the root of -S cos(alpha) - w cos(phi) - k phi = 0 by Newton's method."""
    phi = (-S * np.cos(alpha) - W) / k
    for _ in range(30):
        phi = phi - (-S * np.cos(alpha) - W * np.cos(phi) - k * phi) / (W * np.sin(phi) - k)
    return phi


def solve_frame_ivp(motion, stiffness: float, frame_start: str = "zero"):
    r"""The motion and DOP853's dense solution of (2b) at base stiffness `stiffness` (N/m).

    **Arguments:**

    - `motion`: any object with `coefficients` (the clamped B-spline's control points, rad),
      `duration` (s) and `degree`, such as a `jboom.BoomMotion`.
    - `stiffness`: $c$ (N/m).
    - `frame_start`: `"zero"` or `"equilibrium"`.

    **Returns:** a namespace of NumPy functions of $t$ (s): `alpha(t, d)` (the $d$-th
    derivative), `phi`, `phi_dot`, `psi` $= \alpha - \varphi$, `torque`, `torque_rate`,
    `rod_force` (eq. 3), `phi_eq(alpha)`, `deflection` $= \varphi - \varphi_{eq}(\alpha)$; and
    `T`, `omega` $= \sqrt{k/J_2}$, `end` (the solution's state $(\varphi, \dot\varphi)$ at $T$),
    `alpha_start`, `alpha_end`.
    """
    from scipy.integrate import solve_ivp
    from scipy.interpolate import BSpline

    if frame_start not in ("zero", "equilibrium"):
        raise ValueError(f"frame_start must be 'zero' or 'equilibrium', got {frame_start!r}")
    k = 4.0 * float(stiffness)

    def phi_eq(alpha):
        return _static_angle(alpha, k)

    coefficients, T = np.asarray(motion.coefficients, dtype=float), float(motion.duration)
    p, n = int(motion.degree), coefficients.size
    knots = np.r_[np.zeros(p + 1), np.arange(1, n - p) / (n - p), np.ones(p + 1)]
    spline = BSpline(knots, coefficients, p)
    splines = [spline] + [spline.derivative(d) for d in range(1, p + 1)]

    def alpha(t, d=0):
        return splines[d](np.asarray(t) / T) / T**d

    def torque(t):
        return J * alpha(t, 2) + S * np.cos(alpha(t))

    def torque_rate(t):
        return J * alpha(t, 3) - S * alpha(t, 1) * np.sin(alpha(t))

    def rhs(t, y):
        return [y[1], (-torque(t) - W * np.cos(y[0]) - k * y[0]) / J2]

    y0 = [phi_eq(coefficients[0]) if frame_start == "equilibrium" else 0.0, 0.0]
    sol = solve_ivp(rhs, (0, T), y0, method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True)

    def phi(t):
        return sol.sol(t)[0]

    def phi_dot(t):
        return sol.sol(t)[1]

    def psi(t):
        return alpha(t) - phi(t)

    def rod_force(t):
        q = psi(t)
        return torque(t) * np.sqrt(A1**2 + A2**2 - 2 * A1 * A2 * np.cos(q)) / (A1 * A2 * np.sin(q))

    def deflection(t):
        return phi(t) - phi_eq(alpha(t))

    return types.SimpleNamespace(
        T=T,
        omega=math.sqrt(k / J2),
        end=sol.y[:, -1],
        alpha_start=float(coefficients[0]),
        alpha_end=float(coefficients[-1]),
        alpha=alpha,
        phi=phi,
        phi_dot=phi_dot,
        psi=psi,
        torque=torque,
        torque_rate=torque_rate,
        rod_force=rod_force,
        phi_eq=phi_eq,
        deflection=deflection,
    )


def turning_values(f, rate, T: float, n_grid: int = 20001) -> np.ndarray:
    """The values of `f` at 0, at the roots of `rate` in time order (bracketed by the sign
    changes of `rate` on `n_grid` points, refined by brentq; `rate` None: a central
    difference of `f`) and at `T`."""
    from scipy.optimize import brentq

    if rate is None:
        h = 1e-6 * T

        def rate(t):
            return (f(np.clip(t + h, 0, T)) - f(np.clip(t - h, 0, T))) / (2 * h)

    grid = np.linspace(0.0, T, n_grid)
    r = rate(grid)
    roots = [
        brentq(rate, grid[i], grid[i + 1], xtol=1e-15, rtol=1e-15)
        for i in np.nonzero(r[:-1] * r[1:] < 0)[0]
    ]
    return np.array([float(f(x)) for x in (0.0, *roots, T)])


def continuous_extremes(f, rate, T: float, n_grid: int = 20001) -> tuple[float, float]:
    """(min, max) of `f` on [0, `T`] (see `turning_values`)."""
    values = turning_values(f, rate, T, n_grid)
    return float(values.min()), float(values.max())


def _mean(f, T, n_intervals=1600):
    """(1/T) * integral of `f` over [0, T] by 10-point Gauss-Legendre on equal intervals."""
    x, w = np.polynomial.legendre.leggauss(10)
    edges = np.linspace(0, T, n_intervals + 1)
    tq = (0.5 * (edges[1:] + edges[:-1])[:, None] + 0.5 * np.diff(edges)[:, None] * x).ravel()
    wq = (0.5 * np.diff(edges)[:, None] * w).ravel() / T
    return float(np.sum(wq * f(tq)))


def _rms(f, T):
    return math.sqrt(_mean(lambda t: f(t) ** 2, T))


def _peak(extremes):
    return max(-extremes[0], extremes[1])


def _length(q):
    return float(np.sqrt(A1**2 + A2**2 - 2 * A1 * A2 * np.cos(q)))


def _psi_rate(d):
    return lambda t: d.alpha(t, 1) - d.phi_dot(t)


def _stroke_speed(d):
    """The cylinder's stroke speed $\\dot L = a_1 a_2 \\sin\\psi\\,\\dot\\psi / L$ (m/s)."""

    def speed(t):
        q = d.psi(t)
        return (
            A1 * A2 * np.sin(q) * _psi_rate(d)(t) / np.sqrt(A1**2 + A2**2 - 2 * A1 * A2 * np.cos(q))
        )

    return speed


def _psi_reversal(d):
    """The largest backward travel of psi against its overall direction (rad)."""
    forward = np.sign(d.psi(d.T) - d.psi(0.0)) * turning_values(d.psi, _psi_rate(d), d.T)
    return float(np.max(np.maximum.accumulate(forward) - forward))


def _residual(d):
    phi_t, phi_dot_t = d.end
    return math.hypot(phi_t - d.phi_eq(d.alpha_end), phi_dot_t / d.omega)


#: how each quantity of `frame_reference` is computed from a `solve_frame_ivp` solution; the
#: extremes of one function are shared by the quantities that need them
_EXTREMES = {
    "alpha": lambda d: (d.alpha, lambda t: d.alpha(t, 1)),
    "phi": lambda d: (d.phi, d.phi_dot),
    "psi": lambda d: (d.psi, _psi_rate(d)),
    "torque": lambda d: (d.torque, d.torque_rate),
    "torque_rate": lambda d: (d.torque_rate, None),
    "rod_force": lambda d: (d.rod_force, None),
    "deflection": lambda d: (d.deflection, None),
    "stroke_speed": lambda d: (_stroke_speed(d), None),
    "power": lambda d: (lambda t: d.torque(t) * _psi_rate(d)(t), None),
}
_QUANTITIES = {
    "peak_stroke_speed": lambda d, x: _peak(x("stroke_speed")),
    "peak_power": lambda d, x: _peak(x("power")),
    "rms_torque": lambda d, x: _rms(d.torque, d.T),
    "peak_torque": lambda d, x: _peak(x("torque")),
    "torque_min": lambda d, x: x("torque")[0],
    "torque_max": lambda d, x: x("torque")[1],
    "rms_torque_rate": lambda d, x: _rms(d.torque_rate, d.T),
    "peak_torque_rate": lambda d, x: _peak(x("torque_rate")),
    "overshoot": lambda d, x: max(x("alpha")[1] - d.alpha_end, d.alpha_start - x("alpha")[0], 0.0),
    "deflection_rms": lambda d, x: _rms(d.deflection, d.T),
    "deflection_max": lambda d, x: _peak(x("deflection")),
    "residual_amplitude": lambda d, x: _residual(d),
    "sin_psi_min": lambda d, x: min(math.sin(x("psi")[0]), math.sin(x("psi")[1])),
    "length_min": lambda d, x: _length(x("psi")[0]),
    "length_max": lambda d, x: _length(x("psi")[1]),
    "rod_force_min": lambda d, x: x("rod_force")[0],
    "rod_force_max": lambda d, x: x("rod_force")[1],
    "peak_rod_force": lambda d, x: _peak(x("rod_force")),
    "rms_rod_force": lambda d, x: _rms(d.rod_force, d.T),
    "alpha_min": lambda d, x: x("alpha")[0],
    "alpha_max": lambda d, x: x("alpha")[1],
    "phi_min": lambda d, x: x("phi")[0],
    "phi_max": lambda d, x: x("phi")[1],
    "psi_min": lambda d, x: x("psi")[0],
    "psi_max": lambda d, x: x("psi")[1],
    "psi_reversal": lambda d, x: _psi_reversal(d),
}


def frame_reference(
    motion, stiffness: float, frame_start: str = "zero", names=None
) -> dict[str, float]:
    r"""The measures of `motion` at base stiffness `stiffness` (N/m) from DOP853 at rtol 1e-12
    (`solve_frame_ivp`), under the names of `jboom.measure`'s fields (SI: rad, N m, N).

    RMS values are $\sqrt{\frac1T\int_0^T f^2\,dt}$, extremes those of the continuous solution
    (`continuous_extremes`), `peak_*` the largest magnitude, `overshoot` how far $\alpha$
    passes its end values, `deflection_*` of $\varphi - \varphi_{eq}(\alpha)$,
    `residual_amplitude` $= \sqrt{(\varphi(T) - \varphi_{eq}(\alpha_T))^2 +
    (\dot\varphi(T)/\omega)^2}$, `length_*` the cylinder's length at the extremes of $\psi$,
    `psi_reversal` the largest backward travel of $\psi$.

    **Arguments:** as `solve_frame_ivp`, and `names`: the quantities wanted (default: all).
    """
    names = tuple(_QUANTITIES) if names is None else tuple(names)
    unknown = sorted(set(names) - set(_QUANTITIES))
    if unknown:
        raise ValueError(f"unknown quantities {unknown}; known: {sorted(_QUANTITIES)}")
    d = solve_frame_ivp(motion, stiffness, frame_start)
    found = {}

    def extremes(name):
        if name not in found:
            f, rate = _EXTREMES[name](d)
            found[name] = continuous_extremes(f, rate, d.T)
        return found[name]

    return {name: float(_QUANTITIES[name](d, extremes)) for name in names}
