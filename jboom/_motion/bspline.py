"""Clamped B-splines on the unit interval, written once for NumPy and JAX.

A spline of degree $p$ with $n$ control points $c_0, \\dots, c_{n-1}$ is
$s(x) = \\sum_i c_i N_{i,p}(x)$ on $x \\in [0, 1]$, with the clamped uniform knot vector
$(0^{p+1}, 1/K, \\dots, (K-1)/K, 1^{p+1})$, $K = n - p$ knot intervals. Clamping makes
$s(0) = c_0$, $s(1) = c_{n-1}$, and the first $k$ derivatives at an end depend only on the first
(last) $k + 1$ control points: fixing those makes end conditions exact by construction.

The derivative of a spline is a spline of degree $p - 1$ on the knots without their first and last
entry, with coefficients $d_i = p (c_{i+1} - c_i) / (t_{i+p+1} - t_{i+1})$; this module uses
that identity for every derivative.

The basis is computed by the Cox-de Boor recursion (The NURBS Book, algorithm A2.2). The same code
runs on NumPy arrays (to build constant design matrices once, at set-up) and on JAX arrays (to
evaluate at traced points inside `jit`, `vmap` and `grad`).
"""

from __future__ import annotations

import functools
import math

import jax.numpy as jnp
import numpy as np

__all__ = [
    "clamped_knots",
    "derivative_matrix",
    "design_matrix",
    "evaluate",
    "evaluate_piecewise",
    "evaluate_piecewise_derivatives",
    "gauss_legendre_nodes",
    "projection_matrix",
    "taylor_matrix",
]


@functools.cache
def _clamped_knots_cached(n_control: int, degree: int) -> np.ndarray:
    n_intervals = n_control - degree
    interior = np.arange(1, n_intervals) / n_intervals
    knots = np.concatenate([np.zeros(degree + 1), interior, np.ones(degree + 1)])
    knots.setflags(write=False)
    return knots


def clamped_knots(n_control: int, degree: int) -> np.ndarray:
    """The clamped uniform knot vector on [0, 1] (length `n_control + degree + 1`)."""
    if degree < 0 or n_control < degree + 1:
        raise ValueError(
            f"a clamped B-spline of degree {degree} needs at least {degree + 1} control points, "
            f"got n_control={n_control}"
        )
    return _clamped_knots_cached(int(n_control), int(degree))


def _basis_nonzero(x, knots: np.ndarray, degree: int, xp):
    """The `degree + 1` basis functions that are non-zero at each `x`, and their first index.

    **Returns:** `(first, values)` with `values[..., r] = N_{first + r, p}(x)`.
    """
    n_control = len(knots) - degree - 1
    knots_x = xp.asarray(knots)
    span = xp.searchsorted(knots_x, x, side="right") - 1
    span = xp.clip(span, degree, n_control - 1)
    values = [xp.ones_like(x)]
    left = [None]
    right = [None]
    for j in range(1, degree + 1):
        left.append(x - xp.take(knots_x, span + 1 - j))
        right.append(xp.take(knots_x, span + j) - x)
        saved = xp.zeros_like(x)
        new_values = []
        for r in range(j):
            temp = values[r] / (right[r + 1] + left[j - r])
            new_values.append(saved + right[r + 1] * temp)
            saved = left[j - r] * temp
        new_values.append(saved)
        values = new_values
    return span - degree, xp.stack(values, axis=-1)


def _difference_coefficients(coefficients, knots: np.ndarray, degree: int):
    """Coefficients and knots of the derivative spline (degree `degree - 1`)."""
    denominators = knots[degree + 1 : -1] - knots[1 : -degree - 1]
    d = degree * (coefficients[..., 1:] - coefficients[..., :-1]) / denominators
    return d, knots[1:-1]


def evaluate(coefficients, x, degree: int, derivative: int = 0):
    """Evaluate the clamped spline (or its `derivative`-th derivative) at `x` in [0, 1].

    **Arguments:**
    - `coefficients`: control points, shape `(..., n)` (a JAX array; batch axes broadcast
      against nothing, use `jax.vmap` for batches).
    - `x`: evaluation points, any shape, in [0, 1].
    - `degree`: spline degree $p$ (static).
    - `derivative`: order of the derivative (static, 0 to `degree`).

    **Returns:** an array of the shape of `x`.
    """
    coefficients = jnp.asarray(coefficients)
    n_control = coefficients.shape[-1]
    if not 0 <= derivative <= degree:
        raise ValueError(f"derivative must be in 0..{degree} for degree {degree}, got {derivative}")
    knots = clamped_knots(n_control, degree)
    c = coefficients
    p = degree
    for _ in range(derivative):
        c, knots = _difference_coefficients(c, knots, p)
        p -= 1
    x = jnp.asarray(x, dtype=c.dtype)
    first, values = _basis_nonzero(x, knots, p, jnp)
    idx = first[..., None] + jnp.arange(p + 1)
    return jnp.sum(values * jnp.take(c, idx), axis=-1)


def derivative_matrix(n_control: int, degree: int, derivative: int) -> np.ndarray:
    """Matrix $D$ with $D c$ the coefficients of the `derivative`-th derivative spline."""
    knots = clamped_knots(n_control, degree)
    d = np.eye(n_control)
    p = degree
    for _ in range(derivative):
        d, knots = _difference_coefficients(d, knots, p)
        p -= 1
    # _difference_coefficients acts on the last axis; the rows are to be derivative coefficients.
    return np.ascontiguousarray(d.T)


