"""Sensors and an estimator in the closed loop (:func:`quadmpc.simulation.flight.fly`), sample
by sample: the Python twin of :mod:`quadmpc.estimation._sensing_kernel`."""

from __future__ import annotations

import numpy as np

from ._sensing_setup import absorb, sensing_arguments
from .interface import DisturbanceEstimator
from ..model.params import QuadrotorParams


class Sensing:
    """Sensors and estimator in the loop: the IMU and poses of each sample feed the estimator,
    whose estimate the controllers see at the next sample. An estimator of disturbances
    also learns the rotor speeds flown (the flight computer knows what it commanded)."""

    def __init__(self, sensors, estimator, state: np.ndarray, params: QuadrotorParams):
        self.sensors, self.estimator, self.params = sensors, estimator, params
        self.takes_inputs = isinstance(estimator, DisturbanceEstimator)
        self.last_state = np.array(state, float)
        estimator.reset(self.last_state, sensors)
        self.estimate = self.last_state.copy()  # the vehicle starts where it was placed
        self.last_pose = np.full(6, np.nan)

    def feed(self, path: np.ndarray, rotor_speeds: np.ndarray) -> None:
        """The true states at the IMU instants of one sample, ``path`` (n + 1, 12), flown
        at ``rotor_speeds`` (rad/s)."""
        imu = self.sensors.imu(path)
        poses = self.sensors.poses(path)
        if poses:
            self.last_pose = poses[-1][2]
        if self.takes_inputs:
            self.estimator.observe_inputs(self.params, rotor_speeds)
        self.estimate = self.estimator.step(imu, poses)
        self.last_state = path[-1].copy()

    def kernel_arguments(self, n_steps: int, steps_per_imu: int, n_sub: int) -> tuple | None:
        """The sensing tuple of a compiled flight
        (:func:`quadmpc.estimation._sensing_setup.sensing_arguments`), or None when the
        estimator has no compiled twin."""
        return sensing_arguments(self.sensors, self.estimator, self.params, n_steps,
                                 steps_per_imu, n_sub, self.estimate)

    def after_compiled_flight(self, sensing: tuple, state: np.ndarray,
                              rotor_speeds: np.ndarray) -> None:
        """Carry on from where a compiled flight left the sensors and the estimator."""
        self.estimate, self.last_pose = absorb(sensing, self.sensors, self.estimator,
                                               rotor_speeds)
        self.last_state = np.array(state, float)
