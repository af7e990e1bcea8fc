"""Compiled flatness preview of ``lpv-mpc-of``: attitude references over the whole horizon.

The paper's cascade hands the attitude MPC one roll/pitch pair per outer sample and holds it
over the horizon (SPEC section 5): at speed the MPC chases an angle that has already moved on.
A rigid quadrotor flying the reference exactly points its thrust axis along ``a + g e_z``
(differential flatness, Mellinger & Kumar 2011; :mod:`quadmpc.model.flatness`), so the
reference's acceleration at every horizon instant gives the attitude it will need there.
The position loop's feedback, ``v - a_ref`` at the outer sample, is added to each of them
(held over the horizon, as the outer command is held), and the thrust vector of each is
limited by the vehicle's thrust margin before the angles are taken (:func:`limit_thrust_vector`):
the tilt limit follows from the thrust the rotors can give, and when that thrust is short
the vertical acceleration keeps priority over the horizontal one.

The roll and pitch are taken at the *measured* yaw (moved along the reference's yaw over
the horizon), not at the reference's: a ZYX attitude with the right roll and pitch at the
wrong yaw points the thrust elsewhere, so a yaw error (which the weak yaw moments close
slowly, and which the body-rate coupling of eq 3 excites at large tilt) would turn into a
thrust-direction error. So the thrust axis is tracked first and the yaw as it can.

Memory layout (extends :mod:`._cascade_kernel`'s): index 6..8 hold the feedback part
``v - a_ref`` (m/s^2, earth) of the last outer sample, index 9 the measured yaw minus the
reference's then (rad).
"""

from __future__ import annotations

import math

import numpy as np

from ..._numba.jit import jit
from ...model.thrust_vector import attitude_references
from .position import closing_limited_error, virtual_accelerations

CORRECTION = 6
"""First of the three memory slots of the outer loop's feedback acceleration."""
YAW_OFFSET = 9
"""Memory slot of the measured yaw minus the reference's at the last outer sample."""
MEMORY_SIZE = 10


@jit
def limit_thrust_vector(v, gravity, max_accel, max_tilt):
    """``v`` (3,) with the thrust vector ``v + g e_z`` at most ``max_accel`` (m/s^2) long and
    at most ``max_tilt`` (rad) from vertical.

    The vertical part keeps priority (it holds the altitude): it is capped at ``max_accel``
    alone, and the horizontal part is then scaled to what is left of the thrust and of the
    tilt. Unchanged when both limits hold.
    """
    out = v.copy()
    vertical = min(v[2] + gravity, max_accel)
    out[2] = vertical - gravity
    horizontal = math.sqrt(v[0] ** 2 + v[1] ** 2)
    room = math.sqrt(max(max_accel**2 - vertical**2, 0.0))
    room = min(room, vertical * math.tan(max_tilt))
    if horizontal > room:
        scale = room / horizontal
        out[0], out[1] = v[0] * scale, v[1] * scale
    return out


@jit
def agile_position_law(position, velocity, ref_position, ref_velocity, ref_acceleration,
                       yaw_ref, yaw, k1, k2, disturbance, mass, gravity, max_tilt,
                       max_closing_speed, max_accel, memory):
    """The outer sample of ``lpv-mpc-of`` with preview: (U1 (N), phi_ref, theta_ref (rad)).

    As :func:`quadmpc.controllers.lpv_mpc.position.position_law` (eq 18-24 with the
    feed-forward and the disturbance estimate), but the thrust vector is limited by
    :func:`limit_thrust_vector` instead of clamping each angle, U1 is its exact length
    ``m ||v + g e_z||``, the angles are taken at the measured ``yaw`` (rad), and the
    feedback part ``v - a_ref`` and ``yaw - yaw_ref`` go to ``memory[6:10]`` for
    :func:`preview_references`.
    """
    error = closing_limited_error(k1, k2, ref_position - position, max_closing_speed)
    v = virtual_accelerations(k1, k2, error, ref_velocity - velocity, ref_acceleration) \
        - disturbance
    v[2] = max(v[2], -0.9 * gravity)  # never ask for less than 10 % of hover thrust
    for i in range(3):
        memory[CORRECTION + i] = v[i] - ref_acceleration[i]
    memory[YAW_OFFSET] = yaw - yaw_ref
    v = limit_thrust_vector(v, gravity, max_accel, max_tilt)
    phi_ref, theta_ref = attitude_references(v, yaw, gravity, max_tilt)
    return mass * math.sqrt(v[0] ** 2 + v[1] ** 2 + (v[2] + gravity) ** 2), phi_ref, theta_ref


@jit
def preview_references(memory, horizon_accelerations, horizon_yaws, gravity, max_accel,
                       max_tilt):
    """[phi, theta, psi] references (N, 3) at the horizon instants: the attitude whose thrust
    axis points along ``a_ref(t_i) + (v - a_ref)`` of the last outer sample, limited as the
    outer sample is (:func:`limit_thrust_vector`), at the yaw reference there moved by the
    yaw error of the last outer sample; the yaw reference itself is unchanged."""
    n = horizon_yaws.shape[0]
    refs = np.empty((n, 3))
    v = np.empty(3)
    for i in range(n):
        for k in range(3):
            v[k] = horizon_accelerations[i, k] + memory[CORRECTION + k]
        v[2] = max(v[2], -0.9 * gravity)
        limited = limit_thrust_vector(v, gravity, max_accel, max_tilt)
        refs[i, 0], refs[i, 1] = attitude_references(
            limited, horizon_yaws[i] + memory[YAW_OFFSET], gravity, max_tilt)
        refs[i, 2] = horizon_yaws[i]
    return refs


@jit
def thrust_rate(memory, acceleration_now, acceleration_next, dt, gravity, max_accel, max_tilt):
    """The rate (m/s^3) of the thrust per mass ``||v + g e_z||`` along the reference: the
    limited thrust vector of the last outer sample's feedback on the reference's acceleration
    now and ``dt`` (s) later (the preview's convention: the feedback held, the reference
    moving), differenced."""
    v = np.empty(3)
    length = np.empty(2)
    for j in range(2):
        for k in range(3):
            a = acceleration_now[k] if j == 0 else acceleration_next[k]
            v[k] = a + memory[CORRECTION + k]
        v[2] = max(v[2], -0.9 * gravity)
        lim = limit_thrust_vector(v, gravity, max_accel, max_tilt)
        length[j] = math.sqrt(lim[0] ** 2 + lim[1] ** 2 + (lim[2] + gravity) ** 2)
    return (length[1] - length[0]) / dt
