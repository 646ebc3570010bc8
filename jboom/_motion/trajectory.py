"""The boom's motion $\\alpha(t)$ as a clamped B-spline in normalised time, with exact end
conditions.

With $s = t/T$ the motion is $\\alpha(t) = A(t/T)$, $A(s) = \\sum_i c_i N_{i,p}(s)$ on [0, 1], so
$\\alpha^{(k)}(t) = A^{(k)}(s)/T^k$. Working in normalised time makes the duration $T$ an
ordinary array (differentiable and batchable) while the knots stay fixed.

End conditions are exact by construction: for a clamped spline the first $k$ derivatives at an end
depend only on the first (last) $k + 1$ control points, so
- `"rest"` (eq. 9: $\\alpha = \\alpha_0, \\dot\\alpha = 0$ at $t=0$, $\\alpha = \\alpha_T, \\dot\\alpha = 0$
  at $t=T$) fixes $c_0 = c_1 = \\alpha_0$ and $c_{n-2} = c_{n-1} = \\alpha_T$;
- `"smooth"` also sets $\\ddot\\alpha = 0$ at both ends ($c_2 = \\alpha_0$, $c_{n-3} = \\alpha_T$), so
  the torque starts and ends at the static holding torque.
Only the remaining $n - 2k$ control points are free.

**Monotone motion** (`SplineSpace(..., monotone=True)`: no reverse motion). A B-spline's
derivative is the B-spline of degree $p - 1$ whose control points are
$p\\,(c_{i+1} - c_i)/(u_{i+p+1} - u_{i+1})$; by the convex-hull property, control points that
are monotone in the direction of the move make $\\alpha$ monotone, so it never passes
$\\alpha_T$ (or $\\alpha_0$). The condition is sufficient, not necessary: it is the exact
image of the parametrisation below, a slightly smaller set than all monotone splines, and the
gap closes as $n$ grows. With $\\Delta = \\alpha_T - \\alpha_0$ and the $m + 1$ increments
$d_j$ between consecutive control points from $c_{k-1} = \\alpha_0$ to $c_{n-k} = \\alpha_T$
($m = n - 2k$ free points), the monotone set is the scaled simplex $d_j\\,\\mathrm{sign}\\Delta \\ge 0$,
$\\sum_j d_j = \\Delta$. It is parametrised by $z \\in \\mathbb R^{m+1}$,
$$d_j = \\Delta\\,\\frac{z_j^2}{\\lVert z\\rVert^2},\\qquad c_{k+i} = \\alpha_0 + \\sum_{j \\le i} d_j,$$
whose image is exactly the simplex, including its faces ($z_j = 0$ gives $d_j = 0$, a flat
stretch at an end). At a constrained optimum with strict complementarity the multiplier
$\\mu_j > 0$ of an active $d_j \\ge 0$ becomes the curvature $2\\mu_j\\Delta/\\lVert z\\rVert^2 > 0$ in
$z_j$, so the minimum in $z$ is non-degenerate and Newton's method keeps its quadratic
convergence (no bounds, no active set). The loss is invariant under $z \\to \\lambda z$: the
optimizer adds $(\\lVert z\\rVert^2 - 1)^2$, which pins the scale without moving the minimizer.
Stationary points with some $z_j = 0$ and the wrong multiplier sign are saddles; starting
inside the simplex (every $d_j > 0$, see `free_part`) the descent method does not stop there.
"""

from __future__ import annotations

import dataclasses
import functools

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError, format_value
from .._validation import concrete_or_none, require
from . import bspline as _bspline

__all__ = ["BoomMotion", "Manoeuvre", "PiecewiseMotion", "SplineSpace", "END_CONDITIONS"]

#: Number of control points fixed at each end, per end condition.
END_CONDITIONS = {"rest": 2, "smooth": 3}


class Manoeuvre(eqx.Module):
    """What the motion must do: go from `alpha_start` to `alpha_end` (rad) in `duration` (s).

    Array fields, so a batch of manoeuvres can be vmapped. Checked at construction.
    """

    alpha_start: jnp.ndarray
    alpha_end: jnp.ndarray
    duration: jnp.ndarray

    def __init__(self, alpha_start=np.deg2rad(45.0), alpha_end=np.deg2rad(85.0), duration=1.0):
        self.alpha_start = jnp.asarray(alpha_start, dtype=float)
        self.alpha_end = jnp.asarray(alpha_end, dtype=float)
        self.duration = jnp.asarray(duration, dtype=float)

    def __check_init__(self):
        require("duration T (s)", self.duration, positive=True, fix="Give a positive duration.")
        require("alpha_start (rad)", self.alpha_start)
        require("alpha_end (rad)", self.alpha_end)
        a0, a1 = concrete_or_none(self.alpha_start), concrete_or_none(self.alpha_end)
        if a0 is not None and a1 is not None and np.any(a0 == a1):
            raise ParameterError(
                f"alpha_start and alpha_end are equal ({format_value(np.rad2deg(a0), 'deg')}): there is no "
                "motion to optimize. Give different start and end angles."
            )


