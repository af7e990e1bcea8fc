"""Scenarios: everything that defines one flight, the built-ins, and TOML files.

A scenario file is TOML; every key is optional and ``base`` starts from a
built-in (see docs/scenarios.md, "Writing a scenario")::

    base = "circle"
    duration = 60.0
    [trajectory]
    radius = 3.0
    [disturbance]
    enabled = true
    force_earth = [0.2, 0.0, 0.0]
"""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import field, replace
from pathlib import Path

import numpy as np

from . import config
from .controllers.lpv_mpc.attitude_mpc import MpcSettings
from .controllers.registry import settings_sections
from .environment.paper_disturbance import DisturbanceSettings
from .environment.faults import FaultSettings, plant_params
from .estimation import EstimatorSettings
from .plants import PlantSettings
from .estimation.sensors import SensorSettings
from .model.params import ConfigError, QuadrotorParams, preset
from .simulation.envelope import Envelope
from .simulation.simulate import simulate  # noqa: F401 (quadmpc.scenarios.simulate: public)
from .model.flatness import rotor_speeds_on_path, state_on_path
from .model.state import state_at_rest
from .trajectories import MAX_EXTENT, TRAJECTORIES, Circle, Helix, Hover, Lemniscate, Trajectory
from .validation import bounded, one_of, validate
from .environment.wind import WindSettings
from .scenario_limits import (MAX_DURATION, MAX_PLANT_STEPS, MAX_SAMPLES,  # noqa: F401 (public)
                              MAX_SERIES, check_flight_size)

STARTS = ("reference", "takeoff", "on-path")

DEFAULT_STEADY_FROM = 20.0
"""Default start (s) of the steady window (SPEC section 7)."""


SECTION_ORDER = ("params", "position", "mpc", "disturbance", "envelope", "lqr", "se3", "wind",
                 "faults", "offset_free", "plant", "sensors", "estimator", "tinympc", "nmpc")
"""Sections' order (fields, written tables, the search for a misplaced key's home) whatever the
registry's; one not named here (a new controller's) comes last, in registry order."""


def _in_section_order(names) -> list:
    """``names``, the sections (:data:`SECTION_ORDER`'s, the registry's) last, in that order."""
    rank, sections = {n: i for i, n in enumerate(SECTION_ORDER)}, set(settings_sections())
    sections.update(SECTION_ORDER)
    return sorted(names, key=lambda n: (n in sections, rank.get(n, len(rank))))  # stable


def _with_controller_sections(body: type) -> type:
    """``body`` as a frozen dataclass of its own fields and the controllers' settings
    sections (:func:`~quadmpc.controllers.registry.settings_sections`), in
    :data:`SECTION_ORDER`, each section's default its class's; its methods are ``body``'s."""
    namespace = {k: v for k, v in vars(body).items()
                 if k not in ("__annotations__", "__dict__", "__weakref__")}
    hints = dict(body.__annotations__)
    for section, cls in settings_sections().items():
        if section in hints:  # a shared section (mpc): the same class, declared in the body
            if hints[section] not in (cls, cls.__name__):
                raise TypeError(f"section [{section}]: the registry reads it as "
                                f"{cls.__name__}, Scenario as {hints[section]}")
            continue
        hints[section] = cls
        namespace[section] = field(default_factory=cls)
    fields = [(name, hints[name], namespace.pop(name)) if name in namespace
              else (name, hints[name]) for name in _in_section_order(hints)]
    return dataclasses.make_dataclass(body.__name__, fields, namespace=namespace, frozen=True)


