"""CasADi + IPOPT reference for the batched stiffness sweep: the same optimization problem as
`jboom.solve_batch` with `WeightedCriterion({"torque": 1, "residual": w})` in boom mode, built
once as an NLP with the stiffness as a parameter and solved point after point, each warm-started
from the previous optimum. NumPy, SciPy and CasADi only (no jboom numerics: jboom's objects
are read for their numbers). CasADi is imported when an NLP is built (the extra `compare`).

**The problem** (the paper's model, boom-angle mode): the motion is the clamped B-spline of
degree $p$ with $n$ control points on $t/T \\in [0, 1]$, its first and last $k$ control points
fixed at $\\alpha_0$, $\\alpha_T$ (`"rest"` ends: $k = 2$), the $n - 2k$ others free: the decision
variables $x$. The criterion is

$$\\mathcal C = S\\Big[\\frac{M_{ck}^2}{S^2} + w\\,\\frac{A_{res}^2}{(S/K)^2}\\Big]^{1/2},
\\qquad M = J\\ddot\\alpha + S\\cos\\alpha\\;\\text{(4)},\\quad
A_{res}^2 = (\\varphi(T) - \\varphi_{eq}(\\alpha_T))^2 + \\dot\\varphi(T)^2 J_2/K,$$

$K = c\\,l_2^2$, with the frame (2b) $J_2\\ddot\\varphi = -M - m_2 g\\,\\mathrm{arm}\\cos\\varphi
- K(\\varphi - \\varphi_0)$ from rest at $\\varphi_0$.

**Discretisation** (matched to jboom's, not copied from it):

- $M_{ck}^2$ by Gauss-Legendre quadrature, `quadrature_order` points on each knot interval
  (exact up to round-off for a spline: the integrand is smooth on each interval);
- the frame by `n_steps` equal steps of scipy's DOP853 tableau (Hairer's explicit 8th-order
  Dormand-Prince pair, 12 stages), unrolled symbolically with `casadi.Function.mapaccum`.
  jboom integrates with the same number of equal steps of the Prince-Dormand 8(7) pair
  (diffrax's `Dopri8` tableau, unrolled in `jboom.UnrolledDopri8`): two different 8th-order methods, so the difference of the two
  optima measures both discretisations' error, not a shared one;
- $\\varphi_{eq}(\\alpha_T)$ by Brent's method (`jboom.reference.frame_equilibrium`), a
  parameter of the NLP with $c$.

IPOPT minimizes over $x$ with CasADi's exact Hessian (an NLP of $n - 2k$ variables: single
shooting through the unrolled integrator).

**Variants.** With `rate_weight=None` the torque-rate weight $\\delta$ is a parameter of the NLP
beside $c$ (one NLP for a sweep over $\\delta \\times c$). With `zero_residual=True` the NLP
minimizes the torque term alone subject to the frame's terminal rest, the two equality
constraints
$$\\Big(\\frac{\\varphi(T) - \\varphi_{eq}(\\alpha_T)}{d},\\;\\frac{\\dot\\varphi(T)}{\\omega d}\\Big) = 0,
\\qquad d = S/K,\\quad \\omega = \\sqrt{K/J_2}$$
(as `jboom.MotionConstraints(zero_residual=True)`), with IPOPT's exact Hessian of the
Lagrangian.
"""

from __future__ import annotations

import dataclasses
import time

import equinox as eqx
import numpy as np
import scipy.sparse
from scipy.integrate._ivp import dop853_coefficients as dop853
from scipy.interpolate import BSpline

from .transcription import _constants, frame_equilibrium

__all__ = ["CasadiPoint", "CasadiSweep"]

END_FIXED = {"rest": 2, "smooth": 3}


