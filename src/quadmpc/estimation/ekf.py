"""Error-state extended Kalman filter: IMU propagation, pose updates, IMU biases in the state.

The equations are in :mod:`quadmpc.estimation._ekf_kernel` and docs/estimation.md.
The noise model is the sensors' own (their datasheet figures), the filter starts
at the true initial state with :class:`~quadmpc.estimation.EstimatorSettings`'
uncertainty. A pose that arrives late (``sensors.pose_latency``) is fused at the
time it was taken: the filter keeps its state at every pose instant of the last
latency window and the IMU samples since, updates the old state and propagates
it again to now.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from .interface import EstimatorSettings
from ..model.dynamics import earth_velocity
from ..model.rotations import quat_from_euler
from .disturbance_channel import DisturbanceChannel
from ._ekf_kernel import (BA_, BG_, N_ERROR, N_NOMINAL, P_, Q_, V_, controller_state, log_row,
                          pose_update, propagate, run_interval)


class Ekf:
    """``[estimator] kind = "ekf"``; with ``disturbances`` on it is also a
    :class:`~quadmpc.estimation.DisturbanceEstimator` (:mod:`.disturbance_channel`)."""

    name = "ekf"

    def __init__(self, settings: EstimatorSettings = EstimatorSettings()):
        self.settings = settings
        self._channel = None

    def reset(self, state: np.ndarray, sensors) -> None:
        s, e = sensors.settings, self.settings
        self.h, self.gravity = sensors.imu_dt, sensors.gravity
        self.noise = np.array([s.gyro_noise_density ** 2, s.accel_noise_density ** 2,
                               s.gyro_bias_walk ** 2, s.accel_bias_walk ** 2])
        floor = 1e-12  # keeps S invertible when every noise is set to zero
        self.variances = np.array([max(s.pose_position_sigma ** 2, floor),
                                   max(s.pose_attitude_sigma ** 2, floor)])
        x = np.zeros(N_NOMINAL)
        x[P_:P_ + 3] = state[6:9]
        x[V_:V_ + 3] = earth_velocity(state)
        quat_from_euler(state[9], state[10], state[11], x[Q_:Q_ + 4])
        self.x = x
        bg = e.gyro_bias_sigma if e.gyro_bias_sigma is not None else s.gyro_bias_sigma
        ba = e.accel_bias_sigma if e.accel_bias_sigma is not None else s.accel_bias_sigma
        sigma = np.repeat([e.position_sigma, e.velocity_sigma, e.attitude_sigma,
                           max(bg, 1e-9), max(ba, 1e-9)], 3)
        self.P = np.diag(sigma ** 2)
        self._scratch = np.empty((2, N_ERROR, N_ERROR))
        self._history = deque()  # (IMU count, x, P) at each pose instant in the latency window
        self._imu = deque()       # (IMU count, sample) over the latency window
        self._count = 0
        self._window = sensors._latency_steps
        self._pose_every = sensors.pose_every
        self._rates = np.array(state[3:6], float)
        self.nis = []
        self.last_nis = np.nan
        if e.disturbances:
            self._channel = DisturbanceChannel(self.h, e.force_time_constant,
                                               e.moment_time_constant, e.rate_time_constant)
            self._channel.reset(self._rates)

    @property
    def disturbance(self):
        """The force and moment disturbances believed now (None with ``disturbances`` off)."""
        return None if self._channel is None else self._channel.estimate

    def observe_inputs(self, params, rotor_speeds: np.ndarray) -> None:
        """The nominal vehicle and the rotor speeds flown over the next :meth:`step`'s IMU."""
        if self._channel is not None:
            self._channel.observe_inputs(params, rotor_speeds)

    def step(self, imu: np.ndarray, poses: list) -> np.ndarray:
        q_start = self.x[Q_:Q_ + 4].copy()
        self._fold(imu, poses)
        self._update_rates(imu)
        if self._channel is not None:
            self._channel.update(q_start, imu, self.x[BG_:BG_ + 3], self.x[BA_:BA_ + 3])
        return self.state()

    def _fold(self, imu: np.ndarray, poses: list) -> None:
        """Propagate through the sample's ``imu``, fusing each pose when it arrived."""
        if not self._window:  # no latency: the whole sample in one compiled call
            index = np.array([p[0] for p in poses], dtype=np.int64)
            z = np.array([p[2] for p in poses]).reshape(-1, 6)
            total = run_interval(self.x, self.P, imu, index, z, self.h, self.gravity,
                                 self.noise, self.variances, self._scratch)
            self.last_nis = total / len(poses) if poses else np.nan
            self._count += imu.shape[0]
            return
        arrivals = {}
        before = len(self.nis)
        for index, age, z in poses:
            arrivals.setdefault(index, []).append((age, z))
        start = 0
        for index in sorted(arrivals):
            self._advance(imu, start, index + 1)
            start = index + 1
            for age, z in arrivals[index]:
                self._fuse(age, z)
        self._advance(imu, start, imu.shape[0])
        self.last_nis = float(np.mean(self.nis[before:])) if len(self.nis) > before else np.nan

    def _update_rates(self, imu: np.ndarray) -> None:
        """Body rates now: the gyro reports means over its periods, so the last two are
        extrapolated half a period to the sample's end (exact for rates changing linearly)."""
        if imu.shape[0] >= 2:
            self._rates = 1.5 * imu[-1, :3] - 0.5 * imu[-2, :3] - self.x[BG_:BG_ + 3]
        elif imu.shape[0] == 1:
            self._rates = imu[-1, :3] - self.x[BG_:BG_ + 3]

    def _advance(self, imu: np.ndarray, start: int, stop: int) -> None:
        """Propagate through imu[start:stop], keeping what a late pose will need."""
        if not self._window:
            propagate(self.x, self.P, imu, start, stop, self.h, self.gravity, self.noise,
                      self._scratch)
            self._count += stop - start
            return
        for k in range(start, stop):
            propagate(self.x, self.P, imu, k, k + 1, self.h, self.gravity, self.noise,
                      self._scratch)
            self._count += 1
            self._imu.append((self._count, imu[k].copy()))
            if self._count % self._pose_every == 0:
                self._history.append((self._count, self.x.copy(), self.P.copy()))
        oldest = self._count - self._window - self._pose_every
        while self._history and self._history[0][0] < oldest:
            self._history.popleft()
        while self._imu and self._imu[0][0] <= oldest:
            self._imu.popleft()

    def _fuse(self, age: int, z: np.ndarray) -> None:
        if age == 0:
            self.nis.append(pose_update(self.x, self.P, z, self.variances))
            return
        taken = self._count - age
        past = [i for i, entry in enumerate(self._history) if entry[0] == taken]
        if not past:  # older than the window (cannot happen with consistent settings)
            return
        i = past[0]
        _, x, P = self._history[i]
        x, P = x.copy(), P.copy()
        self.nis.append(pose_update(x, P, z, self.variances))
        self._history[i] = (taken, x.copy(), P.copy())
        samples = [(c, s) for c, s in self._imu if c > taken]
        for c, sample in samples:  # propagate the corrected past state to now again
            propagate(x, P, sample[None, :], 0, 1, self.h, self.gravity, self.noise,
                      self._scratch)
            for j, entry in enumerate(self._history):
                if entry[0] == c:
                    self._history[j] = (c, x.copy(), P.copy())
        self.x, self.P = x, P

    def state(self) -> np.ndarray:
        """The 12-state the controllers see."""
        out = np.empty(12)
        controller_state(self.x, self._rates, out)
        return out

    def log_into(self, state, gyro_bias, accel_bias, bias_out, sigma_out) -> float:
        """Fill one sample's bias and sigma log rows; return the NEES against the truth."""
        return log_row(self.x, self.P, state, gyro_bias, accel_bias, bias_out, sigma_out)
