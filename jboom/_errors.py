"""Exceptions raised by jboom. Each message names the offending value and how to fix it."""

__all__ = [
    "JboomError",
    "ParameterError",
    "GeometryError",
    "SimulationError",
    "OptimizationError",
    "OutputFolderError",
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


class OutputFolderError(JboomError, OSError):
    """An output folder cannot take a result: it holds something jboom would not replace, it
    is in use by another run, or it cannot be written (checked before anything is computed)."""
