"""An independent scipy reference for the frame's response to a B-spline motion in boom mode
(the paper's values written out, stiffness c varied; no jboom numerics), shared by the tests.

Extremes are those of the continuous solution: the roots of each quantity's rate between the
sign changes on a fine grid (`scipy.optimize.brentq` on DOP853's dense output), with the ends."""

import math
import types

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import BSpline
from scipy.optimize import brentq

A0, AT = math.radians(45.0), math.radians(85.0)
J, S, W, J2, A1, A2 = 16000.0, 41202.0, 100.0 * 9.81 * 2.0, 100.0 * 4.0 / 3, 0.5, 1.0


def dense(motion, c, frame_start):
    """The motion and DOP853's dense solution (rtol 1e-12) of (2b) at stiffness `c` (N/m) as
    NumPy functions of t: alpha(t, k), phi, phi_dot, psi, torque, torque_rate, rod_force,
    phi_eq(alpha), deflection; and T, the frame's omega and the solution's end state."""
    k = 4.0 * c

    def phi_eq(alpha):
        phi = (-S * np.cos(alpha) - W) / k
        for _ in range(30):
            phi = phi - (-S * np.cos(alpha) - W * np.cos(phi) - k * phi) / (W * np.sin(phi) - k)
        return phi

    coefficients, T = np.asarray(motion.coefficients), float(motion.duration)
    p, n = motion.degree, coefficients.size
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

    y0 = [phi_eq(A0) if frame_start == "equilibrium" else 0.0, 0.0]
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


def turning_values(f, rate, T, n_grid=20001):
    """The values of `f` at 0, at the roots of `rate` in time order (bracketed by the sign
    changes of `rate` on `n_grid` points, refined by brentq; `rate` None: a central
    difference of `f`) and at T."""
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


def extremes(f, rate, T, n_grid=20001):
    """(min, max) of `f` on [0, T] (see `turning_values`)."""
    values = turning_values(f, rate, T, n_grid)
    return float(values.min()), float(values.max())


def mean(f, T, n_intervals=1600):
    """(1/T) * integral of `f` over [0, T] by 10-point Gauss-Legendre on equal intervals."""
    x, w = np.polynomial.legendre.leggauss(10)
    edges = np.linspace(0, T, n_intervals + 1)
    tq = (0.5 * (edges[1:] + edges[:-1])[:, None] + 0.5 * np.diff(edges)[:, None] * x).ravel()
    wq = (0.5 * np.diff(edges)[:, None] * w).ravel() / T
    return float(np.sum(wq * f(tq)))


def reference(motion, c, frame_start):
    """RMS torque, frame deflection (RMS and largest magnitude), residual amplitude, peak rod
    force and min phi of `motion` at stiffness `c` (N/m), by DOP853 at rtol 1e-12."""
    d = dense(motion, c, frame_start)
    T = d.T
    deflection = extremes(d.deflection, None, T)
    force = extremes(d.rod_force, None, T)
    phi_t, phi_dot_t = d.end
    return {
        "rms_torque": math.sqrt(mean(lambda t: d.torque(t) ** 2, T)),
        "deflection_rms": math.sqrt(mean(lambda t: d.deflection(t) ** 2, T)),
        "deflection_max": max(-deflection[0], deflection[1]),
        "residual_amplitude": math.hypot(phi_t - d.phi_eq(AT), phi_dot_t / d.omega),
        "peak_rod_force": max(-force[0], force[1]),
        "phi_min": extremes(d.phi, d.phi_dot, T)[0],
    }
