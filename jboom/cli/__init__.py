"""The `jboom` command line: `jboom optimize`, `jboom sweep`, `jboom plot`."""

from .main import main as main

__all__ = ["main"]
