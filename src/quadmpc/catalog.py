"""What a user can fly, one line each: ``quadmpc.scenarios()`` and ``quadmpc.controllers()``
(and ``quadmpc scenarios`` / ``quadmpc controllers`` on the command line)."""

from __future__ import annotations

from ._callable import lazy_names


def _descriptions() -> dict[str, str]:
    """The lines the entries give (``DESCRIPTIONS``, a public name), read when asked."""
    from .controllers.registry import CONTROLLERS

    return {n: CONTROLLERS.entry(n).description for n in CONTROLLERS
            if CONTROLLERS.entry(n).description}


lazy_names(__name__, {"DESCRIPTIONS": _descriptions})


def controllers() -> dict[str, str]:
    """Every controller a scenario's ``controller`` may name, with one line on each.

    Returns
    -------
    dict
        ``{name: description}`` in the registry's order (a user's own included): each
        entry's ``description``, or its factory's first docstring line.
    """
    from .controllers.registry import CONTROLLERS

    return {name: CONTROLLERS.entry(name).description_line() for name in CONTROLLERS}


def scenarios() -> dict[str, str]:
    """Every built-in scenario with one line on it (trajectory, disturbance, start,
    duration, and whether it is one of the paper's four).

    Returns
    -------
    dict
        ``{name: description}``; pass a name to :func:`quadmpc.builtin`.
    """
    from .scenarios import BUILTINS, PAPER_SCENARIOS

    out = {}
    for name, s in BUILTINS.items():
        disturbed = "the paper's disturbance" if s.disturbed else "no disturbance"
        start = "from the ground" if s.start == "takeoff" else "from the reference"
        paper = ", one of the paper's four" if name in PAPER_SCENARIOS else ""
        out[name] = (f"{type(s.trajectory).__name__.lower()}, {disturbed}, {start}, "
                     f"{s.duration:g} s{paper}")
    return out
