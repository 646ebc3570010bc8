"""The one integrator of jboom's ODEs: `SimulationSettings`, the equal-step rule and the single
call of `diffrax.diffeqsolve`.

Every simulation in jboom (the frame in boom mode, its running integrals, its transition
matrix and sensitivities, the coupled cylinder-mode state, the batch's frame response) is an
ODE $\\dot y = f(t, y)$ on $[t_0, t_1]$ whose explicit time dependence is the drive (the
motion's torque, the commanded $\\psi$). `integrate` solves it with the settings' solver and
step rule and saves what is asked for (the end state, given times, every step);
`integrate_sensitivities` integrates the variational equations

$$\\dot s_j = \\frac{\\partial f}{\\partial y} s_j + \\frac{\\partial f}{\\partial \\theta}\\,e_j,
\\qquad s_j(t_0) = \\frac{\\partial y_0}{\\partial\\theta} e_j,$$

alongside $y$ for a few directions $e_j$ of the field's parameters $\\theta$ (e.g. the
motion's control points): one forward integration gives $y$ and its whole Jacobian. With
equal steps this is exactly the derivative of the discrete solution (an explicit Runge-Kutta
method commutes with differentiation); with the adaptive controller the step sizes are those
of $y$ alone (the error norm sees only $y$), so $y$ is the same as without sensitivities.

**Step rule.** Equal steps resolve the frame's oscillation with `steps_per_period` steps per
period of $\\omega = \\sqrt{c l_2^2/J_2}$ (`equal_steps`, elementwise, so that each lane of a
batch may take its own number), at least `min_steps`.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._errors import ParameterError
from .._model.parameters import BoomParameters
from .duhamel import DEFAULT_PICARD_ITERATIONS, MAX_PICARD_ITERATIONS, picard_iterations_for
from .solver import UnrolledDopri8

__all__ = [
    "SOLVERS",
    "SimulationSettings",
    "diffrax_solver",
    "equal_step_settings",
    "equal_steps",
    "fixed_steps_for",
    "integrate",
    "integrate_sensitivities",
]


class SimulationSettings(eqx.Module):
    """Numerical settings of every simulation (static).

    - `rtol`, `atol`: tolerances of the PID step-size controller.
    - `max_steps`: step limit; reaching it is an error (`SimulationError`), never a silent
      truncation. With per-lane equal steps (`steps_per_period`) it is the size of the step
      buffers, at least every lane's step count.
    - `solver`: `"dopri8"` (default: Dormand-Prince 8(7) with its stages unrolled,
      `jboom._simulation.solver.UnrolledDopri8`, 3-10 times cheaper per step than diffrax's for
      the frame's few states), `"dopri8-diffrax"` (`diffrax.Dopri8`, the same method to
      round-off, whose program compiles faster: for a simulation that runs once), `"tsit5"`
      or `"dopri5"`. Sensitivity integrations (`integrate_sensitivities`) run `"dopri8"` as
      `diffrax.Dopri8` by default (`looped`): its stages in a loop trace the variational
      field once, where the unrolled stages would compile it fourteen times.
    - `fixed_steps`: if set, integrate with this many equal steps instead of the adaptive
      controller (`rtol`/`atol` then unused). Under `vmap` an adaptive controller makes every
      lane take the slowest lane's steps; equal steps sized once for the whole batch (from its
      fastest natural frequency) cost every lane the same, predictable amount.
    - `steps_per_period`, `min_steps`: if `steps_per_period` is set (and `fixed_steps` is
      not), equal steps sized for each simulation's own parameters by `equal_steps` (traced:
      under `vmap` each lane takes its own number, bounded by `max_steps`).
    - `solver="duhamel"` (with `fixed_steps`, which sizes its panels): no time stepping; the
      frame's **end state** in boom mode by variation of constants with Picard iteration on
      the gravity term (`jboom._simulation.duhamel`), a few vectorised array operations
      instead of hundreds of sequential steps. It serves what needs only
      $(\\varphi(T), \\dot\\varphi(T))$: the `residual` term of a `WeightedCriterion` (alone
      among the simulated terms) and the zero-residual end condition's forward simulation;
      anything that needs the frame's history (`simulate`, the other frame terms, cylinder
      mode) raises `ParameterError`. `picard_iterations` (default 8) is its number of Picard
      iterations (`picard_iterations_for` sizes it from the parameters, as `jboom optimize`
      and `jboom sweep` do); too few are reported as a failed simulation.
    """

    rtol: float = eqx.field(static=True, default=1e-10)
    atol: float = eqx.field(static=True, default=1e-12)
    max_steps: int = eqx.field(static=True, default=100_000)
    solver: str = eqx.field(static=True, default="dopri8")
    fixed_steps: int | None = eqx.field(static=True, default=None)
    picard_iterations: int = eqx.field(static=True, default=DEFAULT_PICARD_ITERATIONS)
    steps_per_period: int | None = eqx.field(static=True, default=None)
    min_steps: int = eqx.field(static=True, default=50)

    def __check_init__(self):
        if self.solver not in SOLVERS:
            raise ParameterError(f"solver must be one of {list(SOLVERS)}, got {self.solver!r}.")
        if not (isinstance(self.picard_iterations, int) and self.picard_iterations >= 1):
            raise ParameterError(
                f"picard_iterations must be an integer >= 1, got {self.picard_iterations!r}."
            )
        if self.solver == "duhamel" and self.fixed_steps is None:
            raise ParameterError(
                "solver='duhamel' sizes its Gauss panels from fixed_steps: give "
                "SimulationSettings(solver='duhamel', fixed_steps=N), e.g. "
                "N = jboom.fixed_steps_for(params, T)."
            )
        if not (self.rtol > 0 and self.atol > 0):
            raise ParameterError(f"rtol and atol must be positive, got {self.rtol}, {self.atol}.")
        if not _positive_int(self.max_steps):
            raise ParameterError(f"max_steps must be a positive integer, got {self.max_steps!r}.")
        if self.fixed_steps is not None and not _positive_int(self.fixed_steps):
            raise ParameterError(
                f"fixed_steps must be None or a positive integer, got {self.fixed_steps!r}."
            )
        if self.steps_per_period is not None and not _positive_int(self.steps_per_period):
            raise ParameterError(
                f"steps_per_period must be None or an integer >= 1, got {self.steps_per_period!r}."
            )
        if not _positive_int(self.min_steps):
            raise ParameterError(f"min_steps must be an integer >= 1, got {self.min_steps!r}.")

    @property
    def equal(self) -> bool:
        """Whether the steps are equal (`fixed_steps` or `steps_per_period`)."""
        return self.fixed_steps is not None or self.steps_per_period is not None


def _positive_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 1


_SOLVERS = {
    "dopri8": UnrolledDopri8,
    "dopri8-diffrax": diffrax.Dopri8,
    "tsit5": diffrax.Tsit5,
    "dopri5": diffrax.Dopri5,
}
#: `SimulationSettings.solver`'s choices: diffrax's time-stepping solvers and `"duhamel"`.
SOLVERS = (*_SOLVERS, "duhamel")


def diffrax_solver(settings: SimulationSettings, *, looped: bool = False):
    """The diffrax solver of `settings` (`looped`: `"dopri8"` as `diffrax.Dopri8`, whose
    stages run in a loop); `ParameterError` for `"duhamel"`, which has no time history."""
    if settings.solver == "duhamel":
        raise ParameterError(
            "solver='duhamel' gives only the frame's end state in boom mode (the 'residual' "
            "term alone, the zero-residual end condition); this simulation needs the frame's "
            "history: use a time-stepping solver, e.g. SimulationSettings(solver='dopri8')."
        )
    if looped and settings.solver == "dopri8":
        return diffrax.Dopri8()
    return _SOLVERS[settings.solver]()


def _step_count(omega, duration, steps_per_period, min_steps, xp):
    periods = omega * duration / (2 * np.pi)
    return xp.maximum(xp.ceil(steps_per_period * periods), min_steps).astype(int)


def equal_steps(params: BoomParameters, duration, steps_per_period: int = 20, min_steps: int = 50):
    """Equal steps that resolve the frame's oscillation over `duration` (s): `steps_per_period`
    per period of $\\omega = \\sqrt{c l_2^2/J_2}$, at least `min_steps`, elementwise over a
    batch of parameters and durations (traceable: under `vmap` each lane gets its own)."""
    omega = jnp.sqrt(params.frame_spring_stiffness / params.frame_inertia)
    return _step_count(omega, jnp.asarray(duration), steps_per_period, min_steps, jnp)


def fixed_steps_for(
    params: BoomParameters, duration, steps_per_period: int = 20, min_steps: int = 50
) -> int:
    """One number of equal steps for `SimulationSettings(fixed_steps=...)`, the rule of
    `equal_steps` at the fastest natural frequency and the longest duration of a batch
    (concrete values). With Dopri8, 20 steps per period give the frame criteria to about
    1e-10 relative (against an adaptive solve at rtol 1e-12 for the paper's case, T = 1 s and 3 s), and a
    loss that is a smooth function of the motion, which the optimizer needs (an adaptive step
    controller makes the loss piecewise smooth at the level of its tolerance)."""
    params = jax.tree.map(np.asarray, params)  # NumPy: no eager JAX operations to compile
    omega = np.max(np.sqrt(params.frame_spring_stiffness / params.frame_inertia))
    steps = _step_count(omega, np.max(duration), steps_per_period, min_steps, np)
    return int(steps)


def equal_step_settings(params: BoomParameters, duration, fixed_steps: int, solver: str):
    """`SimulationSettings` with `fixed_steps` and `solver` for the frame of `params` over
    `duration` (concrete values, e.g. a whole batch): for `"duhamel"` with the Picard
    iterations of `picard_iterations_for`, or `ParameterError` where the base is too soft for
    them."""
    if solver != "duhamel":
        return SimulationSettings(fixed_steps=fixed_steps, solver=solver)
    iterations = picard_iterations_for(params, duration)
    if iterations > MAX_PICARD_ITERATIONS:
        stiffness = float(np.min(np.asarray(params.stiffness)))
        raise ParameterError(
            f"frame_solver 'duhamel': the frame's gravity term is too strong against the "
            f"spring at stiffness {stiffness:g} N/m over {float(np.max(duration)):g} s for its "
            f"Picard iteration (more than {MAX_PICARD_ITERATIONS} iterations): use "
            "frame_solver 'dopri8'."
        )
    return SimulationSettings(fixed_steps=fixed_steps, solver=solver, picard_iterations=iterations)


def _rms_norm_of_state(error):
    """diffrax's default error norm (`optimistix.rms_norm`) of the first part of a `(y, s)`
    error: the adaptive controller of a sensitivity integration sees only $y$ (the same steps
    as without sensitivities)."""
    return optx.rms_norm(error[0])


def integrate(
    field,
    y0,
    t0,
    t1,
    settings: SimulationSettings,
    *,
    args=None,
    ts=None,
    steps: bool = False,
    n_steps=None,
    forward: bool = False,
    looped: bool = False,
    norm=None,
    save_start: bool = False,
    tolerance_scale=None,
):
    """Integrate $\\dot y = $ `field(t, y, args)` from `y0` over $[t_0, t_1]$: the one call of
    `diffrax.diffeqsolve` in jboom.

    **Arguments:**
    - `settings`: the `SimulationSettings` (solver, tolerances or equal steps).
    - `ts`: save at these times (`None`: at $t_1$ only, or at $t_0$ and $t_1$ with
      `save_start`: no dense interpolation).
    - `steps`: also save $t_0$ and every step (`sol.ts`, `sol.ys` become pairs: steps first,
      then `ts`); the step buffers hold `settings.max_steps` steps, padded with `inf`.
    - `n_steps`: a (traced) number of equal steps, e.g. `equal_steps` of this lane; default
      from `settings` (`fixed_steps`, `steps_per_period`, or the adaptive controller).
    - `forward`: diffrax's `ForwardMode` adjoint (forward-differentiable), else the default
      `RecursiveCheckpointAdjoint` (reverse-differentiable).
    - `looped`: run `"dopri8"` as `diffrax.Dopri8` (stages in a loop: a smaller program).
    - `norm`: the adaptive controller's error norm (default diffrax's RMS norm).
    - `tolerance_scale`: a factor (an array: it may differ between the lanes of a `vmap`) on
      the adaptive controller's `rtol` and `atol`, e.g. a tighter twin of a simulation for
      its error estimate; `None`: 1.

    **Returns:** diffrax's `Solution`, with `throw=False` (check `sol.result`).
    """
    if n_steps is None and settings.fixed_steps is not None:
        n_steps = settings.fixed_steps
        max_steps = settings.fixed_steps + 1
    elif n_steps is None and settings.steps_per_period is not None:
        raise ParameterError(
            "per-lane equal steps (steps_per_period) need the lane's step count: pass n_steps "
            "(e.g. equal_steps(params, duration, steps_per_period, min_steps))."
        )
    else:
        max_steps = settings.max_steps + 2  # round-off may add one sliver of a step at t1
    if n_steps is None:
        options = {} if norm is None else {"norm": norm}
        scale = 1.0 if tolerance_scale is None else tolerance_scale
        controller = diffrax.PIDController(
            rtol=settings.rtol * scale, atol=settings.atol * scale, **options
        )
        dt0, max_steps = None, settings.max_steps
    else:
        controller = diffrax.ConstantStepSize()
        dt0 = (t1 - t0) / n_steps
    if steps:
        grid = [diffrax.SubSaveAt(ts=ts)] if ts is not None else [diffrax.SubSaveAt(t1=True)]
        saveat = diffrax.SaveAt(subs=[diffrax.SubSaveAt(t0=True, steps=True), *grid])
    else:
        saveat = diffrax.SaveAt(t0=save_start, t1=True) if ts is None else diffrax.SaveAt(ts=ts)
    return diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax_solver(settings, looped=looped),
        t0=t0,
        t1=t1,
        dt0=dt0,
        y0=y0,
        args=args,
        saveat=saveat,
        stepsize_controller=controller,
        max_steps=max_steps,
        adjoint=diffrax.ForwardMode() if forward else diffrax.RecursiveCheckpointAdjoint(),
        throw=False,
    )


def integrate_sensitivities(
    field,
    initial,
    theta,
    directions,
    t0,
    t1,
    settings: SimulationSettings,
    *,
    ts=None,
    save_start: bool = False,
    looped: bool = True,
):
    """$y$ and its derivatives $s_j = \\partial y/\\partial\\theta\\, e_j$ along `directions`
    from one integration of $y$ with its variational equations (see the module's docstring).

    **Arguments:**
    - `field(t, y, theta)`: the vector field, differentiable in `y` and `theta` (a pytree).
    - `initial(theta)`: the initial state $y_0(\\theta)$.
    - `directions`: a pytree like `theta` whose leaves carry one leading axis of the
      directions $e_j$ (e.g. the identity over the control points).
    - `settings`, `ts`, `save_start`, `looped`: as for `integrate` (equal steps from `settings.fixed_steps` or the
      adaptive controller on $y$ alone).

    **Returns:** diffrax's `Solution` whose `ys` is the pair `(y, s)`; the leaves of `s` carry
    the directions' axis after the saved times' axis. Forward-differentiable (`ForwardMode`):
    the rule of a `jax.custom_jvp` built on it can itself be differentiated.
    """
    y0, s0 = jax.vmap(lambda e: jax.jvp(initial, (theta,), (e,)), out_axes=(None, 0))(directions)

    def augmented(t, state, args):
        y, s = state

        def along(s_j, e_j):
            return jax.jvp(lambda y_, th: field(t, y_, th), (y, theta), (s_j, e_j))

        dy, ds = jax.vmap(along, out_axes=(None, 0))(s, directions)
        return dy, ds

    sol = integrate(
        augmented,
        (y0, s0),
        t0,
        t1,
        settings,
        ts=ts,
        forward=True,
        looped=looped,
        norm=_rms_norm_of_state,
        save_start=save_start,
    )
    return sol
