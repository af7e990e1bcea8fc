"""Physical parameters of the quadrotor (paper Tables 1-2, SPEC section 3).

All quantities are SI with rotor speeds in rad/s. The default preset is the
AscTec Hummingbird thrust/torque model (SPEC section 3): the paper's printed
thrust factor cannot lift the vehicle, see ``docs/decisions.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ..validation import ConfigError, bounded, one_of, validate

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
    layout : str
        Rotor geometry: ``"+"`` (the paper's, eq 13-14: rotor 1 on +x, 2 on +y, 3 on -x,
        4 on -y) or ``"x"`` (the same order turned by 45 deg: 1 front-left, 2 back-left,
        3 back-right, 4 front-right). Rotors 1 and 3 spin about +z in both.
    motor_time_constant : float
        First-order motor lag tau_m (s), used when the plant's motor dynamics are on.
    rotor_drag, inflow_drag : float
        k_d, k_z: rotor drag ``-Omega_i diag(k_d, k_d, k_z) v_i`` on the air velocity at
        each hub (kg/rad), when the plant's rotor aerodynamics are on (RotorPy's model).
    translational_lift : float
        k_h: extra thrust ``k_h (v_x^2 + v_y^2)`` per rotor (kg/m).
    parasitic_drag : tuple of float
        c_D per body axis: body drag ``-|v| diag(c_D) v`` (kg/m).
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
    layout: str = "+"
    # Beyond the paper (docs/model.md): RotorPy's Hummingbird values (Folk et al. 2023)
    motor_time_constant: float = bounded(0.005, gt=0.0, le=10.0)
    rotor_drag: float = bounded(1.19e-4, ge=0.0, le=1.0)
    inflow_drag: float = bounded(2.32e-4, ge=0.0, le=1.0)
    translational_lift: float = bounded(3.39e-3, ge=0.0, le=10.0)
    parasitic_drag: tuple[float, float, float] = bounded((0.5e-2, 0.5e-2, 1e-2), ge=0.0, le=10.0)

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


LAYOUTS = ("+", "x")


def validate_params(p: QuadrotorParams) -> None:
    """Refuse a parameter set that is not physical or cannot hover.

    Raises
    ------
    ConfigError
        Naming the offending field and, for hover, by how much it misses.
    """
    validate(p, "params")
    one_of(p.layout, LAYOUTS, "params.layout")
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


PRESETS: dict[str, dict] = {
    # The paper's vehicle (Tables 1-2 with SPEC section 3's thrust and torque factors).
    "hummingbird": {},
    # Crazyflie 2.0, 'x' layout. Mass, inertia, thrust and torque factors: J. Foerster,
    # "System Identification of the Crazyflie 2.0 Nano Quadrocopter", ETH Zurich, 2015
    # (C_T = 3.1582e-10 N/rpm^2, C_Q = 7.9379e-12 N m/rpm^2, arm 0.046 m). Rotor limits:
    # ~0.59 N of total thrust at full power (T/W 2.2, hover ~14,500 rpm); J_tp estimated
    # from a 0.3 g, 23 mm propeller plus motor bell. Motor lag and rotor aerodynamics:
    # RotorPy's crazyflie_params (Eschmann et al. 2024; k_h and c_D zero there too).
    "crazyflie": {"mass": 0.027, "ixx": 1.657171e-5, "iyy": 1.6655602e-5, "izz": 2.9261652e-5,
                  "jtp": 6e-8, "thrust_factor": 3.1582e-10 / RPM_TO_RAD_S**2,
                  "torque_factor": 7.9379e-12 / RPM_TO_RAD_S**2, "arm_length": 0.046,
                  "rotor_min_rpm": 3000.0, "rotor_max_rpm": 21700.0, "layout": "x",
                  "motor_time_constant": 0.072, "rotor_drag": 10.2506e-07,
                  "inflow_drag": 7.553e-07, "translational_lift": 0.0,
                  "parasitic_drag": (0.0, 0.0, 0.0)},
}
"""Vehicle presets (``[params] preset = ...``); docs/model.md lists their hover speed and T/W."""


def preset(name: str, **overrides) -> QuadrotorParams:
    """The preset ``name`` (:data:`PRESETS`) with some fields overridden."""
    one_of(name, PRESETS, "params.preset")
    return replace(QuadrotorParams(), **{**PRESETS[name], **overrides})


PAPER_TABLE1_THRUST_FACTOR = 3.948e-7
"""The thrust factor printed in the paper's Table 1 (N s^2); cannot hover (SPEC 3)."""
