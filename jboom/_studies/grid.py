"""Grids of a parameter sweep: value specifications, cartesian products and chunks.

A value specification is text, as typed on the command line or written in a config file:

- `START:STOP:N`: N equally spaced values from START to STOP (both included);
- `START:STOP:N:log`: N values equally spaced in log scale (START and STOP positive);
- `A,B,C`: a list of values (at least one; no repeats);
- a number (a list of one value).

A config file may also give a list of numbers. An integer option (`n_control`, `degree`) takes
the same specifications with integer values (`parse_values(..., integer=True)`); an option of
named choices (`ends`, `frame_start`) or a boolean one (`monotone`) takes a list of its values
(`parse_choices`: `rest,smooth`, or a list in a config file): a *categorical* axis. Pure
NumPy: nothing here imports JAX.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .._errors import ParameterError

__all__ = [
    "Axis",
    "check_positive",
    "chunk_slices",
    "parse_choices",
    "parse_values",
    "product_points",
]

SPACINGS = ("linear", "log")


class Axis:
    """One swept parameter: its `name`, its `values` (in the user's units: float64, or int64,
    text or booleans for integer, named-choice and boolean options) and their `spacing`
    (`"linear"`, `"log"` or `"list"`; plots use a log axis for `"log"`)."""

    def __init__(self, name: str, values, spacing: str = "list"):
        self.name = name
        values = np.asarray(values).reshape(-1)
        if values.dtype.kind == "i":
            values = values.astype(np.int64)
        elif values.dtype.kind not in "bU":
            values = values.astype(float)
        self.values = values
        self.values.setflags(write=False)
        self.spacing = spacing

    @property
    def categorical(self) -> bool:
        """Whether the values are named choices or booleans rather than numbers."""
        return self.values.dtype.kind in "bU"

    def __len__(self) -> int:
        return self.values.size

    def __repr__(self) -> str:
        return f"Axis({self.name!r}, {self.values.tolist()!r}, spacing={self.spacing!r})"

    def to_dict(self) -> dict:
        return {"name": self.name, "spacing": self.spacing, "values": self.values.tolist()}


def _number(text: str, name: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ParameterError(f"{name}: {what} {text.strip()!r} is not a number.") from None
    if not math.isfinite(value):
        raise ParameterError(f"{name}: {what} {text.strip()!r} is not finite.")
    return value


def _count(text: str, name: str, spec: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise ParameterError(
            f"{name}: the number of points N in {spec!r} must be an integer, got {text!r}."
        ) from None
    if n < 1:
        raise ParameterError(f"{name}: the number of points N in {spec!r} must be >= 1, got {n}.")
    return n


def parse_values(spec, name: str = "value", *, integer: bool = False) -> Axis:
    """Parse a value specification (see the module's docstring) into an `Axis` named `name`.

    `spec` is a string, a number or a sequence of numbers. Raises `ParameterError` naming the
    parameter and the offending text for empty or malformed input, N < 1, non-finite values,
    a log range with a non-positive end, or repeated values; with `integer`, also for a value
    that is not a whole number (the axis then holds integers).
    """
    axis = _parse_numbers(spec, name)
    if not integer:
        return axis
    whole = np.round(axis.values)
    if np.any(whole != axis.values):
        bad = axis.values[np.argmax(whole != axis.values)]
        raise ParameterError(f"{name}: value {bad:g} is not an integer; give whole numbers.")
    if len(np.unique(whole)) != len(whole):
        raise ParameterError(f"{name}: the range {spec!r} repeats integer values.")
    return Axis(name, whole.astype(np.int64), axis.spacing)


def parse_choices(spec, name: str, choices: tuple) -> Axis:
    """Parse a list of named choices (`"rest,smooth"`, or a sequence) or booleans (a sequence
    of `True`/`False`, or `"true,false"`, when `choices` is `(False, True)`) into a categorical
    `Axis`; each value must be one of `choices`, none repeated."""
    boolean = choices == (False, True)
    if isinstance(spec, str):
        items = [p.strip() for p in spec.split(",")]
        if boolean:
            words = {"true": True, "false": False}
            items = [words.get(p.lower(), p) for p in items]
    elif isinstance(spec, Sequence):
        items = list(spec)
    else:
        items = [spec]
    if not items:
        raise ParameterError(f"{name}: the list of values is empty.")
    for item in items:
        if item not in choices or (boolean and not isinstance(item, bool)):
            valid = "true, false" if boolean else ", ".join(choices)
            raise ParameterError(f"{name}: {item!r} is not one of {valid}.")
    if len(set(items)) != len(items):
        raise ParameterError(f"{name}: repeated value(s) in {spec!r}.")
    return Axis(name, np.asarray(items, dtype=bool if boolean else str), "list")


def _parse_numbers(spec, name: str) -> Axis:
    if isinstance(spec, bool):
        raise ParameterError(f"{name}: expected a number, range or list, got {spec!r}.")
    if isinstance(spec, int | float):
        return _parse_numbers(repr(float(spec)), name)
    if isinstance(spec, Sequence) and not isinstance(spec, str):
        if len(spec) == 0:
            raise ParameterError(f"{name}: the list of values is empty.")
        for item in spec:
            if isinstance(item, bool) or not isinstance(item, int | float):
                raise ParameterError(f"{name}: list item {item!r} is not a number.")
        return _parse_numbers(",".join(repr(float(v)) for v in spec), name)
    if not isinstance(spec, str):
        raise ParameterError(f"{name}: expected a number, range or list, got {spec!r}.")
    text = spec.strip()
    if not text:
        raise ParameterError(f"{name}: the value specification is empty.")
    if ":" in text:
        parts = [p.strip() for p in text.split(":")]
        if len(parts) not in (3, 4):
            raise ParameterError(
                f"{name}: malformed range {text!r}; expected START:STOP:N or START:STOP:N:log."
            )
        start = _number(parts[0], name, "range start")
        stop = _number(parts[1], name, "range stop")
        n = _count(parts[2], name, text)
        spacing = parts[3].lower() if len(parts) == 4 else "linear"
        if spacing not in SPACINGS:
            raise ParameterError(
                f"{name}: unknown spacing {parts[3]!r} in {text!r}; use 'log' or leave it out."
            )
        if n > 1 and start == stop:
            raise ParameterError(f"{name}: range {text!r} has N = {n} points but START == STOP.")
        if spacing == "log":
            if start <= 0 or stop <= 0:
                raise ParameterError(
                    f"{name}: a log range needs positive START and STOP, got {text!r}."
                )
            values = np.geomspace(start, stop, n)
        else:
            values = np.linspace(start, stop, n)
        return Axis(name, values, spacing)
    items = [p.strip() for p in text.split(",")]
    if any(not p for p in items):
        raise ParameterError(f"{name}: empty item in the list {text!r}.")
    values = np.array([_number(p, name, "list item") for p in items])
    _, counts = np.unique(values, return_counts=True)
    if np.any(counts > 1):
        repeated = sorted(set(values[np.isin(values, np.unique(values)[counts > 1])].tolist()))
        raise ParameterError(f"{name}: repeated value(s) {repeated} in {text!r}.")
    return Axis(name, values, "list")


def product_points(axes: Sequence[Axis]) -> dict[str, np.ndarray]:
    """The cartesian product of `axes` as flat arrays, one per axis name, in C order (the last
    axis varies fastest): point `i` has grid index `np.unravel_index(i, shape)`."""
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        raise ParameterError(f"a parameter is swept twice: {names}.")
    if not axes:
        return {}
    grids = np.meshgrid(*[a.values for a in axes], indexing="ij")
    return {a.name: g.reshape(-1) for a, g in zip(axes, grids, strict=True)}


def chunk_slices(order: np.ndarray, chunk_size: int) -> list[np.ndarray]:
    """Split the point indices `order` (a permutation) into consecutive chunks of at most
    `chunk_size` points."""
    if not (isinstance(chunk_size, int) and not isinstance(chunk_size, bool) and chunk_size >= 1):
        raise ParameterError(f"chunk_size must be an integer >= 1, got {chunk_size!r}.")
    order = np.asarray(order)
    return [order[i : i + chunk_size] for i in range(0, order.size, chunk_size)]


def check_positive(axis: Axis, *, allow_zero: bool = False, unit: str = "") -> None:
    """Raise `ParameterError` naming the first value of `axis` that is not positive (or
    negative, with `allow_zero`)."""
    bad = axis.values < 0 if allow_zero else axis.values <= 0
    if np.any(bad):
        i = int(np.argmax(bad))
        need = "non-negative" if allow_zero else "positive"
        raise ParameterError(
            f"{axis.name}: value {axis.values[i]:g}{unit} (point {i + 1} of {len(axis)}) is not "
            f"{need}."
        )
