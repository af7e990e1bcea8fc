"""Compiled inner sample of the cascade (:mod:`quadmpc.controllers.lpv_mpc.cascade`): its blocks in
one call.

The same steps as :meth:`quadmpc.controllers.lpv_mpc.cascade.LpvMpcCascade.step` with the MPC's own
compiled step: every ``ratio``-th sample the position law (eq 18-24,
:func:`quadmpc.controllers.lpv_mpc.position.position_law`) refreshes U1 and the roll/pitch
references; U1 is limited to what the rotors give; the MPC state takes the Euler rates of eq 3
(:func:`quadmpc.model.dynamics.euler_rates`); the horizon references are held, ramped or previewed
from the reference's acceleration (:mod:`._preview_kernel`, ``lpv-mpc-of``); then the
whole MPC step (:func:`quadmpc.controllers.lpv_mpc._actuator_mpc_kernel.attitude_step`). The
trajectory, the yaw branch and the disturbance estimate stay in Python (they are Python objects a
user can replace); ``tests/test_twins.py`` flies both paths of both cascades to 1e-9.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..._numba.jit import jit
from ._actuator_mpc_kernel import attitude_step
from ._attitude_mpc_kernel import MpcArrays
from ...model.dynamics import euler_rates, rotate_to_earth
from ...model.mixer import net_rotor_speed
from ._preview_kernel import agile_position_law, preview_references, thrust_rate
from .position import position_law

# memory layout: the cascade's state between samples
U1, PHI_REF, THETA_REF, PHI_PREV, THETA_PREV, OUTER_TIME = range(6)
# vehicle layout: what the kernel needs of the vehicle and the outer loop
MASS, GRAVITY, MAX_TILT, THRUST_MIN, THRUST_MAX, OUTER_PERIOD, MAX_CLOSING, MAX_ACCEL, \
    THRUST_LEAD = range(9)
# how the horizon's roll/pitch references are made (MpcSettings.reference)
HOLD, RAMP, PREVIEW = range(3)


class CascadeArrays(NamedTuple):
    """What :func:`cascade_sample` takes of the cascade beyond the sample's state, reference
    window, disturbance estimate and last moments."""

    mode: int
    """How the horizon references are made: HOLD, RAMP (SPEC section 5) or PREVIEW
    (:mod:`._preview_kernel`: the attitude of the reference's thrust vector at every horizon
    instant, ``lpv-mpc-of``)."""
    memory: np.ndarray
    """The cascade's state between samples (the ``U1`` .. ``OUTER_TIME`` layout), advanced in
    place."""
    k1: np.ndarray
    """The outer loop's gains (3,)."""
    k2: np.ndarray
    vehicle: np.ndarray
    """(9,): mass, gravity, max tilt (rad), thrust range (2, N), outer period (s), largest
    closing speed (m/s, inf for the paper's cascade), largest thrust per mass the preview
    asks for (m/s^2), the motor lag U1 is led by (s, 0: none; :func:`led_thrust`)."""
    constants: np.ndarray
    """The MPC's model constants (:func:`attitude_step`'s ``c``)."""
    mpc: MpcArrays


class CascadeFlight(NamedTuple):
    """A cascade's side of a compiled flight
    (:func:`quadmpc.simulation._flight_kernel.fly_cascade`)."""

    ratio: int
    """Inner samples per outer one."""
    stride: int
    """Inner samples per prediction step."""
    cascade: CascadeArrays
    u_prev: np.ndarray
    """The moments acting at the flight's start (3,)."""
    use_observer: bool
    """Whether the offset-free observer runs."""
    observer: tuple
    """The offset-free observer's arrays
    (:class:`~quadmpc.controllers.lpv_mpc.disturbance_observer.ObserverArrays`; an idle one's
    when it does not run)."""
    source: np.ndarray
    """The scales (2,) of the estimator's force and moment estimates when the cascade takes
    them from it, or (0,)."""


@jit
def yaw_on_reference_branch(state, yaw_ref):
    """``state`` (12,) with its yaw moved by whole turns to within pi of ``yaw_ref`` (rad).

    An estimator or a quaternion reports yaw in (-pi, pi]; the MPC's model and references
    live on the reference's continuous branch. The state itself is returned when it is
    already there, else a moved copy.
    """
    gap = state[11] - yaw_ref
    if abs(gap) <= math.pi:
        return state
    moved = state.copy()
    moved[11] -= 2.0 * math.pi * np.round(gap / (2.0 * math.pi))
    return moved


@jit
def record_outer_step(memory, u1, phi_ref, theta_ref, t):
    """The position loop ran at ``t``: its U1 and references replace the last ones."""
    memory[PHI_PREV], memory[THETA_PREV] = memory[PHI_REF], memory[THETA_REF]
    memory[U1], memory[PHI_REF], memory[THETA_REF], memory[OUTER_TIME] = u1, phi_ref, theta_ref, t


@jit
def mpc_state(state):
    """[phi, phi_dot, theta, theta_dot, psi, psi_dot] (rad, rad/s) of ``state`` (eq 3)."""
    rates = euler_rates(state)
    x = np.empty(6)
    x[0], x[1], x[2], x[3], x[4], x[5] = state[9], rates[0], state[10], rates[1], state[11], \
        rates[2]
    return x


