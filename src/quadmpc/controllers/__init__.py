"""Controllers: the interface every law flies on, and the registry of names."""

from .._callable import make_callable

make_callable(__name__, "controllers")  # quadmpc.controllers(): the names, one line each
