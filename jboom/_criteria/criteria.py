"""Criteria of a motion in boom-angle mode: the RMS drive torque (eq. 5), the comprehensive
torque-rate criterion, and weighted sums of named, normalised terms.

**RMS torque** (eq. 5):
$$M_{ck} = \\Big[\\frac1T \\int_0^T M^2\\,dt\\Big]^{1/2},
\\qquad M = J\\ddot\\alpha + S\\cos\\alpha \\;\\text{(eq. 4)}.$$

**Comprehensive (torque-rate) criterion** (the paper's proposed follow-up):
$$C_\\delta = \\Big[\\frac1T \\int_0^T \\big(M^2 + \\delta^2 \\dot M^2\\big)\\,dt\\Big]^{1/2},
\\qquad \\dot M = J\\dddot\\alpha - S\\dot\\alpha\\sin\\alpha,\\quad \\delta \\ge 0 \\text{ (s)};$$
$\\delta = 0$ is eq. (5). Its Euler-Poisson equation is of sixth order (`jboom.reference.bvp`).
$\\dot M$ is continuous when the spline's degree is at least 4 (it is square-integrable for
degree 3, but the optimum is smooth and converges much faster at degree 5 or 6).

Both are evaluated by composite Gauss-Legendre quadrature on the spline's knot intervals, on
each of which $\\alpha$ is a polynomial, so the rule converges spectrally (8 points per interval
give round-off accuracy for the paper's cases).

**Weighted criteria** (`WeightedCriterion`): the loss is a weighted sum of squared terms, each
divided by a reference scale of its kind so that a weight of 1 means "as important as the
torque":

| term | value | scale |
|---|---|---|
| `torque` | $C_\\delta$ (N m; $\\delta$ = `rate_weight`) | $S$ |
| `torque_rate` | RMS $\\dot M$ (N m/s) | $S/T$ |
| `deflection` | RMS of $\\varphi - \\varphi_{eq}(\\alpha(t))$ over the move (rad) | $S/(c l_2^2)$ |
| `residual` | $A_{res}$ after the move (rad) | $S/(c l_2^2)$ |
| `peak_rod_force` | smooth maximum of $\\lvert F_1\\rvert$ (N) | $F_S$ |
| `rms_rod_force` | RMS $F_1$ (N) | $F_S$ |

$S/(c l_2^2)$ is the frame's static deflection under the holding torque of a horizontal boom;
$F_S = S\\sqrt{a_1^2 + a_2^2}/(a_1 a_2)$ is the rod force that holds $S$ at $\\psi = 90°$.
$$\\mathcal L = \\sum_i w_i\\,(v_i/s_i)^2, \\qquad \\text{criterion} = S\\sqrt{\\mathcal L}\\;\\text{(N m)},$$
so that `{"torque": 1}` is $C_\\delta$ itself, and any mix reads as an equivalent torque.
The frame terms come from one diffrax simulation of (2b) (`jboom.frame_measures`) that carries
only the running integrals the terms present need; their derivatives are the forward
sensitivities of that simulation over the spline's control points (one integration, no reverse
pass through the solver).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError, format_value
from .._model.dynamics import (
    boom_torque,
    residual_amplitude,
    residual_square,
    torque_rate,
)
from .._model.parameters import BoomParameters
from .._motion.trajectory import BoomMotion
from .._simulation.frame import SimulationSettings, check_frame_start, frame_measures
from .._validation import concrete_or_none

__all__ = [
    "TERMS",
    "RMSTorque",
    "TorqueRate",
    "WeightedCriterion",
    "criterion_terms",
    "mean_square_torque",
    "mean_square_torque_rate",
    "residual_amplitude",
    "torque_rate",
]

#: Named terms of a `WeightedCriterion`, with their units and whether they need a simulation.
TERMS = {
    "torque": ("N m", False),
    "torque_rate": ("N m/s", False),
    "deflection": ("rad", True),
    "residual": ("rad", True),
    "peak_rod_force": ("N", True),
    "rms_rod_force": ("N", True),
}


def mean_square_torque(params: BoomParameters, motion: BoomMotion, order: int = 8):
    """$\\frac1T\\int_0^T M^2\\,dt$ (N$^2$ m$^2$) by Gauss-Legendre quadrature of the spline."""
    _, weights, (alpha, _, alpha_ddot) = motion.on_quadrature(order, max_derivative=2)
    torque = boom_torque(params, alpha, alpha_ddot)
    return jnp.sum(weights * torque**2)


def mean_square_torque_rate(params: BoomParameters, motion: BoomMotion, order: int = 8):
    """$\\frac1T\\int_0^T \\dot M^2\\,dt$ (N$^2$ m$^2$/s$^2$) by the same quadrature."""
    _, weights, (alpha, alpha_dot, _, alpha_dddot) = motion.on_quadrature(order, max_derivative=3)
    return jnp.sum(weights * torque_rate(params, alpha, alpha_dot, alpha_dddot) ** 2)


def _nonnegative_array(name, value, hint=""):
    value = jnp.asarray(value, dtype=float)
    v = concrete_or_none(value)
    if v is not None and not (np.all(np.isfinite(v)) and np.all(v >= 0)):
        raise ParameterError(f"{name} must be finite and >= 0, got {format_value(v)}.{hint}")
    return value


class RMSTorque(eqx.Module):
    """The RMS drive torque (eq. 5), N m. `loss` is its square over $S^2$ (dimensionless, of
    order one), which is what the optimizer minimizes (same minimizer, better scaled)."""

    quadrature_order: int = eqx.field(static=True, default=8)

    needs_simulation = False

    def __call__(self, params: BoomParameters, motion: BoomMotion):
        return jnp.sqrt(mean_square_torque(params, motion, self.quadrature_order))

    def loss(self, params: BoomParameters, motion: BoomMotion):
        return mean_square_torque(params, motion, self.quadrature_order) / params.static_moment**2

    def from_loss(self, params: BoomParameters, loss):
        """The criterion (N m) from a value of `loss`."""
        return jnp.sqrt(loss) * params.static_moment


class TorqueRate(eqx.Module):
    """The comprehensive criterion $C_\\delta = [\\frac1T\\int (M^2 + \\delta^2\\dot M^2) dt]^{1/2}$
    (N m), with `rate_weight` $\\delta \\ge 0$ (s) an array field (batchable, differentiable).
    `loss` is $C_\\delta^2/S^2$. `TorqueRate(0.0)` is `RMSTorque()`."""

    rate_weight: jax.Array
    quadrature_order: int = eqx.field(static=True)

    needs_simulation = False

    def __init__(self, rate_weight=0.0, quadrature_order: int = 8):
        self.rate_weight = _nonnegative_array(
            "rate_weight delta (s)", rate_weight, " Use 0 for the RMS torque alone."
        )
        self.quadrature_order = quadrature_order

    def __call__(self, params: BoomParameters, motion: BoomMotion):
        return self.from_loss(params, self.loss(params, motion))

    def loss(self, params: BoomParameters, motion: BoomMotion):
        torque = mean_square_torque(params, motion, self.quadrature_order)
        rate = mean_square_torque_rate(params, motion, self.quadrature_order)
        return (torque + self.rate_weight**2 * rate) / params.static_moment**2

    def from_loss(self, params: BoomParameters, loss):
        """The criterion (N m) from a value of `loss`."""
        return jnp.sqrt(loss) * params.static_moment


def _scales(params: BoomParameters, duration):
    deflection = params.static_moment / params.frame_spring_stiffness
    a1, a2 = params.boom_mount, params.frame_mount
    force = params.static_moment * jnp.sqrt(a1**2 + a2**2) / (a1 * a2)
    return {
        "torque": params.static_moment,
        "torque_rate": params.static_moment / duration,
        "deflection": deflection,
        "residual": deflection,
        "peak_rod_force": force,
        "rms_rod_force": force,
    }


def _smooth_max_abs(values, sharpness):
    """$\\frac1\\beta\\log\\sum_i (e^{\\beta x_i} + e^{-\\beta x_i})$, with
    $\\max_i|x_i| \\le$ it $\\le \\max_i|x_i| + \\log(2N)/\\beta$."""
    return jax.nn.logsumexp(sharpness * jnp.concatenate([values, -values])) / sharpness


class WeightedCriterion(eqx.Module):
    """A weighted sum of named, normalised terms (see the module's docstring for the table).

    **Arguments:**
    - `weights`: mapping of term name (`jboom.TERMS`) to weight $w_i \\ge 0$. The weights are
      array leaves (batchable, differentiable); which terms are present is static.
    - `rate_weight`: $\\delta \\ge 0$ (s) inside the `torque` term, $C_\\delta$.
    - `frame_start`: the frame's start for the simulated terms (`"zero"` or `"equilibrium"`).
    - `simulation`: `SimulationSettings` of that simulation.
    - `n_grid`: points of the even time grid on which the smooth maximum of $|F_1|$ is taken.
    - `sharpness` $\\beta$: the smooth maximum is
      $F_S\\,\\frac1\\beta\\log\\sum_i (e^{\\beta F_1(t_i)/F_S} + e^{-\\beta F_1(t_i)/F_S})$, which
      lies between the grid maximum of $|F_1|$ and that plus $F_S\\log(2\\,$`n_grid`$)/\\beta$
      (e.g. $0.06 F_S$ for $\\beta = 100$, 201 points; less where $|F_1|$ has a single sharp
      peak it is at most that, never below the grid maximum).
    - `quadrature_order`: Gauss-Legendre points per knot interval for the torque terms.

    **Optimization:** with a simulated term in the loss, `solve_motion` uses preconditioned
    L-BFGS with the Hessian of `preconditioner_loss` (the torque terms, simulation-free): the
    gradient comes from one forward sensitivity integration, the Hessian would need a
    second-order one at every iterate.
    """

    weights: dict
    rate_weight: jax.Array
    frame_start: str = eqx.field(static=True)
    simulation: SimulationSettings = eqx.field(static=True)
    n_grid: int = eqx.field(static=True)
    sharpness: float = eqx.field(static=True)
    quadrature_order: int = eqx.field(static=True)

    def __init__(
        self,
        weights=None,
        rate_weight=0.0,
        *,
        frame_start: str = "zero",
        simulation: SimulationSettings = SimulationSettings(),
        n_grid: int = 201,
        sharpness: float = 100.0,
        quadrature_order: int = 8,
    ):
        weights = {"torque": 1.0} if weights is None else dict(weights)
        unknown = sorted(set(weights) - set(TERMS))
        if unknown or not weights:
            raise ParameterError(
                f"unknown criterion term(s) {unknown}; valid terms are {sorted(TERMS)}."
                if unknown
                else "a weighted criterion needs at least one term."
            )
        self.weights = {
            name: _nonnegative_array(f"weight of {name!r}", w) for name, w in weights.items()
        }
        self.rate_weight = _nonnegative_array("rate_weight delta (s)", rate_weight)
        check_frame_start(frame_start)
        if not (isinstance(n_grid, int) and n_grid >= 2):
            raise ParameterError(f"n_grid must be an integer >= 2, got {n_grid!r}.")
        if not sharpness > 0:
            raise ParameterError(f"sharpness must be positive, got {sharpness!r}.")
        self.frame_start = frame_start
        self.simulation = simulation
        self.n_grid = n_grid
        self.sharpness = float(sharpness)
        self.quadrature_order = quadrature_order

    @property
    def needs_simulation(self) -> bool:
        return any(TERMS[name][1] for name in self.weights)

    @property
    def simulated_terms(self) -> tuple[str, ...]:
        """The names of the terms present that need a simulation, sorted."""
        return tuple(sorted(name for name in self.weights if TERMS[name][1]))

    def _simulation_free_squares(self, params: BoomParameters, motion: BoomMotion) -> dict:
        scales = _scales(params, motion.duration)
        order = self.quadrature_order
        out = {}
        if "torque" in self.weights or "torque_rate" in self.weights:
            rate = mean_square_torque_rate(params, motion, order)
        if "torque" in self.weights:
            torque = mean_square_torque(params, motion, order) + self.rate_weight**2 * rate
            out["torque"] = torque / scales["torque"] ** 2
        if "torque_rate" in self.weights:
            out["torque_rate"] = rate / scales["torque_rate"] ** 2
        return out

    def simulation_free_loss(self, params: BoomParameters, motion: BoomMotion):
        """The weighted sum of the terms present that need no simulation (0 if none)."""
        squares = self._simulation_free_squares(params, motion)
        return sum((self.weights[name] * v for name, v in squares.items()), jnp.zeros(()))

    def normalised_squares(self, params: BoomParameters, motion: BoomMotion) -> dict:
        """$(v_i/s_i)^2$ for every term present (dimensionless)."""
        scales = _scales(params, motion.duration)
        out = self._simulation_free_squares(params, motion)
        if self.needs_simulation:
            integrals = {"deflection": "deflection", "rms_rod_force": "rod_force"}
            frame = frame_measures(
                params,
                motion,
                frame_start=self.frame_start,
                # the grid only where the smooth maximum needs it: fewer saved states
                n_grid=self.n_grid if "peak_rod_force" in self.weights else 2,
                settings=self.simulation,
                end_only=self.simulated_terms == ("residual",),
                integrals=tuple(v for k, v in integrals.items() if k in self.weights),
            )
            for name, value in (
                ("deflection", frame.mean_square_deflection),
                ("rms_rod_force", frame.mean_square_rod_force),
            ):
                if name in self.weights:
                    out[name] = value / scales[name] ** 2
            if "residual" in self.weights:
                square = residual_square(
                    params, motion(motion.duration), frame.phi_end, frame.phi_dot_end
                )
                out["residual"] = square / scales["residual"] ** 2
            if "peak_rod_force" in self.weights:
                force = frame.rod_force / scales["peak_rod_force"]
                out["peak_rod_force"] = _smooth_max_abs(force, self.sharpness) ** 2
            # A failed simulation makes the loss NaN: the optimizer reports DIVERGED.
            nan = jnp.where(frame.succeeded, 0.0, jnp.nan)
            out = {name: value + nan for name, value in out.items()}
        return out

    def terms(self, params: BoomParameters, motion: BoomMotion) -> dict:
        """Every term's value in its own unit (`TERMS`): N m, N m/s, rad, N."""
        scales = _scales(params, motion.duration)
        return {
            name: jnp.sqrt(value) * scales[name]
            for name, value in self.normalised_squares(params, motion).items()
        }

    def __call__(self, params: BoomParameters, motion: BoomMotion):
        """The criterion $S\\sqrt{\\mathcal L}$ (N m)."""
        return self.from_loss(params, self.loss(params, motion))

    def loss(self, params: BoomParameters, motion: BoomMotion):
        squares = self.normalised_squares(params, motion)
        return sum(self.weights[name] * squares[name] for name in squares)

    def preconditioner_loss(self, params: BoomParameters, motion: BoomMotion):
        """A simulation-free stand-in for `loss` whose Hessian preconditions L-BFGS: the torque
        terms with their weights, plus the RMS-torque loss weighted by the sum of the simulated
        terms' weights (their normalised values respond to the torque on the same scale: the
        deflection is, quasi-statically, the torque's deviation over $c l_2^2$)."""
        scales = _scales(params, motion.duration)
        rate = mean_square_torque_rate(params, motion, self.quadrature_order)
        torque = mean_square_torque(params, motion, self.quadrature_order)
        zero = jnp.zeros(())
        w_torque = self.weights.get("torque", zero)
        w_frame = sum((w for n, w in self.weights.items() if TERMS[n][1]), zero)
        loss = (w_torque + w_frame) * torque / scales["torque"] ** 2
        rate_weight = w_torque * self.rate_weight**2 / scales["torque"] ** 2
        rate_weight = (
            rate_weight + self.weights.get("torque_rate", zero) / scales["torque_rate"] ** 2
        )
        # Keep the preconditioner positive definite when only a rate term is weighted.
        loss = loss + rate_weight * rate
        return jnp.where(loss > 0, loss, torque / scales["torque"] ** 2)

    def from_loss(self, params: BoomParameters, loss):
        """The criterion (N m, an equivalent torque) from a value of `loss`."""
        return jnp.sqrt(loss) * params.static_moment


def criterion_terms(
    params: BoomParameters,
    motion: BoomMotion,
    *,
    rate_weight=0.0,
    frame_start: str = "zero",
    simulation: SimulationSettings = SimulationSettings(),
) -> dict:
    """Every term of `TERMS` for `motion` (each in its own unit), e.g. for a report."""
    criterion = WeightedCriterion(
        dict.fromkeys(TERMS, 1.0),
        rate_weight,
        frame_start=frame_start,
        simulation=simulation,
    )
    return criterion.terms(params, motion)
