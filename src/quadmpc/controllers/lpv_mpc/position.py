"""Outer loop: feedback-linearization position controller, eq 17-24 (SPEC section 4).

Pole placement on the position error gives virtual accelerations (eq 19-20);
inverting the translational dynamics (eq 17) gives the total thrust U1 and the
roll/pitch references for the attitude MPC (eq 21-24).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..._numba.jit import jit
from ...model.thrust_vector import attitude_references, total_thrust
from ...validation import bounded, validate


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
        validate(self, "position")


def error_gains(poles: tuple[float, float]) -> tuple[float, float]:
    """(k1, k2) placing the roots of s^2 - k2 s - k1 of eq 19 at ``poles``.

    e_ddot = k1 e + k2 e_dot has characteristic polynomial s^2 - k2 s - k1, so
    k1 = -p1 p2 and k2 = p1 + p2.
    """
    p1, p2 = poles
    return -p1 * p2, p1 + p2


def continuous_gains(settings: PositionSettings) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis (k1, k2) of eq 19 for x, y, z, from the continuous poles (the paper's design)."""
    k1_xy, k2_xy = error_gains(settings.poles_xy)
    k1_z, k2_z = error_gains(settings.poles_z)
    return np.array([k1_xy, k1_xy, k1_z]), np.array([k2_xy, k2_xy, k2_z])


def discrete_error_gains(poles: tuple[float, float], period: float) -> tuple[float, float]:
    """(k1, k2) of eq 19's law placing the *sampled* loop's eigenvalues at z_i = exp(p_i T).

    The command is held for ``T = period``, so each axis is the ZOH double integrator
    ``x+ = [[1, T], [0, 1]] x + [T^2/2, T] a`` (SPEC section 11) with ``a = -K x``.
    Its closed-loop polynomial is ``z^2 - (2 - K1 T^2/2 - K2 T) z + (1 - K2 T + K1 T^2/2)``;
    matching ``(z - z1)(z - z2)`` gives ``K1 = (1 - z1)(1 - z2) / T^2`` and
    ``K2 = (3 - z1 - z2 - z1 z2) / (2 T)``. In eq 19's sign convention k = -K. As T -> 0
    this tends to :func:`error_gains`; for any T and negative poles the eigenvalues lie
    inside the unit circle (unlike the continuous gains sampled at 0.4 s, SPEC section 11).
    """
    z1, z2 = (math.exp(p * period) for p in poles)
    big_k1 = (1.0 - z1) * (1.0 - z2) / period**2
    big_k2 = (3.0 - z1 - z2 - z1 * z2) / (2.0 * period)
    return -big_k1, -big_k2


def sampled_eigenvalues(k1: float, k2: float, period: float) -> np.ndarray:
    """Eigenvalues of one axis's loop when eq 19's (k1, k2) act on samples held ``period`` s."""
    phi = np.array([[1.0, period], [0.0, 1.0]])
    gamma = np.array([[period**2 / 2.0], [period]])
    return np.linalg.eigvals(phi + gamma @ np.array([[k1, k2]]))


@jit(inline=True)
def virtual_accelerations(k1, k2, error, error_rate, acceleration_ref):
    """v = xi_ddot_ref - k1 e - k2 e_dot (eq 19-20 with feed-forward), m/s^2; per-axis gains."""
    return acceleration_ref - k1 * error - k2 * error_rate


@jit(inline=True)
def closing_limited_error(k1, k2, error, max_closing_speed):
    """The position error eq 19 acts on, shrunk so that the closing speed it asks for,
    ``|(k1 / k2) e|`` (m/s; the law is ``v = a_ref - k2 ((k1 / k2) e + e_dot)``), is at
    most ``max_closing_speed``. Unchanged below that (inf: the law as published); above
    it, a large error (a take-off below the reference) is closed at that speed instead of
    with an acceleration that saturates the thrust and leaves no moment authority."""
    closing = 0.0
    for i in range(3):
        closing += (k1[i] / k2[i] * error[i]) ** 2
    closing = math.sqrt(closing)
    if closing <= max_closing_speed:
        return error
    return error * (max_closing_speed / closing)


def position_control(settings: PositionSettings, mass: float, gravity: float,
                     position: np.ndarray, velocity: np.ndarray, reference,
                     gains: tuple[np.ndarray, np.ndarray] | None = None,
                     disturbance: np.ndarray | None = None,
                     max_closing_speed: float = math.inf) -> tuple[float, float, float]:
    """One outer-loop sample: (U1 in N, phi_ref, theta_ref in rad), eq 18-24.

    Parameters
    ----------
    position, velocity : ndarray (3,)
        Measured earth-frame position (m) and velocity (m/s).
    reference : ReferenceSample
        Reference position/velocity/acceleration and yaw at this instant.
    gains : (k1, k2), optional
        Per-axis gains; default: the paper's continuous design (:func:`continuous_gains`).
    disturbance : ndarray (3,), optional
        Estimated disturbance acceleration (m/s^2, earth frame), subtracted from the
        virtual acceleration so the thrust vector cancels it (the offset-free cascade).
    max_closing_speed : float
        Largest closing speed (m/s) the position error may ask for
        (:func:`closing_limited_error`); inf (the paper's law): no limit.
    """
    k1, k2 = continuous_gains(settings) if gains is None else gains
    return position_law(np.asarray(position, float), np.asarray(velocity, float),
                        np.asarray(reference.position, float),
                        np.asarray(reference.velocity, float),
                        np.asarray(reference.acceleration, float), float(reference.yaw),
                        np.asarray(k1, float), np.asarray(k2, float),
                        _NO_DISTURBANCE if disturbance is None
                        else np.asarray(disturbance, float),
                        mass, gravity, math.radians(settings.max_tilt_deg), max_closing_speed)


_NO_DISTURBANCE = np.zeros(3)


@jit
def position_law(position, velocity, ref_position, ref_velocity, ref_acceleration, yaw_ref,
                 k1, k2, disturbance, mass, gravity, max_tilt, max_closing_speed):
    """(U1 in N, phi_ref, theta_ref in rad) of eq 18-24 from arrays: the kernel of
    :func:`position_control`, called by it and by the compiled cascade sample."""
    error = closing_limited_error(k1, k2, ref_position - position,         # eq 18
                                  max_closing_speed)
    error_rate = ref_velocity - velocity
    v = virtual_accelerations(k1, k2, error, error_rate, ref_acceleration) - disturbance
    v[2] = max(v[2], -0.9 * gravity)  # never ask for less than 10 % of hover thrust
    phi_ref, theta_ref = attitude_references(v, yaw_ref, gravity, max_tilt)
    return total_thrust(v[2], phi_ref, theta_ref, mass, gravity), phi_ref, theta_ref
