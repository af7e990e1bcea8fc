"""Physical parameters of the quadrotor (paper Tables 1-2, SPEC section 3).

All quantities are SI with rotor speeds in rad/s. The default preset is the
AscTec Hummingbird thrust/torque model (SPEC section 3): the paper's printed
thrust factor cannot lift the vehicle, see ``docs/decisions.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .validation import ConfigError, bounded, validate

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
"""Multiply a speed in rpm by this to get rad/s."""

__all__ = ["ConfigError", "QuadrotorParams", "RPM_TO_RAD_S", "validate_params"]


@dataclass(frozen=True)
class QuadrotorParams:
    """Rigid-body and rotor parameters.

    Attributes
    ----------
    mass : float
        Total mass m (kg).
    gravity : float
        Gravitational acceleration g (m/s^2).
    ixx, iyy, izz : float
        Principal moments of inertia (kg m^2).
    jtp : float
        Rotor + propeller inertia about its spin axis J_tp (kg m^2).
    thrust_factor : float
        C_t in T_i = C_t Omega_i^2 (N s^2 / rad^2).
    torque_factor : float
        C_q in Q_i = C_q Omega_i^2 (N m s^2 / rad^2).
    arm_length : float
        l, centre of mass to rotor axis (m).
    rotor_min_rpm, rotor_max_rpm : float
        Rotor speed limits (rpm), paper Table 2.
    """

    # Ranges cover everything from a 20 g micro drone to a 500 kg heavy lifter.
    mass: float = bounded(0.698, gt=0.0, le=500.0)
    gravity: float = bounded(9.81, gt=0.0, le=100.0)
    ixx: float = bounded(0.0034, gt=0.0, le=1e3)
    iyy: float = bounded(0.0034, gt=0.0, le=1e3)
    izz: float = bounded(0.006, gt=0.0, le=1e3)
    jtp: float = bounded(1.302e-6, ge=0.0, le=10.0)
    thrust_factor: float = bounded(7.6184e-8 / RPM_TO_RAD_S**2, gt=0.0, le=10.0)
    torque_factor: float = bounded(2.6839e-9 / RPM_TO_RAD_S**2, gt=0.0, le=10.0)
    arm_length: float = bounded(0.171, gt=0.0, le=20.0)
    rotor_min_rpm: float = bounded(1100.0, ge=0.0, le=1e6)
    rotor_max_rpm: float = bounded(8600.0, gt=0.0, le=1e6)

    def __post_init__(self) -> None:
        validate_params(self)

    @property
    def rotor_min(self) -> float:
        """Lowest rotor speed (rad/s)."""
        return self.rotor_min_rpm * RPM_TO_RAD_S

    @property
    def rotor_max(self) -> float:
        """Highest rotor speed (rad/s)."""
        return self.rotor_max_rpm * RPM_TO_RAD_S

    @property
    def weight(self) -> float:
        """m g (N)."""
        return self.mass * self.gravity

    @property
    def hover_rotor_speed(self) -> float:
        """Rotor speed at which four rotors carry the weight (rad/s)."""
        return math.sqrt(self.weight / (4.0 * self.thrust_factor))

    @property
    def inertia(self) -> tuple[float, float, float]:
        """(Ixx, Iyy, Izz) in kg m^2."""
        return (self.ixx, self.iyy, self.izz)


def validate_params(p: QuadrotorParams) -> None:
    """Refuse a parameter set that is not physical or cannot hover.

    Raises
    ------
    ConfigError
        Naming the offending field and, for hover, by how much it misses.
    """
    validate(p, "params")
    if p.rotor_max_rpm <= p.rotor_min_rpm:
        raise ConfigError(
            f"params.rotor_max_rpm: {p.rotor_max_rpm} rpm must exceed "
            f"rotor_min_rpm {p.rotor_min_rpm} rpm")
    max_thrust = 4.0 * p.thrust_factor * p.rotor_max**2
    min_thrust = 4.0 * p.thrust_factor * p.rotor_min**2
    if max_thrust < p.weight:
        raise ConfigError(
            f"params.thrust_factor: cannot hover: 4 rotors at {p.rotor_max_rpm:g} rpm give "
            f"{max_thrust:.3f} N, {p.weight - max_thrust:.3f} N short of the weight "
            f"{p.weight:.3f} N (hover would need {p.hover_rotor_speed / RPM_TO_RAD_S:.0f} rpm)")
    if min_thrust > p.weight:
        raise ConfigError(
            f"params.rotor_min_rpm: cannot hover: 4 rotors at {p.rotor_min_rpm:g} rpm already "
            f"give {min_thrust:.3f} N, {min_thrust - p.weight:.3f} N above the weight")


PAPER_TABLE1_THRUST_FACTOR = 3.948e-7
"""The thrust factor printed in the paper's Table 1 (N s^2); cannot hover (SPEC 3)."""
