"""Sensors: an IMU and a pose source (motion capture / GNSS-like), seeded, plant side.

The IMU is an integrating one, as real MEMS parts are: over each of its periods
h it reports the mean body rate and the mean specific force,

    gyro  = (omega_k + omega_k+1) / 2 + b_g + n_g
    accel = R_mid^T ((v_k+1 - v_k) / h + g z) + b_a + n_a

from the plant's states at the period's ends (``R_mid`` the attitude halfway),
white noise of the datasheet density (variance density^2 / h) and biases that
walk (``b += N(0, walk^2 h)``). Defaults: Bosch BMI088 datasheet (BST-BMI088-DS001,
rev. 1.9): gyro noise 0.014 deg/s/sqrt(Hz), accelerometer 175 ug/sqrt(Hz) (the
"normal" 1.6 kHz bandwidth figures); the bias walks are typical MEMS values, not
from that datasheet. The pose source reports position and attitude every
``1/pose_rate`` s with white noise, ``pose_latency`` s late. Each source has its
own random stream (``[seed, 3]`` IMU, ``[seed, 4]`` pose).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from .._numba.jit import jit
from ..model.dynamics import rotate_to_body, rotate_to_earth
from ..model.rotations import quat_exp, quat_from_euler, quat_log, quat_multiply
from ..validation import ConfigError, bounded, validate

DEG = math.pi / 180.0
G0 = 9.80665  # m/s^2, for datasheet figures in g


@dataclass(frozen=True)
class SensorSettings:
    """``[sensors]``: rates (Hz), noise (SI densities), biases, latency.

    Attributes
    ----------
    imu_rate, pose_rate : float
        Hz. Both must put a whole number of samples in a controller sample, and
        the pose period must be a whole number of IMU periods.
    gyro_noise_density : float
        rad/s/sqrt(Hz) (BMI088: 0.014 deg/s/sqrt(Hz)).
    accel_noise_density : float
        m/s^2/sqrt(Hz) (BMI088: 175 ug/sqrt(Hz)).
    gyro_bias_walk, accel_bias_walk : float
        Bias random walk, rad/s^2/sqrt(Hz) and m/s^3/sqrt(Hz).
    gyro_bias, accel_bias : tuple of float
        A fixed part of the biases at t = 0 (rad/s, m/s^2), unknown to the estimator.
    gyro_bias_sigma, accel_bias_sigma : float
        Spread of the turn-on bias drawn per flight (rad/s, m/s^2 per axis);
        BMI088: zero-rate offset up to 1 deg/s, accelerometer offset ~20 mg, taken
        here as about 3 sigma and 2 sigma.
    pose_position_sigma, pose_attitude_sigma : float
        White noise of the pose source (m, rad per axis).
    pose_latency : float
        The pose measured at t arrives at t + latency (s), a whole number of IMU periods.
    """

    imu_rate: float = bounded(500.0, ge=1.0, le=10000.0)
    pose_rate: float = bounded(100.0, ge=0.1, le=10000.0)
    gyro_noise_density: float = bounded(0.014 * DEG, ge=0.0, le=1.0)
    accel_noise_density: float = bounded(175e-6 * G0, ge=0.0, le=10.0)
    gyro_bias_walk: float = bounded(1e-5, ge=0.0, le=1.0)
    accel_bias_walk: float = bounded(1e-4, ge=0.0, le=10.0)
    gyro_bias: tuple[float, float, float] = bounded((0.0, 0.0, 0.0), ge=-10.0, le=10.0)
    accel_bias: tuple[float, float, float] = bounded((0.0, 0.0, 0.0), ge=-50.0, le=50.0)
    gyro_bias_sigma: float = bounded(0.006, ge=0.0, le=10.0)
    accel_bias_sigma: float = bounded(0.1, ge=0.0, le=50.0)
    pose_position_sigma: float = bounded(0.005, ge=0.0, le=100.0)
    pose_attitude_sigma: float = bounded(0.5 * DEG, ge=0.0, le=1.0)
    pose_latency: float = bounded(0.0, ge=0.0, le=10.0)

    def __post_init__(self) -> None:
        validate(self, "sensors")
        ratio = self.imu_rate / self.pose_rate
        if abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError(f"sensors.pose_rate: {self.pose_rate:g} Hz must divide the "
                              f"IMU rate {self.imu_rate:g} Hz (a whole number of IMU samples)")
        steps = self.pose_latency * self.imu_rate
        if abs(steps - round(steps)) > 1e-9:
            raise ConfigError(f"sensors.pose_latency: {self.pose_latency:g} s must be a whole "
                              f"number of IMU periods (1/{self.imu_rate:g} s)")

    def check_sample_time(self, sample_time: float, duration: float) -> None:
        """Refuse rates that do not fit the controller's sample, a latency past the end."""
        for name in ("imu_rate", "pose_rate"):
            n = getattr(self, name) * sample_time
            if n < 1 - 1e-9 or abs(n - round(n)) > 1e-9:
                raise ConfigError(f"sensors.{name}: {getattr(self, name):g} Hz must give a whole "
                                  f"number (>= 1) of samples per controller sample "
                                  f"({sample_time:g} s)")
        if self.pose_latency >= duration:
            raise ConfigError(f"sensors.pose_latency: {self.pose_latency:g} s is not shorter "
                              f"than the flight ({duration:g} s)")


