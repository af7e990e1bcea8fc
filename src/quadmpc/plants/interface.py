"""The plant's door: its settings (``[plant]``), what it returns per sample and the
:class:`Plant` Protocol; :mod:`quadmpc.plants` re-exports them beside ``make_plant``."""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from ..validation import ConfigError, bounded, one_of, validate

PLANT_KINDS = ("quadmpc", "rotorpy")


def require_rotorpy() -> None:
    """A ConfigError naming ``plant.kind`` unless RotorPy can be imported."""
    if importlib.util.find_spec("rotorpy") is None:
        raise ConfigError("plant.kind: 'rotorpy' needs RotorPy: pip install 'quadmpc[rotorpy]'")


@dataclass(frozen=True)
class PlantSettings:
    """``[plant]``: which plant, and which effects beyond the paper it models.

    Attributes
    ----------
    kind : str
        ``"quadmpc"`` or ``"rotorpy"``.
    motor_dynamics : bool
        First-order motors, ``Omega' = (Omega_cmd - Omega) / tau_m`` with
        ``params.motor_time_constant`` (or the spin-up and spin-down constants below);
        off: the rotors spin at the command at once.
    motor_rate_limit : float or None
        Largest |Omega'| (rad/s^2) when motor dynamics are on; None: unlimited.
    motor_time_constant_up, motor_time_constant_down : float or None
        The plant's motor lag (s) while a rotor speeds up (command above its speed) and
        while it slows down, RotorS-style; None: ``params.motor_time_constant`` (the
        symmetric motor). The controllers' model keeps ``params``.
    rotor_aero : bool
        Rotor drag, induced inflow, translational lift and parasitic body drag
        (RotorPy's lumped model, coefficients in ``params``). With it on, the
        parasitic drag replaces ``wind.drag_area``'s body drag.
    """

    kind: str = "quadmpc"
    motor_dynamics: bool = False
    motor_rate_limit: float | None = bounded(None, gt=0.0, le=1e9)
    rotor_aero: bool = False
    motor_time_constant_up: float | None = bounded(None, gt=0.0, le=10.0)
    motor_time_constant_down: float | None = bounded(None, gt=0.0, le=10.0)

    def __post_init__(self) -> None:
        one_of(self.kind, PLANT_KINDS, "plant.kind")
        validate(self, "plant")
        for name in ("motor_time_constant_up", "motor_time_constant_down"):
            if getattr(self, name) is not None and not self.motor_dynamics:
                raise ConfigError(f"plant.{name}: acts only with plant.motor_dynamics = true")
        if self.kind == "rotorpy":
            require_rotorpy()


    def motor_time_constants(self, params) -> tuple[float, float]:
        """The motors' (spin-up, spin-down) time constants (s) for the vehicle ``params``."""
        tau = params.motor_time_constant
        return (tau if self.motor_time_constant_up is None else self.motor_time_constant_up,
                tau if self.motor_time_constant_down is None else self.motor_time_constant_down)


@dataclass(frozen=True)
class PlantStep:
    """What a plant returns after one controller sample.

    Attributes
    ----------
    state : ndarray (12,)
        See :mod:`quadmpc.model.state`.
    rotor_speeds : ndarray (4,)
        Rotor speeds spinning at the end of the sample (rad/s).
    applied_inputs : ndarray (4,)
        U1 (N), U2..U4 (N m) the rotors produced (at the end of the sample).
    trajectory : ndarray (n + 1, 12) or None
        The states at the n equal parts of the sample (with both ends), when the
        plant was asked to record them (``record = True``) and can; the simulator
        samples the IMU from it (or flies the sample in parts when it is None).
    """

    state: np.ndarray
    rotor_speeds: np.ndarray
    applied_inputs: np.ndarray
    trajectory: np.ndarray | None = None


