"""The configuration of one optimisation run, in the user's units (degrees at the edge, SI
otherwise), as read from the command line or a JSON/TOML file and written beside the results."""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from pathlib import Path

import numpy as np

from .._errors import ParameterError

# The model objects are built on demand (the imports are inside the methods), so that reading
# and checking options does not import JAX: the CLI configures JAX first.

__all__ = ["MODES", "OptimizeConfig", "load_config_file"]

#: What the trajectory commands: the boom angle (the paper) or the cylinder's relative angle.
MODES = ("boom", "cylinder")
#: `frame_solver`'s choices (`SimulationSettings.solver` for the criterion's simulation).
FRAME_SOLVERS = ("dopri8", "duhamel")


@dataclasses.dataclass(frozen=True)
class OptimizeConfig:
    """Everything that determines a `jboom optimize` result. Defaults: the paper's case, T = 1 s.

    Angles in degrees; everything else SI. `boom_inertia`/`frame_inertia` of `None` mean the
    paper's formulas $J_1 = m_1 l_1^2/3$, $J_2 = m_2 l_2^2/3$; `frame_gravity_arm` of `None`
    means $l_2$ as the paper writes (2b).

    The criterion: `weights` maps term names (`jboom.TERMS`) to weights, with `torque` weighted
    1 unless given; `rate_weight` is $\\delta$ (s) in the torque term
    $\\sqrt{\\frac1T\\int (M^2 + \\delta^2\\dot M^2)dt}$; `ends` is `"rest"` or `"smooth"`;
    `monotone` restricts the motion to no reverse motion (monotone control points, exact).
    `mode` is `"boom"` (the trajectory is $\\alpha(t)$, the paper's) or `"cylinder"` (the
    trajectory is the cylinder's command $\\psi(t)$, a rest-to-rest move with the frame at rest
    in equilibrium at both ends: `frame_start` must be `"equilibrium"`, and `n_control` of
    `None` means the cylinder-mode default resolution, `jboom.optimise_cylinder_motion`).
    Constraints (boom mode, `jboom.MotionConstraints`): `zero_residual` ends the move with the
    frame at rest in its equilibrium; `max_speed` (deg/s), `max_torque` (N m) and
    `max_rod_force` (N) bound $|\\dot\\alpha|$, $|M|$ and $|F_1|$ (`None`: no bound);
    `constraint_method` (`"auto"`, `"augmented_lagrangian"` or `"sqp"`) solves them
    (`MotionConstraints.method`: `"auto"` takes SQP for the zero-residual condition alone).
    `frame_solver` integrates the criterion's frame simulation: `"dopri8"` (equal diffrax
    Dopri8 steps, 20 per frame period) or `"duhamel"` (the end state by variation of
    constants, `SimulationSettings(solver="duhamel")`: boom mode, `residual` as the only
    simulated term, or none; faster to compile and to run).
    `gtol` of `None` means 1e-8, or 1e-6 when a term needs the simulation (the optimum's value
    is then within $\\lambda^2/2 \\approx 5\\cdot10^{-13}$ of the loss, below the simulation's
    accuracy, while its round-off keeps the decrement from reaching 1e-8).
    """

    duration: float = 1.0
    alpha_start: float = 45.0
    alpha_end: float = 85.0
    boom_mass: float = 300.0
    frame_mass: float = 100.0
    payload_mass: float = 900.0
    boom_length: float = 4.0
    frame_length: float = 2.0
    gravity: float = 9.81
    stiffness: float = 5e5
    frame_rest_angle: float = 0.0
    boom_inertia: float | None = None
    frame_inertia: float | None = None
    frame_gravity_arm: float | None = None
    boom_mount: float = 0.5
    frame_mount: float = 1.0
    n_control: int | None = 20
    degree: int = 5
    ends: str = "rest"
    monotone: bool = False
    rate_weight: float = 0.0
    weights: dict = dataclasses.field(default_factory=dict)
    frame_start: str = "zero"
    max_iterations: int = 200
    gtol: float | None = None
    n_save: int = 1001
    mode: str = "boom"
    zero_residual: bool = False
    max_speed: float | None = None
    max_torque: float | None = None
    max_rod_force: float | None = None
    constraint_method: str = "auto"
    frame_solver: str = "dopri8"

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if value is None:
                continue
            if field.name == "frame_start":
                from .._simulation.frame import FRAME_STARTS

                if value not in FRAME_STARTS:
                    raise ParameterError(
                        f"frame_start must be one of {FRAME_STARTS}, got {value!r}."
                    )
                continue
            if field.name == "constraint_method":
                from .._criteria.constraints import CONSTRAINED_METHODS

                if value not in CONSTRAINED_METHODS:
                    raise ParameterError(
                        f"constraint_method must be one of {CONSTRAINED_METHODS}, got {value!r}."
                    )
                continue
            if field.name == "frame_solver":
                if value not in FRAME_SOLVERS:
                    raise ParameterError(
                        f"frame_solver must be one of {FRAME_SOLVERS}, got {value!r}."
                    )
                continue
            if field.name == "mode":
                if value not in MODES:
                    raise ParameterError(f"mode must be one of {MODES}, got {value!r}.")
                continue
            if field.name in ("ends", "weights"):
                continue  # checked by the model objects below
            if field.name in ("monotone", "zero_residual"):
                if not isinstance(value, bool):
                    raise ParameterError(f"{field.name} must be true or false, got {value!r}.")
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ParameterError(
                    f"{field.name} must be a number, got {value!r} ({type(value).__name__})."
                )
            if not math.isfinite(value):
                raise ParameterError(f"{field.name} must be finite, got {value!r}.")
        if self.mode == "cylinder":
            self._check_cylinder_mode()
        elif self.n_control is None:
            raise ParameterError("n_control must be an integer in boom mode, got None.")
        for name in ("n_control", "degree", "max_iterations", "n_save"):
            if name == "n_control" and self.n_control is None:
                continue
            if not isinstance(getattr(self, name), int):
                raise ParameterError(f"{name} must be an integer, got {getattr(self, name)!r}.")
        if self.n_save < 2:
            raise ParameterError(f"n_save must be >= 2, got {self.n_save}.")
        # Build the model objects once to run their checks now, before any work is done.
        self.parameters()
        self.manoeuvre()
        self.space()
        self.criterion()
        self.minimise_settings()
        self.constraints()

    def constraints(self):
        """The `jboom.MotionConstraints` (bounds in SI units), or `None` if none is set."""
        bounds = (self.max_speed, self.max_torque, self.max_rod_force)
        if not self.zero_residual and all(b is None for b in bounds):
            return None
        from .._criteria.constraints import MotionConstraints

        units = {"max_speed": "deg/s", "max_torque": "N m", "max_rod_force": "N"}
        for name, unit in units.items():
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ParameterError(
                    f"{name} must be a positive bound in {unit}, got {value!r}; leave it out "
                    "for no bound."
                )
        speed = None if self.max_speed is None else np.deg2rad(self.max_speed)
        return MotionConstraints(
            self.zero_residual,
            speed,
            self.max_torque,
            self.max_rod_force,
            method=self.constraint_method,
        )

    def _check_cylinder_mode(self):
        if self.frame_start != "equilibrium":
            raise ParameterError(
                "cylinder mode starts the frame at rest in equilibrium (the cylinder holds "
                f"psi(0)): frame_start must be 'equilibrium', got {self.frame_start!r}."
            )
        for name in ("zero_residual", "max_speed", "max_torque", "max_rod_force"):
            if getattr(self, name) not in (None, False):
                raise ParameterError(
                    f"{name} is a boom-mode constraint (cylinder mode always ends with the "
                    f"frame at rest in equilibrium, and has no bounds yet): drop it or use "
                    "--mode boom."
                )

    @classmethod
    def from_mapping(cls, mapping: dict) -> OptimizeConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(mapping) - known)
        if unknown:
            raise ParameterError(
                f"unknown configuration key(s) {unknown}; valid keys are {sorted(known)}."
            )
        return cls(**mapping)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def parameters(self):
        """The `BoomParameters` (SI units, radians)."""
        from .._model.parameters import BoomParameters

        return BoomParameters(
            boom_mass=self.boom_mass,
            frame_mass=self.frame_mass,
            payload_mass=self.payload_mass,
            boom_length=self.boom_length,
            frame_length=self.frame_length,
            gravity=self.gravity,
            stiffness=self.stiffness,
            frame_rest_angle=np.deg2rad(self.frame_rest_angle),
            boom_inertia=self.boom_inertia,
            frame_inertia=self.frame_inertia,
            frame_gravity_arm=self.frame_gravity_arm,
            boom_mount=self.boom_mount,
            frame_mount=self.frame_mount,
        )

    def manoeuvre(self):
        from .._motion.trajectory import Manoeuvre

        return Manoeuvre(np.deg2rad(self.alpha_start), np.deg2rad(self.alpha_end), self.duration)

    def space(self):
        """The `SplineSpace` of $\\alpha$ (in cylinder mode without `n_control`, the default
        resolution of `jboom._cylinder.default_alpha_space`, with these ends and monotone)."""
        from .._motion.trajectory import SplineSpace

        options = dict(degree=self.degree, ends=self.ends, monotone=self.monotone)
        if self.n_control is None:
            from .cylinder import default_alpha_space

            return default_alpha_space(self.parameters(), self.duration, **options)
        return SplineSpace(n_control=self.n_control, **options)

    def criterion(self):
        """The `WeightedCriterion` (simulated terms use equal steps, 20 per frame period)."""
        from .._criteria.criteria import WeightedCriterion
        from .._simulation.frame import equal_step_settings, fixed_steps_for

        if not isinstance(self.weights, dict):
            raise ParameterError(
                f"weights must be a mapping of term to weight, got {self.weights!r}."
            )
        for name, value in self.weights.items():
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ParameterError(f"the weight of {name!r} must be a number, got {value!r}.")
        weights = {"torque": 1.0, **self.weights}
        steps = fixed_steps_for(self.parameters(), self.duration)
        criterion = WeightedCriterion(
            weights,
            self.rate_weight,
            frame_start=self.frame_start,
            simulation=equal_step_settings(
                self.parameters(), self.duration, steps, self.frame_solver
            ),
        )
        if self.frame_solver == "duhamel" and (
            self.mode != "boom" or criterion.simulated_terms not in ((), ("residual",))
        ):
            raise ParameterError(
                "frame_solver 'duhamel' gives the frame's end state in boom mode only, for a "
                "criterion whose only simulated term is 'residual' (got mode "
                f"{self.mode!r}, simulated terms {list(criterion.simulated_terms)}); use "
                "frame_solver 'dopri8'."
            )
        return criterion

    def effective_gtol(self) -> float:
        if self.gtol is not None:
            return self.gtol
        return 1e-6 if self.criterion().needs_simulation else 1e-8

    def minimise_settings(self):
        from .._optim.minimise import MinimiseSettings

        return MinimiseSettings(max_iterations=self.max_iterations, gtol=self.effective_gtol())


def load_config_file(path: str | Path) -> dict:
    """Read a JSON or TOML configuration file into a mapping (not yet validated)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as error:
        raise ParameterError(f"cannot read configuration file {path}: {error}") from error
    try:
        if path.suffix.lower() == ".toml":
            data = tomllib.loads(text)
        else:
            data = json.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as error:
        raise ParameterError(f"malformed configuration file {path}: {error}") from error
    if not isinstance(data, dict):
        raise ParameterError(f"configuration file {path} must hold a mapping of keys to values.")
    return data
