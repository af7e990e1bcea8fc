"""Modules a user can call: ``quadmpc.scenarios()`` and ``quadmpc.controllers()`` list
what exists, while ``quadmpc.scenarios`` and ``quadmpc.controllers`` stay the modules
they are (``from quadmpc.scenarios import builtin`` keeps working).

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
