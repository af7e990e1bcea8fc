"""State estimation: what the controllers fly on when sensors are in the loop.

An :class:`Estimator` receives, once per controller sample, the IMU samples of
that sample and the pose measurements that arrived during it
(:class:`quadmpc.estimation.sensors.Sensors`), and returns the 12-state the controller
sees (:mod:`quadmpc.model.state` layout; yaw in (-pi, pi], the controllers accept any
branch). ``[estimator] kind``: ``truth`` (default: the true state, the paper's
setting), ``ekf`` (:class:`~quadmpc.estimation.ekf.Ekf`, error-state, biases in
the state), or ``raw`` (:class:`RawFeedback`: the latest pose, velocity from
differenced poses, rates from the gyro: what a user without an estimator would do).
A user's class with this interface flies from Python
(``simulate(..., estimator=obj)``; docs/estimation.md).
"""

from __future__ import annotations

import numpy as np

from ..model.dynamics import earth_velocity, rotation_matrix
from ..model.rotations import quat_exp, quat_matrix
from ._sensing_kernel import raw_state
from .interface import ESTIMATORS, DisturbanceEstimator, Estimator, EstimatorSettings

__all__ = ["ESTIMATORS", "DisturbanceEstimator", "Estimator", "EstimatorSettings", "RawFeedback",
           "make_estimator", "state_from"]

def make_estimator(settings: EstimatorSettings):
    """The estimator ``settings.kind`` (None for ``truth``: the simulator passes the state)."""
    if settings.kind == "ekf":
        from .ekf import Ekf

        return Ekf(settings)
    if settings.kind == "raw":
        return RawFeedback()
    return None


def state_from(position, velocity_earth, rotation, rates) -> np.ndarray:
    """The 12-state of :mod:`quadmpc.model.state` from earth position and velocity (m, m/s),
    R and body rates (rad/s): the compiled flights' own :func:`._sensing_kernel.raw_state`,
    so both paths feed the controller the same bits."""
    s = np.empty(12)
    raw_state(position, velocity_earth, rotation, rates, s)
    return s


class RawFeedback:
    """No estimator: the latest pose, velocity by differencing poses, rates from the gyro."""

    name = "raw"

    def reset(self, state: np.ndarray, sensors) -> None:
        self._imu_dt = sensors.imu_dt
        self._position = np.array(state[6:9], float)
        self._velocity = earth_velocity(state)
        self._rotation = rotation_matrix(*state[9:12])
        self._rates = np.array(state[3:6], float)
        self.last = state_from(self._position, self._velocity, self._rotation, self._rates)

    def step(self, imu: np.ndarray, poses: list) -> np.ndarray:
        if poses:  # velocity over the controller sample, not between two noisy poses
            z = poses[-1][2]
            self._velocity = (z[:3] - self._position) / (len(imu) * self._imu_dt)
            self._position = z[:3].copy()
            q = np.empty(4)
            quat_exp(z[3], z[4], z[5], q)
            quat_matrix(q, self._rotation)
        if len(imu):
            self._rates = imu[-1, :3].copy()
        self.last = state_from(self._position, self._velocity, self._rotation, self._rates)
        return self.last
