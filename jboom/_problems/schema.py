"""The schema of an optimization problem: one declarative table, `OPTIONS`, of every option of
`jboom optimize` and `jboom sweep`, with its type, unit, default, valid range or choices, help
text and section.

Everything that reads user input comes from this table: the command-line options of both
commands (`jboom.cli`), the keys of a JSON/TOML configuration file, their checks
(`Option.check`, `check_keys`), the merge of a file with the command line (`merge_values`),
the units of a sweep's dataset, and the table in `docs/problem.md`. Values are in the user's
units: angles in degrees, everything else SI; `Option.to_si` converts.

Each entry also says how a sweep treats it (`Option.sweep`): `"axis"` (a numeric value that
may differ between the lanes of one batched solve: a value or a range/list), `"group"` (a
value or a list of values that change the compiled program's shape or structure: each
combination of them is a group of the grid, one compiled, vmapped program), `"fixed"` (one
value shared by every point), or `"no"` (the batched solver does not run it yet: only its
default is accepted).

Pure Python: nothing here imports JAX, so the command line parses and checks its options
before JAX is configured.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .._errors import ParameterError, format_value

__all__ = [
    "COMMANDS",
    "COMMAND_SECTIONS",
    "DESIGN_OBJECTIVES",
    "CONFIG_FORMATS",
    "CONSTRAINT_METHODS",
    "END_CONDITIONS",
    "FRAME_SOLVERS",
    "FRAME_STARTS",
    "MODES",
    "OPTIONS",
    "RTOL_FLOOR",
    "SECTIONS",
    "TERM_NAMES",
    "WEIGHT_AXIS",
    "Option",
    "axis_option",
    "check_keys",
    "load_config_file",
    "merge_values",
    "options_for",
    "options_table",
]

#: The commands whose options come from the schema.
COMMANDS = ("optimize", "sweep", "design")

#: Sections of the schema, in the order of the help texts and the docs: key -> title.
SECTIONS = {
    "model": "Model parameters (paper eqs. 1-4)",
    "manoeuvre": "Manoeuvre",
    "spline": "Spline space",
    "ends": "Ends",
    "criterion": "Criterion",
    "mode": "Mode",
    "constraints": "Constraints (boom mode)",
    "frame_start": "Frame start",
    "numerics": "Numerical settings",
    "design": "Mounting design (jboom design only)",
    "runner": "Sweep runner (jboom sweep only)",
}
#: Sections whose options are settings of one command, not of a problem.
COMMAND_SECTIONS = ("design", "runner")
#: `jboom.design_mounting`'s objectives.
DESIGN_OBJECTIVES = ("peak", "rms", "speed")

#: What the trajectory commands: the boom angle (the paper) or the cylinder's relative angle.
MODES = ("boom", "cylinder")
#: `SplineSpace.ends` (the keys of `jboom.END_CONDITIONS`).
END_CONDITIONS = ("rest", "smooth")
#: The frame's start (`jboom.FRAME_STARTS`).
FRAME_STARTS = ("zero", "equilibrium")
#: `frame_solver`'s choices (`SimulationSettings.solver` for the criterion's simulation).
FRAME_SOLVERS = ("dopri8", "duhamel")
#: `MotionConstraints.method`'s choices.
CONSTRAINT_METHODS = ("auto", "augmented_lagrangian", "sqp")
#: Terms of the weighted criterion (the keys of `jboom.TERMS`).
TERM_NAMES = ("torque", "torque_rate", "deflection", "residual", "peak_rod_force", "rms_rod_force")

#: The smallest relative tolerance (`rtol`, `curve_rtol`) float64 can meet: about 5e4 times
#: its machine epsilon. The criterion is a sum of about a thousand quadrature terms, the
#: optima of two spline spaces agree only to the optimizer's convergence, and the frame's
#: Dopri8 tolerance (a hundredth of `rtol`) stays above its round-off; the differences an
#: estimate is made of are then at least ten times their round-off.
RTOL_FLOOR = 1e-11

_UNSET = object()


@dataclasses.dataclass(frozen=True)
class Option:
    """One option: its `name` (the config key; the command-line flag is `--name-with-dashes`),
    Python `kind` (`float`, `int`, `bool`, `str` with `choices`, `dict` for the criterion's
    weights, or `tuple` for a pair of numbers LO HI), `default`, `section` (a key of `SECTIONS`) and `help` text.

    - `unit`: the user's unit (`"deg"` for angles, else SI; `""` for none); `degrees` marks
      the values that `to_si` converts from degrees to radians.
    - `low`, `low_open`: the valid range, `>= low` (or `> low` if `low_open`); `None`: any
      finite number. `noun` words the range in messages (e.g. "a positive bound in deg/s").
    - `optional`: `None` is a valid value, meaning `none` (a derived default, or no bound).
    - `cylinder_default`: the default in cylinder mode, if it differs; `sweep_default`: the
      default in a sweep, if it differs.
    - `sweep`: `"axis"`, `"group"`, `"fixed"` or `"no"` (see the module's docstring).
    - `commands`: the commands that take it.
    """

    name: str
    kind: type
    default: Any
    section: str
    help: str
    unit: str = ""
    degrees: bool = False
    low: float | None = None
    low_open: bool = False
    noun: str = "number"
    choices: tuple[str, ...] = ()
    optional: bool = False
    none: str = ""
    cylinder_default: Any = _UNSET
    sweep_default: Any = _UNSET
    sweep: str = "fixed"
    commands: tuple[str, ...] = COMMANDS

    @property
    def flag(self) -> str:
        """The command-line flag, `--name-with-dashes` (`--weight TERM=W` for the weights)."""
        return "--weight" if self.kind is dict else "--" + self.name.replace("_", "-")

    def default_for(self, mode: str = "boom", command: str = "optimize"):
        """The default in `mode` for `command`."""
        if command == "sweep" and self.sweep_default is not _UNSET:
            return self.sweep_default
        if mode == "cylinder" and self.cylinder_default is not _UNSET:
            return self.cylinder_default
        return self.default

    def range_text(self) -> str:
        """The valid values in words, e.g. `"> 0"`, `">= 1"`, `"rest, smooth"`, `"any"`."""
        if self.choices:
            return ", ".join(self.choices)
        if self.kind is bool:
            return "true, false"
        if self.kind is dict:
            return "TERM = W >= 0; TERM: " + ", ".join(TERM_NAMES)
        if self.kind is tuple:
            return f"LO HI, each {'>' if self.low_open else '>='} {self.low:g}"
        if self.low is None:
            return "any"
        return f"{'>' if self.low_open else '>='} {self.low:g}"

    def default_text(self, mode: str = "boom", command: str = "optimize") -> str:
        """The default as the help texts and the docs show it."""
        value = self.default_for(mode, command)
        if value is None:
            return self.none
        if self.kind is dict:
            return "torque = 1"
        if self.kind is bool:
            return str(value).lower()
        if self.kind is float:
            return f"{value:g}"
        if self.kind is tuple:
            return " ".join(f"{v:g}" for v in value)
        return str(value)

    def default_note(self, command: str | None = None) -> str:
        """The default of `command` in words, with the cylinder mode's where it differs (not
        in a sweep); `None` (the docs): also the sweep's where it differs."""
        text = self.default_text(command=command or "optimize")
        if command != "sweep" and self.default_for("cylinder") is not self.default:
            text += f"; cylinder mode: {self.default_text('cylinder')}"
        if command is None and self.default_for(command="sweep") is not self.default:
            text += f"; jboom sweep: {self.default_text(command='sweep')}"
        return text

    def check(self, value):
        """`value` checked against the option's type and range (a number of a `float`
        option as a `float`); raises `ParameterError` naming the key, the value, the valid
        range and its unit."""
        if value is None and self.optional:
            return None
        if self.kind is bool:
            if not isinstance(value, bool):
                raise ParameterError(f"{self.name} must be true or false, got {value!r}.")
            return value
        if self.choices:
            if value not in self.choices:
                raise ParameterError(
                    f"{self.name} must be one of {self.choices}, got {value!r}.{self._hint(value)}"
                )
            return value
        if self.kind is dict:
            return _check_weights(self.name, value)
        if self.kind is tuple:
            if isinstance(value, str) or not hasattr(value, "__len__") or len(value) != 2:
                raise ParameterError(
                    f"{self.name} must be two numbers LO HI{' in ' + self.unit if self.unit else ''}"
                    f", got {format_value(value)}."
                )
            single = dataclasses.replace(self, kind=float, optional=False)
            return tuple(single.check(v) for v in value)
        if self.kind is str:
            if not isinstance(value, str) or not value.strip():
                raise ParameterError(f"{self.name} must be text, got {format_value(value)}.")
            return value.strip()
        if self.kind is int:
            if isinstance(value, bool) or not isinstance(value, int) or value < self.low:
                raise ParameterError(
                    f"{self.name} must be an integer >= {self.low:g}, got {format_value(value)}."
                )
            return value
        unit = f" in {self.unit}" if self.unit else ""
        if isinstance(value, bool) or not isinstance(value, int | float):
            valid = "" if self.low is None else f" ({self.range_text()})"
            raise ParameterError(
                f"{self.name} must be a number{unit}{valid}, got {format_value(value)} "
                f"({type(value).__name__})."
            )
        if not math.isfinite(value):
            raise ParameterError(f"{self.name} must be finite, got {format_value(value)}.")
        if self.low is not None and not (value > self.low if self.low_open else value >= self.low):
            if self.low == 0:
                what = f"a {'positive' if self.low_open else 'non-negative'} {self.noun}"
            else:
                what = f"a {self.noun} {self.range_text()}"
            fix = f"; leave it out for {self.none}" if self.optional and self.none else ""
            raise ParameterError(
                f"{self.name} must be {what}{unit} ({self.range_text()}), got "
                f"{format_value(value, self.unit)}{fix}."
            )
        return float(value)

    def _hint(self, value) -> str:
        close = difflib.get_close_matches(str(value), self.choices, n=1)
        return f" Did you mean {close[0]!r}?" if close else ""

    def to_si(self, value):
        """`value` (a number, an array or `None`) in SI units: degrees to radians."""
        if value is None or not self.degrees:
            return value
        return value * (math.pi / 180.0)


