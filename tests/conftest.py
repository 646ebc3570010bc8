"""Test configuration: float64 everywhere (the library itself never flips global JAX config),
and no persistent compilation cache from in-process CLI runs (tests stay hermetic)."""

import os

os.environ["JBOOM_NO_CACHE"] = "1"

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
