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

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..model.dynamics import earth_velocity, rotation_matrix
from ..model.rotations import quat_exp, quat_matrix
from ..validation import bounded, one_of, validate
from ._sensing_kernel import raw_state

ESTIMATORS = ("truth", "ekf", "raw")


@dataclass(frozen=True)
class EstimatorSettings:
    """``[estimator]``.

    Attributes
    ----------
    kind : str
        ``truth``, ``ekf`` or ``raw``.
    position_sigma, velocity_sigma, attitude_sigma : float
        The EKF's initial uncertainty (m, m/s, rad per axis) around the true
        starting state (the vehicle starts where it was placed).
    gyro_bias_sigma, accel_bias_sigma : float or None
        Its initial bias uncertainty (rad/s, m/s^2); None: the sensors' turn-on
        bias spread (``sensors.gyro_bias_sigma``, ``sensors.accel_bias_sigma``).
    disturbances : bool
        The EKF also estimates the force and moment disturbances
        (:mod:`quadmpc.estimation.disturbance_channel`); ``lpv-mpc-of`` then takes them from it.
    force_time_constant, moment_time_constant, rate_time_constant : float
        Time constants (s) of that channel: the force filter, the moment estimate's
        error and the body-rate estimate's error.
    """

    kind: str = "truth"
    position_sigma: float = bounded(0.01, gt=0.0, le=100.0)
    velocity_sigma: float = bounded(0.01, gt=0.0, le=100.0)
    attitude_sigma: float = bounded(math.radians(1.0), gt=0.0, le=1.0)
    gyro_bias_sigma: float | None = bounded(None, gt=0.0, le=10.0)
    accel_bias_sigma: float | None = bounded(None, gt=0.0, le=50.0)
    disturbances: bool = True
    force_time_constant: float = bounded(0.3, ge=1e-3, le=1e4)
    moment_time_constant: float = bounded(0.3, ge=1e-3, le=1e4)
    rate_time_constant: float = bounded(0.02, ge=1e-3, le=1e4)

    def __post_init__(self) -> None:
        one_of(self.kind, ESTIMATORS, "estimator.kind")
        validate(self, "estimator")


@runtime_checkable
class Estimator(Protocol):
    """What the simulator needs of an estimator."""

    name: str

    def reset(self, state: np.ndarray, sensors) -> None:
        """Start a flight that begins at ``state``; ``sensors`` is the flight's
        :class:`~quadmpc.estimation.sensors.Sensors` (rates, noise figures)."""

    def step(self, imu: np.ndarray, poses: list) -> np.ndarray:
        """Fold in one controller sample's ``imu`` (n, 6) and arrived ``poses``;
        return the 12-state estimate at the sample's end."""


@runtime_checkable
class DisturbanceEstimator(Estimator, Protocol):
    """An estimator that also estimates the force and moment disturbances.

    The simulator calls :meth:`observe_inputs` before each :meth:`step`, and hands the
    estimator to a controller that can use its ``disturbance``
    (``take_disturbances_from``: ``lpv-mpc-of``), which then runs no observer of its own.
    """

    @property
    def disturbance(self):
        """:class:`~quadmpc.model.disturbance_estimate.DisturbanceEstimate` now, or None when
        not estimated."""

    def observe_inputs(self, params, rotor_speeds: np.ndarray) -> None:
        """The nominal vehicle and the rotor speeds (rad/s) flown over the coming step's IMU."""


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