@dataclasses.dataclass(frozen=True)
class CasadiPoint:
    """One optimum: `criterion` (N m), `residual_amplitude` (rad), the full control points
    `coefficients` (rad), IPOPT's `status` text, `success`, `iterations` and `seconds`."""

    criterion: float
    residual_amplitude: float
    coefficients: np.ndarray
    status: str
    success: bool
    iterations: int
    seconds: float


def _basis(n_control: int, degree: int, s: np.ndarray, derivative: int) -> np.ndarray:
    """Matrix $B$ with $\\alpha^{(d)}(s) = B c$ for the clamped uniform B-spline on [0, 1]."""
    intervals = n_control - degree
    knots = np.concatenate(
        [np.zeros(degree), np.linspace(0.0, 1.0, intervals + 1), np.ones(degree)]
    )
    spline = BSpline(knots, np.eye(n_control), degree)
    return (spline.derivative(derivative) if derivative else spline)(s)


def _sparse(matrix: np.ndarray):
    """A CasADi sparse matrix of `matrix` (a B-spline basis has $p + 1$ non-zeros a row)."""
    import casadi as ca

    matrix = np.where(np.abs(matrix) > 0, matrix, 0.0)
    return ca.DM(scipy.sparse.csc_matrix(matrix))


class CasadiSweep:
    """The NLP, built once for a base problem whose only varying parameter is the stiffness.

    **Arguments:**
    - `params`: a `BoomParameters` (scalars; its stiffness is ignored: each `solve` gives one).
    - `manoeuvre`: a `Manoeuvre` (scalars).
    - `n_control`, `degree`, `ends`, `quadrature_order`: the spline space (as
      `jboom.SplineSpace`).
    - `residual_weight`: $w$; 0 leaves the frame out of the NLP (a simulation-free problem).
    - `rate_weight`: $\\delta$ (s): the torque term becomes the comprehensive criterion's
      $\\frac1T\\int (M^2 + \\delta^2 \\dot M^2)\\,dt$, $\\dot M = J\\dddot\\alpha - S\\sin\\alpha\\,\\dot\\alpha$
      (as `jboom.TorqueRate`), by the same quadrature; `None`: $\\delta$ is a parameter of
      the NLP, given to each `solve`.
    - `zero_residual`: constrain the residual vibration to zero (see "Variants"); the
      `residual_weight` must then be 0.
    - `n_steps`: equal DOP853 steps of the frame over $[0, T]$ (size it for the stiffest
      point of the sweep, as jboom's `fixed_steps`).
    - `tol`: IPOPT's convergence tolerance.
    """

    def __init__(
        self,
        params,
        manoeuvre,
        *,
        n_control: int = 20,
        degree: int = 5,
        ends: str = "rest",
        quadrature_order: int = 8,
        residual_weight: float = 1.0,
        rate_weight: float | None = 0.0,
        zero_residual: bool = False,
        n_steps: int = 0,
        tol: float = 1e-10,
        jit: bool = False,
        ipopt_options: dict | None = None,
    ):
        import casadi as ca

        if zero_residual and residual_weight != 0:
            raise ValueError("zero_residual constrains the residual: give residual_weight=0.")
        start = time.perf_counter()
        self.params = params
        self.rate_parameter = rate_weight is None
        self.alpha_start = float(manoeuvre.alpha_start)
        self.alpha_end = float(manoeuvre.alpha_end)
        self.duration = T = float(manoeuvre.duration)
        self.n_control, self.degree, self.k = n_control, degree, END_FIXED[ends]
        self.n_free = n_control - 2 * self.k
        constants = _constants(params)
        J, S, J2 = constants["J"], constants["S"], constants["J2"]
        w_frame, phi_rest = constants["w"], constants["phi0"]
        self.S = S
        self.l2_squared = float(np.asarray(params.frame_length)) ** 2

        # MX (matrix-valued nodes) for the NLP's graph; the integrator's step in SX
        x = ca.MX.sym("x", self.n_free)
        K = ca.MX.sym("K")  # c l2^2
        phi_eq_end = ca.MX.sym("phi_eq_end")
        delta = ca.MX.sym("delta") if self.rate_parameter else rate_weight
        p = ca.vertcat(K, phi_eq_end, *([delta] if self.rate_parameter else []))
        coefficients = ca.vertcat(*([self.alpha_start] * self.k), x, *([self.alpha_end] * self.k))

        def torque(s):
            b0, b2 = (_sparse(_basis(n_control, degree, s, d)) for d in (0, 2))
            return J * (b2 @ coefficients) / T**2 + S * ca.cos(b0 @ coefficients)

        # mean square torque: Gauss-Legendre on every knot interval (weights sum to one)
        nodes, weights = np.polynomial.legendre.leggauss(quadrature_order)
        edges = np.linspace(0.0, 1.0, n_control - degree + 1)
        half = 0.5 * np.diff(edges)[:, None]
        s_q = (0.5 * (edges[1:] + edges[:-1])[:, None] + half * nodes).ravel()
        w_q = (half * weights).ravel()
        mean_square_torque = ca.dot(ca.DM(w_q), torque(s_q) ** 2)
        if self.rate_parameter or rate_weight > 0:
            b0, b1, b3 = (_sparse(_basis(n_control, degree, s_q, d)) for d in (0, 1, 3))
            rate = (
                J * (b3 @ coefficients) / T**3
                - S * ca.sin(b0 @ coefficients) * (b1 @ coefficients) / T
            )
            mean_square_torque = mean_square_torque + delta**2 * ca.dot(ca.DM(w_q), rate**2)
        if residual_weight == 0 and not zero_residual:
            loss = mean_square_torque / S**2
            self._finish(x, p, loss, ca.MX.zeros(1), None, tol, jit, ipopt_options, start)
            return
        if n_steps < 1:
            raise ValueError("n_steps (equal DOP853 steps of the frame) must be >= 1.")

        # the frame: DOP853 stages at t_n + C_i h, torque there precomputed from x
        stages = dop853.N_STAGES
        a, b, c = dop853.A[:stages, :stages], dop853.B, dop853.C[:stages]
        h = T / n_steps
        s_stage = ((np.arange(n_steps)[:, None] + c[None, :]) / n_steps).ravel()
        m_stage = ca.reshape(torque(s_stage), stages, n_steps)  # column n: step n's stages

        y = ca.SX.sym("y", 2)
        m = ca.SX.sym("m", stages)
        k_sym = ca.SX.sym("k")

        def rhs(state, torque_value):
            phi, phi_dot = state[0], state[1]
            acc = (-torque_value - w_frame * ca.cos(phi) - k_sym * (phi - phi_rest)) / J2
            return ca.vertcat(phi_dot, acc)

        slopes = []
        for i in range(stages):
            increment = sum((a[i, j] * slopes[j] for j in range(i) if a[i, j] != 0), ca.SX.zeros(2))
            slopes.append(rhs(y + h * increment, m[i]))
        y_next = y + h * sum(b[i] * slopes[i] for i in range(stages))
        step = ca.Function("dop853_step", [y, m, k_sym], [y_next])
        run = step.mapaccum("frame", n_steps)
        states = run(ca.DM([phi_rest, 0.0]), m_stage, ca.repmat(K, 1, n_steps))
        phi_end, phi_dot_end = states[0, -1], states[1, -1]
        residual_square = (phi_end - phi_eq_end) ** 2 + phi_dot_end**2 * J2 / K

        loss = mean_square_torque / S**2 + residual_weight * residual_square * K**2 / S**2
        terminal = None
        if zero_residual:  # (phi(T) - phi_eq) / d and phi'(T) / (omega d), d = S/K
            terminal = ca.vertcat(phi_end - phi_eq_end, phi_dot_end * ca.sqrt(J2 / K)) * K / S
        self._finish(x, p, loss, residual_square, terminal, tol, jit, ipopt_options, start)

    def _finish(self, x, p, loss, residual_square, terminal, tol, jit, ipopt_options, start):
        """Build the measures function and IPOPT's solver for the loss, subject to
        `terminal == 0` unless it is `None`."""
        import casadi as ca

        self._measures = ca.Function(
            "measures", [x, p], [loss, ca.sqrt(residual_square), ca.gradient(loss, x)]
        )
        options = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": tol,
            "ipopt.hessian_approximation": "exact",
            **{"ipopt." + k: v for k, v in (ipopt_options or {}).items()},
        }
        if jit:  # C code of the NLP's functions, compiled by the system's C compiler
            options.update(jit=True, compiler="shell", jit_options={"flags": ["-O2"]})
        nlp = {"x": x, "p": p, "f": loss}
        self._n_constraints = 0
        if terminal is not None:
            nlp["g"] = terminal
            self._n_constraints = terminal.shape[0]
        self._solver = ca.nlpsol("boom", "ipopt", nlp, options)
        self.build_seconds = time.perf_counter() - start

    def initial_free(self) -> np.ndarray:
        """The quintic rest-to-rest motion's free control points (jboom's starting point),
        by least squares on a fine grid."""
        s = np.linspace(0.0, 1.0, 20 * self.n_control + 1)
        profile = self.alpha_start + (self.alpha_end - self.alpha_start) * (
            10 * s**3 - 15 * s**4 + 6 * s**5
        )
        basis = _basis(self.n_control, self.degree, s, 0)
        coefficients = np.linalg.lstsq(basis, profile, rcond=None)[0]
        return coefficients[self.k : self.n_control - self.k]

    def solve(self, stiffness: float, x0=None, rate_weight: float | None = None) -> CasadiPoint:
        """Optimize at base stiffness `stiffness` (N/m) from the free control points `x0`
        (default: `initial_free()`), with the torque-rate weight `rate_weight` (s) where it is
        a parameter of the NLP (required there, refused otherwise)."""
        if self.rate_parameter != (rate_weight is not None):
            raise ValueError("give rate_weight exactly when the NLP was built with None.")
        x0 = self.initial_free() if x0 is None else np.asarray(x0)
        point_params = eqx.tree_at(lambda p: p.stiffness, self.params, np.float64(stiffness))
        K = stiffness * self.l2_squared
        parameters = [K, frame_equilibrium(point_params, self.alpha_end)]
        if self.rate_parameter:
            parameters.append(float(rate_weight))
        bounds = {"lbg": 0.0, "ubg": 0.0} if self._n_constraints else {}
        start = time.perf_counter()
        out = self._solver(x0=x0, p=parameters, **bounds)
        seconds = time.perf_counter() - start
        stats = self._solver.stats()
        x = np.asarray(out["x"]).ravel()
        loss, residual, _ = self._measures(x, parameters)
        loss, residual = float(loss), float(residual)
        return CasadiPoint(
            criterion=self.S * np.sqrt(loss),
            residual_amplitude=residual,
            coefficients=np.concatenate(
                [[self.alpha_start] * self.k, x, [self.alpha_end] * self.k]
            ),
            status=stats["return_status"],
            success=bool(stats["success"]),
            iterations=int(stats["iter_count"]),
            seconds=seconds,
        )

    def sweep(self, stiffness, rate_weight=None) -> list[CasadiPoint]:
        """Solve at every value of `stiffness` in order (with the matching value of
        `rate_weight` where it is a parameter of the NLP), each from the previous optimum."""
        points, x0 = [], None
        stiffness = np.asarray(stiffness, dtype=float)
        rates = [None] * stiffness.size if rate_weight is None else np.asarray(rate_weight)
        for c, delta in zip(stiffness, rates, strict=True):
            point = self.solve(float(c), x0, None if delta is None else float(delta))
            points.append(point)
            x0 = point.coefficients[self.k : self.n_control - self.k]
        return points
