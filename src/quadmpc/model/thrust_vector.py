"""The attitude and collective thrust that give a wanted acceleration (eq 21-24).

A quadrotor accelerates along its thrust axis: for a wanted earth acceleration ``v``
(m/s^2, gravity excluded) at yaw ``psi``, roll and pitch point the axis along ``v + g``
and U1 sets its length. The paper's cascade (its position law) and the LQR's
feed-forward both invert the model this way.
"""

from __future__ import annotations

import math

import numpy as np

from .._numba.jit import jit


@jit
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


@jit
def total_thrust(v_z: float, phi_ref: float, theta_ref: float, mass: float,
                 gravity: float) -> float:
    """U1 = m (v_z + g) / (cos phi_ref cos theta_ref), eq 21 (N)."""
    return mass * (v_z + gravity) / (math.cos(phi_ref) * math.cos(theta_ref))
