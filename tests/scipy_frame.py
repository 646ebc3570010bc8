"""An independent scipy reference for the frame's response to a B-spline motion in boom mode
(the paper's values written out, stiffness c varied; no jboom numerics), shared by the tests."""

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import BSpline

A0, AT = math.radians(45.0), math.radians(85.0)
J, S, W, J2, A1, A2 = 16000.0, 41202.0, 100.0 * 9.81 * 2.0, 100.0 * 4.0 / 3, 0.5, 1.0


def reference(motion, c, frame_start, n_grid):
    """RMS torque, frame deflection, residual amplitude, peak rod force and min phi of
    `motion` at stiffness `c` (N/m), by DOP853 at rtol 1e-12."""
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
    d2 = spline.derivative(2)

    def torque(t):
        return J * d2(t / T) / T**2 + S * np.cos(spline(t / T))

    def rhs(t, y):
        return [y[1], (-torque(t) - W * np.cos(y[0]) - k * y[0]) / J2]

    y0 = [phi_eq(A0) if frame_start == "equilibrium" else 0.0, 0.0]
    sol = solve_ivp(rhs, (0, T), y0, method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True)
    t = np.linspace(0, T, n_grid)
    phi = sol.sol(t)[0]
    psi = spline(t / T) - phi
    force = torque(t) * np.sqrt(A1**2 + A2**2 - 2 * A1 * A2 * np.cos(psi)) / (A1 * A2 * np.sin(psi))
    x, w = np.polynomial.legendre.leggauss(10)
    edges = np.linspace(0, T, 1601)
    tq = (0.5 * (edges[1:] + edges[:-1])[:, None] + 0.5 * np.diff(edges)[:, None] * x).ravel()
    wq = (0.5 * np.diff(edges)[:, None] * w).ravel() / T
    phi_q = sol.sol(tq)[0]
    phi_t, phi_dot_t = sol.y[:, -1]
    return {
        "rms_torque": math.sqrt(np.sum(wq * torque(tq) ** 2)),
        "deflection_rms": math.sqrt(np.sum(wq * (phi_q - phi_eq(spline(tq / T))) ** 2)),
        "deflection_max": np.max(np.abs(phi - phi_eq(spline(t / T)))),
        "residual_amplitude": math.hypot(phi_t - phi_eq(AT), phi_dot_t / math.sqrt(k / J2)),
        "peak_rod_force": np.max(np.abs(force)),
        "phi_min": np.min(phi),
    }
