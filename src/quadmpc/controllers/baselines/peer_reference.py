"""The reference the field's MPCs (TinyMPC, the nonlinear MPC) track over their horizon.

Both peers get the same thing from the trajectory at each horizon instant: the
position and velocity, the heading (yaw) and its rate, and the level-flight
feed-forward the path's acceleration asks for (roll and pitch from eq 22-24,
thrust from eq 21), as a full 12-state reference in :mod:`quadmpc.model.state`'s
coordinates with the velocity in the reference's heading frame.
"""

from __future__ import annotations

import math

import numpy as np

from ...model.thrust_vector import attitude_references, total_thrust
from ...model.state import N_STATES, PHI, PSI, R, THETA, U, W, X, Z
from ...trajectories import Trajectory


def horizon_references(trajectory: Trajectory, times: np.ndarray, mass: float,
                       gravity: float, frame_yaw: float | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Reference states and feed-forward thrusts at ``times`` (s).

    Parameters
    ----------
    frame_yaw : float, optional
        Express position, velocity and yaw in the earth frame turned by this yaw (rad),
        the frame of a model linearized at yaw 0; None: the velocity in each instant's
        own heading frame (the body velocity of level flight), the rest in the earth frame.

    Returns
    -------
    states : ndarray (n, 12)
        Velocity (m/s), rates [0, 0, yaw rate] (rad/s), position (m), [phi_ff, theta_ff,
        yaw] (rad).
    thrust : ndarray (n,)
        U1 (N) of eq 21 at the feed-forward attitude.
    """
    kinematics, yaw, yaw_rate = trajectory.table(np.asarray(times, float))
    n = len(times)
    states, thrust = np.zeros((n, N_STATES)), np.empty(n)
    for k in range(n):
        acc = kinematics[k, 6:9]
        phi, theta = attitude_references(acc, float(yaw[k]), gravity)
        turn = yaw[k] if frame_yaw is None else frame_yaw
        states[k, U:W + 1] = _turned(kinematics[k, 3:6], turn)
        states[k, X:Z + 1] = kinematics[k, 0:3] if frame_yaw is None else \
            _turned(kinematics[k, 0:3], frame_yaw)
        states[k, R] = yaw_rate[k]
        states[k, PHI], states[k, THETA] = phi, theta
        states[k, PSI] = yaw[k] if frame_yaw is None else yaw[k] - frame_yaw
        thrust[k] = total_thrust(acc[2], phi, theta, mass, gravity)
    return states, thrust


def _turned(v: np.ndarray, yaw: float) -> np.ndarray:
    """Rz(yaw)^T ``v``: an earth vector (3,) in the frame turned by ``yaw`` (rad)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])


def nearest_turn(yaw: float, reference_yaw: float) -> float:
    """``reference_yaw`` moved by whole turns to within pi of ``yaw`` (rad), so an error
    in yaw never counts a full turn."""
    return reference_yaw + 2.0 * math.pi * round((yaw - reference_yaw) / (2.0 * math.pi))