def design_matrix(x: np.ndarray, n_control: int, degree: int, derivative: int = 0) -> np.ndarray:
    """Dense NumPy matrix $B$ with $(B c)_q = s^{(k)}(x_q)$, built once at set-up time."""
    x = np.asarray(x, dtype=np.float64)
    knots = clamped_knots(n_control, degree)
    d = derivative_matrix(n_control, degree, derivative)
    p = degree - derivative
    first, values = _basis_nonzero(x, knots[derivative : len(knots) - derivative], p, np)
    basis = np.zeros((x.size, n_control - derivative))
    rows = np.arange(x.size)[:, None]
    basis[rows, first.reshape(-1)[:, None] + np.arange(p + 1)] = values.reshape(x.size, p + 1)
    return basis @ d


@functools.cache
def _projection_matrix_cached(n_from: int, n_to: int, degree: int) -> np.ndarray:
    x = np.linspace(0.0, 1.0, 8 * max(n_from, n_to) + 1)
    coarse = design_matrix(x, n_from, degree)
    fine = design_matrix(x, n_to, degree)
    matrix, *_ = np.linalg.lstsq(fine, coarse, rcond=None)
    matrix.setflags(write=False)
    return matrix


def projection_matrix(n_from: int, n_to: int, degree: int) -> np.ndarray:
    """Matrix $P$ (shape `(n_to, n_from)`) with $P c$ the control points of the spline with
    `n_to` control points nearest, in least squares on a grid eight times finer than either
    knot vector, to the spline of `c` with `n_from`. Where the knots of `n_from` are among
    those of `n_to` (e.g. `n_to - degree` a multiple of `n_from - degree`) the first space
    lies in the second and $P$ is exact knot insertion: the same curve, to round-off."""
    return _projection_matrix_cached(int(n_from), int(n_to), int(degree))


@functools.cache
def _taylor_matrix_cached(n_control: int, degree: int) -> np.ndarray:
    n_intervals = n_control - degree
    left = np.arange(n_intervals) / n_intervals
    rows = [
        design_matrix(left, n_control, degree, k) / math.factorial(k) for k in range(degree + 1)
    ]
    matrix = np.stack(rows, axis=1)
    matrix.setflags(write=False)
    return matrix


def taylor_matrix(n_control: int, degree: int) -> np.ndarray:
    """The spline's piecewise-polynomial (Taylor) form as a linear map of its control points.

    On knot interval $i$, $x \\in [x_i, x_{i+1})$ with $x_i = i/K$,
    $s(x) = \\sum_{k=0}^{p} a_{ik} (x - x_i)^k$, $a_{ik} = s^{(k)}(x_i^+)/k!$. Returns the
    constant array $A$ of shape `(K, p + 1, n)` with $a_{ik} = (A c)_{ik}$ (built once, cached).
    """
    clamped_knots(n_control, degree)  # validates
    return _taylor_matrix_cached(int(n_control), int(degree))


def evaluate_piecewise(taylor, x, derivative: int = 0):
    """Evaluate a spline in Taylor form at `x` in [0, 1] (JAX), equal to `evaluate` up to
    round-off.

    `taylor`: the coefficients $a_{ik}$, shape `(K, p + 1)` (`taylor_matrix(n, p) @ c`).
    The interval is found arithmetically, $i = \\min(\\lfloor K x\\rfloor, K - 1)$ (the knots
    are uniform; a point on a knot belongs to the interval on its right, as in `evaluate`), and
    the local polynomial and its derivatives by Horner's rule: a handful of operations against
    the Cox-de Boor recursion's $O(p^2)$, which keeps programs that evaluate
    the spline at every solver stage small (faster to compile and to run).
    """
    (value,) = evaluate_piecewise_derivatives(taylor, x, (derivative,))
    return value


def evaluate_piecewise_derivatives(taylor, x, derivatives: tuple[int, ...]):
    """Several derivatives of a spline in Taylor form at `x` (see `evaluate_piecewise`), with
    one interval search and one gather of the interval's coefficients for all of them (what an
    ODE solver's stage needs: e.g. $\\alpha$ and $\\ddot\\alpha$ for the torque, eq. 4).
    `taylor` may carry axes between the interval and the power, shape `(K, ..., p + 1)`: several
    splines on the same knots at once (e.g. every basis function), each value of shape `...`."""
    n_intervals, order = taylor.shape[0], taylor.shape[-1]
    for derivative in derivatives:
        if not 0 <= derivative < order:
            raise ValueError(f"derivative must be in 0..{order - 1}, got {derivative}")
    x = jnp.asarray(x, dtype=taylor.dtype)
    index = jnp.floor(x * n_intervals).astype(int)
    index = index + (x >= (index + 1) / n_intervals)  # x K may round below an exact knot
    index = jnp.clip(index, 0, n_intervals - 1)
    u = x - index / n_intervals
    a = taylor[index]  # in range after the clip
    values = []
    for derivative in derivatives:
        value = jnp.zeros_like(x)
        for k in range(order - 1, derivative - 1, -1):
            factor = math.factorial(k) // math.factorial(k - derivative)
            value = value * u + factor * a[..., k]
        values.append(value)
    return tuple(values)


@functools.cache
def _gauss_legendre_cached(n_intervals: int, order: int):
    nodes, weights = np.polynomial.legendre.leggauss(order)
    edges = np.linspace(0.0, 1.0, n_intervals + 1)
    half = 0.5 * np.diff(edges)
    mid = 0.5 * (edges[1:] + edges[:-1])
    x = (mid[:, None] + half[:, None] * nodes[None, :]).reshape(-1)
    w = (half[:, None] * weights[None, :]).reshape(-1)
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


def gauss_legendre_nodes(n_intervals: int, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre rule on [0, 1] with `order` points on each of `n_intervals`
    equal intervals (the spline's knot intervals, so the integrand is smooth on each).

    **Returns:** `(nodes, weights)`; the weights sum to one.
    """
    return _gauss_legendre_cached(int(n_intervals), int(order))
