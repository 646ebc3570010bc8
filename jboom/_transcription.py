"""An independent reference for cylinder mode: the optimal-control problem solved by a direct
transcription (Hermite-Simpson collocation) with CasADi and IPOPT. NumPy and CasADi only, no
JAX and no jboom numerics, so that it checks `jboom.optimise_cylinder_motion` from outside.

**The problem.** States $x = (\\psi, \\dot\\psi, \\varphi, \\dot\\varphi)$, control $u = \\ddot\\psi$,

$$\\min_u \\frac1T\\int_0^T M^2\\,dt, \\qquad
(J_2 + J)\\ddot\\varphi = -J u - S\\cos(\\psi + \\varphi) - w\\cos\\varphi - k(\\varphi - \\varphi_0),$$
$$M = -J_2\\ddot\\varphi - w\\cos\\varphi - k(\\varphi - \\varphi_0)\\;\\text{(2b)},$$

$J = J_1 + m l_1^2$, $S = (m + m_1/2) g l_1$, $w = m_2 g\\,\\mathrm{arm}$, $k = c l_2^2$, with
$\\psi(0) = \\alpha_0 - \\varphi_{eq}(\\alpha_0)$, $\\psi(T) = \\alpha_T - \\varphi_{eq}(\\alpha_T)$,
$\\dot\\psi = 0$ at both ends, the frame at rest at $\\varphi_{eq}(\\alpha_0)$ at $t = 0$ and, the
terminal condition, at rest at $\\varphi_{eq}(\\alpha_T)$ at $t = T$. $\\varphi_{eq}$ is solved
here by `scipy.optimize.brentq` (not by jboom's Newton iteration).

**Transcription.** $N$ equal intervals; states and control at the nodes and midpoints;
Hermite-Simpson defects (separated form) and Simpson's rule for the cost, so that the error of
the optimal value is $O(h^4)$ for a smooth solution: the refinement study in
`docs/cylinder-mode.md` observes that order and extrapolates (Richardson). IPOPT solves the NLP
with CasADi's exact Hessian of the Lagrangian. The frame angle is a scaled variable
$\\varphi = \\varphi_{eq}(\\alpha_0) + d\\,z$, $d = S/k$, so that every unknown is of order one.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from scipy.optimize import brentq

__all__ = ["TranscriptionResult", "frame_equilibrium", "solve_transcription"]


def _constants(params) -> dict:
    """The model's constants as floats from a `BoomParameters` (or any object with its fields)."""
    f = {
        name: float(np.asarray(getattr(params, name)))
        for name in (
            "boom_mass",
            "payload_mass",
            "boom_length",
            "frame_length",
            "frame_mass",
            "gravity",
            "stiffness",
            "frame_rest_angle",
            "boom_inertia",
            "frame_inertia",
            "frame_gravity_arm",
        )
    }
    return {
        "J": f["boom_inertia"] + f["payload_mass"] * f["boom_length"] ** 2,
        "J2": f["frame_inertia"],
        "S": (f["payload_mass"] + f["boom_mass"] / 2) * f["gravity"] * f["boom_length"],
        "w": f["frame_mass"] * f["gravity"] * f["frame_gravity_arm"],
        "k": f["stiffness"] * f["frame_length"] ** 2,
        "phi0": f["frame_rest_angle"],
    }


def frame_equilibrium(params, alpha: float) -> float:
    """$\\varphi_{eq}(\\alpha)$: the root of $-S\\cos\\alpha - w\\cos\\varphi - k(\\varphi - \\varphi_0)$,
    by Brent's method in the bracket $\\varphi_0 + (-S\\cos\\alpha \\mp w)/k$ (exact to 1e-15)."""
    c = _constants(params)

    def residual(phi):
        return -c["S"] * np.cos(alpha) - c["w"] * np.cos(phi) - c["k"] * (phi - c["phi0"])

    centre = c["phi0"] - c["S"] * np.cos(alpha) / c["k"]
    half = c["w"] / c["k"] * (1 + 1e-9) + 1e-300
    return brentq(residual, centre - half, centre + half, xtol=1e-16, rtol=4 * np.finfo(float).eps)


@dataclasses.dataclass(frozen=True)
class TranscriptionResult:
    """The collocation optimum: `rms_torque` (N m), node times `t` (s), `psi`, `phi` (rad),
    `torque` (N m) at the nodes, the largest defect `max_defect`, IPOPT's `status`, `success`,
    the number of intervals `n_intervals` and the wall time of the IPOPT solve `solve_seconds`
    (without building the NLP)."""

    rms_torque: float
    t: np.ndarray
    psi: np.ndarray
    phi: np.ndarray
    torque: np.ndarray
    max_defect: float
    status: str
    success: bool
    n_intervals: int
    solve_seconds: float