@jit
def horizon_references(memory, horizon_times, horizon_yaws, ramp, outer_period):
    """[phi, theta, psi] references (N, 3) at ``horizon_times``: roll and pitch held from the
    last outer step, or ramped on from the one before (SPEC section 5); the yaw given."""
    refs = np.empty((horizon_times.shape[0], 3))
    phi, theta = memory[PHI_REF], memory[THETA_REF]
    for i in range(horizon_times.shape[0]):
        frac = (horizon_times[i] - memory[OUTER_TIME]) / outer_period if ramp else 0.0
        refs[i, 0] = phi + frac * (phi - memory[PHI_PREV])
        refs[i, 1] = theta + frac * (theta - memory[THETA_PREV])
        refs[i, 2] = horizon_yaws[i]
    return refs


@jit
def led_thrust(u1, memory, acceleration_now, acceleration_next, dt, vehicle):
    """U1 (N) led by the motor lag ``vehicle[THRUST_LEAD]`` (s): ``m (c + tau c')``.

    The rotors give a first-order lag of the commanded thrust; the attitude MPC models that
    lag on the moments, but the position loop's U1 would reach the rotors ``tau`` late. The
    rate ``c'`` of the thrust per mass is taken along the reference (its acceleration now and
    ``dt`` s later, the feedback of this outer sample held: :func:`thrust_rate`), so the lead
    carries the path's jerk and never differentiates the feedback (no noise amplified).
    """
    if vehicle[THRUST_LEAD] <= 0.0:
        return u1
    return u1 + vehicle[MASS] * vehicle[THRUST_LEAD] * thrust_rate(
        memory, acceleration_now, acceleration_next, dt, vehicle[GRAVITY], vehicle[MAX_ACCEL],
        vehicle[MAX_TILT])


@jit(inline=True)
def cascade_sample(state, spinning, outer, t, window, force, moment, u_prev, cascade):
    """One inner sample; ``cascade.memory`` (10,) is updated in place.

    Parameters
    ----------
    state : ndarray (12,)
        The measured state, its yaw on the reference's branch.
    spinning : ndarray (4,)
        The rotor speeds (rad/s) spinning now (eq 12's Omega, and the actuator-aware MPC's
        initial moments).
    outer : bool
        Whether the position loop runs at this sample (at ``t``, on the window's reference).
    window : tuple
        ``(reference, yaw_now, horizon_times, horizon_yaws, horizon_accelerations)``: the
        reference now, [position, velocity, acceleration] (9,) and yaw (rad); the horizon
        instants (N,) (s), the yaw references there (N,) (rad) and the reference's
        acceleration there (N, 3) (m/s^2; read with ``mode`` PREVIEW only).
    force, moment : ndarray (3,)
        The force disturbance to cancel (m/s^2, earth) and the moment disturbance in the
        prediction (N m); zeros for the paper's cascade.
    u_prev : ndarray (3,)
        The moments acting now (N m).
    cascade : CascadeArrays
        The cascade's mode, memory, gains, vehicle and MPC (:class:`CascadeArrays`).

    Returns
    -------
    (U1 (N), whether it was limited, moments (3,), plan, QP status, QP iterations)
    """
    reference, yaw_now, horizon_times, horizon_yaws, horizon_accelerations = window
    mode, memory, k1, k2, vehicle, c, mpc = cascade
    if outer:
        velocity = np.empty(3)
        rotate_to_earth(state, state[0], state[1], state[2], velocity, 0)
        if mode == PREVIEW:
            u1, phi_ref, theta_ref = agile_position_law(
                state[6:9], velocity, reference[0:3], reference[3:6], reference[6:9], yaw_now,
                state[11], k1, k2, force, vehicle[MASS], vehicle[GRAVITY], vehicle[MAX_TILT],
                vehicle[MAX_CLOSING], vehicle[MAX_ACCEL], memory)
            u1 = led_thrust(u1, memory, reference[6:9], horizon_accelerations[0],
                            horizon_times[0] - t, vehicle)
        else:
            u1, phi_ref, theta_ref = position_law(
                state[6:9], velocity, reference[0:3], reference[3:6], reference[6:9], yaw_now,
                k1, k2, force, vehicle[MASS], vehicle[GRAVITY], vehicle[MAX_TILT],
                vehicle[MAX_CLOSING])
        record_outer_step(memory, u1, phi_ref, theta_ref, t)
    u1 = min(max(memory[U1], vehicle[THRUST_MIN]), vehicle[THRUST_MAX])
    if mode == PREVIEW:
        refs = preview_references(memory, horizon_accelerations, horizon_yaws,
                                  vehicle[GRAVITY], vehicle[MAX_ACCEL], vehicle[MAX_TILT])
    else:
        refs = horizon_references(memory, horizon_times, horizon_yaws, mode == RAMP,
                                  vehicle[OUTER_PERIOD])
    u, du, status, iterations = attitude_step(c, mpc_state(state), spinning, u_prev, moment,
                                              net_rotor_speed(spinning), u1, refs.reshape(-1),
                                              mpc)
    return u1, u1 != memory[U1], u, du, status, iterations
