"""The frame's end state in boom mode by variation of constants (Duhamel's integral), with
Picard iteration on the frame's gravity term: no time stepping.

In boom mode the torque $M(t)$ (eq. 4) is known before the frame moves, and (2b) is a linear
oscillator but for the gravity term $w\\cos\\varphi$ ($w = m_2 g\\,\\mathrm{arm}$). With
$\\theta = \\varphi - \\varphi_0$, $\\omega^2 = c l_2^2/J_2$,

$$\\ddot\\theta + \\omega^2\\theta = g(t) := -\\frac{M(t) + w\\cos(\\varphi_0 + \\theta(t))}{J_2},$$

whose solution from $(\\theta_0, \\dot\\theta_0)$ is

$$\\theta(t) = u(t)\\cos\\omega t + v(t)\\sin\\omega t, \\qquad
\\dot\\theta(t)/\\omega = -u(t)\\sin\\omega t + v(t)\\cos\\omega t,$$
$$u(t) = \\theta_0 - \\frac1\\omega\\int_0^t \\sin(\\omega s)\\,g(s)\\,ds, \\qquad
v(t) = \\frac{\\dot\\theta_0}{\\omega} + \\frac1\\omega\\int_0^t \\cos(\\omega s)\\,g(s)\\,ds .$$

$g$ depends on $\\theta$ only through $w\\cos\\varphi$, whose slope $w\\sin\\varphi$ is small
against the spring's $c l_2^2$ (for the paper's values $w|\\sin\\varphi|/(c l_2^2) \\approx 2\\cdot
10^{-5}$). The map $\\theta \\mapsto$ (the right-hand side above) is therefore a strong
contraction: the error of the Picard iterate $\\theta^{(i)}$ shrinks by about
$\\omega T\\, w\\max|\\sin\\varphi|/(c l_2^2)$ per iteration and by $1/i!$ overall (a Volterra
operator), e.g. $3.6\\cdot10^{-3}$ per iteration at T = 1 s for the paper's values.

The integrals are taken on Gauss-Legendre panels that subdivide every knot interval of the
spline (where $M$ is smooth; it is only $C^2$ across knots): each panel's total by its Gauss
rule (exact for polynomials of degree $2p-1$), the running integral at its nodes by the
Legendre interpolant's integration matrix (degree $p-1$), and the panels chained by a
cumulative sum. Every operation is vectorised over all nodes: a few dozen array operations per
iteration, where a time-stepping solver runs a dozen per step over hundreds of steps (what
makes the frame's simulation the cost of an optimization on a CPU, docs/performance.md). The
end state is differentiable in forward and reverse mode (plain array code, a fixed number of
iterations).

Panel size: `panels_for(fixed_steps, n_intervals)` makes every panel at most five of the equal
steps that `jboom.fixed_steps_for` would take (a quarter of a frame period at its default 20
steps per period), with 8 nodes each. The end state needs only the panels' Gauss totals,
exact to degree 15, whose error on a quarter period is of order
$(\\pi/4)^{16}/16! \\approx 10^{-15}$. The running integrals at the nodes (degree 7,
$(\\pi/4)^{8}/8! \\approx 4\\cdot10^{-6}$ relative) enter only through the small gravity term
$w\\cos\\varphi$. 8 nodes agree with 16 to 6e-13 static deflections (T up to 5 s),
and the end state with scipy's DOP853 at rtol 1e-13 to 1.2e-11 (tests/test_duhamel.py).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._model.dynamics import boom_torque
from .._model.parameters import BoomParameters
from .._motion.trajectory import BoomMotion

__all__ = [
    "DEFAULT_PICARD_ITERATIONS",
    "DUHAMEL_NODES",
    "MAX_PICARD_ITERATIONS",
    "frame_end_duhamel",
    "panels_for",
    "picard_iterations_for",
]

#: Gauss-Legendre nodes per panel.
DUHAMEL_NODES = 8
#: Equal solver steps (of `fixed_steps_for`) per panel at most: a quarter of a frame period at
#: 20 steps per period.
_STEPS_PER_PANEL = 5
#: Most panels for which the running sum over panels is a matrix product.
_MATRIX_CUMSUM_LIMIT = 1024


#: Picard iterations where nothing sizes them (`SimulationSettings.picard_iterations`).
DEFAULT_PICARD_ITERATIONS = 8
#: Most Picard iterations `picard_iterations_for` asks for.
MAX_PICARD_ITERATIONS = 40


def picard_iterations_for(params: BoomParameters, duration, tolerance: float = 1e-13) -> int:
    """Picard iterations that make the bound $q^n/n!$ on the iteration's relative error at
    most `tolerance` (concrete values; the largest over a batch), with the contraction
    estimate $q = \\omega T\\, w \\sin\\varphi_{max}/(c l_2^2)$ and
    $\\varphi_{max} = |\\varphi_0| + 2(S + w)/(c l_2^2)$ (twice the static deflection under
    the largest torque: the frame's dynamic overshoot), capped at $\\pi/2$. At least 4;
    `MAX_PICARD_ITERATIONS + 1` where even that many would not do (a base too soft for the
    method: use a time-stepping solver). Conservative: the paper's case gets 5, where 3
    reach round-off (tests/test_duhamel.py)."""
    p = jax.tree.map(np.asarray, params)
    stiffness, inertia = p.frame_spring_stiffness, p.frame_inertia
    gravity = np.abs(p.frame_gravity_moment)
    angle = np.abs(p.frame_rest_angle) + 2 * (np.abs(p.static_moment) + gravity) / stiffness
    omega = np.sqrt(stiffness / inertia)
    q = float(
        np.max(
            omega * np.max(duration) * gravity * np.sin(np.minimum(angle, np.pi / 2)) / stiffness
        )
    )
    bound = 1.0
    for n in range(1, MAX_PICARD_ITERATIONS + 1):
        bound *= q / n
        if n >= 4 and bound <= tolerance:
            return n
    return MAX_PICARD_ITERATIONS + 1


def panels_for(fixed_steps: int, n_intervals: int) -> int:
    """Panels per knot interval so that the `n_intervals` knot intervals hold at least
    `fixed_steps / 5` panels in all (static integers)."""
    total = -(-fixed_steps // _STEPS_PER_PANEL)
    return max(1, -(-total // n_intervals))


@functools.cache
def _panel_rule(n_nodes: int):
    """Gauss-Legendre nodes $x_j$ and weights $w_j$ on $[-1, 1]$ and the integration matrix
    $S_{jl} = \\int_{-1}^{x_j} \\ell_l(\\xi)\\,d\\xi$ of the Lagrange basis $\\ell_l$ on those
    nodes (from the Legendre polynomials: $S = Q V^{-1}$, $V_{jk} = P_k(x_j)$,
    $Q_{jk} = \\int_{-1}^{x_j} P_k$)."""
    legendre = np.polynomial.legendre
    x, w = legendre.leggauss(n_nodes)
    vandermonde = legendre.legvander(x, n_nodes - 1)
    integrals = np.empty((n_nodes, n_nodes))
    for k in range(n_nodes):
        unit = np.zeros(n_nodes)
        unit[k] = 1.0
        integrals[:, k] = legendre.legval(x, legendre.legint(unit, lbnd=-1.0))
    matrix = np.linalg.solve(vandermonde.T, integrals.T).T
    for array in (x, w, matrix):
        array.setflags(write=False)
    return x, w, matrix


@functools.cache
def _strictly_upper(size: int) -> np.ndarray:
    """$U_{ij} = 1$ for $i < j$: `totals @ U` sums the panels before each one, a cumulative
    sum as one small matrix product (XLA's `cumsum` is a reduce-window on a CPU; `cumsum`
    is used beyond `_MATRIX_CUMSUM_LIMIT` panels, where the matrix would grow large)."""
    upper = np.triu(np.ones((size, size)), 1)
    upper.setflags(write=False)
    return upper


@functools.cache
def _panel_nodes(n_intervals: int, panels_per_interval: int, n_nodes: int) -> np.ndarray:
    """Normalised times $s \\in (0, 1)$ of every panel's nodes, shape `(panels, n_nodes)`."""
    x, _, _ = _panel_rule(n_nodes)
    panels = n_intervals * panels_per_interval
    centres = (np.arange(panels) + 0.5) / panels
    nodes = centres[:, None] + x[None, :] / (2 * panels)
    nodes.setflags(write=False)
    return nodes


def frame_end_duhamel(
    params: BoomParameters,
    motion: BoomMotion,
    phi_start,
    panels_per_interval: int,
    iterations: int = DEFAULT_PICARD_ITERATIONS,
    tolerance: float = 1e-12,
):
    """$(\\varphi(T), \\dot\\varphi(T))$ of (2b) driven by the torque of `motion`, from rest
    at $\\varphi(0) =$ `phi_start`, and whether the Picard iteration converged (its last
    increment at most `tolerance` times the frame's static deflection $S/(c l_2^2)$).

    `panels_per_interval` (static): Gauss panels per knot interval (`panels_for`);
    `iterations` (static): Picard iterations. See the module's docstring for the method.
    """
    n_intervals = motion.n_control - motion.degree
    x, weights, integration = _panel_rule(DUHAMEL_NODES)
    s = _panel_nodes(n_intervals, panels_per_interval, DUHAMEL_NODES)
    duration = motion.duration
    curve = motion.piecewise()
    alpha, alpha_ddot = curve.derivatives(jnp.asarray(s) * duration, (0, 2))
    torque = boom_torque(params, alpha, alpha_ddot)

    stiffness = params.frame_spring_stiffness
    inertia = params.frame_inertia
    gravity = params.frame_gravity_moment
    phi0 = params.frame_rest_angle
    omega = jnp.sqrt(stiffness / inertia)
    half_width = 0.5 * duration / s.shape[0]
    cos_t, sin_t = jnp.cos(omega * s * duration), jnp.sin(omega * s * duration)
    theta0 = phi_start - phi0
    integration = jnp.asarray(integration)
    weights = jnp.asarray(weights)

    phase = jnp.stack([cos_t, sin_t])  # (2, panels, nodes)

    def coordinates(theta):
        """$(u, v)$ at every node and at T for the forcing of the iterate `theta`: the running
        integrals of $g\\cos\\omega s$ and $g\\sin\\omega s$ by each panel's integration
        matrix, chained by the panels' Gauss totals."""
        g = -(torque + gravity * jnp.cos(phi0 + theta)) / inertia
        f = phase * g
        panels, nodes = f.shape[1:]
        partial = (f.reshape(-1, nodes) @ integration.T).reshape(f.shape)
        totals = half_width * (f @ weights)  # (2, panels)
        if panels <= _MATRIX_CUMSUM_LIMIT:  # sum over the earlier panels
            before = totals @ jnp.asarray(_strictly_upper(panels))
        else:
            before = jnp.cumsum(totals, axis=1) - totals
        running = before[..., None] + half_width * partial
        end = jnp.sum(totals, axis=1)
        return (theta0 - running[1] / omega, running[0] / omega), (
            theta0 - end[1] / omega,
            end[0] / omega,
        )

    def picard(_, state):
        theta, _ = state
        (u, v), _ = coordinates(theta)
        new = u * cos_t + v * sin_t
        return new, jnp.max(jnp.abs(new - theta))

    theta_start = jnp.zeros_like(torque) + theta0
    theta, increment = jax.lax.fori_loop(
        0, iterations, picard, (theta_start, jnp.zeros_like(theta0) + jnp.inf)
    )
    _, (u_end, v_end) = coordinates(theta)
    angle = omega * duration
    theta_end = u_end * jnp.cos(angle) + v_end * jnp.sin(angle)
    rate_end = omega * (-u_end * jnp.sin(angle) + v_end * jnp.cos(angle))
    deflection = params.static_moment / stiffness
    converged = jax.lax.stop_gradient(increment) <= tolerance * deflection
    return phi0 + theta_end, rate_end, converged
