"""Exceptions raised by jboom. Each message names the offending value and how to fix it."""

__all__ = [
    "DerivativeError",
    "GeometryError",
    "JboomError",
    "OutputFolderError",
    "OptimizationError",
    "ParameterError",
    "SimulationError",
    "format_value",
]


class JboomError(Exception):
    """Base class of every error jboom raises on purpose."""


class ParameterError(JboomError, ValueError):
    """A physical parameter, duration, angle or numerical setting is out of its valid range."""


class GeometryError(JboomError, ValueError):
    """The cylinder geometry makes eq. (3) singular (sin psi = 0 or zero cylinder length)."""


class SimulationError(JboomError, RuntimeError):
    """The diffrax simulation failed (step limit reached, non-finite state, ...)."""


class OptimizationError(JboomError, RuntimeError):
    """The optimizer diverged (non-finite criterion) or failed to produce a usable motion."""


class DerivativeError(JboomError, NotImplementedError):
    """A derivative was asked of a result that jboom cannot differentiate (e.g. a constrained
    optimum with respect to the parameters): raised when the derivative is traced, rather than
    returning zero."""


class OutputFolderError(JboomError, OSError):
    """An output folder cannot take a result: it holds something jboom would not replace, it
    is in use by another run, or it cannot be written (checked before anything is computed)."""


def format_value(value, unit: str = "", digits: int = 6) -> str:
    """`value` as an error message shows it: a number plain and rounded to `digits`
    significant digits (`60`, `-300`, `1.5e-07`, never `np.float64(59.99999999999999)` or
    `array(-300.)`), an array as a short list of such numbers, followed by `unit` if given;
    text and other objects as their `repr`."""
    import numpy as np

    if isinstance(value, str):
        text = repr(value)
    elif isinstance(value, bool | np.bool_):
        text = str(bool(value))
    else:
        try:
            array = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            text = repr(value)
        else:
            numbers = [f"{x:.{digits}g}" for x in array.ravel()]
            if array.ndim == 0:
                text = numbers[0]
            else:
                if len(numbers) > 6:
                    numbers = [*numbers[:3], "...", *numbers[-2:]]
                text = "[" + ", ".join(numbers) + "]"
    return f"{text} {unit}" if unit else text
