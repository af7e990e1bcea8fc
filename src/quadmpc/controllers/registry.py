"""Controllers by the name a scenario or the CLI uses: one entry per controller.

Each entry holds everything the rest of the package needs to know about a controller:
its factory, its sample time rule (and its slowest loop's), its settings check, its settings
sections (the :class:`~quadmpc.scenarios.Scenario` fields and TOML sections it reads, built
from the entries), the compiled flight that flies it whole, if any, its one line in
``quadmpc controllers``, and the built-in lists it is in (:data:`LISTS`: the commands'
default controllers, the build's ``precompile``, what ``export`` writes, ...). A controller's module
is imported only when its entry is used, so naming one controller does not load the others:
a settings class is named ``"module:Class"`` until a scenario needs it. A user's law
registers with its factory alone (``CONTROLLERS["my-law"] = factory``, docs/controllers.md)
and samples at ``mpc.period``; adding a built-in controller is its module and one entry
here (docs/architecture.md, "Adding a block").
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable, Iterator, MutableMapping
from dataclasses import dataclass, replace
from functools import reduce

from .interface import Controller
from ..validation import ConfigError

LISTS = ("compare", "reproduce", "agility", "precompile", "export", "built-cheaply")
"""The built-in lists an entry may be in (:func:`controllers_in`): ``compare``'s,
``reproduce``'s and ``agility``'s default controllers; those the build compiles ahead
(:mod:`quadmpc.precompile`, entries with a ``flight_kernel``); those ``quadmpc export``
writes as C (:mod:`quadmpc.export.data`: the cascade's variants); and those cheap to build
(a Riccati solve at most), which the report builds to show the settings they flew
(:mod:`quadmpc.outputs.flight_config`)."""


def _no_check(scenario) -> None:
    return None


def _by_name(rule: str | Callable[..., float], scenario) -> float:
    """A rule's value: ``rule(scenario)``, or the scenario field its dotted name names."""
    if callable(rule):
        return rule(scenario)
    return reduce(getattr, rule.split("."), scenario)


def resolve(reference):
    """``reference`` itself, or for a ``"package.module:name"`` string that name, imported."""
    if not isinstance(reference, str):
        return reference
    module, _, name = reference.partition(":")
    return getattr(importlib.import_module(module), name)


@dataclass(frozen=True)
class ControllerEntry:
    """One controller of :data:`CONTROLLERS`.

    Attributes
    ----------
    factory : callable
        ``factory(scenario)``: a fresh :class:`~quadmpc.controllers.interface.Controller`.
    sample_time : str or callable
        Its sample time (s), known before it is built: a scenario field's dotted name
        (``"lqr.sample_time"``) or ``sample_time(scenario)``.
    outer_period : str, callable or None
        Its slowest loop's period (s), the same way (``"position.period"``); None: its
        sample time (a single-rate controller). ``quadmpc margins`` pulses at its instants.
    check : callable
        ``check(scenario)``: raises :class:`~quadmpc.validation.ConfigError` for settings it
        cannot be built with (before anything flies).
    sections : tuple of (str, type or str)
        The settings sections it reads, ``(name, settings class)``: each is a field of
        :class:`~quadmpc.scenarios.Scenario` and a TOML section (``[lqr]``), shared by the
        entries naming it with the same class; the class may be a ``"module:Class"`` string.
    flight_kernel : str or None
        The name, in :data:`quadmpc.simulation.flight.KERNELS`, of the compiled flight its
        ``flight_kernel_arguments()`` asks for; None: it flies sample by sample only.
    lists : frozenset of str
        The built-in lists of :data:`LISTS` it belongs to.
    description : str
        Its one line in ``quadmpc controllers``; empty: its factory's first docstring line.
    """

    factory: Callable[..., Controller]
    sample_time: str | Callable[..., float] = "mpc.period"
    check: Callable[..., None] = _no_check
    sections: tuple[tuple[str, type | str], ...] = ()
    flight_kernel: str | None = None
    lists: frozenset[str] = frozenset()
    description: str = ""
    outer_period: str | Callable[..., float] | None = None

    def __post_init__(self) -> None:
        unknown = set(self.lists) - set(LISTS)
        if unknown:
            raise ValueError(f"lists: {sorted(unknown)} are not among {LISTS}")

    def sample_time_of(self, scenario) -> float:
        """The sample time (s) this controller flies ``scenario`` at."""
        return _by_name(self.sample_time, scenario)

    def outer_period_of(self, scenario) -> float:
        """The period (s) of this controller's slowest loop flying ``scenario``."""
        return _by_name(self.outer_period or self.sample_time, scenario)

    def description_line(self) -> str:
        """:attr:`description`, or the factory's first docstring line."""
        doc = (self.factory.__doc__ or "").strip().splitlines()
        return self.description or (doc[0] if doc else "a user's controller")

    @property
    def section_names(self) -> tuple[str, ...]:
        """The names of :attr:`sections`, in order."""
        return tuple(name for name, _ in self.sections)


class ControllerRegistry(MutableMapping):
    """Names -> factories, as a dict reads; each name keeps its whole
    :class:`ControllerEntry` (:meth:`entry`). Assigning a bare factory registers it with
    the default sample time (``mpc.period``) and nothing else; assigning an entry, all of it."""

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
                             scenario.plant.rotor_aero, scenario.plant.motor_dynamics)