@_with_controller_sections
class Scenario:
    """One flight's full configuration.

    Attributes
    ----------
    name : str
    trajectory : Trajectory
    controller : str
        A name from :data:`quadmpc.controllers.registry.CONTROLLERS`.
    duration : float
        Flight time (s).
    plant_step : float
        Largest RK4 step of the plant (s).
    start : str
        ``"reference"``: at rest at the reference's first point, level, yawed to
        psi_ref(0); ``"takeoff"``: at rest at ``takeoff_position`` (m); ``"on-path"``:
        on the reference in motion at t = 0 (position, velocity, attitude and body rates
        from its flat outputs, :func:`quadmpc.model.flatness.state_on_path`), the rotors
        at the speeds that fly it (:meth:`initial_rotor_speeds`).
    seed : int
        Seeds every random draw (0 <= seed < 2**63).
    steady_from : float or None
        Start (s) of the "steady" RMSE window; None: see :attr:`steady_start`.

    The sections follow in :data:`SECTION_ORDER`: the shared ones and those the controllers'
    entries read (:data:`quadmpc.controllers.registry.CONTROLLERS`).
    """

    name: str
    trajectory: Trajectory
    controller: str = "lpv-mpc"
    duration: float = bounded(100.0, gt=0.0, le=MAX_DURATION)
    plant_step: float = bounded(0.02, ge=1e-5)
    start: str = "reference"
    takeoff_position: tuple[float, float, float] = bounded((0.0, 0.0, 0.0),
                                                           ge=-MAX_EXTENT, le=MAX_EXTENT)
    seed: int = bounded(0, ge=0, lt=2**63)
    steady_from: float | None = bounded(None, ge=0.0)
    params: QuadrotorParams = field(default_factory=QuadrotorParams)
    mpc: MpcSettings = field(default_factory=MpcSettings)  # mpc.period: the default rate
    disturbance: DisturbanceSettings = field(default_factory=DisturbanceSettings)
    envelope: Envelope = field(default_factory=Envelope)
    wind: WindSettings = field(default_factory=WindSettings)
    faults: FaultSettings = field(default_factory=FaultSettings)
    plant: PlantSettings = field(default_factory=PlantSettings)
    sensors: SensorSettings = field(default_factory=SensorSettings)
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)

    def __post_init__(self) -> None:
        validate(self, "")
        if not self.plant_step <= self.mpc.period:
            raise ConfigError(f"plant_step: must be <= mpc.period ({self.mpc.period:g} s), "
                              f"got {self.plant_step!r}")
        one_of(self.start, STARTS, "start")
        from .controllers.registry import CONTROLLERS

        one_of(self.controller, CONTROLLERS, "controller")
        if self.steady_from is not None and not self.steady_from < self.duration:
            raise ConfigError(f"steady_from: {self.steady_from:g} s must be before the end of "
                              f"the flight (duration {self.duration:g} s)")
        check_flight_size(self)
        plant_params(self.params, self.faults)  # refuse a perturbed plant that cannot hover

    @property
    def steady_start(self) -> float:
        """Start (s) of the steady RMSE window: ``steady_from``, by default 20 s, or half
        the flight when it is shorter than 40 s."""
        if self.steady_from is not None:
            return self.steady_from
        return min(DEFAULT_STEADY_FROM, self.duration / 2.0)

    @property
    def model_params(self) -> QuadrotorParams:
        """The nominal parameters the controllers are designed with."""
        return self.params

    @property
    def plant_params(self) -> QuadrotorParams:
        """The plant's true parameters (nominal perturbed by ``faults``)."""
        return plant_params(self.params, self.faults)

    @property
    def label(self) -> str:
        """``name``, with ``-disturbed`` when the paper's disturbance is on, ``@<plant>``
        when another plant than quadmpc's own flies it, ``+<estimator>`` when the
        controller flies on an estimate."""
        plant = "" if self.plant.kind == "quadmpc" else f"@{self.plant.kind}"
        feedback = "" if self.estimator.kind == "truth" else f"+{self.estimator.kind}"
        return self.name + ("-disturbed" if self.disturbed else "") + plant + feedback

    @property
    def disturbed(self) -> bool:
        """Whether the paper's disturbance is switched on."""
        return self.disturbance.enabled

    def initial_state(self) -> np.ndarray:
        """Plant state at t = 0 (SPEC section 7; ``start``)."""
        if self.start == "on-path":
            return state_on_path(self.trajectory.flat_outputs(0.0), self.params.gravity)
        ref = self.trajectory.sample(0.0)
        if self.start == "takeoff":
            return state_at_rest(self.takeoff_position, ref.yaw)
        return state_at_rest(ref.position, ref.yaw)

    def initial_rotor_speeds(self) -> np.ndarray:
        """Rotor speeds (rad/s) at t = 0: those that hold the hover, or for ``"on-path"``
        those whose thrust and moments fly the reference's flat outputs at t = 0 (with the
        nominal parameters, as the controllers assume them)."""
        p = self.params
        if self.start != "on-path":
            return np.full(4, p.hover_rotor_speed)
        return rotor_speeds_on_path(self.trajectory.flat_outputs(0.0), p, limit=True)

    def with_(self, **changes) -> "Scenario":
        """A copy with some fields changed, checked as a scenario file's are.

        A value replaces a field (``controller="lqr"``, ``duration=20.0``). A section
        (``params``, ``mpc``, ``plant``, ...) or ``trajectory`` also takes a dict of some of
        its keys, merged into the current ones (``params={"mass": 0.8}``; a trajectory dict
        with ``kind`` starts a new trajectory). A bad key or value is a one-line
        :class:`ConfigError` naming it, with a hint for a misspelled or misplaced key.
        """
        return replace(self, **merged_changes(self, changes))


