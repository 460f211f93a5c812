"""Packages whose public names load on first use: :func:`lazy_exports`.

A package lists ``{public name: submodule}`` and gets the module-level ``__getattr__`` and
``__dir__`` that import the submodule the first time one of its names is asked for, so importing
the package itself loads nothing heavy (torch, PyBullet, the compiled core)::

    _EXPORTS = {"GraphPlacement": "graph_placement", ...}
    __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, exports: Mapping[str, str], *, listed: Iterable[str] | None = None
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` of the package named ``package`` whose names ``exports`` maps to
    the submodules (relative to the package) that define them; a name, once loaded, is kept in the
    package's namespace (later lookups skip ``__getattr__``).  ``dir()`` lists ``listed`` when
    given (e.g. the package's ``__all__``), else the package's namespace and the exports."""
    module = sys.modules[package]
    shown = None if listed is None else sorted(listed)

    def __getattr__(name: str) -> Any:
        if name in exports:
            value = getattr(importlib.import_module(f".{exports[name]}", package), name)
            setattr(module, name, value)
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        if shown is not None:
            return list(shown)
        return sorted(set(vars(module)) | set(exports))

    return __getattr__, __dir__
