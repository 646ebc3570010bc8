"""Robust motion: one motion for a range of base stiffness, and the open-loop response of a
given motion at stiffness values off its design point.

The paper's optimum is computed for one stiffness $c_0$; its conclusion names the open question
of a base whose stiffness is not known exactly. `RobustCriterion` wraps a stiffness-dependent
criterion (e.g. a `WeightedCriterion` with a frame term) and evaluates its loss $\\mathcal L_k$
at every value $c_k$ of a stiffness sample, vmapped inside the loss, so that one optimization
(`jboom.solve_motion`, L-BFGS through the simulation) minimizes

- `aggregate="mean"`: $\\bar{\\mathcal L} = \\sum_k p_k \\mathcal L_k$ (weights $p_k \\ge 0$,
  summing to one; equal by default), the mean square of the equivalent torque
  $S\\sqrt{\\mathcal L_k}$ over the sample;
- `aggregate="worst"`: a smooth maximum, the $\\beta$-norm
  $\\mathcal L_\\beta = \\big(\\sum_k \\mathcal L_k^\\beta\\big)^{1/\\beta}$ (computed as
  $\\exp(\\frac1\\beta \\log\\sum_k e^{\\beta\\log\\mathcal L_k})$), with
  $\\max_k \\mathcal L_k \\le \\mathcal L_\\beta \\le K^{1/\\beta}\\max_k \\mathcal L_k$ for $K$
  sample points (a relative overestimate of at most $\\log K/\\beta$ for large $\\beta$; 0.8 % for
  $K = 5$, $\\beta = 200$). It is scale-free (the losses are positive), smooth, and close to
  the worst case only for large $\\beta$: lanes whose losses differ by less than about
  $1/\\beta$ relative are blended. The sample weights $p_k$ are not used here.

In boom-angle mode the RMS torque does not depend on $c$; only the frame terms do, so the
robust motion trades torque for the frame's response over the whole sample.

`open_loop_response` executes one motion $\\alpha(t)$ (boom mode: the drive imposes the same
$\\alpha(t)$ whatever the real stiffness) on a set of stiffness values, vmapped, and reports the
frame's response at each.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError, format_value
from .._model.parameters import BoomParameters
from .._motion.trajectory import BoomMotion
from .._simulation.frame import FRAME_STARTS, SimulationSettings, fixed_steps_for, simulate
from .._simulation.measures import measure, save_points_for

__all__ = ["AGGREGATES", "OpenLoopResponse", "RobustCriterion", "open_loop_response"]

AGGREGATES = ("mean", "worst")


def with_stiffness(params: BoomParameters, stiffness) -> BoomParameters:
    """`params` with its stiffness $c$ (N/m) replaced (no checks: works under `vmap`)."""
    return eqx.tree_at(lambda p: p.stiffness, params, jnp.asarray(stiffness, dtype=float))


class RobustCriterion(eqx.Module):
    """The mean or (smooth) worst case of `base` over a stiffness sample (see the module's
    docstring).

    **Arguments:**
    - `base`: a criterion with `loss(params, motion)` and `from_loss(params, loss)` (e.g.
      `WeightedCriterion`); its loss is evaluated with `params.stiffness` replaced by each
      sample value.
    - `stiffness`: the sample $c_k$ (N/m), a 1-D array of positive values.
    - `aggregate`: `"mean"` or `"worst"`.
    - `probability`: weights $p_k$ of the mean (default equal); normalised to sum to one.
    - `sharpness`: $\\beta$ of the smooth maximum (`"worst"`).

    `stiffness` and `probability` are array leaves (differentiable); `params.stiffness` itself
    is ignored by the loss. `from_loss` is the base's (an equivalent torque, N m).
    """

    base: eqx.Module
    stiffness: jax.Array
    probability: jax.Array
    aggregate: str = eqx.field(static=True)
    sharpness: float = eqx.field(static=True)

    def __init__(self, base, stiffness, aggregate="mean", probability=None, sharpness=200.0):
        stiffness = jnp.asarray(stiffness, dtype=float)
        concrete = np.asarray(stiffness) if not isinstance(stiffness, jax.core.Tracer) else None
        if stiffness.ndim != 1 or stiffness.shape[0] < 1:
            raise ParameterError(
                f"the stiffness sample must be a non-empty 1-D array, got shape {stiffness.shape}."
            )
        if concrete is not None and not np.all(np.isfinite(concrete) & (concrete > 0)):
            raise ParameterError(
                "every stiffness of the sample must be finite and positive, got "
                f"{format_value(concrete, 'N/m')}."
            )
        if aggregate not in AGGREGATES:
            raise ParameterError(f"aggregate must be one of {AGGREGATES}, got {aggregate!r}.")
        if not sharpness > 0:
            raise ParameterError(f"sharpness must be positive, got {sharpness!r}.")
        if probability is None:
            probability = jnp.ones_like(stiffness)
        probability = jnp.asarray(probability, dtype=float)
        if probability.shape != stiffness.shape:
            raise ParameterError(
                f"probability has shape {probability.shape}, the stiffness sample "
                f"{stiffness.shape}."
            )
        p = np.asarray(probability) if not isinstance(probability, jax.core.Tracer) else None
        if p is not None and not (np.all(np.isfinite(p) & (p >= 0)) and p.sum() > 0):
            raise ParameterError(
                f"probability must be finite, >= 0 and not all 0, got {format_value(p)}."
            )
        self.base = base
        self.stiffness = stiffness
        self.probability = probability / jnp.sum(probability)
        self.aggregate = aggregate
        self.sharpness = float(sharpness)

    @property
    def needs_simulation(self) -> bool:
        return bool(getattr(self.base, "needs_simulation", False))

    def sample_losses(self, params: BoomParameters, motion: BoomMotion):
        """$\\mathcal L_k$, the base's loss at every sample stiffness (vmapped), shape (K,)."""
        return jax.vmap(lambda c: self.base.loss(with_stiffness(params, c), motion))(self.stiffness)

    def aggregate_losses(self, losses):
        """The mean or the smooth maximum of `losses` (shape (K,))."""
        if self.aggregate == "mean":
            return jnp.sum(self.probability * losses)
        beta = self.sharpness
        return jnp.exp(jax.nn.logsumexp(beta * jnp.log(losses)) / beta)

    def loss(self, params: BoomParameters, motion: BoomMotion):
        return self.aggregate_losses(self.sample_losses(params, motion))

    def preconditioner_loss(self, params: BoomParameters, motion: BoomMotion):
        """The sample mean of the base's simulation-free `preconditioner_loss` (its loss where
        it has none), for the L-BFGS preconditioner of `solve_motion`."""
        base = getattr(self.base, "preconditioner_loss", self.base.loss)
        values = jax.vmap(lambda c: base(with_stiffness(params, c), motion))(self.stiffness)
        return jnp.sum(self.probability * values)

    def __call__(self, params: BoomParameters, motion: BoomMotion):
        return self.from_loss(params, self.loss(params, motion))

    def from_loss(self, params: BoomParameters, loss):
        return self.base.from_loss(params, loss)


