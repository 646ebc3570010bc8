"""The number of control points chosen from a tolerance: the spline's discretisation error,
estimated by a check solve on a refined spline, and the frame simulation's error, estimated
by a tighter twin of the simulation.

**Levels.** A level is the optimum in the spline space of $K$ knot intervals
($n = K + p$ control points, degree $p$). Its check level has $2K$ intervals: the knots of
the first are among those of the second, so the coarse space lies in the refined one, and the
refined solve starts from the coarse optimum itself (`jboom._motion.bspline.projection_matrix`,
exact knot insertion).

**The estimator.** Let $e_K$ be the error of a quantity at level $K$ (for the criterion,
$C_K - C^*$, relative) and $r = e_{2K}/e_K$ its reduction when the knot spacing halves. The
spaces are nested, so $C_{2K} \\le C_K$ and the difference $D = C_K - C_{2K} = (1 - r)\\,e_K$;
for a curve $x(t)$ (as a fraction of its peak) the triangle inequality gives
$(1 - r)\\,e_K \\le D = \\max_t |x_K - x_{2K}| \\le (1 + r)\\,e_K$. The reported estimate is
$E = $ `SAFETY`$\\,D$ with `SAFETY` = 1.5: whenever the error at least thirds when the knot
spacing halves ($r \\le 1/3$, an order of convergence of 1.6 or more),
$$e_K \\le E \\le 3\\,e_K,$$
an upper bound of the error within a factor of 3. A quintic spline converges much faster:
the RMS torque (stationary at its optimum) at order about 8 ($r \\approx 1/256$), the
torque-rate criterion about 6, the curves $\\alpha$, $M$, $\\varphi$, $F_1$ about 4. The
reported numbers are those of level $K$; the refined solve is the check.

**The rule.** Starting from `jboom._problems.problem.AUTO_START` control points (or the given
`n_control`), the check runs; while the criterion's estimate exceeds `rtol`, or a curve's
exceeds `curve_rtol`, the next level is predicted from the estimate and the order of
convergence ($K\\,(2E/\\tau)^{1/q}$ intervals, $q$ observed between the last two levels, or
at first the order the spline degree gives: $2(p + 1 - d)$ for a criterion in the $d$-th
derivative, whose spline approximation errs by $O(h^{p+1-d})$ and which, stationary at its
optimum, errs by the square of that; $p - 2$ for the curves, below what they show), and at
least $2K$ (then the check level becomes the next level, and one solve is new). The check
level may not exceed `max_n_control`: where the criterion cannot meet `rtol` below it, the
run fails (`OptimizationError`, with the best estimate); the curves are refined towards
`curve_rtol` where the predicted level fits below it, and their estimates are reported
either way. A given `n_control` is solved and checked, never changed.

**Simulation error.** Every level's simulations run as three lanes of one program on the same
grid: the coarse optimum (the reported simulation), the refined optimum, and the coarse
optimum again at a hundredth of the tolerances. The simulation error is `SAFETY` times
$\\max_t |\\varphi - \\varphi_{tight}|$ over the range of $\\varphi$ (a bound by the same
argument: Dopri8's error falls far more than threefold when its tolerances do a hundredfold);
above `rtol` the run is refused (`SimulationError`).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import OptimizationError, SimulationError
from .._motion import bspline as _bspline
from .._motion.trajectory import BoomMotion, SplineSpace
from .._simulation.frame import Simulation, SimulationSettings, simulate
from .._simulation.measures import measure

__all__ = [
    "CURVES",
    "SAFETY",
    "TIGHT",
    "TIGHTEST",
    "Check",
    "check_level",
    "compile_level",
    "criterion_error",
    "curve_errors",
    "embedded",
    "free_start",
    "next_intervals",
    "prior_orders",
    "refined_count",
    "refinement_failed",
    "simulate_level",
    "simulation_error",
    "simulation_failed",
    "simulation_settings",
]

#: The factor on the differences between a level and its check (the module's docstring).
SAFETY = 1.5
#: The tighter twin's tolerances, relative to the run's simulation.
TIGHT = 1e-2
#: The smallest Dopri8 relative tolerance the tighter twin is given (above round-off).
TIGHTEST = 1e-14
#: The curves whose discretisation errors are estimated: name -> `Simulation` field.
CURVES = {"alpha": "alpha", "torque": "torque", "phi": "phi", "rod_force": "rod_force"}


def refined_count(n_control: int, degree: int) -> int:
    """The control points of the check level: twice the knot intervals, $2(n - p) + p$."""
    return 2 * (n_control - degree) + degree


def simulation_settings(rtol: float, max_steps: int) -> SimulationSettings:
    """The run's frame simulation: diffrax's Dopri8 with relative tolerance `rtol`/100 and
    absolute tolerance `rtol`/$10^4$ rad (the default 1e-10 and 1e-12 at `rtol` = 1e-8)."""
    return SimulationSettings(
        solver="dopri8-diffrax", rtol=rtol * 1e-2, atol=rtol * 1e-4, max_steps=max_steps
    )


def embedded(motion: BoomMotion, n_control: int) -> BoomMotion:
    """`motion` as a spline with `n_control` control points (exact where its knots are
    among theirs), in NumPy."""
    coefficients = np.asarray(motion.coefficients)
    matrix = _bspline.projection_matrix(coefficients.size, n_control, motion.degree)
    return BoomMotion(jnp.asarray(matrix @ coefficients), motion.duration, motion.degree)


def free_start(space: SplineSpace, motion: BoomMotion):
    """The free vector of `space` nearest `motion` (a warm start), in NumPy where it can."""
    coefficients = np.asarray(embedded(motion, space.n_control).coefficients)
    if space.monotone:
        return space.free_part(coefficients)
    k = space.n_fixed
    return jnp.asarray(coefficients[k : space.n_control - k])


def _scales(settings: SimulationSettings) -> tuple[float, float, float]:
    """The tolerance factors of the three lanes: the run's twice, and the tighter twin's."""
    return 1.0, 1.0, max(TIGHT, TIGHTEST / settings.rtol)


def simulate_level(params, coarse: BoomMotion, fine: BoomMotion, frame_start, n_save, settings):
    """The simulations of a level and its check on `n_save` points: `(coarse, refined,
    tight, measures)`, in NumPy (`coarse` is the reported simulation, `tight` its twin at
    tighter tolerances, `measures` those of `coarse`). The three are runs of one program:
    the coarse motion is embedded in the refined spline space (exactly) and the tolerance
    factor is an argument."""
    lifted = embedded(coarse, fine.n_control)
    lanes = []
    for motion, scale in zip((lifted, fine, lifted), _scales(settings), strict=True):
        sim = simulate(
            params,
            motion,
            frame_start=frame_start,
            n_save=n_save,
            settings=settings,
            tolerance_scale=np.asarray(scale),
        )
        lanes.append(jax.tree.map(np.asarray, sim))
    measures = measure(params, coarse, lanes[0].t, lanes[0].phi, lanes[0].phi_dot)
    return (*lanes, jax.tree.map(np.asarray, measures))


def compile_level(params, manoeuvre, n_control: int, n_fine: int, degree: int, *args):
    """Run `simulate_level`'s programs once on stand-in motions (linear ramps of
    `n_control` and `n_fine` points, built in NumPy) only to get them compiled, e.g. in a
    thread while the optimizer compiles (`args`: `frame_start, n_save, settings`)."""

    def ramp(n):
        points = np.linspace(float(manoeuvre.alpha_start), float(manoeuvre.alpha_end), n)
        return BoomMotion(jnp.asarray(points), manoeuvre.duration, degree)

    simulate_level(params, ramp(n_control), ramp(n_fine), *args)


def curve_errors(coarse: Simulation, fine: Simulation) -> dict[str, float]:
    """`SAFETY` times $\\max_t|x_K - x_{2K}|$ over the peak $\\max_t|x_{2K}|$ of each curve of
    `CURVES` (NumPy simulations on one grid)."""
    errors = {}
    for name, field in CURVES.items():
        a, b = np.asarray(getattr(coarse, field)), np.asarray(getattr(fine, field))
        peak = np.max(np.abs(b))
        errors[name] = float(SAFETY * np.max(np.abs(a - b)) / peak) if peak > 0 else 0.0
    return errors


def simulation_error(run: Simulation, tight: Simulation) -> float:
    """`SAFETY` times $\\max_t|\\varphi - \\varphi_{tight}|$ over the range of
    $\\varphi_{tight}$."""
    phi, reference = np.asarray(run.phi), np.asarray(tight.phi)
    span = np.ptp(reference)
    return float(SAFETY * np.max(np.abs(phi - reference)) / span) if span > 0 else 0.0


def criterion_error(coarse: float, fine: float) -> float:
    """`SAFETY` times $|C_K - C_{2K}|/|C_{2K}|$."""
    return float(SAFETY * abs(coarse - fine) / abs(fine)) if fine != 0 else 0.0


@dataclasses.dataclass(frozen=True)
class Check:
    """A level and its check: the level's control points `n_control`, the check's
    `check_n_control`, the estimated relative error of the criterion (`criterion`), of each
    curve (`curves`) and of the simulation (`simulation`)."""

    n_control: int
    check_n_control: int
    criterion: float
    curves: dict
    simulation: float

    def meets(self, rtol: float, curve_rtol: float) -> tuple[bool, bool]:
        """Whether the criterion meets `rtol`, and whether every curve meets `curve_rtol`."""
        return self.criterion <= rtol, max(self.curves.values()) <= curve_rtol


def check_level(coarse_result, fine_result, sims) -> Check:
    """The `Check` of two solves (`OptimizationResult`s) and their `simulate_level` lanes."""
    coarse, fine, tight = sims[:3]
    return Check(
        n_control=int(coarse_result.motion.n_control),
        check_n_control=int(fine_result.motion.n_control),
        criterion=criterion_error(float(coarse_result.criterion), float(fine_result.criterion)),
        curves=curve_errors(coarse, fine),
        simulation=simulation_error(coarse, tight),
    )


def _order(previous: tuple[int, float] | None, intervals: int, error: float, prior: float):
    """The observed order between the last two levels, or `prior` (clipped to [1, 12])."""
    if previous is None or previous[1] <= error or error <= 0:
        return prior
    return float(np.clip(math.log(previous[1] / error) / math.log(intervals / previous[0]), 1, 12))


def next_intervals(
    intervals: int,
    errors: dict[str, tuple[float, float, float]],
    previous: dict[str, tuple[int, float]] | None,
) -> int:
    """The knot intervals of the next level: for each quantity above its tolerance
    (`errors`: name -> (estimate, tolerance, prior order)), $K\\,(2E/\\tau)^{1/q}$ with the
    observed order $q$ (`previous`: name -> (intervals, estimate) of the last level), and at
    least $2K$."""
    wanted = 2 * intervals
    for name, (error, tolerance, prior) in errors.items():
        if error <= tolerance:
            continue
        last = previous.get(name) if previous else None
        q = _order(last, intervals, error, prior)
        wanted = max(wanted, math.ceil(intervals * (2 * error / tolerance) ** (1 / q)))
    return wanted


def prior_orders(degree: int, rate: bool) -> tuple[float, float]:
    """The orders of convergence assumed before two levels are known: $2(p + 1 - d)$ for a
    criterion in the $d$-th derivative ($d = 3$ with a torque-rate term, else 2), $p - 2$ for
    the curves (at least 1)."""
    d = 3 if rate else 2
    return max(2.0 * (degree + 1 - d), 1.0), max(degree - 2.0, 1.0)


def refinement_failed(
    check: Check, rtol: float, max_n_control: int, advice: str = ""
) -> OptimizationError:
    """The error of a criterion that does not meet `rtol` below `max_n_control`; `advice`
    (a sentence or nothing) comes before the generic fix."""
    return OptimizationError(
        f"the criterion's discretisation error estimate is {check.criterion:.2g} with "
        f"n_control = {check.n_control} (checked with {check.check_n_control}), above rtol = "
        f"{rtol:g}, and a finer check would exceed max_n_control = {max_n_control}: the "
        f"result is not as accurate as asked. {advice}{' ' if advice else ''}Raise "
        "--max-n-control or loosen --rtol (docs/accuracy.md); nothing was written."
    )


def simulation_failed(check: Check, rtol: float) -> SimulationError:
    """The error of a simulation whose error estimate exceeds `rtol`."""
    return SimulationError(
        f"the frame simulation's error estimate is {check.simulation:.2g} of phi's range, "
        f"above rtol = {rtol:g} (a twin at {TIGHT:g} of its tolerances disagrees): the "
        "frame's response is not resolved to the tolerance. Loosen --rtol, or soften the "
        "base (--stiffness)."
    )