@jit
def imu_samples(path, h, gravity, gyro_bias, accel_bias, g_sigma, a_sigma, g_walk, a_walk,
                noise, out):
    """The integrating IMU of the module docstring over the periods of ``path``.

    ``out`` (n, 6) receives [gyro, accel]; the biases (3,) walk in place; ``noise``
    (n, 12) are standard normal draws (measurement noise, then bias walk).
    """
    n = path.shape[0] - 1
    va, vb, mid, f = np.empty(3), np.empty(3), np.empty(12), np.empty(3)
    sqrt_h = math.sqrt(h)
    for k in range(n):
        a, b = path[k], path[k + 1]
        rotate_to_earth(a, a[0], a[1], a[2], va, 0)
        rotate_to_earth(b, b[0], b[1], b[2], vb, 0)
        for i in range(12):
            mid[i] = 0.5 * (a[i] + b[i])
        rotate_to_body(mid, (vb[0] - va[0]) / h, (vb[1] - va[1]) / h,
                       (vb[2] - va[2]) / h + gravity, f, 0)
        for i in range(3):
            out[k, i] = 0.5 * (a[3 + i] + b[3 + i]) + gyro_bias[i] + g_sigma * noise[k, i]
            out[k, 3 + i] = f[i] + accel_bias[i] + a_sigma * noise[k, 3 + i]
            gyro_bias[i] += g_walk * sqrt_h * noise[k, 6 + i]
            accel_bias[i] += a_walk * sqrt_h * noise[k, 9 + i]


@jit(inline=True)
def pose_sample(x, noise, position_sigma, attitude_sigma, out):
    """A pose measurement of state ``x``: position + white noise, and the rotation
    vector of ``R Exp(attitude_sigma n)`` (noise in the body frame)."""
    q, dq, qm = np.empty(4), np.empty(4), np.empty(4)
    quat_from_euler(x[9], x[10], x[11], q)
    quat_exp(attitude_sigma * noise[3], attitude_sigma * noise[4], attitude_sigma * noise[5],
             dq)
    quat_multiply(q, dq, qm)
    for i in range(3):
        out[i] = x[6 + i] + position_sigma * noise[i]
    quat_log(qm, out[3:6])


@jit
def pose_samples(path, rows, noise, position_sigma, attitude_sigma, out):
    """:func:`pose_sample` of ``path[rows[j]]`` into ``out[j]`` for every j."""
    for j in range(rows.shape[0]):
        pose_sample(path[rows[j]], noise[j], position_sigma, attitude_sigma, out[j])


class Sensors:
    """The IMU and pose samples of one flight, from the plant's states."""

    def __init__(self, settings: SensorSettings, gravity: float, seed: int):
        self.settings, self.gravity = settings, gravity
        self.imu_dt = 1.0 / settings.imu_rate
        self.pose_every = int(round(settings.imu_rate / settings.pose_rate))
        self._latency_steps = int(round(settings.pose_latency * settings.imu_rate))
        self._imu_rng = np.random.default_rng([seed, 3])
        self._pose_rng = np.random.default_rng([seed, 4])
        turn_on = self._imu_rng.standard_normal(6)
        self.gyro_bias = (np.array(settings.gyro_bias, float)
                          + settings.gyro_bias_sigma * turn_on[:3])
        self.accel_bias = (np.array(settings.accel_bias, float)
                           + settings.accel_bias_sigma * turn_on[3:])
        self._in_transit = deque()
        self._count = 0
        self._rows = {}

    def imu(self, path: np.ndarray) -> np.ndarray:
        """(n, 6) [gyro (rad/s), accel (m/s^2)] over the n IMU periods of ``path`` (n + 1, 12)."""
        s, h = self.settings, self.imu_dt
        n = path.shape[0] - 1
        out = np.empty((n, 6))
        imu_samples(path, h, self.gravity, self.gyro_bias, self.accel_bias,
                    s.gyro_noise_density / math.sqrt(h), s.accel_noise_density / math.sqrt(h),
                    s.gyro_bias_walk, s.accel_bias_walk,
                    self._imu_rng.standard_normal((n, 12)), out)
        return out

    def poses(self, path: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """Pose measurements arriving during the periods of ``path``: (IMU index within the
        path at arrival, [position (3), attitude rotation vector (3) of the measured R])."""
        s = self.settings
        first = self._count
        n = path.shape[0] - 1
        self._count += n
        # the pose instants among IMU counts first+1 .. first+n, as rows of path
        key = (first % self.pose_every, n)
        if key not in self._rows:  # the same few patterns all flight: build each once
            start = self.pose_every - key[0]
            self._rows[key] = np.arange(start, n + 1, self.pose_every, dtype=np.int64)
        rows = self._rows[key]
        values = np.empty((len(rows), 6))
        pose_samples(path, rows, self._pose_rng.standard_normal((len(rows), 6)),
                     s.pose_position_sigma, s.pose_attitude_sigma, values)
        if not self._latency_steps:  # arrives when taken: right after IMU sample row - 1
            return [(int(r) - 1, 0, values[j]) for j, r in enumerate(rows)]
        counts = rows + first
        self._in_transit.extend(zip((counts + self._latency_steps).tolist(), counts.tolist(),
                                    values))
        arrived = []
        while self._in_transit and self._in_transit[0][0] <= self._count:
            due, taken, value = self._in_transit.popleft()
            arrived.append((due - first - 1, due - taken, value))
        return arrived