def _paper(name: str, trajectory: Trajectory, disturbed: bool) -> Scenario:
    return Scenario(name=name, trajectory=trajectory,
                    disturbance=DisturbanceSettings(enabled=disturbed))


BUILTINS: dict[str, Scenario] = {
    "circle": _paper("circle", Circle(), False),
    "circle-disturbed": _paper("circle", Circle(), True),
    "helix": _paper("helix", Helix(), False),
    "helix-disturbed": _paper("helix", Helix(), True),
    "helix-takeoff": replace(_paper("helix", Helix(), False), start="takeoff"),
    "lemniscate": _paper("lemniscate", Lemniscate(), False),
    "lemniscate-disturbed": _paper("lemniscate", Lemniscate(), True),
    "hover": _paper("hover", Hover(), False),
}
"""Built-in scenarios by name; the first four are the paper's (SPEC section 7)."""

PAPER_SCENARIOS = ("circle", "circle-disturbed", "helix", "helix-disturbed")


def builtin(name: str) -> Scenario:
    """The built-in scenario ``name``."""
    try:
        return BUILTINS[name]
    except (KeyError, TypeError):
        import difflib

        close = difflib.get_close_matches(str(name), list(BUILTINS), n=1, cutoff=0.6)
        hint = f"did you mean {close[0]}? " if close else ""
        raise ConfigError(f"scenario: unknown scenario {name!r}; {hint}built-ins: "
                          f"{', '.join(BUILTINS)}") from None


def _trajectory_from_table(table: dict, base: Trajectory) -> Trajectory:
    table = dict(table)
    kind = table.pop("kind", None)
    if kind is not None:
        kind = config.convert(kind, str, "trajectory.kind")
    if kind is None:
        cls, start = type(base), config.as_table(base)
    else:
        one_of(kind, TRAJECTORIES, "trajectory.kind")
        cls, start = TRAJECTORIES[kind], {}
    return config.build(cls, {**start, **table}, "trajectory")


_SECTIONS = {"params": QuadrotorParams, "mpc": MpcSettings,
             "disturbance": DisturbanceSettings, "envelope": Envelope, "wind": WindSettings,
             "faults": FaultSettings, "plant": PlantSettings, "sensors": SensorSettings,
             "estimator": EstimatorSettings, **settings_sections()}
_SECTIONS = {name: _SECTIONS[name] for name in _in_section_order(_SECTIONS)}
"""Every section of a scenario (its fields and TOML tables) -> its settings class: the shared
ones and the controllers' (:func:`~quadmpc.controllers.registry.settings_sections`), ordered."""


def _elsewhere(but: str = "") -> dict[str, set[str]]:
    """Each section's keys except ``but``'s, for "belongs in [section]" hints."""
    return {name: config.setting_names(cls) for name, cls in _SECTIONS.items() if name != but}


_TOP_HINTS = {"name": str, "controller": str, "duration": float, "plant_step": float,
              "start": str, "seed": int, "steady_from": float | None,
              "takeoff_position": tuple[float, float, float]}
"""The types of a scenario's top-level keys (everything but the sections)."""


def _unknown_top(key: str) -> ConfigError:
    top = set(_TOP_HINTS) | set(_SECTIONS) | {"trajectory", "base"}
    return config.unknown_setting(key, key, top, _elsewhere())


