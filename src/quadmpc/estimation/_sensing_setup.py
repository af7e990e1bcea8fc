"""The arrays of :mod:`quadmpc.estimation._sensing_kernel` for one flight, and back.

:func:`sensing_arguments` builds the sensing tuple of a compiled flight from the flight's
:class:`~quadmpc.estimation.sensors.Sensors` and a built-in estimator just reset (the EKF or
raw feedback; a user's estimator, or a subclass, has no compiled twin: None). It pre-draws
both sensor streams: the Python loop draws, per controller sample, an (n, 12) block of IMU
normals (n IMU samples: measurement noise, then bias walk) from ``[seed, 3]`` after the six
turn-on numbers, and a (m, 6) block of pose normals (m poses taken in the sample) from
``[seed, 4]``; numpy's generators give one (N, 12) draw the numbers of N / n successive
(n, 12) draws, so one draw per stream here gives the flight the same numbers.
:func:`absorb` hands what the flight left back to the Python objects.
"""

from __future__ import annotations

import math

import numpy as np

from ._ekf_kernel import N_ERROR, N_NOMINAL
from ._sensing_kernel import (COUNT, EKF, FILTER, INTS, LAST_NIS, NIS_COUNT, NONE, OUT,
                              RAW, RAW_STATE, REALS)


def sensing_arguments(sensors, estimator, params, n_steps: int, steps_per_imu: int,
                      n_sub: int, estimate: np.ndarray) -> tuple | None:
    """The sensing tuple of a compiled flight of ``n_steps`` controller samples of ``n_sub``
    RK4 steps (``steps_per_imu`` per IMU period), the estimator ``estimator`` (reset at the
    start) on ``sensors``; ``estimate`` (12,) is what the controller sees first. None when
    the estimator has no compiled twin, or the sensors have sampled before (nothing is drawn
    then: the Python loop flies)."""
    from . import RawFeedback
    from .ekf import Ekf

    kind = EKF if type(estimator) is Ekf else RAW if type(estimator) is RawFeedback else None
    if kind is None or sensors._count != 0:  # the kernel counts IMU samples from the first
        return None
    s, h = sensors.settings, sensors.imu_dt
    n_imu = len(range(0, n_sub + 1, steps_per_imu)) - 1
    every, latency = sensors.pose_every, sensors._latency_steps
    n_poses = n_steps * n_imu // every
    draws = (sensors._imu_rng.standard_normal((n_steps * n_imu, 12)),
             sensors._pose_rng.standard_normal((n_poses, 6)), np.empty((n_poses, 6)),
             np.empty((n_imu, 6)))
    channel = getattr(estimator, "_channel", None)
    ints = np.array([kind, steps_per_imu, n_imu, every, latency, sensors._count, 0, 0, 0,
                     channel is not None], np.int64)
    reals = np.array([h, sensors.gravity, s.gyro_noise_density / math.sqrt(h),
                      s.accel_noise_density / math.sqrt(h), s.gyro_bias_walk, s.accel_bias_walk,
                      s.pose_position_sigma, s.pose_attitude_sigma, math.nan])
    truth = (sensors.gyro_bias, sensors.accel_bias)
    out = (np.array(estimate, float), np.full(6, np.nan))
    if kind == RAW:
        return (ints, reals, draws, truth, _idle_filter(), _idle_channel(), _history(0, 1),
                out, (estimator._position, estimator._velocity,
                      np.ascontiguousarray(estimator._rotation), estimator._rates))
    filt = (estimator.x, estimator.P, estimator.noise, estimator.variances, estimator._scratch,
            estimator._rates, np.empty(n_poses if latency else 0))
    if channel is not None:
        if channel._vehicle is not params:  # the gains of the nominal vehicle
            channel._set_vehicle(params)
        side = (channel._constants, np.array(channel._mix), channel._gains,  # a writable copy:
                channel._rates, channel._estimate)  # the kernels' types stay fixed
    else:
        side = _idle_channel()
    history = _history(latency // every + 3 if latency else 0, latency + every + 2)
    return ints, reals, draws, truth, filt, side, history, out, _idle_raw()


def idle_sensing() -> tuple:
    """The sensing tuple of a flight on the true state (the kernels' types stay fixed)."""
    ints = np.zeros(10, np.int64)
    ints[0] = NONE
    draws = (np.zeros((0, 12)), np.zeros((0, 6)), np.zeros((0, 6)), np.zeros((0, 6)))
    return (ints, np.zeros(9), draws, (np.zeros(3), np.zeros(3)), _idle_filter(),
            _idle_channel(), _history(0, 1), (np.zeros(12), np.zeros(6)), _idle_raw())


def absorb(sensing: tuple, sensors, estimator, spinning: np.ndarray) -> tuple:
    """After a compiled flight: the sensors and the estimator carry on from where it ended
    (biases, counts, filter state, the disturbance channel's rotor speeds); returns the last
    (estimate, pose) for :class:`~quadmpc.estimation.sensing.Sensing`. The EKF's latency
    window (its deques) is not rebuilt: a flight continued after a compiled one with late
    poses starts that window afresh."""
    ints, reals = sensing[INTS], sensing[REALS]
    sensors._count = int(ints[COUNT])
    if ints[0] == EKF:
        estimator._count = int(ints[COUNT])
        estimator.last_nis = float(reals[LAST_NIS])
        estimator.nis.extend(sensing[FILTER][6][:ints[NIS_COUNT]].tolist())
        channel = getattr(estimator, "_channel", None)
        if channel is not None:
            channel._rotor_speeds = np.array(spinning, float)  # its arrays moved in place
    elif ints[0] == RAW:
        estimator.last = sensing[OUT][0].copy()
        estimator._rotation = sensing[RAW_STATE][2]
    return sensing[OUT][0].copy(), sensing[OUT][1].copy()


def _idle_filter() -> tuple:
    return (np.zeros(N_NOMINAL), np.zeros((N_ERROR, N_ERROR)), np.zeros(4), np.zeros(2),
            np.zeros((2, N_ERROR, N_ERROR)), np.zeros(3), np.zeros(0))


def _idle_channel() -> tuple:
    return np.zeros(6), np.zeros((4, 4)), np.zeros(7), np.zeros(3), np.zeros(6)


def _idle_raw() -> tuple:
    return np.zeros(3), np.zeros(3), np.zeros((3, 3)), np.zeros(3)


def _history(states: int, samples: int) -> tuple:
    """Rings of ``states`` kept filter states (one per pose instant of the latency window)
    and ``samples`` kept IMU samples, their IMU counts -1 (empty)."""
    return (np.full(max(states, 1), -1, np.int64), np.zeros((max(states, 1), N_NOMINAL)),
            np.zeros((max(states, 1), N_ERROR, N_ERROR)), np.zeros((samples, 6)),
            np.full(samples, -1, np.int64))
