"""Outer loop: feedback-linearization position controller, eq 17-24 (SPEC section 4).

Pole placement on the position error gives virtual accelerations (eq 19-20);
inverting the translational dynamics (eq 17) gives the total thrust U1 and the
roll/pitch references for the attitude MPC (eq 21-24).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .validation import ConfigError, bounded, validate


@dataclass(frozen=True)
class PositionSettings:
    """Outer-loop design.

    Attributes
    ----------
    poles_xy, poles_z : tuple of float
        Closed-loop poles (1/s, negative) of the error dynamics eq 19 per axis.
    period : float
        Outer sample time (s); the paper uses 0.4 s.
    max_tilt_deg : float
        Bound on the roll/pitch references (deg); the paper has none, the
        default is loose enough never to bind on the paper's scenarios.
    """

    poles_xy: tuple[float, float] = bounded((-1.0, -2.0), ge=-100.0, lt=0.0)
    poles_z: tuple[float, float] = bounded((-1.0, -2.0), ge=-100.0, lt=0.0)
    period: float = bounded(0.4, ge=1e-3, le=10.0)
    max_tilt_deg: float = bounded(35.0, gt=0.0, lt=90.0)

    def __post_init__(self) -> None:
        for name in ("poles_xy", "poles_z"):
            if len(getattr(self, name)) != 2:
                raise ConfigError(f"position.{name}: need two negative poles, "
                                  f"got {getattr(self, name)!r}")
        validate(self, "position")


def error_gains(poles: tuple[float, float]) -> tuple[float, float]:
    """(k1, k2) placing the roots of s^2 - k2 s - k1 of eq 19 at ``poles``.

    e_ddot = k1 e + k2 e_dot has characteristic polynomial s^2 - k2 s - k1, so
    k1 = -p1 p2 and k2 = p1 + p2.
    """
    p1, p2 = poles
    return -p1 * p2, p1 + p2


def virtual_accelerations(settings: PositionSettings, error: np.ndarray,
                          error_rate: np.ndarray, acceleration_ref: np.ndarray) -> np.ndarray:
    """v = xi_ddot_ref - k1 e - k2 e_dot (eq 19-20 with feed-forward), m/s^2."""
    k1_xy, k2_xy = error_gains(settings.poles_xy)
    k1_z, k2_z = error_gains(settings.poles_z)
    k1 = np.array([k1_xy, k1_xy, k1_z])
    k2 = np.array([k2_xy, k2_xy, k2_z])
    return acceleration_ref - k1 * error - k2 * error_rate


def attitude_references(v: np.ndarray, yaw_ref: float, gravity: float,
                        max_tilt: float = math.radians(35.0)) -> tuple[float, float]:
    """(phi_ref, theta_ref) in rad from virtual accelerations ``v``, eq 22-24 (corrected).

    The sector test of eq 23/24 picks whichever of cos(psi) and sin(psi) is the
    larger divisor, so the formula never divides by a small number.
    """
    denom = v[2] + gravity
    a, b = v[0] / denom, v[1] / denom
    c, s = math.cos(yaw_ref), math.sin(yaw_ref)
    theta = math.atan(a * c + b * s)                                        # eq 22
    wrapped = yaw_ref % (2.0 * math.pi)
    distance_to_x_axis = min(abs(wrapped), abs(wrapped - math.pi), abs(wrapped - 2 * math.pi))
    near_x_axis = distance_to_x_axis <= math.pi / 4
    if near_x_axis:
        phi = math.atan(math.cos(theta) * (math.tan(theta) * s - b) / c)  # eq 23
    else:
        phi = math.atan(math.cos(theta) * (a - math.tan(theta) * c) / s)  # eq 24
    return (min(max(phi, -max_tilt), max_tilt), min(max(theta, -max_tilt), max_tilt))


def total_thrust(v_z: float, phi_ref: float, theta_ref: float, mass: float,
                 gravity: float) -> float:
    """U1 = m (v_z + g) / (cos phi_ref cos theta_ref), eq 21 (N)."""
    return mass * (v_z + gravity) / (math.cos(phi_ref) * math.cos(theta_ref))


def position_control(settings: PositionSettings, mass: float, gravity: float,
                     position: np.ndarray, velocity: np.ndarray,
                     reference) -> tuple[float, float, float]:
    """One outer-loop sample: (U1 in N, phi_ref, theta_ref in rad), eq 18-24.

    Parameters
    ----------
    position, velocity : ndarray (3,)
        Measured earth-frame position (m) and velocity (m/s).
    reference : ReferenceSample
        Reference position/velocity/acceleration and yaw at this instant.
    """
    error = reference.position - position                                  # eq 18
    error_rate = reference.velocity - velocity
    v = virtual_accelerations(settings, error, error_rate, reference.acceleration)
    v[2] = max(v[2], -0.9 * gravity)  # never ask for less than 10 % of hover thrust
    phi_ref, theta_ref = attitude_references(v, reference.yaw, gravity,
                                             math.radians(settings.max_tilt_deg))
    return total_thrust(v[2], phi_ref, theta_ref, mass, gravity), phi_ref, theta_ref