@dataclasses.dataclass(frozen=True)
class SplineSpace:
    """The discretisation: a clamped B-spline of `degree` with `n_control` control points, its
    end conditions (`"rest"` or `"smooth"`) and the Gauss-Legendre order used on each knot
    interval for the criteria's integrals. Hashable: pass it as a static argument.
    """

    n_control: int = 20
    degree: int = 5
    ends: str = "rest"
    quadrature_order: int = 8
    monotone: bool = False

    def __post_init__(self):
        if not isinstance(self.monotone, bool):
            raise ParameterError(f"monotone must be True or False, got {self.monotone!r}.")
        if self.ends not in END_CONDITIONS:
            raise ParameterError(
                f"ends must be one of {sorted(END_CONDITIONS)}, got {self.ends!r}."
            )
        if not isinstance(self.degree, int) or self.degree < 3:
            raise ParameterError(
                f"spline degree must be an integer >= 3 (the torque needs a continuous "
                f"alpha''), got {self.degree!r}. The default, 5, is recommended."
            )
        if self.ends == "smooth" and self.degree < 4:
            raise ParameterError(f"'smooth' ends need degree >= 4, got degree={self.degree}.")
        minimum = max(self.degree + 1, 2 * self.n_fixed + 1)
        if not isinstance(self.n_control, int) or self.n_control < minimum:
            raise ParameterError(
                f"n_control={self.n_control!r} is too few control points for degree "
                f"{self.degree} with {self.ends!r} ends: need at least {minimum} "
                f"({self.n_fixed} are fixed at each end and at least one must be free)."
            )
        if not isinstance(self.quadrature_order, int) or self.quadrature_order < 2:
            raise ParameterError(
                f"quadrature_order must be an integer >= 2, got {self.quadrature_order!r}."
            )

    @property
    def n_fixed(self) -> int:
        """Control points fixed at each end by the end condition."""
        return END_CONDITIONS[self.ends]

    @property
    def n_free(self) -> int:
        """Length of the `free` vector the optimizer works on: the $n - 2k$ free control
        points, or the $n - 2k + 1$ increment parameters $z$ of a monotone space."""
        return self.n_interior + (1 if self.monotone else 0)

    @property
    def n_interior(self) -> int:
        """Control points not fixed by the end condition, $n - 2k$."""
        return self.n_control - 2 * self.n_fixed

    def interior_points(self, free, alpha_start, alpha_end):
        """The $n - 2k$ control points between the fixed ends, from `free` (for a monotone
        space, $c_{k+i} = \\alpha_0 + \\Delta\\sum_{j\\le i} z_j^2/\\lVert z\\rVert^2$)."""
        free = jnp.asarray(free)
        if not self.monotone:
            return free
        fractions = jnp.cumsum(free**2)[:-1] / jnp.sum(free**2)
        return alpha_start + (alpha_end - alpha_start) * fractions

    def scale_penalty(self, free):
        """$(\\lVert z\\rVert^2 - 1)^2$ for a monotone space (zero otherwise): added to the loss
        by the optimizer to remove the scale invariance of $z$; it does not move the
        minimizer."""
        if not self.monotone:
            return jnp.zeros((), dtype=jnp.asarray(free).dtype)
        return (jnp.sum(jnp.asarray(free) ** 2) - 1.0) ** 2

    @property
    def n_intervals(self) -> int:
        return self.n_control - self.degree

    def assemble(self, free, alpha_start, alpha_end):
        """Full control-point vector from the free ones, with the ends fixed exactly."""
        free = self.interior_points(free, alpha_start, alpha_end)
        start = jnp.broadcast_to(alpha_start, (self.n_fixed,)).astype(free.dtype)
        end = jnp.broadcast_to(alpha_end, (self.n_fixed,)).astype(free.dtype)
        return jnp.concatenate([start, free, end])

    def free_part(self, coefficients, *, interior_floor: float = 1e-3):
        """The `free` vector of a full control-point vector (the inverse of `assemble`).

        For a monotone space: $z_j = (d_j/\\Delta)^{1/2}$ of the increments, after each
        fraction $d_j/\\Delta$ is floored at `interior_floor`$/(m+1)$ and the fractions are
        renormalised, so the result lies strictly inside the simplex (a start on a face
        could not leave it: $\\partial d_j/\\partial z_j = 0$ at $z_j = 0$) and a
        non-monotone input is projected onto the monotone set. Exact for a strictly monotone
        input when `interior_floor` is 0."""
        coefficients = jnp.asarray(coefficients)
        k = self.n_fixed
        if not self.monotone:
            return coefficients[k : self.n_control - k]
        span = coefficients[-1] - coefficients[0]
        fractions = jnp.diff(coefficients[k - 1 : self.n_control - k + 1]) / span
        fractions = jnp.maximum(fractions, interior_floor / fractions.size)
        return jnp.sqrt(fractions / jnp.sum(fractions))

    def initial_coefficients(self, alpha_start, alpha_end):
        """Control points of the quintic rest-to-rest motion
        $\\alpha_0 + (\\alpha_T - \\alpha_0)(10 s^3 - 15 s^4 + 6 s^5)$ (exact for degree >= 5,
        a least-squares fit otherwise): the optimizer's default starting point."""
        unit = jnp.asarray(_unit_profile_coefficients(self))
        return alpha_start + (alpha_end - alpha_start) * unit

    def motion(self, free, manoeuvre: Manoeuvre) -> BoomMotion:
        coefficients = self.assemble(free, manoeuvre.alpha_start, manoeuvre.alpha_end)
        return BoomMotion(coefficients, manoeuvre.duration, self.degree)


