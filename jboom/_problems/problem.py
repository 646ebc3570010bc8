"""One optimization problem, described by the values of the schema's options
(`jboom._problems.schema.OPTIONS`) in the user's units, and the library objects it yields.

A `Problem` is what `jboom optimize` solves and what every point of `jboom sweep` solves; it is
written back (`Problem.to_dict`) as the `config.json` beside a result, which reads back into
the same problem.
"""

from __future__ import annotations

import json
from collections.abc import Mapping

from .._errors import ParameterError
from .schema import OPTIONS, RTOL_FLOOR, check_keys, load_config_file, options_for

# The model objects are built on demand (the imports are inside the methods), so that reading
# and checking options does not import JAX: the CLI configures JAX first.

__all__ = ["AUTO_START", "Problem"]

#: The first number of control points that the automatic choice of `n_control` tries (or
#: the smallest the spline space allows, if more).
AUTO_START = 20


class Problem:
    """An optimization problem: every option of the schema, defaults filled in. Defaults: the
    paper's case (45 deg -> 85 deg in 1 s, RMS torque, eq. 5).

    Built from a mapping of option names to values and/or keywords
    (`Problem({"stiffness": 1e6}, duration=3.0)`, `Problem.from_file("case.toml")`); the
    values are read as attributes (`problem.stiffness`). Angles in degrees, everything else
    SI. Checked at construction: each value against its option's type and range, then the
    options together (the model objects are built once, which runs their checks).

    `n_control` `None` (the default): in boom mode `jboom.optimize` chooses it from `rtol`
    (`jboom._studies.refine`), starting from `space()`'s `AUTO_START` control points; in
    cylinder mode it is the cylinder-mode resolution of `jboom.optimize_cylinder_motion`.
    Defaults that depend on the mode: in cylinder mode `frame_start` is `"equilibrium"`. `None` for `boom_inertia`/`frame_inertia` means $J_1 = m_1 l_1^2/3$,
    $J_2 = m_2 l_2^2/3$, for `frame_gravity_arm` $l_2$ as the paper writes (2b); for a bound
    `max_*`, no bound; for `gtol`, 1e-8, or 1e-6 when a term needs the simulation (the
    optimum's value is then within $\\lambda^2/2 \\approx 5\\cdot10^{-13}$ of the loss, below
    the simulation's accuracy, while its round-off keeps the decrement from reaching 1e-8).

    The criterion: `weights` maps term names (`jboom.TERMS`) to weights, with `torque`
    weighted 1 unless given; `rate_weight` is $\\delta$ (s) in the torque term
    $\\sqrt{\\frac1T\\int (M^2 + \\delta^2\\dot M^2)dt}$. `frame_solver` `"duhamel"` (the end
    state by variation of constants) needs boom mode and `residual` as the only simulated
    term. Constraints (`jboom.MotionConstraints`) are boom-mode only: cylinder mode always
    ends with the frame at rest in equilibrium (its `constraints()`), and needs a base stiff
    enough for a unique cylinder-held equilibrium, $c l_2^2 > S + m_2 g\\,\\mathrm{arm}$.
    """

    __slots__ = ("_given", "_values")

    def __init__(self, values: Mapping | None = None, /, **options):
        given = {**(values or {}), **options}
        check_keys(given)
        mode = OPTIONS["mode"].check(given.get("mode", OPTIONS["mode"].default))
        resolved = {}
        for option in options_for():
            value = given[option.name] if option.name in given else option.default_for(mode)
            resolved[option.name] = option.check(value)
        object.__setattr__(self, "_given", given)
        object.__setattr__(self, "_values", resolved)
        self._check()

    @classmethod
    def from_mapping(cls, mapping: Mapping) -> Problem:
        return cls(mapping)

    @classmethod
    def from_file(cls, path, **overrides) -> Problem:
        """The problem of a JSON or TOML file of option keys, `overrides` replacing its keys."""
        return cls(load_config_file(path), **overrides)

    # -- values ---------------------------------------------------------------------------

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(f"'Problem' has no option {name!r}") from None

    def __setattr__(self, name, value):
        raise AttributeError("a Problem is immutable: use Problem.replace(...)")

    def __reduce__(self):
        return (Problem, (self._given,))

    def __eq__(self, other):
        return isinstance(other, Problem) and self._values == other._values

    def __hash__(self):
        return hash(json.dumps(self._values, sort_keys=True))

    def __repr__(self):
        items = ", ".join(f"{k}={v!r}" for k, v in self._given.items())
        return f"Problem({items})"

    @property
    def given(self) -> dict:
        """The values given at construction (the rest are defaults)."""
        return dict(self._given)

    def replace(self, **changes) -> Problem:
        """The problem with `changes` to the given values (defaults follow, e.g. the mode's)."""
        return Problem(self._given, **changes)

    def to_dict(self) -> dict:
        """Every option's value (defaults included): reads back into the same problem."""
        return {k: dict(v) if isinstance(v, dict) else v for k, v in self._values.items()}

    def _si(self, section: str, overrides: Mapping | None):
        """The options of `section` in SI units, keyword arguments of its model object, with
        `overrides` (user units; e.g. arrays of a batch) for some of them."""
        overrides = overrides or {}
        return {
            o.name: o.to_si(overrides.get(o.name, self._values[o.name]))
            for o in options_for(section=section)
        }

    # -- checks ---------------------------------------------------------------------------

    def _check(self):
        if self.mode == "cylinder":
            self._check_cylinder_mode()
        for name in ("rtol", "curve_rtol"):
            if self._values[name] < RTOL_FLOOR:
                raise ParameterError(
                    f"{name} = {self._values[name]:g} is below what float64 can reach: the "
                    f"achievable floor is {RTOL_FLOOR:g} (round-off of the criterion's "
                    f"quadrature and of the optima it compares). Give {name} >= {RTOL_FLOOR:g}."
                )
        if self.n_control is not None and self.n_control > self.max_n_control:
            raise ParameterError(
                f"n_control = {self.n_control} exceeds max_n_control = {self.max_n_control}; "
                "raise --max-n-control or give fewer control points."
            )
        # Build the model objects once to run their checks now, before any work is done.
        self.parameters()
        self.manoeuvre()
        self.space()
        self.criterion()
        self.minimize_settings()
        self.constraints()

    def _check_cylinder_mode(self):
        if self.frame_start != "equilibrium":
            raise ParameterError(
                "cylinder mode starts the frame at rest in equilibrium (the cylinder holds "
                f"psi(0)): frame_start must be 'equilibrium', got {self.frame_start!r}."
            )
        for option in options_for(section="constraints"):
            if option.name != "constraint_method" and self._values[option.name] not in (
                None,
                False,
            ):
                raise ParameterError(
                    f"{option.name} is a boom-mode constraint (cylinder mode always ends with "
                    "the frame at rest in equilibrium, and has no bounds yet): drop it or use "
                    "--mode boom."
                )
        from .cylinder import check_held_stability

        check_held_stability(self.parameters())

    # -- the library objects --------------------------------------------------------------

    def parameters(self, overrides: Mapping | None = None):
        """The `BoomParameters` (SI units, radians); `overrides` replaces model values (user
        units; arrays give a batch)."""
        from .._model.parameters import BoomParameters

        return BoomParameters(**self._si("model", overrides))

    def manoeuvre(self, overrides: Mapping | None = None):
        """The `Manoeuvre` (radians), with `overrides` as for `parameters`."""
        from .._motion.trajectory import Manoeuvre

        return Manoeuvre(**self._si("manoeuvre", overrides))

    def space(self, n_control: int | None = None, params=None, duration=None):
        """The `SplineSpace` of $\\alpha$ with `n_control` control points (default: this
        problem's; without one, in boom mode the first one the automatic choice tries,
        `AUTO_START` or the smallest the degree and ends allow, and in cylinder mode the
        default resolution of `jboom._problems.cylinder.default_alpha_space` for the frame of
        `params` over `duration`: default this problem's; a batch sizes it for its stiffest
        point and longest duration), with these ends and monotone."""
        from .._motion.trajectory import END_CONDITIONS, SplineSpace

        options = dict(degree=self.degree, ends=self.ends, monotone=self.monotone)
        n_control = self.n_control if n_control is None else n_control
        if n_control is None and self.mode == "cylinder":
            from .cylinder import default_alpha_space

            params = self.parameters() if params is None else params
            duration = self.duration if duration is None else duration
            return default_alpha_space(params, duration, **options)
        if n_control is None:
            smallest = max(self.degree + 1, 2 * END_CONDITIONS[self.ends] + 1)
            n_control = max(AUTO_START, smallest)
        return SplineSpace(n_control=n_control, **options)

    def criterion(self, params=None, duration=None, steps_per_period: int = 20):
        """The `WeightedCriterion`: its simulated terms use equal steps, `steps_per_period`
        per frame period, for the frame of `params` over `duration` (default: this problem's;
        a batch sizes them for its stiffest point and longest duration)."""
        from .._criteria.criteria import WeightedCriterion
        from .._simulation.frame import equal_step_settings, fixed_steps_for

        params = self.parameters() if params is None else params
        duration = self.duration if duration is None else duration
        steps = fixed_steps_for(params, duration, steps_per_period)
        criterion = WeightedCriterion(
            {"torque": 1.0, **self.weights},
            self.rate_weight,
            frame_start=self.frame_start,
            simulation=equal_step_settings(params, duration, steps, self.frame_solver),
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

    @property
    def trivial_criterion(self) -> bool:
        """Whether the criterion is the RMS torque alone (eq. 5): no weights, no rate."""
        return not self.weights and self.rate_weight == 0

    def constraints(self):
        """The `jboom.MotionConstraints` (bounds in SI units), or `None` if none is set. In
        cylinder mode, the frame's terminal condition: `MotionConstraints(zero_residual=True)`
        with this `constraint_method` (`jboom.optimize_cylinder_motion` solves the problem in
        that form)."""
        values = self._si("constraints", None)
        method = values.pop("constraint_method")
        if self.mode == "cylinder":
            values["zero_residual"] = True
        if not values["zero_residual"] and all(
            v is None for k, v in values.items() if k != "zero_residual"
        ):
            return None
        from .._criteria.constraints import MotionConstraints

        return MotionConstraints(**values, method=method)

    def effective_gtol(self) -> float:
        """`gtol`, or its default: 1e-8, 1e-6 when a term needs the simulation."""
        if self.gtol is not None:
            return self.gtol
        return 1e-6 if self.criterion().needs_simulation else 1e-8

    def minimize_settings(self):
        """The `MinimizeSettings` (iteration cap, tolerance)."""
        from .._optim.minimize import MinimizeSettings

        return MinimizeSettings(max_iterations=self.max_iterations, gtol=self.effective_gtol())
