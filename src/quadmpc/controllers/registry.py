"""Controllers by the name a scenario or the CLI uses."""

from __future__ import annotations

from dataclasses import replace
from typing import Callable

from .baselines import LqrTracker, Se3Tracker
from .lpv_mpc.cascade import LpvMpcCascade, OffsetFreeCascade, outer_inner_ratio
from .interface import Controller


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


CONTROLLERS: dict[str, Callable[..., Controller]] = {
    "lpv-mpc": _lpv_mpc,
    "lpv-mpc-of": _lpv_mpc_offset_free,
    "lqr": _lqr,
    "lqr-i": _lqr_integral,
    "se3": _se3,
}
"""Factories taking a :class:`~quadmpc.scenarios.Scenario`; add yours here to fly it by name."""


SAMPLE_TIMES: dict[str, Callable[..., float]] = {
    "lpv-mpc": lambda s: s.mpc.period,
    "lpv-mpc-of": lambda s: s.mpc.period,
    "lqr": lambda s: s.lqr.sample_time,
    "lqr-i": lambda s: s.lqr.sample_time,
    "se3": lambda s: s.se3.sample_time,
}
"""Each built-in controller's sample time (s) from its scenario, known before it is built."""


def check_controller_settings(scenario) -> None:
    """Refuse settings the named controller cannot be built with (before anything flies)."""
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
