r"""Independent reference solver for the minimum-RMS-torque luffing motion (boom-angle mode).

This module uses **only numpy and scipy** (no JAX, no other `jboom` module), so that it can serve as an
independent reference for the JAX optimizer.

## The problem

In boom-angle mode the drive torque follows from the boom's equation of motion, the paper's eq. (4):

$$
M(t) = J\,\ddot\alpha + S\cos\alpha, \qquad J = J_1 + m l_1^2 \;(\text{the paper's } J_{np}),
\qquad S = \left(m + \tfrac{m_1}{2}\right) g\, l_1 \;(\text{the paper's } M_{cr} = 2S).
$$

Minimizing the squared-torque functional, eq. (6),

$$
I[\alpha] = \int_0^T \left(J\ddot\alpha + S\cos\alpha\right)^2 \mathrm{d}t \;\to\; \min,
$$

under the rest-to-rest boundary conditions, eq. (9),

$$
\alpha(0) = \alpha_0,\quad \dot\alpha(0) = 0,\quad \alpha(T) = \alpha_T,\quad \dot\alpha(T) = 0,
$$

gives the Euler-Poisson equation, eq. (8), with $k = S/J$:

$$
\alpha^{(4)} - 2k\,\ddot\alpha\sin\alpha - k\,\dot\alpha^2\cos\alpha - k^2 \sin\alpha\cos\alpha = 0.
$$

(Dividing the Euler-Poisson equation of (6) by $2J^2$ gives exactly this form; with $M_{cr} = 2S$ it is the
paper's (8).) The RMS torque, eq. (5), is $\sqrt{I/T}$.

## Numerical method

* **Time scaling.** The boundary-value problem is solved in the dimensionless time
  $\sigma = t/\theta \in [0, L]$, with the time unit $\theta = \min(T, \sqrt{J/S})$ and $L = T/\theta$,
  for the state $y = [\alpha, \alpha_\sigma, \alpha_{\sigma\sigma}, \alpha_{\sigma\sigma\sigma}]$.
  Eq. (8) keeps its form with $k$ replaced by the dimensionless $\rho = k\theta^2 \le 1$:
  $\alpha_{\sigma\sigma\sigma\sigma} = 2\rho\,\alpha_{\sigma\sigma}\sin\alpha
  + \rho\,\alpha_\sigma^2\cos\alpha + \rho^2\sin\alpha\cos\alpha$.
  For short moves ($T\sqrt{S/J} \le 1$) this is $s = t/T \in [0, 1]$; for long moves the time unit is
  the natural time $\sqrt{J/S}$ of the gravity term. Either way all state components stay of the size
  of $\alpha_T - \alpha_0$, which keeps `solve_bvp`'s relative residual measure and its collocation
  matrices well balanced. (Scaling by $T$ alone works for short moves but, from about
  $T = 6$ s with the paper's values and `tol=1e-10`, the third derivative is $\sim 10^3$ times
  the angle, and `solve_bvp`'s mesh refinement stalls in round-off and runs into `max_nodes`;
  with this scaling it converges up to at least $T = 10$ s, with fewer nodes.)
* **Solver.** `scipy.integrate.solve_bvp` (4th-order Lobatto IIIA collocation with mesh adaption),
  with the analytic Jacobians `fun_jac` and `bc_jac`. The initial guess is the quintic rest-to-rest
  polynomial $\alpha_0 + (\alpha_T - \alpha_0)(10s^3 - 15s^4 + 6s^5)$ and its derivatives.
* **RMS torque.** $\int_0^T M^2\,\mathrm{d}t$ is evaluated with composite 10-point Gauss-Legendre
  quadrature on every interval of the solver's final mesh, with the state taken from the solver's
  $C^1$ cubic interpolant (`sol.sol`). The integrand is smooth on each mesh interval, so the quadrature
  error itself is negligible; the remaining error is that of the interpolant. As an a-posteriori check
  the same quadrature is repeated with the state at the Gauss points obtained *independently of the
  interpolant*, by integrating the ODE from each mesh node with classical RK4 substeps (vectorised over
  all intervals). The difference of the two values is reported as
  `RMSTorqueBVPSolution.rms_torque_error_estimate`.

  Verified for the paper's case (45 deg -> 85 deg, T = 1 s and 3 s): at `tol=1e-10` the interpolant
  quadrature agrees with the RK4-propagated quadrature, with a solve at `tol=1e-11` and with a
  high-accuracy single-shooting solution (DOP853, rtol 1e-13, Newton on the two unknown initial
  derivatives; see `tests/test_reference.py`) to about 1e-14 relative (a solve at `tol=1e-8` is
  within ~3e-12), so no extra mesh refinement is needed at the default tolerance. (The criterion is stationary at the optimum, and
  the interpolant error at `tol=1e-10` is ~1e-13 rad in the angle.) `solve_bvp` cannot reach `tol`
  much below ~1e-11: the collocation residual then stalls in round-off, the mesh is refined without
  end, and a `RuntimeError` (`max_nodes` exceeded) is raised.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np
from scipy.integrate import solve_bvp

__all__ = [
    "RMSTorqueBVPSolution",
    "TorqueRateBVPSolution",
    "euler_poisson_fourth_derivative",
    "paper_inertia_and_static_moment",
    "solve_rms_torque_bvp",
    "solve_torque_rate_bvp",
    "torque_rate_sixth_derivative",
]

# Composite Gauss-Legendre rule used for the torque integral (points per mesh interval).
_N_GAUSS = 10
_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(_N_GAUSS)


def paper_inertia_and_static_moment(
    m1: float = 300.0, m: float = 900.0, l1: float = 4.0, g: float = 9.81
) -> tuple[float, float]:
    r"""Boom inertia $J$ and static moment $S$ of the paper's model.

    $J_1 = m_1 l_1^2 / 3$ (uniform boom about its hinge), $J = J_1 + m l_1^2$ ($J_{np}$ in the paper) and
    $S = (m + m_1/2)\, g\, l_1$ (half the paper's $M_{cr}$), so that eq. (4) reads
    $M = J\ddot\alpha + S\cos\alpha$.

    With the paper's values ($m_1 = 300$ kg, $m = 900$ kg, $l_1 = 4$ m, $g = 9.81$ m/s$^2$):
    $J = 16000$ kg m$^2$, $S = 41202$ N m.

    Returns
    -------
    (J, S) : tuple of float
    """
    j1 = m1 * l1**2 / 3.0
    inertia = j1 + m * l1**2
    static_moment = (m + m1 / 2.0) * g * l1
    return float(inertia), float(static_moment)


def euler_poisson_fourth_derivative(alpha, d1, d2, ratio):
    r"""$\alpha^{(4)}$ from the Euler-Poisson equation (8), solved for the fourth derivative.

    $$
    \alpha^{(4)} = 2k\,\ddot\alpha\sin\alpha + k\,\dot\alpha^2\cos\alpha + k^2\sin\alpha\cos\alpha .
    $$

    With `ratio = k = S / J` (units 1/s^2) and physical-time derivatives `d1`, `d2` this is eq. (8)
    in $t$. With `ratio = rho = k theta^2` and derivatives with respect to $\sigma = t/\theta$ it is
    the scaled form that the solver integrates (eq. (8) keeps its form under $t = \theta\sigma$).
    """
    sa = np.sin(alpha)
    ca = np.cos(alpha)
    return 2.0 * ratio * d2 * sa + ratio * d1**2 * ca + ratio**2 * sa * ca


def _time_unit(duration: float, inertia: float, static_moment: float) -> float:
    """The solver's time unit theta = min(T, sqrt(J / S)) (see the module docstring)."""
    return min(duration, math.sqrt(inertia / static_moment))


def _ode(x, y, ratio):
    """First-order form y' = f(y) of eq. (8) in scaled time, y = [a, a_s, a_ss, a_sss]."""
    del x
    return np.array([y[1], y[2], y[3], euler_poisson_fourth_derivative(y[0], y[1], y[2], ratio)])


def _ode_jacobian(x, y, ratio):
    """Analytic Jacobian df/dy of `_ode`, shape (4, 4, n) for y of shape (4, n)."""
    del x
    a, a1, a2 = y[0], y[1], y[2]
    sa = np.sin(a)
    ca = np.cos(a)
    jac = np.zeros((4, 4) + np.shape(a), dtype=float)
    jac[0, 1] = 1.0
    jac[1, 2] = 1.0
    jac[2, 3] = 1.0
    jac[3, 0] = 2.0 * ratio * a2 * ca - ratio * a1**2 * sa + ratio**2 * np.cos(2.0 * a)
    jac[3, 1] = 2.0 * ratio * a1 * ca
    jac[3, 2] = 2.0 * ratio * sa
    return jac


def _rk4_propagate(y, ratio, dt, n_sub):
    """Propagate states y (4, n) by steps dt (n,) with `n_sub` classical RK4 substeps, vectorised."""
    h = dt / n_sub
    for _ in range(n_sub):
        k1 = _ode(None, y, ratio)
        k2 = _ode(None, y + 0.5 * h * k1, ratio)
        k3 = _ode(None, y + 0.5 * h * k2, ratio)
        k4 = _ode(None, y + h * k3, ratio)
        y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return y


def _gauss_points(mesh):
    """Gauss-Legendre points (n_intervals, N_GAUSS) and weights on every interval of `mesh`."""
    h = np.diff(mesh)
    mid = 0.5 * (mesh[:-1] + mesh[1:])
    pts = mid[:, None] + 0.5 * h[:, None] * _GAUSS_X[None, :]
    wts = 0.5 * h[:, None] * _GAUSS_W[None, :]
    return pts, wts


def _scaled_torque(y, inertia, static_moment, theta):
    """Eq. (4) from the scaled state: M = J a_ss / theta^2 + S cos a."""
    return inertia * y[2] / theta**2 + static_moment * np.cos(y[0])


def _propagated_mean_square(y_nodes, mesh, pts, wts, ratio, inertia, static_moment, theta):
    """Integral of M^2 d(sigma) with the Gauss-point states integrated from each interval's left node.

    RK4 runs through the Gauss points of all intervals simultaneously. The number of substeps per
    gap keeps `gap * rate` below 1e-3, where `rate` bounds the moduli of the eigenvalues of the
    linearised equation at the nodes (Fujiwara's bound for the roots of
    lambda^4 = J30 + J31 lambda + J32 lambda^2), so that the RK4 error is far below the level the
    check is meant to resolve.
    """
    gaps = np.diff(np.concatenate([mesh[:-1, None], pts], axis=1), axis=1)  # (n_int, N_GAUSS)
    jac = _ode_jacobian(None, y_nodes, ratio)
    rate = 1.0 + float(
        np.max(
            2.0 * np.abs(jac[3, 0]) ** 0.25
            + 2.0 * np.abs(jac[3, 1]) ** (1.0 / 3.0)
            + 2.0 * np.abs(jac[3, 2]) ** 0.5
        )
    )
    n_sub = min(64, max(1, math.ceil(float(np.max(gaps)) * rate / 1e-3)))
    y = np.array(y_nodes, dtype=float)
    total = 0.0
    for j in range(pts.shape[1]):
        y = _rk4_propagate(y, ratio, gaps[:, j], n_sub)
        m_j = _scaled_torque(y, inertia, static_moment, theta)
        total += float(np.sum(wts[:, j] * m_j**2))
    return total


def _check_real(name, value, *, positive):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    return float(value)


def _check_int(name, value, minimum):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be at least {minimum}, got {value!r}")
    return int(value)


def _check_problem(inertia, static_moment, duration, a0, a1, tol, n_initial_nodes, max_nodes):
    """The checked, converted common arguments of the BVP solvers (`ValueError` naming a bad one)."""
    n_initial_nodes = _check_int("n_initial_nodes", n_initial_nodes, 3)
    return (
        _check_real("inertia", inertia, positive=True),
        _check_real("static_moment", static_moment, positive=True),
        _check_real("duration", duration, positive=True),
        _check_real("alpha_start", a0, positive=False),
        _check_real("alpha_end", a1, positive=False),
        _check_real("tol", tol, positive=True),
        n_initial_nodes,
        _check_int("max_nodes", max_nodes, n_initial_nodes),
    )


@dataclasses.dataclass(frozen=True)
class RMSTorqueBVPSolution:
    r"""Solution of the Euler-Poisson boundary-value problem (8)-(9).

    Attributes
    ----------
    duration : float
        Move time $T$ in seconds.
    rms_torque : float
        $\sqrt{\frac{1}{T}\int_0^T M^2\,\mathrm{d}t}$ (eq. 5) in N m, by composite 10-point
        Gauss-Legendre quadrature on the final mesh.
    max_residual : float
        `solve_bvp`'s `rms_residuals.max()` (relative collocation residual).
    n_nodes : int
        Number of nodes of the final mesh.
    sol : object
        scipy's `solve_bvp` result. **Its independent variable is the scaled time**
        $\sigma = t/\theta \in [0, T/\theta]$, $\theta$ = `time_unit` $= \min(T, \sqrt{J/S})$, and its
        state is $[\alpha, \alpha_\sigma, \alpha_{\sigma\sigma}, \alpha_{\sigma\sigma\sigma}]$ with
        $\alpha_\sigma = \theta\dot\alpha$, etc. Use `alpha(t, derivative)` for physical units.
    inertia : float
        $J = J_1 + m l_1^2$ in kg m^2.
    static_moment : float
        $S = (m + m_1/2) g l_1$ in N m.
    rms_torque_error_estimate : float
        $|M_{rms} - M_{rms}^{RK4}|$ (N m), where $M_{rms}^{RK4}$ uses the same quadrature but with the
        state at the Gauss points propagated from the mesh nodes by RK4, independently of the cubic
        interpolant. A consistency check of the interpolant, not a rigorous error bound.
    """

    duration: float
    rms_torque: float
    max_residual: float
    n_nodes: int
    sol: object
    inertia: float
    static_moment: float
    rms_torque_error_estimate: float = float("nan")

    @property
    def time_unit(self) -> float:
        r"""The solver's time unit $\theta = \min(T, \sqrt{J/S})$ in seconds."""
        return _time_unit(self.duration, self.inertia, self.static_moment)

    def _state(self, t):
        t = np.asarray(t, dtype=float)
        T = self.duration
        slack = 1e-12 * T
        if not np.all(np.isfinite(t)) or np.any(t < -slack) or np.any(t > T + slack):
            raise ValueError(f"t must lie in [0, duration={T!r}]")
        theta = self.time_unit
        sigma = np.clip(t, 0.0, T) / theta
        return self.sol.sol(sigma.ravel()).reshape((4,) + t.shape), theta

    def alpha(self, t, derivative: int = 0) -> np.ndarray:
        r"""Boom angle $\alpha(t)$ (rad) or its `derivative`-th time derivative, `derivative` in 0..4.

        `t` (s) must lie in $[0, T]$. Derivatives 0..3 come from the solution's state
        $[\alpha, \dot\alpha, \ddot\alpha, \dddot\alpha]$ (rescaled from $\sigma$ to $t$ by
        $\theta^{-d}$); derivative 4 is evaluated from eq. (8),
        $\alpha^{(4)} = 2k\ddot\alpha\sin\alpha + k\dot\alpha^2\cos\alpha + k^2\sin\alpha\cos\alpha$.
        """
        if isinstance(derivative, bool) or derivative not in (0, 1, 2, 3, 4):
            raise ValueError(f"derivative must be one of 0, 1, 2, 3, 4, got {derivative!r}")
        y, theta = self._state(t)
        if derivative < 4:
            return y[derivative] / theta**derivative
        k = self.static_moment / self.inertia
        return euler_poisson_fourth_derivative(y[0], y[1] / theta, y[2] / theta**2, k)

    def torque(self, t) -> np.ndarray:
        r"""Drive torque, eq. (4): $M = J\ddot\alpha + S\cos\alpha$ (N m), `t` in $[0, T]$."""
        y, theta = self._state(t)
        return _scaled_torque(y, self.inertia, self.static_moment, theta)

    def torque_rate(self, t) -> np.ndarray:
        r"""Torque rate $\dot M = J\dddot\alpha - S\dot\alpha\sin\alpha$ (N m / s), `t` in $[0, T]$."""
        y, theta = self._state(t)
        return self.inertia * y[3] / theta**3 - self.static_moment * (y[1] / theta) * np.sin(y[0])


def solve_rms_torque_bvp(
    *,
    inertia: float,
    static_moment: float,
    duration: float,
    alpha_start: float,
    alpha_end: float,
    tol: float = 1e-10,
    max_nodes: int = 1_000_000,
    n_initial_nodes: int = 201,
) -> RMSTorqueBVPSolution:
    r"""Solve the Euler-Poisson equation (8) with the rest-to-rest conditions (9) by `solve_bvp`.

    Minimizes eq. (6), $I = \int_0^T (J\ddot\alpha + S\cos\alpha)^2\,\mathrm{d}t$, over motions with
    $\alpha(0) = \alpha_0$, $\dot\alpha(0) = 0$, $\alpha(T) = \alpha_T$, $\dot\alpha(T) = 0$, by solving
    its necessary condition (8),
    $\alpha^{(4)} - 2k\ddot\alpha\sin\alpha - k\dot\alpha^2\cos\alpha - k^2\sin\alpha\cos\alpha = 0$,
    $k = S/J$, in the scaled time $\sigma = t/\theta$ (see the module docstring).

    Parameters
    ----------
    inertia : float
        $J = J_1 + m l_1^2 > 0$ (kg m^2).
    static_moment : float
        $S = (m + m_1/2) g l_1 > 0$ (N m).
    duration : float
        Move time $T > 0$ (s).
    alpha_start, alpha_end : float
        Boundary angles $\alpha_0$, $\alpha_T$ (rad).
    tol : float
        `solve_bvp` relative residual tolerance (default 1e-10). Values much below ~1e-11 are not
        reachable in double precision (`solve_bvp` then runs into `max_nodes`).
    max_nodes : int
        `solve_bvp`'s node limit.
    n_initial_nodes : int
        Nodes of the uniform initial mesh carrying the quintic initial guess.

    Returns
    -------
    RMSTorqueBVPSolution

    Raises
    ------
    ValueError
        Non-positive or non-finite `inertia`, `static_moment`, `duration` or `tol`; non-finite
        angles; bad node counts. The message names the offending value.
    RuntimeError
        If `solve_bvp` does not converge (its message and the max residual are included).
    """
    inertia, static_moment, duration, a0, a1, tol, n_initial_nodes, max_nodes = _check_problem(
        inertia, static_moment, duration, alpha_start, alpha_end, tol, n_initial_nodes, max_nodes
    )

    theta = _time_unit(duration, inertia, static_moment)
    length = duration / theta  # sigma in [0, length], length >= 1
    ratio = static_moment * theta**2 / inertia  # rho = k theta^2 <= 1

    def fun(x, y):
        return _ode(x, y, ratio)

    def fun_jac(x, y):
        return _ode_jacobian(x, y, ratio)

    def bc(ya, yb):
        return np.array([ya[0] - a0, ya[1], yb[0] - a1, yb[1]])

    bc_a = np.zeros((4, 4))
    bc_b = np.zeros((4, 4))
    bc_a[0, 0] = bc_a[1, 1] = 1.0
    bc_b[2, 0] = bc_b[3, 1] = 1.0

    def bc_jac(ya, yb):
        return bc_a, bc_b

    # Quintic rest-to-rest initial guess a0 + d q(s), s = sigma / length, and its sigma-derivatives.
    x = np.linspace(0.0, length, n_initial_nodes)
    s = x / length
    d = a1 - a0
    y_guess = np.array(
        [
            a0 + d * (10 * s**3 - 15 * s**4 + 6 * s**5),
            d * (30 * s**2 - 60 * s**3 + 30 * s**4) / length,
            d * (60 * s - 180 * s**2 + 120 * s**3) / length**2,
            d * (60 - 360 * s + 360 * s**2) / length**3,
        ]
    )

    res = solve_bvp(
        fun, bc, x, y_guess, fun_jac=fun_jac, bc_jac=bc_jac, tol=tol, max_nodes=max_nodes
    )
    max_residual = float(np.max(res.rms_residuals))
    if not res.success:
        raise RuntimeError(
            f"solve_bvp failed (status {res.status}): {res.message} "
            f"(max rms residual {max_residual:.3e}, tol {tol:.1e}, {res.x.size} nodes)"
        )

    # (1/T) int_0^T M^2 dt = (1/length) int_0^length M^2 dsigma: composite Gauss-Legendre on the
    # final mesh, with the state from the solver's interpolant.
    mesh = res.x
    pts, wts = _gauss_points(mesh)
    y_gauss = res.sol(pts.ravel())
    m_gauss = _scaled_torque(y_gauss, inertia, static_moment, theta).reshape(pts.shape)
    rms = math.sqrt(float(np.sum(wts * m_gauss**2)) / length)

    # A-posteriori check of the interpolant: Gauss-point states propagated from the nodes by RK4.
    check = _propagated_mean_square(
        res.y[:, :-1], mesh, pts, wts, ratio, inertia, static_moment, theta
    )
    rms_check = math.sqrt(check / length)

    return RMSTorqueBVPSolution(
        duration=duration,
        rms_torque=rms,
        max_residual=max_residual,
        n_nodes=int(mesh.size),
        sol=res,
        inertia=inertia,
        static_moment=static_moment,
        rms_torque_error_estimate=abs(rms - rms_check),
    )


# --- The comprehensive (torque-rate) criterion: a sixth-order Euler-Poisson problem ----------------
#
# Criterion (the paper's proposed follow-up, design notes):
#
#     C[alpha] = sqrt( (1/T) int_0^T (M^2 + delta^2 Mdot^2) dt ),
#     M = J a'' + S cos a (eq. 4),  Mdot = J a''' - S a' sin a.
#
# With m = M/J, k = S/J and f = a' sin a, the first variation is
#     dI = int 2 Q dM dt + [2 delta^2 Mdot dM]_0^T,   Q = M - delta^2 M'',
#     dM = J da'' - S sin a da,
# and two more integrations by parts give the Euler-Poisson equation (sixth order in a)
#     J Q'' - S sin a Q = 0,                                                        (EP6)
# i.e., divided by J^2 and solved for the sixth derivative,
#     a^(6) = (m'' - k sin a m) / delta^2 + k f''' + k sin a m'',
#     m = a'' + k cos a,  m'' = a^(4) - k f',
#     f' = a'' s + a'^2 c,   f''' = a^(4) s + 4 a' a''' c + 3 a''^2 c - 6 a'^2 a'' s - a'^4 c,
# (s = sin a, c = cos a). For delta -> 0 it reduces to J M'' = S sin a M, eq. (8).
#
# Boundary conditions, three at each end: alpha and alpha' fixed (eq. 9), plus
#   * ends="smooth": a'' = 0 (fixed, so dM = 0 at the ends and no natural condition remains);
#   * ends="rest":   a'' is free, so its conjugate in the boundary term must vanish, 2 delta^2 J Mdot = 0,
#                    i.e. Mdot = J a''' - S a' sin a = 0, which with a' = 0 is the natural condition
#                    a''' = 0.

#: End conditions of the torque-rate problem: the condition on the third state component at each end.
TORQUE_RATE_ENDS = ("rest", "smooth")


def torque_rate_sixth_derivative(a, d1, d2, d3, d4, ratio, delta):
    r"""$\alpha^{(6)}$ from the sixth-order Euler-Poisson equation (EP6) of the torque-rate criterion.

    $$\alpha^{(6)} = \frac{m'' - k\sin\alpha\, m}{\delta^2} + k f''' + k \sin\alpha\, m'',\qquad
    m = \ddot\alpha + k\cos\alpha,\; m'' = \alpha^{(4)} - k f',\; f = \dot\alpha\sin\alpha,$$

    with `ratio` $= k = S/J$ and `delta` $= \delta$ in the time unit of the derivatives (physical, or
    scaled: the equation keeps its form under $t = \theta\sigma$ with $k \to k\theta^2$,
    $\delta \to \delta/\theta$). $\delta > 0$.
    """
    s, c = np.sin(a), np.cos(a)
    m = d2 + ratio * c
    f1 = d2 * s + d1**2 * c
    f3 = d4 * s + 4 * d1 * d3 * c + 3 * d2**2 * c - 6 * d1**2 * d2 * s - d1**4 * c
    m2 = d4 - ratio * f1
    return (m2 - ratio * s * m) / delta**2 + ratio * f3 + ratio * s * m2


@dataclasses.dataclass(frozen=True)
class TorqueRateBVPSolution:
    r"""Solution of the sixth-order Euler-Poisson problem (EP6) of the torque-rate criterion.

    Attributes
    ----------
    duration, rate_weight : float
        $T$ and $\delta$ (s).
    ends : str
        `"rest"` or `"smooth"`.
    criterion : float
        $\sqrt{\frac1T\int_0^T (M^2 + \delta^2\dot M^2)\,dt}$ (N m), composite 10-point Gauss-Legendre
        quadrature on the final mesh.
    rms_torque, rms_torque_rate : float
        $\sqrt{\frac1T\int M^2}$ (N m) and $\sqrt{\frac1T\int \dot M^2}$ (N m/s).
    max_residual : float
        `solve_bvp`'s largest relative collocation residual.
    n_nodes : int
        Nodes of the final mesh.
    sol : object
        scipy's result, in the scaled time $\sigma = t/\theta$ (state $[\alpha, \alpha_\sigma, \dots,
        \alpha_{\sigma^5}]$).
    time_unit : float
        $\theta = \min(T, \sqrt{J/S})$ (s).
    inertia, static_moment : float
        $J$, $S$.
    """

    duration: float
    rate_weight: float
    ends: str
    criterion: float
    rms_torque: float
    rms_torque_rate: float
    max_residual: float
    n_nodes: int
    sol: object
    time_unit: float
    inertia: float
    static_moment: float

    def alpha(self, t, derivative: int = 0) -> np.ndarray:
        r"""$\alpha^{(d)}(t)$ (rad/s$^d$) for `derivative` $d$ in 0..5, `t` in $[0, T]$ (s)."""
        if isinstance(derivative, bool) or derivative not in range(6):
            raise ValueError(f"derivative must be one of 0..5, got {derivative!r}")
        t = np.asarray(t, dtype=float)
        if np.any(t < -1e-12 * self.duration) or np.any(t > self.duration * (1 + 1e-12)):
            raise ValueError(f"t must lie in [0, duration={self.duration!r}]")
        sigma = np.clip(t, 0.0, self.duration).ravel() / self.time_unit
        y = self.sol.sol(sigma)[derivative].reshape(t.shape)
        return y / self.time_unit**derivative


def _torque_and_rate_scaled(y, inertia, static_moment, theta):
    """M (N m) and Mdot (N m/s) from the scaled state of the sixth-order problem."""
    torque = inertia * y[2] / theta**2 + static_moment * np.cos(y[0])
    rate = inertia * y[3] / theta**3 - static_moment * (y[1] / theta) * np.sin(y[0])
    return torque, rate


def solve_torque_rate_bvp(
    *,
    inertia: float,
    static_moment: float,
    duration: float,
    alpha_start: float,
    alpha_end: float,
    rate_weight: float,
    ends: str = "rest",
    tol: float = 1e-10,
    max_nodes: int = 1_000_000,
    n_initial_nodes: int = 201,
) -> TorqueRateBVPSolution:
    r"""Minimize $\int_0^T (M^2 + \delta^2 \dot M^2)\,dt$ by solving its Euler-Poisson equation (EP6).

    Boundary conditions: $\alpha(0) = \alpha_0$, $\dot\alpha(0) = 0$, $\alpha(T) = \alpha_T$,
    $\dot\alpha(T) = 0$ (eq. 9), and at both ends $\dddot\alpha = 0$ (`ends="rest"`: the natural
    condition $\dot M = 0$ of the free $\ddot\alpha$) or $\ddot\alpha = 0$ (`ends="smooth"`).
    The sixth-order system is solved by `scipy.integrate.solve_bvp` (finite-difference Jacobians) in the
    scaled time $\sigma = t/\theta$, $\theta = \min(T, \sqrt{J/S})$, from the septic rest-to-rest
    polynomial $\alpha_0 + (\alpha_T - \alpha_0)(35s^4 - 84s^5 + 70s^6 - 20s^7)$ (zero first to third
    derivatives at both ends, so it satisfies both end conditions).

    Parameters are as for `solve_rms_torque_bvp`, plus `rate_weight` $\delta > 0$ (s) and `ends`.
    Raises `ValueError` for bad input and `RuntimeError` if `solve_bvp` fails.
    """
    inertia, static_moment, duration, a0, a1, tol, n_initial_nodes, max_nodes = _check_problem(
        inertia, static_moment, duration, alpha_start, alpha_end, tol, n_initial_nodes, max_nodes
    )
    delta = _check_real("rate_weight", rate_weight, positive=True)
    if ends not in TORQUE_RATE_ENDS:
        raise ValueError(f"ends must be one of {TORQUE_RATE_ENDS}, got {ends!r}")

    theta = _time_unit(duration, inertia, static_moment)
    length = duration / theta
    ratio = static_moment * theta**2 / inertia
    delta_scaled = delta / theta
    third = 3 if ends == "rest" else 2  # the state component that vanishes at both ends

    def fun(x, y):
        del x
        a6 = torque_rate_sixth_derivative(*y[:5], ratio, delta_scaled)
        return np.vstack([y[1:], a6])

    def bc(ya, yb):
        return np.array([ya[0] - a0, ya[1], ya[third], yb[0] - a1, yb[1], yb[third]])

    x = np.linspace(0.0, length, n_initial_nodes)
    s = x / length
    d = a1 - a0
    # Septic smoothstep q(s) = 35 s^4 - 84 s^5 + 70 s^6 - 20 s^7 and its derivatives in sigma.
    poly = np.polynomial.Polynomial([0, 0, 0, 0, 35, -84, 70, -20])
    y_guess = np.array(
        [(a0 if k == 0 else 0.0) + d * poly.deriv(k)(s) / length**k for k in range(6)]
    )
    res = solve_bvp(fun, bc, x, y_guess, tol=tol, max_nodes=max_nodes)
    max_residual = float(np.max(res.rms_residuals))
    if not res.success:
        raise RuntimeError(
            f"solve_bvp failed (status {res.status}): {res.message} "
            f"(max rms residual {max_residual:.3e}, tol {tol:.1e}, {res.x.size} nodes)"
        )
    pts, wts = _gauss_points(res.x)
    torque, rate = _torque_and_rate_scaled(res.sol(pts.ravel()), inertia, static_moment, theta)
    w = wts.ravel() / length  # (1/T) dt = (1/length) dsigma
    mean_m2 = float(np.sum(w * torque**2))
    mean_r2 = float(np.sum(w * rate**2))
    return TorqueRateBVPSolution(
        duration=duration,
        rate_weight=delta,
        ends=ends,
        criterion=math.sqrt(mean_m2 + delta**2 * mean_r2),
        rms_torque=math.sqrt(mean_m2),
        rms_torque_rate=math.sqrt(mean_r2),
        max_residual=max_residual,
        n_nodes=int(res.x.size),
        sol=res,
        time_unit=theta,
        inertia=inertia,
        static_moment=static_moment,
    )