class OpenLoopResponse(eqx.Module):
    """The frame's response to one motion at each stiffness of a set (leading axis: the set),
    from `jboom.measure` (extremes of the continuous solution).

    - `stiffness` (N/m); `rms_torque` (N m; boom mode: the same for every stiffness);
    - `deflection_max`: $\\max_t|\\varphi - \\varphi_{eq}(\\alpha(t))|$ (rad);
    - `deflection_rms`: RMS of $\\varphi - \\varphi_{eq}(\\alpha(t))$ over $[0, T]$ (rad);
    - `residual_amplitude`: $A_{res}$ after the move (rad);
    - `peak_rod_force`: $\\max_t|F_1|$ (N); `rms_rod_force` (N);
    - `phi_min` (rad): the lowest frame angle; `psi_min`, `psi_max` (rad);
    - `criterion`: the given criterion's value at each stiffness (NaN if none was given);
    - `succeeded`: both integrations succeeded.
    """

    stiffness: jax.Array
    rms_torque: jax.Array
    deflection_max: jax.Array
    deflection_rms: jax.Array
    residual_amplitude: jax.Array
    peak_rod_force: jax.Array
    rms_rod_force: jax.Array
    phi_min: jax.Array
    psi_min: jax.Array
    psi_max: jax.Array
    criterion: jax.Array
    succeeded: jax.Array


