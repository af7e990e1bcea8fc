"""Controllers by the name a scenario or the CLI uses."""

from __future__ import annotations

import importlib.util
from dataclasses import replace
from typing import Callable

from .baselines import LqrTracker, Se3Tracker
from .cascade import LpvMpcCascade, OffsetFreeCascade, outer_inner_ratio
from .controller import Controller
from .validation import ConfigError


def _lpv_mpc(scenario) -> Controller:
    return LpvMpcCascade(scenario.model_params, scenario.position, scenario.mpc)


def _lpv_mpc_offset_free(scenario) -> Controller:
    return OffsetFreeCascade(scenario.model_params, scenario.position, scenario.mpc,
                             scenario.offset_free)


def _lqr(scenario) -> Controller:
    return LqrTracker(scenario.model_params, scenario.lqr)


def _lqr_integral(scenario) -> Controller:
    return LqrTracker(scenario.model_params, replace(scenario.lqr, integral=True))


def _se3(scenario) -> Controller:
    return Se3Tracker(scenario.model_params, scenario.se3)


def _tinympc(scenario) -> Controller:
    from .baselines.tinympc_peer import TinyMpcPeer  # imports the optional tinympc

    return TinyMpcPeer(scenario.model_params, scenario.tinympc)


def _nmpc(scenario) -> Controller:
    from .baselines.nmpc import NonlinearMpc  # imports the optional casadi

    return NonlinearMpc(scenario.model_params, scenario.nmpc)


CONTROLLERS: dict[str, Callable[..., Controller]] = {
    "lpv-mpc": _lpv_mpc,
    "lpv-mpc-of": _lpv_mpc_offset_free,
    "lqr": _lqr,
    "lqr-i": _lqr_integral,
    "se3": _se3,
    "tinympc": _tinympc,
    "nmpc": _nmpc,
}
"""Factories taking a :class:`~quadmpc.scenarios.Scenario`; add yours here to fly it by name."""


SAMPLE_TIMES: dict[str, Callable[..., float]] = {
    "lpv-mpc": lambda s: s.mpc.period,
    "lpv-mpc-of": lambda s: s.mpc.period,
    "lqr": lambda s: s.lqr.sample_time,
    "lqr-i": lambda s: s.lqr.sample_time,
    "se3": lambda s: s.se3.sample_time,
    "tinympc": lambda s: s.tinympc.sample_time,
    "nmpc": lambda s: s.nmpc.sample_time,
}
"""Each built-in controller's sample time (s) from its scenario, known before it is built."""


PEERS_INSTALL = 'pip install "quadmpc[peers]"'
EXTRAS: dict[str, tuple[str, str]] = {
    "tinympc": ("tinympc", f'{PEERS_INSTALL} && pip install --no-deps "tinympc>=0.0.8"'),
    "nmpc": ("casadi", PEERS_INSTALL)}
"""The optional package each peer controller needs, and the command that installs it
(tinympc without its dependencies: its metadata pins scipy<1.12, which it never imports)."""


def check_extra(controller: str) -> None:
    """Refuse ``controller`` in one line when the package it needs is not installed."""
    package, command = EXTRAS.get(controller, (None, None))
    if package is not None and importlib.util.find_spec(package) is None:
        raise ConfigError(f"controller: {controller} needs the 'peers' extra and the "
                          f"{package} package: {command}")


def check_controller_settings(scenario) -> None:
    """Refuse settings the named controller cannot be built with (before anything flies)."""
    check_extra(scenario.controller)
    if scenario.controller == "lpv-mpc":
        outer_inner_ratio(scenario.position, scenario.mpc)
    elif scenario.controller == "lpv-mpc-of":
        own = scenario.offset_free.outer_period
        outer_inner_ratio(replace(scenario.position, period=own or scenario.position.period),
                          scenario.mpc, "offset_free.outer_period" if own else "position.period")


def controller_sample_time(scenario) -> float:
    """The sample time (s) of ``scenario.controller``; a user's controller: ``mpc.period``."""
    return SAMPLE_TIMES.get(scenario.controller, SAMPLE_TIMES["lpv-mpc"])(scenario)


def make_controller(scenario) -> Controller:
    """A fresh controller for ``scenario`` (its ``controller`` field names it)."""
    return CONTROLLERS[scenario.controller](scenario)
