"""The package's imports point one way (docs/architecture.md): cli -> io, studies -> problems ->
criteria -> simulation -> motion -> model, with the generic optimizers at the bottom beside the
model and the foundations (errors, checks) beneath everything. Read from the source (every
import, those inside functions included), so no import cycle between parts can hide."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "jboom"

#: each part of the package and its level: a part imports only parts of lower levels
LEVELS = {
    "_errors": 0,
    "_lazy": 0,
    "_validation": 1,
    "reference": 1,
    "_optim": 2,
    "_model": 2,
    "_motion": 3,
    "_simulation": 4,
    "_criteria": 5,
    "_problems": 6,
    "_io": 7,
    "_studies": 8,
    "cli": 9,
    "io": 9,
    "__init__": 10,
}
#: parts that know nothing of booms: they import foundations only
GENERIC = {"_optim": {"_errors", "_validation"}, "reference": {"_lazy", "_errors"}}


def _module(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """The jboom modules that `path` imports, anywhere in it."""
    module = _module(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if node.module is None:
                found |= {f"{target}.{alias.name}" for alias in node.names}
            elif target.startswith("jboom"):
                found.add(target)
        elif isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names if alias.name.startswith("jboom")}
    return {name for name in found if name.startswith("jboom")}


def _part(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


FILES = sorted(PACKAGE.rglob("*.py"))


def test_every_part_has_a_level():
    assert {_part(_module(path)) for path in FILES} <= set(LEVELS)


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.relative_to(PACKAGE).as_posix())
def test_imports_point_down(path):
    here = _part(_module(path))
    for target in _imports(path):
        there = _part(target)
        if there == here:
            continue
        assert LEVELS[there] < LEVELS[here], f"{_module(path)} imports {target}: upward"
        if here in GENERIC:
            assert there in GENERIC[here], f"{_module(path)} imports {target}"