def _lpv_mpc_offset_free_outer_period(scenario) -> float:
    return scenario.offset_free.outer_period or scenario.position.period


def _check_lpv_mpc_offset_free(scenario) -> None:
    from .lpv_mpc.cascade import offset_free_mpc, outer_inner_ratio

    own = scenario.offset_free.outer_period
    outer_inner_ratio(replace(scenario.position,
                              period=_lpv_mpc_offset_free_outer_period(scenario)),
                      offset_free_mpc(scenario.mpc, scenario.offset_free, scenario.params),
                      "offset_free.outer_period" if own else "position.period")
    if (scenario.offset_free.disturbance_source == "estimator"
            and not (scenario.estimator.kind == "ekf" and scenario.estimator.disturbances)):
        raise ConfigError("offset_free.disturbance_source: 'estimator' needs estimator.kind = "
                          "'ekf' with estimator.disturbances = true")


def _lpv_mpc_offset_free_sample_time(scenario) -> float:
    return scenario.offset_free.inner_period or scenario.mpc.period


def _lqr(scenario) -> Controller:
    from .baselines.lqr import LqrTracker

    return LqrTracker(scenario.model_params, scenario.lqr)


def _lqr_integral(scenario) -> Controller:
    from .baselines.lqr import LqrTracker

    return LqrTracker(scenario.model_params, replace(scenario.lqr, integral=True))


def _se3(scenario) -> Controller:
    from .baselines.se3 import Se3Tracker

    return Se3Tracker(scenario.model_params, scenario.se3)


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
TINYMPC_INSTALL = (PEERS_INSTALL + " (a C++ compiler builds tinympc; on Python < 3.13 it "
                   "holds pyarrow below 26: docs/setup.md)")


def _needs(package: str, command: str) -> Callable[..., None]:
    """A settings check refusing, in one line, a peer whose optional ``package`` is missing."""
    def check(scenario) -> None:
        if importlib.util.find_spec(package) is None:
            raise ConfigError(f"controller: {scenario.controller} needs the 'peers' extra and "
                              f"the {package} package: {command}")
    return check


_LPV = "quadmpc.controllers.lpv_mpc."
_BASELINES = "quadmpc.controllers.baselines."
_CASCADE_SECTIONS = (("position", _LPV + "position:PositionSettings"),
                     ("mpc", _LPV + "attitude_mpc:MpcSettings"))
_LQR_SECTIONS = (("lqr", _BASELINES + "lqr:LqrSettings"),)
_COMPILED_LISTS = frozenset({"compare", "reproduce", "precompile"})

