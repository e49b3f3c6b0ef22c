"""Lazy public names of a package (PEP 562): each imported from its module on first access."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable, Mapping
from types import ModuleType
from typing import Any


def lazy_names(
    package: str, modules: Mapping[str, str], public: Iterable[str], namespace: dict[str, Any]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of ``package``, whose names ``modules`` maps to their modules.

    :param package: the package's ``__name__``
    :param modules: public name -> the module that defines it
    :param public: the package's ``__all__``
    :param namespace: the package's ``globals()`` (a name, once imported, is stored there and skips ``__getattr__``)
    """
    names = sorted(set(public))

    def __getattr__(name: str) -> Any:
        module = modules.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value  # later lookups skip __getattr__
        return value

    def __dir__() -> list[str]:
        """The public names, and the submodules imported so far."""
        loaded = {n for n, v in namespace.items() if isinstance(v, ModuleType) and v.__name__.startswith(f"{package}.")}
        return sorted(set(names) | loaded)

    return __getattr__, __dir__