def _check_weights(name: str, value) -> dict:
    if not isinstance(value, Mapping):
        raise ParameterError(f"{name} must be a mapping of term to weight, got {value!r}.")
    weights = {}
    for term, weight in value.items():
        if term not in TERM_NAMES:
            close = difflib.get_close_matches(str(term), TERM_NAMES, n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise ParameterError(
                f"unknown criterion term {term!r} in {name}; valid terms are "
                f"{list(TERM_NAMES)}.{hint}"
            )
        if isinstance(weight, bool) or not isinstance(weight, int | float):
            raise ParameterError(
                f"the weight of {term!r} must be a number, got {format_value(weight)}."
            )
        if not (math.isfinite(weight) and weight >= 0):
            raise ParameterError(
                f"the weight of {term!r} must be a finite number >= 0, got {format_value(weight)}."
            )
        weights[term] = float(weight)
    if not any(w > 0 for w in {"torque": 1.0, **weights}.values()):
        raise ParameterError(
            f"every weight of the criterion is 0 ({_weights_text(weights)}): there is nothing "
            "to minimize. Give at least one term a positive weight, e.g. --weight torque=1 "
            "(key weights; torque weighs 1 unless given)."
        )
    return weights


def _weights_text(weights: Mapping) -> str:
    return ", ".join(f"{term}={weight:g}" for term, weight in weights.items())


def _design_bounds(name, help):
    """Bounds (LO, HI) on a mount of `jboom design`, in m."""
    return Option(
        name,
        tuple,
        (0.2, 2.0),
        "design",
        help,
        unit="m",
        low=0.0,
        low_open=True,
        commands=("design",),
    )


def _design_limit(name, help, unit, default=None, low=0.0):
    """A limit of `jboom design` above `low`; optional (`None`: no limit) unless it has a
    default."""
    return Option(
        name,
        float,
        default,
        "design",
        help,
        unit=unit,
        low=low,
        low_open=True,
        noun="limit",
        optional=default is None,
        none="no limit",
        commands=("design",),
    )


def _model(name, help, unit, low=0.0, low_open=True, **more):
    """A model parameter: a float, positive unless told, that may be swept."""
    return Option(
        name,
        float,
        more.pop("default"),
        "model",
        help,
        unit,
        low=low,
        low_open=low_open,
        sweep="axis",
        **more,
    )


#: Every option, in the order of the help texts: name -> `Option`.
OPTIONS: dict[str, Option] = {
    option.name: option
    for option in (
        _model("boom_mass", "Boom mass m1", "kg", default=300.0),
        _model("frame_mass", "Frame mass m2", "kg", default=100.0),
        _model("payload_mass", "Payload m at the boom tip", "kg", low_open=False, default=900.0),
        _model("boom_length", "Boom length l1", "m", default=4.0),
        _model("frame_length", "Frame length l2", "m", default=2.0),
        _model("gravity", "Gravity g", "m/s^2", default=9.81),
        _model("stiffness", "Base stiffness c", "N/m", default=5e5),
        _model(
            "frame_rest_angle", "Frame rest angle phi0", "deg", low=None, degrees=True, default=0.0
        ),
        _model(
            "boom_inertia",
            "Boom inertia J1 about the hinge",
            "kg m^2",
            default=None,
            optional=True,
            none="m1 l1^2/3",
        ),
        _model(
            "frame_inertia",
            "Frame inertia J2 about the hinge",
            "kg m^2",
            default=None,
            optional=True,
            none="m2 l2^2/3",
        ),
        _model(
            "frame_gravity_arm",
            "Arm of the frame's weight in (2b)",
            "m",
            low_open=False,
            default=None,
            optional=True,
            none="l2",
        ),
        _model("boom_mount", "Cylinder mount on the boom a1", "m", default=0.5),
        _model("frame_mount", "Cylinder mount on the frame a2", "m", default=1.0),
        Option(
            "duration",
            float,
            1.0,
            "manoeuvre",
            "Duration T of the motion",
            "s",
            low=0.0,
            low_open=True,
            sweep="axis",
        ),
        Option(
            "alpha_start",
            float,
            45.0,
            "manoeuvre",
            "Start boom angle alpha0",
            "deg",
            degrees=True,
            sweep="axis",
        ),
        Option(
            "alpha_end",
            float,
            85.0,
            "manoeuvre",
            "End boom angle alphaT",
            "deg",
            degrees=True,
            sweep="axis",
        ),
        Option(
            "n_control",
            int,
            None,
            "spline",
            "Number of B-spline control points (the minimum follows degree and ends); given, "
            "it is fixed and the discretisation error only reported",
            low=2,
            optional=True,
            none="auto: chosen from rtol (boom mode, docs/accuracy.md; jboom sweep: 20); "
            "cylinder mode: resolves the frame's period (jboom.optimize_cylinder_motion)",
            sweep="group",
        ),
        Option(
            "max_n_control",
            int,
            200,
            "spline",
            "Cap on the control points that the automatic choice of n_control may reach",
            low=2,
            sweep="no",
        ),
        Option(
            "degree",
            int,
            5,
            "spline",
            "B-spline degree; >= 4 keeps the torque rate continuous",
            low=3,
            sweep="group",
        ),
        Option(
            "ends",
            str,
            "rest",
            "ends",
            "End conditions: rest (alpha = alpha0/alphaT, "
            "alpha' = 0) or smooth (also alpha'' = 0: no torque jump)",
            choices=END_CONDITIONS,
            sweep="group",
        ),
        Option(
            "monotone",
            bool,
            False,
            "ends",
            "No reverse motion: monotone spline control "
            "points, so alpha never passes its ends (docs/monotone.md)",
            sweep="group",
        ),
        Option(
            "weights",
            dict,
            {},
            "criterion",
            "Weight of a criterion term (repeatable; a "
            "--config file's weights merge term by term): torque (1 unless given), "
            "torque_rate, deflection, residual, peak_rod_force, rms_rod_force; each term is "
            "normalised (docs/criteria.md)",
            sweep="axis",
        ),
        Option(
            "rate_weight",
            float,
            0.0,
            "criterion",
            "delta of the torque-rate criterion sqrt(mean(M^2 + delta^2 M'^2))",
            "s",
            low=0.0,
            sweep="axis",
        ),
        Option(
            "mode",
            str,
            "boom",
            "mode",
            "What the trajectory commands: the boom angle "
            "alpha(t) (the paper) or the cylinder's relative angle psi(t) (a rest-to-rest move "
            "ending with the frame at rest in equilibrium; the frame starts in equilibrium; "
            "docs/cylinder-mode.md)",
            choices=MODES,
            sweep="group",
        ),
        Option(
            "zero_residual",
            bool,
            False,
            "constraints",
            "End the move with the frame at rest "
            "in its equilibrium (no residual vibration), exactly up to a reported violation "
            "(docs/constraints.md)",
            sweep="group",
        ),
        Option(
            "max_speed",
            float,
            None,
            "constraints",
            "Bound on the boom's speed |alpha'|",
            "deg/s",
            degrees=True,
            low=0.0,
            low_open=True,
            noun="bound",
            optional=True,
            none="no bound",
            sweep="axis",
        ),
        Option(
            "max_torque",
            float,
            None,
            "constraints",
            "Bound on the drive torque |M|",
            "N m",
            low=0.0,
            low_open=True,
            noun="bound",
            optional=True,
            none="no bound",
            sweep="axis",
        ),
        Option(
            "max_rod_force",
            float,
            None,
            "constraints",
            "Bound on the cylinder's rod force |F1|",
            "N",
            low=0.0,
            low_open=True,
            noun="bound",
            optional=True,
            none="no bound",
            sweep="axis",
        ),
        Option(
            "constraint_method",
            str,
            "auto",
            "constraints",
            "How constraints are solved: "
            "auto (SQP for zero_residual alone with a simulation-free criterion, else the "
            "augmented Lagrangian), augmented_lagrangian or sqp",
            choices=CONSTRAINT_METHODS,
            sweep="group",
        ),
        Option(
            "frame_start",
            str,
            "zero",
            "frame_start",
            "Frame start: phi(0) = phi0 (the paper) or static equilibrium under the load",
            choices=FRAME_STARTS,
            cylinder_default="equilibrium",
            sweep="group",
        ),
        Option(
            "frame_solver",
            str,
            "dopri8",
            "numerics",
            "The criterion's frame simulation: "
            "equal Dopri8 steps (diffrax), or the end state by variation of constants "
            "(duhamel: boom mode, residual as the only simulated term; docs/criteria.md)",
            choices=FRAME_SOLVERS,
        ),
        Option(
            "rtol",
            float,
            1e-8,
            "numerics",
            "Relative tolerance of the reported criterion (discretisation and simulation "
            "error estimates; docs/accuracy.md)",
            low=0.0,
            low_open=True,
            noun="relative tolerance",
            sweep="no",
        ),
        Option(
            "curve_rtol",
            float,
            3e-6,
            "numerics",
            "Target of the reported curves' errors (alpha, M, phi, F1 as fractions of their "
            "peaks), pursued where a level below max_n_control is predicted to meet it "
            "(docs/accuracy.md)",
            low=0.0,
            low_open=True,
            noun="relative tolerance",
            sweep="no",
        ),
        Option("max_iterations", int, 200, "numerics", "Optimizer iteration cap", low=1),
        Option(
            "gtol",
            float,
            None,
            "numerics",
            "Convergence tolerance on the Newton decrement",
            low=0.0,
            low_open=True,
            optional=True,
            none="1e-8; 1e-6 with simulated terms",
        ),
        Option(
            "n_save",
            int,
            1001,
            "numerics",
            "Saved time points of the trajectories (0: none; jboom optimize needs >= 2)",
            low=0,
            sweep_default=0,
        ),
        Option(
            "objective",
            str,
            "peak",
            "design",
            "What the mounting minimises: peak |F1| (N), RMS of F1 (N) or peak stroke "
            "speed |L'| (m/s) over the motion",
            choices=DESIGN_OBJECTIVES,
            commands=("design",),
        ),
        _design_bounds("a1_bounds", "Bounds on the boom mount a1 (distance from the hinge)"),
        _design_bounds("a2_bounds", "Bounds on the frame mount a2 (distance from the hinge)"),
        _design_limit("min_length", "Least cylinder length L over the motion", "m"),
        _design_limit("max_length", "Greatest cylinder length L over the motion", "m"),
        _design_limit(
            "max_stroke_ratio",
            "Greatest stroke ratio L_max / L_min (a cylinder's body holds its stroke)",
            "",
            default=2.0,
            low=1.0,
        ),
        Option(
            "min_sin_psi",
            float,
            0.05,
            "design",
            "Least sin(psi) over the motion, a margin from the singularity of eq. 3 (psi "
            "does not depend on the mounts: a check of the motion)",
            low=0.0,
            commands=("design",),
        ),
        _design_limit("max_stroke_speed", "Greatest stroke speed |L'| (pump flow)", "m/s"),
        Option(
            "stiffness_range",
            tuple,
            None,
            "design",
            "A robust design over 5 log-spaced base stiffnesses c in LO..HI (the motion's "
            "frame simulated at each; the limits hold at every one)",
            unit="N/m",
            low=0.0,
            low_open=True,
            optional=True,
            none="the problem's stiffness alone",
            commands=("design",),
        ),
        Option(
            "robust",
            str,
            "mean",
            "design",
            "How a robust design combines the objective over the stiffnesses: their mean or "
            "their (smooth) maximum",
            choices=("mean", "max"),
            commands=("design",),
        ),
        Option(
            "sensitivities",
            bool,
            False,
            "design",
            "Also the derivatives of the optimal objective and mounts with respect to c, m, "
            "m1, l1, l2 (implicit differentiation at the optimum), with a bar chart of their "
            "elasticities",
            commands=("design",),
        ),
        Option(
            "codesign",
            bool,
            False,
            "design",
            "Co-design: optimise the motion's control points and the mounts together for the "
            "rod-force objective (peak or rms), from the sequential design (motion first, then "
            "mounting)",
            commands=("design",),
        ),
        Option(
            "torque_weight",
            float,
            0.0,
            "design",
            "Co-design: the weight w of the torque term C_delta in the objective "
            "sqrt(F^2 + (w C_delta)^2)",
            unit="1/m",
            low=0.0,
            commands=("design",),
        ),
        Option(
            "chunk_size",
            int,
            64,
            "runner",
            "Points per chunk (one batched call, one file)",
            low=1,
            commands=("sweep",),
        ),
        Option(
            "steps_per_period",
            int,
            16,
            "runner",
            "Equal frame steps per natural period",
            low=1,
            commands=("sweep",),
        ),
        Option(
            "min_steps",
            int,
            64,
            "runner",
            "Minimum frame steps per motion",
            low=1,
            commands=("sweep",),
        ),
        Option(
            "force",
            bool,
            False,
            "runner",
            "Run a grid of more than 1e6 points, or one whose estimated memory exceeds this "
            "machine's, instead of refusing it (not part of the sweep's configuration)",
            commands=("sweep",),
        ),
        Option(
            "num_processes",
            int,
            None,
            "runner",
            "Processes that share the sweep's chunks (jax.distributed; not part of the sweep's "
            "configuration; docs/sweeps.md, Across machines)",
            low=1,
            optional=True,
            none="1, or the SLURM or MPI launch's",
            commands=("sweep",),
        ),
        Option(
            "process_id",
            int,
            None,
            "runner",
            "This process's number, 0 to num_processes - 1; process 0 writes sweep.json and "
            "assembles the dataset (not part of the sweep's configuration)",
            low=0,
            optional=True,
            none="0, or the SLURM or MPI launch's",
            commands=("sweep",),
        ),
        Option(
            "coordinator",
            str,
            None,
            "runner",
            "HOST:PORT of process 0's coordinator (jax.distributed; any free port on process "
            "0's host; not part of the sweep's configuration)",
            optional=True,
            none="found from a SLURM or Open MPI launch",
            commands=("sweep",),
        ),
    )
}


def options_for(command: str | None = None, *, section: str | None = None) -> list[Option]:
    """The options that `command` takes (`None`: the problem's, every command's), optionally
    of one `section`, in the schema's order."""
    return [
        o
        for o in OPTIONS.values()
        if (command in o.commands if command else o.section not in COMMAND_SECTIONS)
        and (section is None or o.section == section)
    ]


_SWEEP_WORDS = {
    "axis": "value or axis",
    "group": "value or list (one group each)",
    "fixed": "one value",
    "no": "default only (not yet)",
}


def options_table() -> str:
    """The Markdown table of every option (`docs/problem.md`), section by section: key and
    flag, unit, default, valid values, what `jboom sweep` takes, and the help text."""
    lines = []
    for section, title in SECTIONS.items():
        lines += [
            f"### {title}",
            "",
            "| key | flag | unit | default | valid | jboom sweep | description |",
            "|---|---|---|---|---|---|---|",
        ]
        for o in OPTIONS.values():
            if o.section != section:
                continue
            default = o.default_note()
            sweep = "runner setting" if o.section == "runner" else _SWEEP_WORDS[o.sweep]
            flag = f"`{o.flag} TERM=W`" if o.kind is dict else f"`{o.flag}`"
            cells = (f"`{o.name}`", flag, o.unit, default, o.range_text(), sweep, o.help)
            lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
        lines.append("")
    return "\n".join(lines)


#: The prefix of a criterion weight's sweep axis: `weight_residual` sweeps `--weight residual=`.
WEIGHT_AXIS = "weight_"


def axis_option(name: str) -> Option:
    """The `Option` of the sweep axis `name`: the option of that name, or `weights` for
    `weight_<term>`; `ParameterError` for a name that is neither."""
    if name.startswith(WEIGHT_AXIS) and name[len(WEIGHT_AXIS) :] in TERM_NAMES:
        return OPTIONS["weights"]
    check_keys({name: None}, "sweep")
    return OPTIONS[name]


def check_keys(mapping: Mapping, command: str | None = None) -> None:
    """Raise `ParameterError` for the first key of `mapping` that `command` does not take
    (`None`: a problem's keys), with the closest valid keys (`difflib.get_close_matches`)."""
    valid = [o.name for o in options_for(command)]
    for key in mapping:
        if key in valid:
            continue
        if key in OPTIONS:
            owner = "the sweep runner (jboom sweep)"
            if OPTIONS[key].section == "design":
                owner = "the mounting design (jboom design)"
            raise ParameterError(f"{key!r} is a setting of {owner}, not of a problem.")
        close = difflib.get_close_matches(str(key), valid, n=3)
        hint = f" Did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
        raise ParameterError(
            f"unknown configuration key {key!r}.{hint} Valid keys: {', '.join(valid)}."
        )


def merge_values(file_values: Mapping, command_line: Mapping) -> dict:
    """A configuration file's values overridden by the command line's, key by key; the
    criterion's `weights` merge term by term (a term on the command line overrides the
    file's weight of that term, the file's other terms stay)."""
    merged = dict(file_values)
    for key, value in command_line.items():
        old = merged.get(key)
        if key == "weights" and isinstance(old, Mapping) and isinstance(value, Mapping):
            value = {**old, **value}
        merged[key] = value
    return merged


#: The formats of a configuration file, by extension.
CONFIG_FORMATS = {".toml": "TOML", ".json": "JSON"}


def _unique_keys(pairs) -> dict:
    """A JSON object's pairs as a mapping; a key given twice is an error naming it."""
    mapping = {}
    for key, value in pairs:
        if key in mapping:
            raise ParameterError(f"key {key!r} is given twice; give it once.")
        mapping[key] = value
    return mapping


def load_config_file(path: str | Path) -> dict:
    """Read a configuration file into a mapping (checked by its consumer): UTF-8 text, TOML
    or JSON by its extension (`CONFIG_FORMATS`); a key given twice is an error."""
    path = Path(path)
    kind = CONFIG_FORMATS.get(path.suffix.lower())
    if kind is None:
        raise ParameterError(
            f"configuration file {path}: unknown format {path.suffix or '(no extension)'}; "
            f"use one of {', '.join(CONFIG_FORMATS)} ({', '.join(CONFIG_FORMATS.values())})."
        )
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as error:
        raise ParameterError(f"cannot read configuration file {path}: {error}") from error
    except UnicodeDecodeError as error:
        raise ParameterError(
            f"configuration file {path} is not UTF-8 text (byte {error.start} is "
            f"0x{error.object[error.start]:02x}); save it as UTF-8."
        ) from None
    try:
        if kind == "TOML":
            data = tomllib.loads(text)
        else:
            data = json.loads(text, object_pairs_hook=_unique_keys)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError, ParameterError) as error:
        raise ParameterError(f"malformed {kind} configuration file {path}: {error}") from None
    if not isinstance(data, dict):
        raise ParameterError(f"configuration file {path} must hold a mapping of keys to values.")
    return data
