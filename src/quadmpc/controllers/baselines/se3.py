"""Geometric tracking controller on SE(3) (Lee, Leok & McClamroch, CDC 2010).

Position PD with acceleration feed-forward gives a desired thrust vector; its
direction and the reference heading give a desired attitude on SO(3); an
attitude PD on the rotation error gives the moments. Written for this
package's z-up earth frame. The gains are set by natural frequency and damping
per loop (``Se3Settings``), scaled by the mass and inertias.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..interface import ControlCommand
from ...validation import bounded, validate
from ...model.params import QuadrotorParams
from ..._numba.jit import jit, matmul
from ...model.dynamics import plant_constants, rotation_matrix
from ...model.state import BODY_RATES, BODY_VELOCITY, PHI, POSITION, PSI, THETA
from ...trajectories import Trajectory


@dataclass(frozen=True)
class Se3Settings:
    """Gains of the geometric controller as natural frequencies (rad/s) and damping ratios.

    Attributes
    ----------
    sample_time : float
        Controller sample time (s). A PD attitude loop needs a fast sample:
        the default 0.01 s is what research simulators run it at.
    position_frequency, position_damping : float
        k_x = m w^2, k_v = 2 zeta w m.
    attitude_frequency, attitude_damping : float
        k_R = J w^2, k_Omega = 2 zeta w J (per axis).
    """

    sample_time: float = bounded(0.01, ge=1e-3, le=1.0)
    position_frequency: float = bounded(2.0, gt=0.0, le=1e3)
    position_damping: float = bounded(1.0, gt=0.0, le=100.0)
    attitude_frequency: float = bounded(15.0, gt=0.0, le=1e4)
    attitude_damping: float = bounded(0.9, gt=0.0, le=100.0)

    def __post_init__(self) -> None:
        validate(self, "se3")


@jit
def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@jit
def vee(m):
    """The vector of a skew-symmetric 3x3 matrix."""
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


@jit
def desired_rotation(thrust_direction, yaw):
    """R_d = [b1_d, b2_d, b3_d] with b3_d along the thrust and b1_d towards ``yaw``."""
    b3 = thrust_direction / math.sqrt(np.sum(thrust_direction * thrust_direction))
    b1_heading = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    b2 = _cross(b3, b1_heading)
    b2 = b2 / math.sqrt(np.sum(b2 * b2))
    b1 = _cross(b2, b3)
    Rd = np.empty((3, 3))
    for i in range(3):
        Rd[i, 0], Rd[i, 1], Rd[i, 2] = b1[i], b2[i], b3[i]
    return Rd


@jit
def euler_from_rotation(Rm):
    """ZYX Euler angles (rad) of a rotation matrix, for logging the attitude reference."""
    return np.array([math.atan2(Rm[2, 1], Rm[2, 2]), -math.asin(max(-1.0, min(1.0, Rm[2, 0]))),
                     math.atan2(Rm[1, 0], Rm[0, 0])])


@jit
def geometric_control(c, gains, Rm, position, velocity, omega, reference, yaw, yaw_rate):
    """Lee et al.'s law: inputs [f, M] (N, N m) and the desired rotation R_d.

    ``c`` is [m, g, Ixx, Iyy, Izz, Jtp]; ``gains`` is [k_x, k_v, k_R (3), k_Omega (3)];
    ``Rm`` the rotation, ``position`` and ``velocity`` (earth) and ``omega`` (body rates) the
    state seen; ``reference`` is [position, velocity, acceleration] (9,) at yaw ``yaw``
    (rad) turning at ``yaw_rate`` (rad/s).
    """
    ref_pos, ref_vel, ref_acc = reference[0:3], reference[3:6], reference[6:9]
    m, g = c[0], c[1]
    inertia = c[2:5]
    force = -gains[0] * (position - ref_pos) - gains[1] * (velocity - ref_vel) + m * ref_acc
    force[2] += m * g
    force[2] = max(force[2], 0.1 * m * g)  # never command a downward thrust vector
    Rd = desired_rotation(force, yaw)
    thrust = force[0] * Rm[0, 2] + force[1] * Rm[1, 2] + force[2] * Rm[2, 2]
    e_r = 0.5 * vee(matmul(Rd.T, Rm) - matmul(Rm.T, Rd))
    omega_d = yaw_rate * matmul(Rm.T, Rd)[:, 2]  # R^T R_d [0, 0, yaw_rate]
    moments = (-gains[2:5] * e_r - gains[5:8] * (omega - omega_d)
               + _cross(omega, inertia * omega))
    inputs = np.empty(4)
    inputs[0] = thrust
    inputs[1:] = moments
    return inputs, Rd


class Se3Tracker:
    """Lee et al.'s geometric tracker; its inputs pass through the same mixer and limits."""

    name = "se3"

    def __init__(self, params: QuadrotorParams, settings: Se3Settings = Se3Settings()):
        self.params, self.settings = params, settings
        self.sample_time = settings.sample_time
        wp, zp = settings.position_frequency, settings.position_damping
        wa, za = settings.attitude_frequency, settings.attitude_damping
        inertia = np.array(params.inertia)
        self.gains = np.concatenate([[params.mass * wp**2, 2 * zp * wp * params.mass],
                                     inertia * wa**2, 2 * za * wa * inertia])
        self._constants = plant_constants(params)

    def reset(self, state: np.ndarray, rotor_speeds: np.ndarray) -> None:
        """Stateless: nothing to reset."""

    def flight_kernel_arguments(self) -> tuple | None:
        """``("se3", 0, arguments)`` of :func:`quadmpc.simulation._flight_kernel.fly_se3` (as
        :meth:`quadmpc.controllers.lpv_mpc.cascade.LpvMpcCascade.flight_kernel_arguments`) to fly
        this tracker as one compiled call; None for a subclass (it may change the step)."""
        return ("se3", 0, (self._constants, self.gains)) if type(self) is Se3Tracker else None

    def after_compiled_flight(self, samples: int, *_) -> None:
        """Stateless: nothing to take up."""

    def step(self, t: float, state: np.ndarray, rotor_speeds: np.ndarray,
             trajectory: Trajectory) -> ControlCommand:
        ref = trajectory.sample(t)
        Rm = rotation_matrix(state[PHI], state[THETA], state[PSI])
        inputs, Rd = geometric_control(
            self._constants, self.gains, Rm, state[POSITION].copy(), Rm @ state[BODY_VELOCITY],
            state[BODY_RATES].copy(),
            np.concatenate([ref.position, ref.velocity, ref.acceleration]), ref.yaw,
            trajectory.yaw_rate_at(t))
        return ControlCommand(inputs=inputs, attitude_ref=euler_from_rotation(Rd))