CONTROLLERS = ControllerRegistry({
    "lpv-mpc": ControllerEntry(
        _lpv_mpc, check=_check_lpv_mpc, sections=_CASCADE_SECTIONS, flight_kernel="cascade",
        lists=_COMPILED_LISTS | {"export"}, outer_period="position.period",
        description="the paper's cascade: feedback-linearized position loop (0.4 s) + "
                    "LPV-MPC attitude (0.1 s)"),
    "lpv-mpc-of": ControllerEntry(
        _lpv_mpc_offset_free, _lpv_mpc_offset_free_sample_time, _check_lpv_mpc_offset_free,
        _CASCADE_SECTIONS + (("offset_free", _LPV + "disturbance_observer:OffsetFreeSettings"),),
        "cascade", _COMPILED_LISTS | {"agility", "export"},
        outer_period=_lpv_mpc_offset_free_outer_period,
        description="the same architecture, offset-free and actuator-aware (disturbance "
                    "observer, motor lag in the MPC; 0.02 s)"),
    "lqr": ControllerEntry(_lqr, "lqr.sample_time", sections=_LQR_SECTIONS,
                           flight_kernel="lqr", lists=_COMPILED_LISTS | {"built-cheaply"},
                           description="hover-linearized discrete LQR with feed-forward "
                                       "(0.02 s)"),
    "lqr-i": ControllerEntry(
        _lqr_integral, "lqr.sample_time", sections=_LQR_SECTIONS, flight_kernel="lqr",
        lists=_COMPILED_LISTS | {"agility", "built-cheaply"},
        description="the LQR with integral action on the position error (0.02 s)"),
    "se3": ControllerEntry(_se3, "se3.sample_time",
                           sections=(("se3", _BASELINES + "se3:Se3Settings"),),
                           flight_kernel="se3",
                           lists=_COMPILED_LISTS | {"agility", "built-cheaply"},
                           description="Lee, Leok & McClamroch (2010) geometric tracker "
                                       "(0.01 s)"),
    "tinympc": ControllerEntry(
        _tinympc, "tinympc.sample_time", _needs("tinympc", TINYMPC_INSTALL),
        (("tinympc", _BASELINES + "tinympc_peer:TinyMpcSettings"),),
        description="TinyMPC's ADMM solver on the hover-linearized model (needs the 'peers' "
                    "extra)"),
    "nmpc": ControllerEntry(
        _nmpc, "nmpc.sample_time", _needs("casadi", PEERS_INSTALL),
        (("nmpc", _BASELINES + "nmpc:NmpcSettings"),), lists=frozenset({"agility"}),
        description="nonlinear MPC by CasADi/IPOPT, a reference peer (needs the 'peers' "
                    "extra)"),
})
"""Every controller by name; add yours here to fly it by name (a factory taking a
:class:`~quadmpc.scenarios.Scenario`, or a whole :class:`ControllerEntry`)."""


def controllers_in(name: str) -> tuple[str, ...]:
    """The controllers of the built-in list ``name`` (:data:`LISTS`), in registry order."""
    if name not in LISTS:
        raise KeyError(f"{name!r} is not among {LISTS}")
    return tuple(c for c in CONTROLLERS if name in CONTROLLERS.entry(c).lists)


def settings_sections() -> dict[str, type]:
    """Every section an entry reads -> its settings class (imported now), in registry
    order; a ValueError when two entries give one section different classes."""
    out: dict[str, type] = {}
    for controller in CONTROLLERS:
        for section, cls in CONTROLLERS.entry(controller).sections:
            cls = resolve(cls)
            if out.setdefault(section, cls) is not cls:
                raise ValueError(f"section [{section}]: {controller} reads it as "
                                 f"{cls.__name__}, another controller as "
                                 f"{out[section].__name__}")
    return out


def check_controller_settings(scenario) -> None:
    """Refuse settings the named controller cannot be built with (before anything flies)."""
    if scenario.controller in CONTROLLERS:
        entry = CONTROLLERS.entry(scenario.controller)
        missing = [name for name in entry.section_names if not hasattr(scenario, name)]
        if missing:  # the sections are the Scenario's fields, made when it is first imported
            raise ConfigError(f"controller: {scenario.controller} reads section(s) "
                              f"{', '.join(missing)}, which a scenario does not have: register "
                              f"it before quadmpc.scenarios is first imported")
        entry.check(scenario)


def _entry_of(scenario) -> ControllerEntry:
    name = scenario.controller
    return CONTROLLERS.entry(name) if name in CONTROLLERS else ControllerEntry(make_controller)


def controller_sample_time(scenario) -> float:
    """The sample time (s) of ``scenario.controller``; a user's controller: ``mpc.period``."""
    return _entry_of(scenario).sample_time_of(scenario)


def controller_outer_period(scenario) -> float:
    """The period (s) of ``scenario.controller``'s slowest loop (its entry's
    ``outer_period``; a single-rate controller's: its sample time)."""
    return _entry_of(scenario).outer_period_of(scenario)


def make_controller(scenario) -> Controller:
    """A fresh controller for ``scenario`` (its ``controller`` field names it)."""
    return CONTROLLERS[scenario.controller](scenario)