def merged_changes(scenario: Scenario, changes: dict) -> dict:
    """:meth:`Scenario.with_`'s ``changes`` as field values: section and trajectory dicts
    merged into ``scenario``'s own and built (checked as a file's), other keys checked."""
    out = {}
    for key, value in changes.items():
        if key not in _TOP_HINTS and key not in _SECTIONS and key != "trajectory":
            raise _unknown_top(key)
        if key == "trajectory" and isinstance(value, dict):
            value = _trajectory_from_table(value, scenario.trajectory)
        elif key in _SECTIONS and isinstance(value, dict):
            start = config.as_table(getattr(scenario, key))
            value = config.build(_SECTIONS[key], {**start, **value}, key, _elsewhere(key))
        elif key in _SECTIONS and not isinstance(value, _SECTIONS[key]):
            raise ConfigError(f"{key}: expected a dict of settings or a "
                              f"{_SECTIONS[key].__name__}, got {type(value).__name__}")
        elif key == "trajectory" and not hasattr(value, "sample"):
            raise ConfigError(f"trajectory: expected a dict of settings or a trajectory "
                              f"object, got {type(value).__name__}")
        elif key in _TOP_HINTS:
            if isinstance(value, numbers.Integral) and not isinstance(value, bool):
                value = int(value)  # a numpy integer is a whole number too
            value = config.convert(value, _TOP_HINTS[key], key)
        out[key] = value
    return out


def scenario_from_table(table: dict) -> Scenario:
    """A scenario from a parsed TOML/JSON table (see the module docstring)."""
    table = dict(table)
    base = builtin(config.convert(table.pop("base", "circle"), str, "base"))
    changes = {}
    if "trajectory" in table:
        changes["trajectory"] = _trajectory_from_table(
            config.as_dict(table.pop("trajectory"), "trajectory"), base.trajectory)
    for section, cls in _SECTIONS.items():
        if section in table:
            start = config.as_table(getattr(base, section))
            own = dict(config.as_dict(table.pop(section), section))
            if section == "params" and "preset" in own:  # a vehicle preset, then overrides
                start = config.as_table(preset(config.convert(own.pop("preset"), str,
                                                              "params.preset")))
            changes[section] = config.build(cls, {**start, **own}, section,
                                            _elsewhere(section))
    for key in list(table):
        if key not in _TOP_HINTS:
            raise _unknown_top(key)
    fields = {f.name: f for f in dataclasses.fields(Scenario)}
    for key, value in table.items():
        changes[key] = config.convert(value, _TOP_HINTS[key], key)
        config.check_field(fields[key], changes[key], key)
    return replace(base, **changes)


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario TOML file; every problem is a :class:`ConfigError` naming the field."""
    from .paths.recorded import resolve_path

    if str(path) in BUILTINS and not Path(path).exists():
        raise ConfigError(f"{path}: no such file; {path!r} is a built-in scenario: "
                          f"quadmpc.builtin({str(path)!r})")
    return scenario_from_table(resolve_path(config.read_toml(path), Path(path).parent))


def scenario_to_table(s: Scenario) -> dict:
    """The exact configuration of ``s`` as a JSON-ready table (loadable again)."""
    kind = next((k for k, c in TRAJECTORIES.items() if type(s.trajectory) is c),
                type(s.trajectory).__name__)
    traj = {"kind": kind}
    if dataclasses.is_dataclass(s.trajectory):
        traj.update(config.as_table(s.trajectory))
    out = {k: getattr(s, k) for k in ("name", "controller", "duration", "plant_step", "start",
                                      "seed", "steady_from")}
    out["takeoff_position"] = list(s.takeoff_position)
    out["trajectory"] = traj
    for section in _SECTIONS:
        out[section] = config.as_table(getattr(s, section))
    return out


_ELSEWHERE = {"fly": "simulation.flight", "make_estimator": "estimation",
              "rotor_inputs_on_path": "model.flatness", "net_rotor_speed": "model.mixer",
              "rotor_speeds_from_inputs": "model.mixer"}
"""Public names of this module living in the blocks below it -> their module (in
:mod:`quadmpc`), imported when first asked; so are the sections' settings classes."""

from ._callable import lazy_names, make_callable  # noqa: E402 (the module's last act)

lazy_names(__name__, {**{n: f"quadmpc.{m}" for n, m in _ELSEWHERE.items()},
                      **{c.__name__: (lambda c=c: c) for c in _SECTIONS.values()}})
make_callable(__name__, "scenarios")  # quadmpc.scenarios(): the built-ins, one line each
