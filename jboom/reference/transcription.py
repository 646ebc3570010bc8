"""An independent reference for cylinder mode: the optimal-control problem solved by a direct
transcription (Hermite-Simpson collocation) with CasADi and IPOPT. NumPy and CasADi only, no
JAX and no jboom numerics, so that it checks `jboom.optimize_cylinder_motion` from outside.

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

**Refinement.** `refine_transcription` solves on a sequence of grids $N, 2N, 4N, \\dots$, each
started from the previous solution interpolated onto the finer grid (IPOPT from the quintic at
large $N$ can stop at a poor "acceptable" point), and reports the observed order
$p = \\log_2(|\\Delta_{k-1}|/|\\Delta_k|)$ and the Richardson extrapolation
$V_N + (V_N - V_{N/2})/(2^p - 1)$ of the last pair.

**Precision.** The parameters must be float64 arrays (a `BoomParameters` built with
`jax_enable_x64` on): in float32, $g = 9.81$ is stored as 9.8100004, which moves the optimum by
about 5e-9 relative, more than the converged reference's own error.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from scipy.optimize import brentq

__all__ = [
    "Refinement",
    "TranscriptionResult",
    "frame_equilibrium",
    "refine_transcription",
    "solve_transcription",
]


def _constants(params) -> dict:
    """The model's constants as floats from a `BoomParameters` (or any object with its fields),
    refusing float32 values (see the module's docstring)."""
    names = (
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
    for name in names:
        dtype = np.asarray(getattr(params, name)).dtype
        if dtype != np.float64:
            raise ValueError(
                f"the reference needs float64 parameters, got {name} as {dtype}: build the "
                "BoomParameters after jax.config.update('jax_enable_x64', True)."
            )
    f = {name: float(np.asarray(getattr(params, name))) for name in names}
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
    """The collocation optimum: `criterion` (N m: the RMS torque, or $C_\\delta$ with a
    `rate_weight`), `rms_torque` (N m), node times `t` (s), `psi`, `phi` (rad), `torque`
    (N m) at the nodes, the largest defect `max_defect`, IPOPT's `status`, `success` (IPOPT's
    own "Solve_Succeeded" only, not an "acceptable" stop), the number of intervals
    `n_intervals`, the wall time of the IPOPT solve `solve_seconds` (without building the NLP),
    IPOPT's `iterations`, and the whole solution on the nodes and midpoints (`times`,
    `states` of shape `(n_x, 2N + 1)` in the NLP's scaled variables, `controls`) to start a
    finer grid from."""

    criterion: float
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
    iterations: int
    times: np.ndarray
    states: np.ndarray
    controls: np.ndarray


def solve_transcription(
    params,
    alpha_start: float,
    alpha_end: float,
    duration: float,
    n_intervals: int = 200,
    *,
    rate_weight: float = 0.0,
    ends: str = "rest",
    terminal_rest: bool = True,
    initial: TranscriptionResult | None = None,
    tol: float = 1e-12,
    max_iter: int = 500,
    print_level: int = 0,
) -> TranscriptionResult:
    """Solve the cylinder-mode problem by Hermite-Simpson collocation and IPOPT.

    The criterion is $\\frac1T\\int_0^T (M^2 + \\delta^2\\dot M^2)\\,dt$ ($\\delta$ =
    `rate_weight`; 0 is the RMS torque, eq. 5). With $\\delta > 0$ the relative acceleration
    $\\ddot\\psi$ becomes a state and its rate $\\dddot\\psi$ the control, so that $\\dot M$
    (linear in $\\dddot\\psi$) is defined; `ends="smooth"` adds $\\ddot\\psi = 0$ at both ends
    (with the frame at rest in equilibrium there, this is $\\ddot\\alpha = 0$: the torque starts
    and ends at the holding torque).

    **Arguments:**
    - `params`: a `jboom.BoomParameters` (only its fields are read, as float64).
    - `alpha_start`, `alpha_end` (rad), `duration` (s): the manoeuvre.
    - `n_intervals`: collocation intervals $N$.
    - `rate_weight`: $\\delta \\ge 0$ (s); `ends`: `"rest"` or `"smooth"`.
    - `terminal_rest`: impose the frame's rest at equilibrium at $T$.
    - `initial`: a `TranscriptionResult` of the same kind (both with or both without a
      `rate_weight`) to start from, interpolated onto this grid; default: the quintic $\\psi$.
    - `tol`, `max_iter`, `print_level`: IPOPT's options.

    **Returns:** a `TranscriptionResult`.
    """
    import casadi as ca

    if not duration > 0:
        raise ValueError(f"duration must be positive, got {duration!r}")
    if not rate_weight >= 0:
        raise ValueError(f"rate_weight must be >= 0, got {rate_weight!r}")
    if ends not in ("rest", "smooth"):
        raise ValueError(f"ends must be 'rest' or 'smooth', got {ends!r}")
    c = _constants(params)
    J, J2, S, w, k, phi0 = (c[n] for n in ("J", "J2", "S", "w", "k", "phi0"))
    d = S / k
    phi_a = frame_equilibrium(params, alpha_start)
    phi_b = frame_equilibrium(params, alpha_end)
    psi_a, psi_b = alpha_start - phi_a, alpha_end - phi_b
    T = float(duration)
    N = int(n_intervals)
    h = T / N
    rate = rate_weight > 0

    # Scaled states (psi, psi', z, z') and, with a rate weight, psi''; phi = phi_a + d z.
    # The control is psi'' (psi''' with a rate weight).
    n_x = 5 if rate else 4
    x = ca.SX.sym("x", n_x)
    u = ca.SX.sym("u")
    accel = x[4] if rate else u
    phi = phi_a + d * x[2]
    spring = w * ca.cos(phi) + k * (phi - phi0)
    phi_ddot = (-J * accel - S * ca.cos(x[0] + phi) - spring) / (J2 + J)
    torque = -J2 * phi_ddot - spring
    xdot = ca.vertcat(x[1], accel, x[3], phi_ddot / d, *([u] if rate else []))
    integrand = (torque / S) ** 2
    if rate:
        torque_dot = ca.jtimes(torque, x, xdot)
        integrand = integrand + (rate_weight * torque_dot / S) ** 2
    f = ca.Function("f", [x, u], [xdot, integrand, torque / S])

    X = ca.SX.sym("X", n_x, N + 1)
    XM = ca.SX.sym("XM", n_x, N)
    U = ca.SX.sym("U", 1, N + 1)
    UM = ca.SX.sym("UM", 1, N)
    f_nodes, f_mid = f.map(N + 1), f.map(N)
    F, L, _ = f_nodes(X, U)
    FM, LM, _ = f_mid(XM, UM)
    defect_mid = XM - 0.5 * (X[:, :-1] + X[:, 1:]) - h / 8 * (F[:, :-1] - F[:, 1:])
    defect_end = X[:, 1:] - X[:, :-1] - h / 6 * (F[:, :-1] + 4 * FM + F[:, 1:])
    cost = ca.sum2(L[:, :-1] + 4 * LM + L[:, 1:]) * h / (6 * T)
    boundary = [X[0, 0] - psi_a, X[1, 0], X[2, 0], X[3, 0], X[0, N] - psi_b, X[1, N]]
    if terminal_rest:
        boundary += [X[2, N] - (phi_b - phi_a) / d, X[3, N]]
    if ends == "smooth":
        boundary += [X[4, 0], X[4, N]] if rate else [U[0, 0], U[0, N]]
    g = ca.vertcat(ca.vec(defect_mid), ca.vec(defect_end), *boundary)
    z = ca.vertcat(ca.vec(X), ca.vec(XM), ca.vec(U), ca.vec(UM))

    times = np.linspace(0, T, 2 * N + 1)
    if initial is None:
        states, controls = _quintic_guess(times / T, T, psi_a, psi_b, (phi_b - phi_a) / d, rate)
    else:
        if initial.states.shape[0] != n_x:
            raise ValueError("initial comes from a problem of another kind (rate_weight).")
        states = np.stack([np.interp(times, initial.times, row) for row in initial.states])
        controls = np.interp(times, initial.times, initial.controls)
    guess = np.concatenate(
        [
            states[:, ::2].ravel(order="F"),
            states[:, 1::2].ravel(order="F"),
            controls[::2],
            controls[1::2],
        ]
    )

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
    n_nodes, n_mid = n_x * (N + 1), n_x * N
    all_states = np.empty((n_x, 2 * N + 1))
    all_states[:, ::2] = z_opt[:n_nodes].reshape(N + 1, n_x).T
    all_states[:, 1::2] = z_opt[n_nodes : n_nodes + n_mid].reshape(N, n_x).T
    all_controls = np.empty(2 * N + 1)
    all_controls[::2] = z_opt[n_nodes + n_mid : n_nodes + n_mid + N + 1]
    all_controls[1::2] = z_opt[n_nodes + n_mid + N + 1 :]
    _, _, scaled_torque = f.map(2 * N + 1)(all_states, all_controls.reshape(1, -1))
    torque_all = np.asarray(scaled_torque).ravel() * S
    # RMS torque by the cost's Simpson rule (equal to the criterion when delta = 0).
    squares = torque_all[:-1:2] ** 2 + 4 * torque_all[1::2] ** 2 + torque_all[2::2] ** 2
    return TranscriptionResult(
        criterion=float(np.sqrt(float(sol["f"]))) * S,
        rms_torque=float(np.sqrt(np.sum(squares) * h / (6 * T))),
        t=times[::2],
        psi=all_states[0, ::2],
        phi=phi_a + d * all_states[2, ::2],
        torque=torque_all[::2],
        max_defect=float(np.max(np.abs(np.asarray(sol["g"])))),
        status=str(stats["return_status"]),
        success=str(stats["return_status"]) == "Solve_Succeeded",
        n_intervals=N,
        solve_seconds=seconds,
        iterations=int(stats["iter_count"]),
        times=times,
        states=all_states,
        controls=all_controls,
    )


def _quintic_guess(s, T, psi_a, psi_b, z_end, rate):
    """The quintic $\\psi$ and its derivatives at the normalised times `s`, the frame moving
    linearly between its equilibria: the states and the control of the default start."""
    span = psi_b - psi_a
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5
    velocity = span * (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    accel = span * (60 * s - 180 * s**2 + 120 * s**3) / T**2
    jerk = span * (60 - 360 * s + 360 * s**2) / T**3
    rows = [psi_a + span * shape, velocity, s * z_end, 0 * s]
    if rate:
        return np.stack([*rows, accel]), jerk
    return np.stack(rows), accel


@dataclasses.dataclass(frozen=True)
class Refinement:
    """A grid-refinement study: `n_intervals`, the criterion's `values` (N m), the
    `differences` between consecutive grids, the observed `orders`
    $\\log_2(|\\Delta_{k-1}|/|\\Delta_k|)$ (NaN for the first two grids), the Richardson
    `extrapolated` value from the last two grids with the last observed `order` (4, the
    scheme's order, with fewer than three grids), the `results` and whether every solve
    `succeeded`."""

    n_intervals: tuple
    values: tuple
    differences: tuple
    orders: tuple
    extrapolated: float
    order: float
    results: tuple
    succeeded: bool


def refine_transcription(
    params,
    alpha_start: float,
    alpha_end: float,
    duration: float,
    n_intervals=(200, 400, 800, 1600),
    **options,
) -> Refinement:
    """`solve_transcription` on each grid of `n_intervals` (increasing, each twice the last),
    every solve started from the previous solution; `options` go to `solve_transcription`.

    **Returns:** a `Refinement`."""
    results = []
    for n in n_intervals:
        previous = results[-1] if results else None
        results.append(
            solve_transcription(
                params, alpha_start, alpha_end, duration, n, initial=previous, **options
            )
        )
    values = tuple(r.criterion for r in results)
    differences = tuple(float(v) for v in np.diff(values))
    orders = [float("nan")] * len(values)
    for i in range(2, len(values)):
        orders[i] = float(np.log2(abs(differences[i - 2]) / abs(differences[i - 1])))
    order = orders[-1] if len(values) >= 3 else 4.0
    extrapolated = values[-1]
    if len(values) >= 2:
        extrapolated = values[-1] + (values[-1] - values[-2]) / (2**order - 1)
    return Refinement(
        n_intervals=tuple(int(n) for n in n_intervals),
        values=values,
        differences=differences,
        orders=tuple(orders),
        extrapolated=float(extrapolated),
        order=float(order),
        results=tuple(results),
        succeeded=all(r.success for r in results),
    )
