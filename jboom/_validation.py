"""Checks of user input that run on concrete values and are skipped on JAX tracers."""

from __future__ import annotations

import jax
import numpy as np

from ._errors import ParameterError, format_value

__all__ = ["concrete_or_none", "require"]


def concrete_or_none(value):
    """`value` as a NumPy array, or `None` when it is a tracer (inside jit/vmap/grad)."""
    if isinstance(value, jax.core.Tracer):
        return None
    return np.asarray(value)


def require(name: str, value, *, positive=False, non_negative=False, fix: str = "") -> None:
    """Raise `ParameterError` naming `name` if a concrete `value` is non-finite or out of range.

    Tracers pass unchecked: validation happens once, where the user builds the object.
    """
    v = concrete_or_none(value)
    if v is None:
        return
    hint = f" {fix}" if fix else ""
    for bad, what in (
        (~np.isfinite(v), "finite"),
        (~(v > 0) if positive else None, "positive"),
        (~(v >= 0) if non_negative else None, "non-negative"),
    ):
        if bad is not None and np.any(bad):
            raise ParameterError(f"{name} must be {what}, got {_offending(v, bad)}.{hint}")


def _offending(v: np.ndarray, bad: np.ndarray) -> str:
    """The values of `v` where `bad` holds (a scalar: itself), as a message shows them."""
    if v.ndim == 0:
        return format_value(v)
    return f"{format_value(v[bad])} (of {v.size} values)"
