"""The public API: one export list per namespace, every exported name resolves and is
documented, the docs and the experiments use public names only, and the CLI's start-up and
`import jboom` leave JAX alone."""

import ast
import importlib
import inspect
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import jboom
import jboom.io
import jboom.reference

ROOT = Path(__file__).resolve().parent.parent
#: the lazy namespaces: module -> its `_EXPORTS` (public name -> defining module)
LAZY = {"jboom": jboom, "jboom.reference": jboom.reference}
NAMESPACES = [jboom, jboom.reference, jboom.io]


def _type_checking_imports(module) -> dict[str, str]:
    """name -> relative module of the `from .module import name as name` lines of the
    module's `if TYPE_CHECKING:` block."""
    tree = ast.parse(Path(module.__file__).read_text())
    blocks = [
        node
        for node in tree.body
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING"
    ]
    assert len(blocks) == 1, "one `if TYPE_CHECKING:` block"
    imports = {}
    for node in blocks[0].body:
        assert isinstance(node, ast.ImportFrom) and node.level == 1, ast.dump(node)
        for alias in node.names:
            assert alias.asname == alias.name, f"re-export {alias.name} as itself"
            assert alias.name not in imports, f"{alias.name} imported twice"
            imports[alias.name] = node.module
    return imports


@pytest.mark.parametrize("name", sorted(LAZY))
def test_one_export_list(name):
    module = LAZY[name]
    assert module.__all__ == sorted(module._EXPORTS)
    assert _type_checking_imports(module) == module._EXPORTS
    assert set(module.__all__) <= set(dir(module))


def _documented_constant(obj, name) -> bool:
    """A data constant is documented by a `#:` comment right above its assignment."""
    for module in sys.modules.copy().values():
        file = getattr(module, "__file__", None) or ""
        if not file.startswith(str(ROOT / "jboom")) or getattr(module, name, None) is not obj:
            continue
        lines = Path(file).read_text().splitlines()
        for i, line in enumerate(lines):
            if re.match(rf"{name}\s*(:[^=]*)?=", line) and i and lines[i - 1].startswith("#:"):
                return True
    return False


@pytest.mark.parametrize(
    "namespace, name",
    [(ns.__name__, name) for ns in NAMESPACES for name in ns.__all__],
)
def test_every_export_resolves_and_is_documented(namespace, name):
    module = importlib.import_module(namespace)
    obj = getattr(module, name)
    if inspect.isclass(obj) or callable(obj):
        doc = obj.__doc__ if inspect.isclass(obj) else inspect.getdoc(obj)
        assert doc and doc.strip(), f"{namespace}.{name} has no docstring"
        # a dataclass without a docstring gets its signature as `__doc__`
        assert not doc.startswith(f"{name}("), f"{namespace}.{name} has no docstring"
    else:
        assert _documented_constant(obj, name), f"{namespace}.{name} needs a `#:` comment"


def test_exports_are_defined_where_the_list_says():
    for namespace, module in LAZY.items():
        for name, where in module._EXPORTS.items():
            defining = importlib.import_module(f"{namespace}.{where}")
            assert getattr(defining, name) is getattr(module, name), name


def _resolve(path: str):
    """`jboom.a.b.c` by attribute access from `jboom`, importing submodules on the way."""
    obj, parts = jboom, path.split(".")[1:]
    for i, part in enumerate(parts):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            obj = importlib.import_module(".".join(["jboom", *parts[: i + 1]]))
    return obj


def test_names_the_docs_and_readme_use_resolve():
    """Every public `jboom.X...` that README.md and docs/*.md write exists (private modules
    that the design pages describe, `jboom._...`, are not part of the API)."""
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    missing = []
    for page in pages:
        for match in re.finditer(r"\bjboom(?:\.[A-Za-z]\w*)+", page.read_text()):
            path = match.group(0)
            try:
                _resolve(path)
            except (AttributeError, ModuleNotFoundError):
                missing.append(f"{page.name}: {path}")
    assert not missing, missing


def test_experiments_use_public_names_only():
    offenders = [
        f"{path.name}:{number}: {line.strip()}"
        for path in sorted((ROOT / "experiments").glob("*.py"))
        for number, line in enumerate(path.read_text().splitlines(), 1)
        if re.search(r"\bjboom\._", line)
    ]
    assert not offenders, offenders


def _python(code: str) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_cli_help_imports_no_jax():
    out = _python(
        "import contextlib, io, json, sys\n"
        "from jboom.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()) as help_text:\n"
        "    try:\n"
        "        main(['--help'])\n"
        "    except SystemExit as stop:\n"
        "        assert stop.code in (0, None), stop.code\n"
        "assert 'optimize' in help_text.getvalue()\n"
        "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in "
        "('jax', 'jaxlib', 'equinox', 'diffrax', 'optax'))))\n"
    )
    assert out == []


def test_import_jboom_leaves_jax_config_alone():
    """`import jboom` and its namespaces, and loading every exported name, neither import
    casadi nor flip `jax_enable_x64` (tests and users choose the precision)."""
    out = _python(
        "import json, sys\n"
        "import jax\n"
        "before = bool(jax.config.jax_enable_x64)\n"
        "import jboom, jboom.io, jboom.reference\n"
        "for ns in (jboom, jboom.io, jboom.reference):\n"
        "    for name in ns.__all__:\n"
        "        getattr(ns, name)\n"
        "jboom.BoomParameters()\n"
        "print(json.dumps([before, bool(jax.config.jax_enable_x64), 'casadi' in sys.modules]))\n"
    )
    assert out == [False, False, False]


def test_reference_loads_lazily():
    out = _python(
        "import json, sys\n"
        "import jboom.reference\n"
        "loaded = [m for m in sys.modules if m.split('.')[0] in ('jax', 'casadi', 'scipy')]\n"
        "print(json.dumps(loaded))\n"
    )
    assert out == []


def test_api_reference_is_current():
    """docs/api.md is what `experiments/api_reference.py` writes from the export lists."""
    script = Path(__file__).resolve().parents[1] / "experiments" / "api_reference.py"
    done = subprocess.run(
        [sys.executable, str(script), "--check"], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