@functools.cache
def _unit_profile_coefficients(space: SplineSpace) -> np.ndarray:
    s = np.linspace(0.0, 1.0, 20 * space.n_control + 1)
    profile = 10 * s**3 - 15 * s**4 + 6 * s**5
    basis = _bspline.design_matrix(s, space.n_control, space.degree)
    k = space.n_fixed
    fixed = np.zeros(space.n_control)
    fixed[-k:] = 1.0
    free_basis = basis[:, k:-k]
    rhs = profile - basis @ fixed
    free, *_ = np.linalg.lstsq(free_basis, rhs, rcond=None)
    coefficients = fixed.copy()
    coefficients[k:-k] = free
    coefficients.setflags(write=False)
    return coefficients


@functools.cache
def quadrature_matrices(n_control: int, degree: int, order: int, max_derivative: int = 3):
    """Composite Gauss-Legendre nodes $s_q$, weights $w_q$ (summing to one) and the design
    matrices $B^{(k)}_{qi} = N^{(k)}_{i,p}(s_q)$ for $k = 0..$`max_derivative`."""
    nodes, weights = _bspline.gauss_legendre_nodes(n_control - degree, order)
    matrices = tuple(
        _bspline.design_matrix(nodes, n_control, degree, k)
        for k in range(min(max_derivative, degree) + 1)
    )
    for m in matrices:
        m.setflags(write=False)
    return nodes, weights, matrices


class BoomMotion(eqx.Module):
    """A boom motion $\\alpha(t)$ on $[0, T]$: spline control points (rad) in normalised time
    and the duration $T$ (s). `degree` is static."""

    coefficients: jnp.ndarray
    duration: jnp.ndarray
    degree: int = eqx.field(static=True)

    @property
    def n_control(self) -> int:
        return self.coefficients.shape[-1]

    def __call__(self, t, derivative: int = 0):
        """$\\alpha^{(k)}(t)$ in rad/s$^k$ at times `t` (s) in $[0, T]$."""
        s = jnp.asarray(t) / self.duration
        value = _bspline.evaluate(self.coefficients, s, self.degree, derivative)
        return value / self.duration**derivative

    def piecewise(self) -> PiecewiseMotion:
        """The same motion in piecewise-polynomial form (`jboom._motion.bspline.taylor_matrix`):
        cheaper to evaluate at scattered times, e.g. at every stage of an ODE solver."""
        matrix = jnp.asarray(_bspline.taylor_matrix(self.n_control, self.degree))
        return PiecewiseMotion(matrix @ self.coefficients, self.duration)

    def on_quadrature(self, order: int = 8, max_derivative: int = 3):
        """Times $t_q$, weights $w_q$ with $\\sum_q w_q f(t_q) \\approx \\frac1T\\int_0^T f\\,dt$,
        and $[\\alpha, \\dot\\alpha, \\ddot\\alpha, \\dddot\\alpha]$ at $t_q$ (up to
        `max_derivative`). Exact for polynomials of degree $2\\,$`order`$-1$ on each knot
        interval."""
        nodes, weights, matrices = quadrature_matrices(
            self.n_control, self.degree, order, max_derivative
        )
        derivatives = [
            (jnp.asarray(b) @ self.coefficients) / self.duration**k for k, b in enumerate(matrices)
        ]
        return nodes * self.duration, jnp.asarray(weights), derivatives


class PiecewiseMotion(eqx.Module):
    """A `BoomMotion` in Taylor form: coefficients $a_{ik}$ (shape `(K, p + 1)`, normalised
    time) per knot interval and the duration $T$ (s). Built by `BoomMotion.piecewise`; call it
    like the motion itself."""

    taylor: jnp.ndarray
    duration: jnp.ndarray

    def __call__(self, t, derivative: int = 0):
        """$\\alpha^{(k)}(t)$ in rad/s$^k$ at times `t` (s) in $[0, T]$."""
        s = jnp.asarray(t) / self.duration
        return _bspline.evaluate_piecewise(self.taylor, s, derivative) / self.duration**derivative

    def derivatives(self, t, orders: tuple[int, ...]):
        """$(\\alpha^{(k)}(t))_{k \\in \\mathrm{orders}}$ (rad/s$^k$) with one interval
        search and one gather for all of them (e.g. `orders=(0, 2)` at every solver stage)."""
        s = jnp.asarray(t) / self.duration
        values = _bspline.evaluate_piecewise_derivatives(self.taylor, s, tuple(orders))
        return tuple(v / self.duration**k for v, k in zip(values, orders, strict=True))