@runtime_checkable
class Plant(Protocol):
    """What the simulator needs of a plant."""

    name: str

    def reset(self, state: np.ndarray, rotor_speeds: np.ndarray) -> None:
        """Start a flight at ``state`` (12,) with ``rotor_speeds`` (rad/s) spinning."""

    def advance(self, commanded_speeds: np.ndarray, duration: float, wind: np.ndarray,
                force_earth: np.ndarray, wrench_body: np.ndarray) -> PlantStep:
        """Fly ``duration`` s with the motors commanded to ``commanded_speeds`` (rad/s).

        ``wind`` (n, 3) is the earth-frame wind (m/s) held over n equal parts of the
        sample; ``force_earth`` (3,) and ``wrench_body`` (6,) the eq 15-16 disturbance.
        """


@runtime_checkable
class RecordingPlant(Plant, Protocol):
    """A :class:`Plant` that can hand back the states inside a sample
    (:attr:`PlantStep.trajectory`), so the simulator samples the IMU from them instead of
    flying the sample one IMU period at a time."""

    can_record: bool
    """Whether :meth:`~Plant.advance` can return the sub-step states (now, with its options)."""
    record: bool
    """Set by the simulator: return them (False: do not spend the memory)."""


@runtime_checkable
class AirWrenchPlant(Plant, Protocol):
    """A :class:`Plant` that says what the air does to it, for the log's ``wind_force`` and
    ``wind_moment`` columns (a plant without it logs NaN there)."""

    def air_wrench(self, commanded_speeds: np.ndarray, wind: np.ndarray) -> np.ndarray:
        """The air's force (N, earth) and moment (N m, body), (6,), on the body at the
        start of a sample: rotors commanded to ``commanded_speeds`` (4,, rad/s), in the wind
        ``wind`` (3,, m/s, earth)."""
        ...


class MotorOptions(NamedTuple):
    """The extended plant's options as its kernels take them
    (:attr:`quadmpc.plants.rigid_body.RigidBodyPlant.kernel_motors`); the same types for
    every plant, so one compiled flight serves them all."""

    extended: bool
    """Motor dynamics or rotor aerodynamics on: the extended RK4 flies."""
    motor_on: bool
    """First-order motors (else the rotors spin at the command at once)."""
    tau_up: float
    """Spin-up lag (s)."""
    tau_down: float
    """Spin-down lag (s)."""
    rate_limit: float
    """Largest rotor acceleration (rad/s^2; inf: none)."""
    geometry: np.ndarray
    """Rotor hubs (4, 3) (m, body frame)."""
    aero: np.ndarray
    """Rotor drag, inflow drag, translational lift, parasitic drag (3) coefficients (6,);
    all zero when the rotor aerodynamics are off."""


class Airframe(NamedTuple):
    """What the plant's compiled kernels fly it with
    (:meth:`quadmpc.plants.CompiledPlant.compiled_arrays`)."""

    mixing: np.ndarray
    """The eq 13-14 mixer (4, 4) with each rotor's efficiency in its column."""
    rotor_limits: np.ndarray
    """The rotor speed range (2,) (rad/s)."""
    constants: np.ndarray
    """:func:`quadmpc.model.dynamics.plant_constants` of the plant."""
    motors: MotorOptions
    drag: np.ndarray
    """The wind's body drag gains (3,)."""


@runtime_checkable
class CompiledPlant(Plant, Protocol):
    """A :class:`Plant` whose whole sample the compiled plant side flies
    (:func:`quadmpc.plants._rigid_body_kernel.advance_plant_side`, the built-in rigid body):
    it hands over its arrays, and the simulator keeps its ``state`` (12,) and
    ``rotor_speeds`` (4,, rad/s) current between the compiled calls."""

    extended: bool
    """Motor dynamics or rotor aerodynamics on (the extended plant's kernel)."""
    state: np.ndarray
    rotor_speeds: np.ndarray

    def compiled_arrays(self) -> Airframe:
        """:class:`Airframe` ``(mixing, rotor_limits, constants, motors, drag)`` as
        :func:`~quadmpc.plants._rigid_body_kernel.advance_plant_side` takes them: the eq
        13-14 mixer (4, 4) with each rotor's efficiency, the rotor speed limits (2,) (rad/s),
        the rigid body's constants, the motors' options and the body drag gains (3,)."""
