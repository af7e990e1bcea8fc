"""Scenarios: everything that defines one flight, the built-ins, and TOML files.

A scenario file is TOML; every key is optional and ``base`` starts from a
built-in (see README "Writing a scenario")::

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
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import config
from .controllers.lpv_mpc.attitude_mpc import MpcSettings
from .controllers.baselines import LqrSettings, Se3Settings
from .controllers.baselines.nmpc import NmpcSettings
from .controllers.baselines.tinympc_peer import TinyMpcSettings
from .environment.paper_disturbance import DisturbanceSettings
from .environment.faults import FaultSettings, delay_steps, plant_params
from .controllers.lpv_mpc.disturbance_observer import OffsetFreeSettings
from .estimation import EstimatorSettings, make_estimator
from .plants import PlantSettings
from .estimation.sensors import SensorSettings
from .model.params import ConfigError, QuadrotorParams, preset
from .controllers.lpv_mpc.position import PositionSettings
from .simulation.flight import Envelope, fly
from .model.flatness import rotor_speeds_on_path, state_on_path
from .model.state import state_at_rest
from .trajectories import MAX_EXTENT, TRAJECTORIES, Circle, Helix, Hover, Lemniscate, Trajectory
from .validation import bounded, one_of, validate
from .environment.wind import WindSettings

STARTS = ("reference", "takeoff", "on-path")

MAX_SAMPLES = 1_000_000
"""Most controller samples in one flight: the log holds ~0.5 KB a sample (0.5 GB here)."""
MAX_PLANT_STEPS = 50_000_000
"""Most RK4 steps in one flight (about a minute of compiled integration)."""
MAX_SERIES = 10_000_000
"""Most samples of a precomputed random series (wind, disturbance draws), 240 MB."""
MAX_DURATION = 1e6
"""Longest flight (s) before the sample limits above are even considered."""
DEFAULT_STEADY_FROM = 20.0
"""Default start (s) of the steady window (SPEC section 7)."""


@dataclass(frozen=True)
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
    position: PositionSettings = field(default_factory=PositionSettings)
    mpc: MpcSettings = field(default_factory=MpcSettings)
    disturbance: DisturbanceSettings = field(default_factory=DisturbanceSettings)
    envelope: Envelope = field(default_factory=Envelope)
    lqr: LqrSettings = field(default_factory=LqrSettings)
    se3: Se3Settings = field(default_factory=Se3Settings)
    wind: WindSettings = field(default_factory=WindSettings)
    faults: FaultSettings = field(default_factory=FaultSettings)
    offset_free: OffsetFreeSettings = field(default_factory=OffsetFreeSettings)
    plant: PlantSettings = field(default_factory=PlantSettings)
    sensors: SensorSettings = field(default_factory=SensorSettings)
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    tinympc: TinyMpcSettings = field(default_factory=TinyMpcSettings)
    nmpc: NmpcSettings = field(default_factory=NmpcSettings)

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


def check_flight_size(s: Scenario) -> None:
    """Refuse a flight whose arrays or integration would not fit (the MAX_* limits above)."""
    from .controllers.registry import check_controller_settings, controller_sample_time

    check_controller_settings(s)
    ts = controller_sample_time(s)
    samples = s.duration / ts
    if samples < 1 - 1e-9:
        raise ConfigError(f"duration: {s.duration:g} s is shorter than one sample of "
                          f"{s.controller} ({ts:g} s)")
    sizes = (
        ("duration", samples, MAX_SAMPLES, f"controller samples of {ts:g} s"),
        ("plant_step", s.duration / s.plant_step, MAX_PLANT_STEPS, "RK4 steps"),
        ("wind.sample_time", s.duration / s.wind.sample_time if s.wind.enabled else 0,
         MAX_SERIES, "wind samples"),
        ("disturbance.period", s.duration / s.disturbance.period if s.disturbance.enabled
         else 0, MAX_SERIES, "disturbance draws"),
    )
    for field_name, n, limit, what in sizes:
        if n > limit:
            raise ConfigError(f"{field_name}: a {s.duration:g} s flight would need {n:.3g} "
                              f"{what}; the limit is {limit:,} (memory and time); fly a shorter "
                              f"duration or a coarser step")
    if s.estimator.kind != "truth":
        s.sensors.check_sample_time(ts, s.duration)
    if (s.controller == "lpv-mpc-of" and s.offset_free.disturbance_source == "estimator"
            and not (s.estimator.kind == "ekf" and s.estimator.disturbances)):
        raise ConfigError("offset_free.disturbance_source: 'estimator' needs estimator.kind = "
                          "'ekf' with estimator.disturbances = true")
    delay = delay_steps(s.faults.control_delay, ts)
    if delay * ts > s.duration:
        raise ConfigError(f"faults.control_delay: {s.faults.control_delay:g} s is longer than "
                          f"the flight ({s.duration:g} s)")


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


_SECTIONS = {"params": QuadrotorParams, "position": PositionSettings, "mpc": MpcSettings,
             "disturbance": DisturbanceSettings, "envelope": Envelope,
             "lqr": LqrSettings, "se3": Se3Settings, "wind": WindSettings,
             "faults": FaultSettings, "offset_free": OffsetFreeSettings, "plant": PlantSettings,
             "sensors": SensorSettings, "estimator": EstimatorSettings,
             "tinympc": TinyMpcSettings, "nmpc": NmpcSettings}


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


def simulate(scenario: Scenario, seed: int | None = None, controller=None, plant=None,
             estimator=None):
    """Fly ``scenario`` and return its :class:`~quadmpc.simulation.results.FlightResult`.

    Parameters
    ----------
    seed : int, optional
        Overrides ``scenario.seed``.
    controller : str or Controller, optional
        A name from :data:`quadmpc.controllers.registry.CONTROLLERS` to fly instead of
        ``scenario.controller`` (an unknown name is the command line's one-line
        :class:`ConfigError`), or a controller object to fly as it is.
    plant : Plant, optional
        Fly this plant object instead of the one ``scenario.plant`` names.
    estimator : Estimator, optional
        Fly on this estimator instead of the one ``scenario.estimator`` names.
    """
    from .controllers.registry import check_controller_settings, make_controller

    if isinstance(controller, str):  # by name, as on the command line: the same checks
        scenario = scenario.with_(controller=controller)
        check_controller_settings(scenario)
        controller = None
    ctrl = controller if controller is not None else make_controller(scenario)
    return fly(scenario.params, scenario.trajectory, ctrl, scenario.initial_state(),
               scenario.duration, plant_step=scenario.plant_step,
               rotor_speeds=scenario.initial_rotor_speeds(),
               disturbance=scenario.disturbance, wind=scenario.wind, faults=scenario.faults,
               seed=scenario.seed if seed is None else seed, envelope=scenario.envelope,
               plant=plant, plant_settings=scenario.plant, sensors=scenario.sensors,
               estimator=estimator if estimator is not None
               else make_estimator(scenario.estimator))


from ._callable import make_callable  # noqa: E402 (the module's last act)

make_callable(__name__, "scenarios")  # quadmpc.scenarios(): the built-ins, one line each
