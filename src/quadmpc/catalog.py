"""What a user can fly, one line each: ``quadmpc.scenarios()`` and ``quadmpc.controllers()``
(and ``quadmpc scenarios`` / ``quadmpc controllers`` on the command line)."""

from __future__ import annotations

DESCRIPTIONS = {
    "lpv-mpc": "the paper's cascade: feedback-linearized position loop (0.4 s) + LPV-MPC "
               "attitude (0.1 s)",
    "lpv-mpc-of": "the same architecture, offset-free and actuator-aware (disturbance "
                  "observer, motor lag in the MPC; 0.02 s)",
    "lqr": "hover-linearized discrete LQR with feed-forward (0.02 s)",
    "lqr-i": "the LQR with integral action on the position error (0.02 s)",
    "se3": "Lee, Leok & McClamroch (2010) geometric tracker (0.01 s)",
    "tinympc": "TinyMPC's ADMM solver on the hover-linearized model (needs the 'peers' extra)",
    "nmpc": "nonlinear MPC by CasADi/IPOPT, a reference peer (needs the 'peers' extra)",
}
"""One line per built-in controller; a user's own controller shows its factory's first
docstring line."""


def controllers() -> dict[str, str]:
    """Every controller a scenario's ``controller`` may name, with one line on each.

    Returns
    -------
    dict
        ``{name: description}`` in the registry's order (a user's own included).
    """
    from .controllers.registry import CONTROLLERS

    out = {}
    for name in CONTROLLERS:
        doc = (CONTROLLERS.entry(name).factory.__doc__ or "").strip().splitlines()
        out[name] = DESCRIPTIONS.get(name) or (doc[0] if doc else "a user's controller")
    return out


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
