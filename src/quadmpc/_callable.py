"""Modules a user can call: ``quadmpc.scenarios()`` and ``quadmpc.controllers()`` list
what exists, while ``quadmpc.scenarios`` and ``quadmpc.controllers`` stay the modules
they are (``from quadmpc.scenarios import builtin`` keeps working); and public names a
module gives without holding them (:func:`lazy_names`).

A package attribute named like a submodule is replaced by the submodule once it is
imported, so a plain function of that name cannot live beside it; the module's class is
swapped for one with a ``__call__`` instead (standard library only: imported by both).
"""

from __future__ import annotations

import importlib
import sys
import types


class CallableModule(types.ModuleType):
    """A module whose call is ``__listing__`` of :mod:`quadmpc.catalog`."""

    def __call__(self, *args, **kwargs):
        catalog = importlib.import_module("quadmpc.catalog")
        return getattr(catalog, self.__dict__["__listing__"])(*args, **kwargs)


def make_callable(module_name: str, listing: str) -> None:
    """Make the module ``module_name`` callable as :func:`quadmpc.catalog.<listing>`."""
    module = sys.modules[module_name]
    module.__listing__ = listing
    module.__class__ = CallableModule


def lazy_names(module_name: str, names: dict) -> None:
    """Give the module ``module_name`` the public ``names``, each read when asked: a
    ``"package.module"`` string names the module it lives in (imported then), a function of
    no arguments gives its value (called each time: a list read from the registry)."""
    module = sys.modules[module_name]

    def __getattr__(name: str):
        if name not in names:
            raise AttributeError(f"module {module_name!r} has no attribute {name!r}")
        found = names[name]
        return found() if callable(found) else getattr(importlib.import_module(found), name)

    def __dir__() -> list[str]:
        return sorted({*vars(module), *names})

    module.__getattr__, module.__dir__ = __getattr__, __dir__
