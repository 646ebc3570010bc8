"""Test configuration: float64 everywhere (the library itself never flips global JAX config),
and no persistent compilation cache from in-process CLI runs (tests stay hermetic)."""

import os

os.environ["JBOOM_NO_CACHE"] = "1"

# The tests are dominated by XLA compilation: compile as `jboom optimize` does (see
# `jboom.cli._common.quick_compile_flags`; about 2x faster test runs, results equal to round-off).
# JBOOM_TEST_XLA_DEFAULTS=1 keeps XLA's defaults.
if os.environ.get("JBOOM_TEST_XLA_DEFAULTS", "") in ("", "0"):
    from jboom.cli._common import quick_compile_flags

    _flags = os.environ.get("XLA_FLAGS", "")
    _extra = [f for f in quick_compile_flags() if f.split("=")[0] not in _flags]
    os.environ["XLA_FLAGS"] = " ".join([_flags, *_extra]).strip()

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)


def pytest_addoption(parser):
    parser.addoption(
        "--shard",
        default=None,
        metavar="K/N",
        help="Run only the test files of shard K of N (files in sorted order, file i in shard "
        "i mod N), so that N processes can share the run: e.g. CI's slow tests on two cores.",
    )


def pytest_collection_modifyitems(config, items):
    shard = config.getoption("--shard")
    if shard is None:
        return
    k, n = (int(x) for x in shard.split("/"))
    if not 0 <= k < n:
        raise ValueError(f"--shard K/N needs 0 <= K < N, got {shard!r}")
    files = sorted({item.path for item in items})
    mine = {path for i, path in enumerate(files) if i % n == k}
    selected = [item for item in items if item.path in mine]
    config.hook.pytest_deselected(items=[item for item in items if item.path not in mine])
    items[:] = selected
