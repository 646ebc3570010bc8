"""Checks of user input that run on concrete values and are skipped on JAX tracers."""

from __future__ import annotations

import jax
import numpy as np

from ._errors import ParameterError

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
    if not np.all(np.isfinite(v)):
        raise ParameterError(f"{name} must be finite, got {v!r}.{hint}")
    if positive and not np.all(v > 0):
        raise ParameterError(f"{name} must be positive, got {v!r}.{hint}")
    if non_negative and not np.all(v >= 0):
        raise ParameterError(f"{name} must be non-negative, got {v!r}.{hint}")