def solve_transcription(
    params,
    alpha_start: float,
    alpha_end: float,
    duration: float,
    n_intervals: int = 200,
    *,
    terminal_rest: bool = True,
    tol: float = 1e-12,
    max_iter: int = 500,
    print_level: int = 0,
) -> TranscriptionResult:
    """Solve the cylinder-mode RMS-torque problem by Hermite-Simpson collocation and IPOPT.

    **Arguments:**
    - `params`: a `jboom.BoomParameters` (only its fields are read, as floats).
    - `alpha_start`, `alpha_end` (rad), `duration` (s): the manoeuvre.
    - `n_intervals`: collocation intervals $N$.
    - `terminal_rest`: impose the frame's rest at equilibrium at $T$ (without it the problem
      has no minimiser: the value keeps falling as $N$ grows).
    - `tol`, `max_iter`, `print_level`: IPOPT's options.

    **Returns:** a `TranscriptionResult`.
    """
    import casadi as ca

    if not duration > 0:
        raise ValueError(f"duration must be positive, got {duration!r}")
    c = _constants(params)
    J, J2, S, w, k, phi0 = (c[n] for n in ("J", "J2", "S", "w", "k", "phi0"))
    d = S / k
    phi_a = frame_equilibrium(params, alpha_start)
    phi_b = frame_equilibrium(params, alpha_end)
    psi_a, psi_b = alpha_start - phi_a, alpha_end - phi_b
    T = float(duration)
    N = int(n_intervals)
    h = T / N

    # Scaled dynamics: x = (psi, psi', z, z'), phi = phi_a + d z.
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    phi = phi_a + d * x[2]
    spring = w * ca.cos(phi) + k * (phi - phi0)
    phi_ddot = (-J * u - S * ca.cos(x[0] + phi) - spring) / (J2 + J)
    torque = -J2 * phi_ddot - spring
    f = ca.Function("f", [x, u], [ca.vertcat(x[1], u, x[3], phi_ddot / d), torque / S])

    X = ca.SX.sym("X", 4, N + 1)
    XM = ca.SX.sym("XM", 4, N)
    U = ca.SX.sym("U", 1, N + 1)
    UM = ca.SX.sym("UM", 1, N)
    fmap = f.map(N + 1)
    fmid = f.map(N)
    F, L = fmap(X, U)
    FM, LM = fmid(XM, UM)
    defect_mid = XM - 0.5 * (X[:, :-1] + X[:, 1:]) - h / 8 * (F[:, :-1] - F[:, 1:])
    defect_end = X[:, 1:] - X[:, :-1] - h / 6 * (F[:, :-1] + 4 * FM + F[:, 1:])
    cost = ca.sum2(L[:, :-1] ** 2 + 4 * LM**2 + L[:, 1:] ** 2) * h / (6 * T)
    boundary = [X[0, 0] - psi_a, X[1, 0], X[2, 0], X[3, 0], X[0, N] - psi_b, X[1, N]]
    if terminal_rest:
        boundary += [X[2, N] - (phi_b - phi_a) / d, X[3, N]]
    g = ca.vertcat(ca.vec(defect_mid), ca.vec(defect_end), *boundary)
    z = ca.vertcat(ca.vec(X), ca.vec(XM), ca.vec(U), ca.vec(UM))

    # Start: the quintic psi, the frame moving linearly between its equilibria.
    def quintic(s):
        shape = 10 * s**3 - 15 * s**4 + 6 * s**5
        rate = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
        accel = (60 * s - 180 * s**2 + 120 * s**3) / T**2
        span = psi_b - psi_a
        z_lin = s * (phi_b - phi_a) / d
        return np.stack([psi_a + span * shape, span * rate, z_lin, 0 * s]), span * accel

    s_nodes = np.linspace(0, 1, N + 1)
    s_mid = (s_nodes[:-1] + s_nodes[1:]) / 2
    x_nodes, u_nodes = quintic(s_nodes)
    x_mid, u_mid = quintic(s_mid)
    guess = np.concatenate([x_nodes.ravel(order="F"), x_mid.ravel(order="F"), u_nodes, u_mid])

    solver = ca.nlpsol(
        "cylinder",
        "ipopt",
        {"x": z, "f": cost, "g": g},
        {
            "ipopt.tol": tol,
            "ipopt.max_iter": max_iter,
            "ipopt.print_level": print_level,
            "print_time": False,
            "ipopt.sb": "yes",
        },
    )
    start = time.perf_counter()
    sol = solver(x0=guess, lbg=0, ubg=0)
    seconds = time.perf_counter() - start
    stats = solver.stats()
    z_opt = np.asarray(sol["x"]).ravel()
    n_x = 4 * (N + 1)
    X_opt = z_opt[:n_x].reshape(N + 1, 4).T
    U_opt = z_opt[n_x + 4 * N : n_x + 4 * N + N + 1]
    _, L_opt = fmap(X_opt, U_opt.reshape(1, -1))
    return TranscriptionResult(
        rms_torque=float(np.sqrt(float(sol["f"]))) * S,
        t=s_nodes * T,
        psi=X_opt[0],
        phi=phi_a + d * X_opt[2],
        torque=np.asarray(L_opt).ravel() * S,
        max_defect=float(np.max(np.abs(np.asarray(sol["g"])))),
        status=str(stats["return_status"]),
        success=bool(stats["success"]),
        n_intervals=N,
        solve_seconds=seconds,
    )