@eqx.filter_jit
def _open_loop(params, motion, stiffness, criterion, frame_start, n_save, settings):
    def one(c):
        p = with_stiffness(params, c)
        sim = simulate(p, motion, frame_start=frame_start, n_save=n_save, settings=settings)
        m = measure(p, motion, sim.t, sim.phi, sim.phi_dot)
        value = jnp.nan if criterion is None else criterion(p, motion)
        return OpenLoopResponse(
            stiffness=c,
            rms_torque=m.rms_torque,
            deflection_max=m.deflection_max,
            deflection_rms=m.deflection_rms,
            residual_amplitude=m.residual_amplitude,
            peak_rod_force=m.peak_rod_force,
            rms_rod_force=m.rms_rod_force,
            phi_min=m.phi_min,
            psi_min=m.psi_min,
            psi_max=m.psi_max,
            criterion=jnp.asarray(value, dtype=float),
            succeeded=sim.succeeded,
        )

    return jax.vmap(one)(stiffness)


def open_loop_response(
    params: BoomParameters,
    motion: BoomMotion,
    stiffness,
    *,
    criterion=None,
    frame_start: str = "zero",
    steps_per_period: int = 20,
    samples_per_period: int = 20,
    min_samples: int = 201,
) -> OpenLoopResponse:
    """Execute `motion` open-loop (boom mode: the same $\\alpha(t)$) at every stiffness in
    `stiffness` (N/m, 1-D), vmapped, and return the frame's response (`OpenLoopResponse`).

    The frame (from `frame_start`, `"zero"` or `"equilibrium"`) is integrated by
    `jboom.simulate` with equal Dopri8 steps, `steps_per_period` per period of the stiffest
    value (`jboom.fixed_steps_for`: 20 give about 1e-10 relative), and saved on an even grid of
    `samples_per_period` points per period of the stiffest value (at least `min_samples`,
    `jboom.save_points_for`), from which `jboom.measure` gives the extremes and RMS values.
    `criterion`, if given, is evaluated at every stiffness too (its own simulation settings
    apply). Sizes come from the concrete inputs: call it outside `jit`.
    """
    if frame_start not in FRAME_STARTS:
        raise ParameterError(f"frame_start must be one of {FRAME_STARTS}, got {frame_start!r}.")
    stiffness = np.atleast_1d(np.asarray(stiffness, dtype=float))
    if stiffness.ndim != 1 or not np.all(np.isfinite(stiffness) & (stiffness > 0)):
        raise ParameterError(f"stiffness must be finite, positive values, got {stiffness!r}.")
    for c in (stiffness.min(), stiffness.max()):  # the static-equilibrium check of the model
        with_stiffness(params, c).__check_init__()
    stiffest = with_stiffness(params, stiffness.max())
    duration = float(np.asarray(motion.duration))
    settings = SimulationSettings(fixed_steps=fixed_steps_for(stiffest, duration, steps_per_period))
    n_save = max(min_samples, save_points_for(stiffest, duration, samples_per_period))
    return _open_loop(
        params, motion, jnp.asarray(stiffness), criterion, frame_start, n_save, settings
    )
