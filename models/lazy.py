"""A module imported when first used: for a heavy library only some paths of a module need.

``pin = lazy_module("pinocchio")`` binds a stand-in whose first attribute access imports Pinocchio
(about 0.1-0.2 s) and then hands every attribute over; a command that never touches it (a rigid-drive
campaign) never imports it. Annotations stay plain (``from __future__ import annotations``).
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any

__all__ = ["lazy_module"]


class _LazyModule:
    """The stand-in of :func:`lazy_module`."""

    def __init__(self, name: str) -> None:
        self._name = name
        self._module: ModuleType | None = None

    def __getattr__(self, attribute: str) -> Any:
        module = self.__dict__["_module"]
        if module is None:
            module = self.__dict__["_module"] = importlib.import_module(self.__dict__["_name"])
        return getattr(module, attribute)

    def __repr__(self) -> str:
        return f"<lazy module {self._name!r}{' (imported)' if self._module is not None else ''}>"


def lazy_module(name: str) -> Any:
    """A stand-in for the module ``name`` that imports it at its first attribute access."""
    return _LazyModule(name)
