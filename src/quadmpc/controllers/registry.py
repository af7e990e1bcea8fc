"""Controllers by the name a scenario or the CLI uses: one entry per controller.

Each entry holds the controller's factory, its sample time and its settings check, all
read from a :class:`~quadmpc.scenarios.Scenario`; a controller's module is imported only
when its entry is used, so naming one controller does not load the others. A user's law
registers with its factory alone (``CONTROLLERS["my-law"] = factory``, docs/controllers.md)
and samples at ``mpc.period``.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable, Iterator, MutableMapping
from dataclasses import dataclass, replace

from .interface import Controller
from ..validation import ConfigError


def _mpc_period(scenario) -> float:
    return scenario.mpc.period


def _no_check(scenario) -> None:
    return None


@dataclass(frozen=True)
class ControllerEntry:
    """One controller of :data:`CONTROLLERS`.

    Attributes
    ----------
    factory : callable
        ``factory(scenario)``: a fresh :class:`~quadmpc.controllers.interface.Controller`.
    sample_time : callable
        ``sample_time(scenario)``: its sample time (s), known before it is built.
    check : callable
        ``check(scenario)``: raises :class:`~quadmpc.validation.ConfigError` for settings it
        cannot be built with (before anything flies).
    """

    factory: Callable[..., Controller]
    sample_time: Callable[..., float] = _mpc_period
    check: Callable[..., None] = _no_check


class ControllerRegistry(MutableMapping):
    """Names -> factories, as a dict reads; each name keeps its whole
    :class:`ControllerEntry` (:meth:`entry`). Assigning a bare factory registers it with
    the default sample time (``mpc.period``) and no check; assigning an entry, all three."""

    def __init__(self, entries: dict[str, ControllerEntry]) -> None:
        self._entries = dict(entries)

    def entry(self, name: str) -> ControllerEntry:
        """The whole entry of ``name`` (KeyError when unknown)."""
        return self._entries[name]

    def __getitem__(self, name: str) -> Callable[..., Controller]:
        return self._entries[name].factory

    def __setitem__(self, name: str, value) -> None:
        self._entries[name] = value if isinstance(value, ControllerEntry) else (
            ControllerEntry(value))

    def __delitem__(self, name: str) -> None:
        del self._entries[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"ControllerRegistry({list(self._entries)})"


def _lpv_mpc(scenario) -> Controller:
    from .lpv_mpc.cascade import LpvMpcCascade

    return LpvMpcCascade(scenario.model_params, scenario.position, scenario.mpc)


def _check_lpv_mpc(scenario) -> None:
    from .lpv_mpc.cascade import outer_inner_ratio

    outer_inner_ratio(scenario.position, scenario.mpc)


def _lpv_mpc_offset_free(scenario) -> Controller:
    from .lpv_mpc.cascade import OffsetFreeCascade

    return OffsetFreeCascade(scenario.model_params, scenario.position, scenario.mpc,
                             scenario.offset_free, scenario.faults.control_delay,
                             scenario.plant.rotor_aero)


def _check_lpv_mpc_offset_free(scenario) -> None:
    from .lpv_mpc.cascade import offset_free_mpc, outer_inner_ratio

    own = scenario.offset_free.outer_period
    outer_inner_ratio(replace(scenario.position, period=own or scenario.position.period),
                      offset_free_mpc(scenario.mpc, scenario.offset_free, scenario.params),
                      "offset_free.outer_period" if own else "position.period")


def _lpv_mpc_offset_free_sample_time(scenario) -> float:
    return scenario.offset_free.inner_period or scenario.mpc.period


def _lqr(scenario) -> Controller:
    from .baselines.lqr import LqrTracker

    return LqrTracker(scenario.model_params, scenario.lqr)


def _lqr_integral(scenario) -> Controller:
    from .baselines.lqr import LqrTracker

    return LqrTracker(scenario.model_params, replace(scenario.lqr, integral=True))


def _lqr_sample_time(scenario) -> float:
    return scenario.lqr.sample_time


def _se3(scenario) -> Controller:
    from .baselines.se3 import Se3Tracker

    return Se3Tracker(scenario.model_params, scenario.se3)


def _se3_sample_time(scenario) -> float:
    return scenario.se3.sample_time


def _tinympc(scenario) -> Controller:
    from .baselines.tinympc_peer import TinyMpcPeer  # imports the optional tinympc

    return TinyMpcPeer(scenario.model_params, scenario.tinympc)


def _nmpc(scenario) -> Controller:
    from .baselines.nmpc import NonlinearMpc  # imports the optional casadi

    s = scenario.nmpc  # None: the lag and the delay of the scenario's vehicle
    return NonlinearMpc(scenario.model_params, s, scenario.plant.motor_dynamics
                        if s.motor_model is None else s.motor_model,
                        scenario.faults.control_delay if s.control_delay is None
                        else s.control_delay)


PEERS_INSTALL = 'pip install "quadmpc[peers]"'
TINYMPC_INSTALL = (PEERS_INSTALL + ', and on Python < 3.13 then pip install --no-deps '
                   '"tinympc>=0.0.8" (its scipy<1.12 pin would break pyarrow)')


def _needs(package: str, command: str) -> Callable[..., None]:
    """A settings check refusing, in one line, a peer whose optional ``package`` is missing."""
    def check(scenario) -> None:
        if importlib.util.find_spec(package) is None:
            raise ConfigError(f"controller: {scenario.controller} needs the 'peers' extra and "
                              f"the {package} package: {command}")
    return check


CONTROLLERS = ControllerRegistry({
    "lpv-mpc": ControllerEntry(_lpv_mpc, check=_check_lpv_mpc),
    "lpv-mpc-of": ControllerEntry(_lpv_mpc_offset_free, _lpv_mpc_offset_free_sample_time,
                                  _check_lpv_mpc_offset_free),
    "lqr": ControllerEntry(_lqr, _lqr_sample_time),
    "lqr-i": ControllerEntry(_lqr_integral, _lqr_sample_time),
    "se3": ControllerEntry(_se3, _se3_sample_time),
    "tinympc": ControllerEntry(_tinympc, lambda s: s.tinympc.sample_time,
                               _needs("tinympc", TINYMPC_INSTALL)),
    "nmpc": ControllerEntry(_nmpc, lambda s: s.nmpc.sample_time,
                            _needs("casadi", PEERS_INSTALL)),
})
"""Every controller by name; add yours here to fly it by name (a factory taking a
:class:`~quadmpc.scenarios.Scenario`, or a whole :class:`ControllerEntry`)."""


def check_controller_settings(scenario) -> None:
    """Refuse settings the named controller cannot be built with (before anything flies)."""
    if scenario.controller in CONTROLLERS:
        CONTROLLERS.entry(scenario.controller).check(scenario)


def controller_sample_time(scenario) -> float:
    """The sample time (s) of ``scenario.controller``; a user's controller: ``mpc.period``."""
    name = scenario.controller
    return (CONTROLLERS.entry(name).sample_time if name in CONTROLLERS else _mpc_period)(scenario)


def make_controller(scenario) -> Controller:
    """A fresh controller for ``scenario`` (its ``controller`` field names it)."""
    return CONTROLLERS[scenario.controller](scenario)
