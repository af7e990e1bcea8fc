"""The estimator's door: its settings (``[estimator]``) and the :class:`Estimator` and
:class:`DisturbanceEstimator` Protocols; :mod:`quadmpc.estimation` re-exports them."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..validation import bounded, one_of, validate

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
