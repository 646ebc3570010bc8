"""Lazy re-exports for a public namespace (PEP 562): a name's defining module is imported on
the first access to the name, so that importing the namespace costs nothing until it is used."""

from __future__ import annotations

import importlib

__all__ = ["lazy_exports"]


def lazy_exports(package: str, exports: dict[str, str], namespace: dict, submodules=()):
    """The module-level `__getattr__` and `__dir__` of the package `package`.

    **Arguments:**
    - `exports`: public name -> module (relative to `package`) that defines it;
    - `namespace`: the package's `globals()`, where a loaded name is cached;
    - `submodules`: names of public submodules, imported on first access as attributes.
    """

    def __getattr__(name):
        if name in submodules:
            return importlib.import_module(f"{package}.{name}")
        try:
            module = exports[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        namespace[name] = value
        return value

    def __dir__():
        return sorted({*namespace, *exports, *submodules})

    return __getattr__, __dir__
