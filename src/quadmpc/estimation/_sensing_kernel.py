"""Sensors and estimator of one controller sample as compiled steps, for a compiled flight.

:class:`quadmpc.estimation.sensing.Sensing` feeds the sensors
(:class:`~quadmpc.estimation.sensors.Sensors`) and the estimator
(:class:`~quadmpc.estimation.ekf.Ekf`, :class:`~quadmpc.estimation.RawFeedback`) sample by
sample from Python. For the built-in ones a compiled flight
(:mod:`quadmpc.simulation._flight_kernel`) calls :func:`observed` before each controller sample
(the estimate the controller sees, its log row) and :func:`feed` after the plant has flown it
(the IMU and pose samples of the plant's states, then the estimator's step), with the same
kernels in the same order: the IMU (:func:`~quadmpc.estimation.sensors.imu_samples`), the
poses (:func:`~quadmpc.estimation.sensors.pose_samples`), the EKF's propagation and pose
updates (:mod:`quadmpc.estimation._ekf_kernel`), late poses fused at the time they were taken
(the filter's state at each pose instant of the latency window kept in a ring), the
disturbance channel (:func:`~quadmpc.estimation.disturbance_channel.disturbance_interval`).
The random draws of both sensor streams (``[seed, 3]`` IMU, ``[seed, 4]`` pose) are taken
before the flight, in the order the Python loop takes them
(:func:`quadmpc.estimation._sensing_setup.sensing_arguments`), so both loops fly the same
numbers (``tests/estimation/test_sensing_kernel.py``).

The sensing tuple, by the indices below: ``(ints, reals, draws, truth, filter, channel,
history, out, raw)``.
"""

from __future__ import annotations

import math

import numpy as np

from .._numba.jit import jit
from ..model.rotations import quat_exp, quat_matrix
from .disturbance_channel import disturbance_interval
from ._ekf_kernel import BG_, controller_state, log_row, pose_update, propagate, run_interval
from .sensors import imu_samples, pose_samples

NONE, EKF, RAW = 0, 1, 2
"""Estimator kinds (``ints[KIND]``): none (truth feedback), the EKF, raw sensors."""
INTS, REALS, DRAWS, TRUTH, FILTER, CHANNEL, HISTORY, OUT, RAW_STATE = range(9)
"""Parts of the sensing tuple."""
KIND, STEPS_PER_IMU, N_IMU, POSE_EVERY, LATENCY, COUNT, POSES_TAKEN, NEXT_ARRIVAL, \
    NIS_COUNT, CHANNEL_ON = range(10)
"""``ints`` (int64): kind, RK4 steps per IMU period, IMU samples per controller sample, IMU
periods per pose, pose latency (IMU periods), IMU samples so far, poses taken so far, the next
pose to arrive, NIS values kept (latency only, as ``Ekf.nis``), whether the channel runs."""
IMU_DT, GRAVITY, GYRO_SIGMA, ACCEL_SIGMA, GYRO_WALK, ACCEL_WALK, POSE_POSITION_SIGMA, \
    POSE_ATTITUDE_SIGMA, LAST_NIS = range(9)
"""``reals``: IMU period (s), gravity (m/s^2), the IMU's per-sample noise sigmas and bias walks
(as :meth:`Sensors.imu` passes them), the pose noise, the last sample's mean NIS."""


@jit
def numpy_sum(values, n):
    """``np.sum(values[:n])`` bit for bit: numpy's pairwise summation (blocks of 128, eight
    partial sums) of a contiguous float64 array, which ``Ekf._fold``'s ``np.mean`` uses."""
    if n < 8:
        total = -0.0
        for i in range(n):
            total += values[i]
        return total
    if n <= 128:
        r = values[:8].copy()
        i = 8
        while i < n - n % 8:
            for j in range(8):
                r[j] += values[i + j]
            i += 8
        total = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
        while i < n:
            total += values[i]
            i += 1
        return total
    half = n // 2
    half -= half % 8
    return numpy_sum(values, half) + numpy_sum(values[half:], n - half)


@jit
def observed(sensing, state, estimate, bias_estimate, bias_true, sigma, pose):
    """The state the controller sees at this sample (what :meth:`Sensing.estimate` holds) into
    ``estimate`` (12,), and the rest of the sample's estimation log row (as
    :meth:`FlightLog.record_estimate` writes it against the true ``state``); returns (NEES,
    NIS), NaN for an estimator without a covariance."""
    ints, reals, out = sensing[INTS], sensing[REALS], sensing[OUT]
    gyro_bias, accel_bias = sensing[TRUTH]
    estimate[:] = out[0]
    bias_true[:3], bias_true[3:] = gyro_bias, accel_bias
    pose[:] = out[1]
    if ints[KIND] != EKF:
        return math.nan, math.nan
    x, P = sensing[FILTER][0], sensing[FILTER][1]
    return log_row(x, P, state, gyro_bias, accel_bias, bias_estimate, sigma), reals[LAST_NIS]


@jit
def feed(sensing, path, spinning):
    """One controller sample's IMU and poses from the plant's RK4 ``path`` (n_sub + 1, 12),
    flown at rotor speeds ``spinning`` (rad/s), folded into the estimator
    (:meth:`Sensing.feed`)."""
    ints, reals, draws = sensing[INTS], sensing[REALS], sensing[DRAWS]
    imu_noise, pose_noise, poses, imu = draws
    gyro_bias, accel_bias = sensing[TRUTH]
    states = path[::ints[STEPS_PER_IMU]]
    n, first, every = ints[N_IMU], ints[COUNT], ints[POSE_EVERY]
    imu_samples(states, reals[IMU_DT], reals[GRAVITY], gyro_bias, accel_bias, reals[GYRO_SIGMA],
                reals[ACCEL_SIGMA], reals[GYRO_WALK], reals[ACCEL_WALK],
                imu_noise[first:first + n], imu)
    rows = np.arange(every - first % every, n + 1, every)
    taken = ints[POSES_TAKEN]
    pose_samples(states, rows, pose_noise[taken:taken + rows.shape[0]],
                 reals[POSE_POSITION_SIGMA], reals[POSE_ATTITUDE_SIGMA],
                 poses[taken:taken + rows.shape[0]])
    ints[POSES_TAKEN] = taken + rows.shape[0]
    ints[COUNT] = first + n
    if ints[KIND] == EKF:
        ekf_step(sensing, imu, first, rows, spinning)
    else:
        raw_step(sensing, imu, first)


@jit(inline=True)
def ekf_step(sensing, imu, first, rows, spinning):
    """:meth:`Ekf.step` over this sample's ``imu`` and the poses arrived during it."""
    ints, reals, poses = sensing[INTS], sensing[REALS], sensing[DRAWS][2]
    x, P, noise, variances, scratch, rates, _ = sensing[FILTER]
    q_start = x[6:10].copy()
    if ints[LATENCY] == 0:  # each pose arrives as it is taken: right after IMU sample row - 1
        taken = ints[POSES_TAKEN] - rows.shape[0]
        index = rows - 1
        total = run_interval(x, P, imu, index, poses[taken:taken + rows.shape[0]], reals[IMU_DT],
                             reals[GRAVITY], noise, variances, scratch)
        reals[LAST_NIS] = total / rows.shape[0] if rows.shape[0] else math.nan
        if rows.shape[0]:
            sensing[OUT][1][:] = poses[taken + rows.shape[0] - 1]
    else:
        fold_late(sensing, imu, first)
    n = imu.shape[0]
    for i in range(3):  # Ekf._update_rates
        if n >= 2:
            rates[i] = 1.5 * imu[n - 1, i] - 0.5 * imu[n - 2, i] - x[BG_ + i]
        elif n == 1:
            rates[i] = imu[n - 1, i] - x[BG_ + i]
    if ints[CHANNEL_ON] and n > 0:
        constants, mix, gains, channel_rates, channel_estimate = sensing[CHANNEL]
        disturbance_interval(q_start, imu, reals[IMU_DT], x[10:13], x[13:16], constants, mix,
                             spinning, gains, channel_rates, channel_estimate)
    controller_state(x, rates, sensing[OUT][0])


@jit(inline=True)
def fold_late(sensing, imu, first):
    """``Ekf._fold`` with a latency window: propagate IMU sample by IMU sample, fusing each
    pose when it arrives at the state of the instant it was taken."""
    ints, reals, poses = sensing[INTS], sensing[REALS], sensing[DRAWS][2]
    nis_all = sensing[FILTER][6]
    every, latency, n = ints[POSE_EVERY], ints[LATENCY], imu.shape[0]
    before, start = ints[NIS_COUNT], 0
    while ints[NEXT_ARRIVAL] < ints[POSES_TAKEN]:
        j = ints[NEXT_ARRIVAL]
        due = (j + 1) * every + latency
        if due > first + n:
            break
        stop = due - first  # arrives right after IMU sample stop - 1 of this sample
        advance(sensing, imu, first, start, stop)
        start = stop
        fuse_late(sensing, (j + 1) * every, poses[j])
        sensing[OUT][1][:] = poses[j]
        ints[NEXT_ARRIVAL] = j + 1
    advance(sensing, imu, first, start, n)
    fused = ints[NIS_COUNT] - before
    reals[LAST_NIS] = (numpy_sum(nis_all[before:], fused) / fused) if fused else math.nan


@jit(inline=True)
def advance(sensing, imu, first, start, stop):
    """``Ekf._advance`` in a latency window: propagate through imu[start:stop] one sample at a
    time, keeping each IMU sample and the filter's state at each pose instant in the rings."""
    ints, reals = sensing[INTS], sensing[REALS]
    x, P, noise, _, scratch, _, _ = sensing[FILTER]
    counts, xs, Ps, ring, ring_counts = sensing[HISTORY]
    for k in range(start, stop):
        propagate(x, P, imu, k, k + 1, reals[IMU_DT], reals[GRAVITY], noise, scratch)
        count = first + k + 1
        slot = count % ring.shape[0]
        ring[slot], ring_counts[slot] = imu[k], count
        if count % ints[POSE_EVERY] == 0:
            keep(sensing, count, x, P)


@jit(inline=True)
def keep(sensing, count, x, P):
    """The filter's state at pose instant ``count`` into the history ring."""
    counts, xs, Ps, _, _ = sensing[HISTORY]
    slot = (count // sensing[INTS][POSE_EVERY]) % counts.shape[0]
    counts[slot] = count
    xs[slot] = x
    Ps[slot] = P


@jit(inline=True)
def fuse_late(sensing, taken, z):
    """``Ekf._fuse`` of a pose taken at IMU count ``taken``: update the state kept then,
    propagate it to now again through the kept IMU samples (refreshing the kept states on the
    way) and carry on from it."""
    ints, reals = sensing[INTS], sensing[REALS]
    x, P, noise, variances, scratch, _, nis_all = sensing[FILTER]
    counts, xs, Ps, ring, ring_counts = sensing[HISTORY]
    slot = (taken // ints[POSE_EVERY]) % counts.shape[0]
    if counts[slot] != taken:  # older than the window (cannot happen with consistent settings)
        return
    now = taken + ints[LATENCY]
    x_past, P_past = xs[slot].copy(), Ps[slot].copy()
    nis_all[ints[NIS_COUNT]] = pose_update(x_past, P_past, z, variances)
    ints[NIS_COUNT] += 1
    keep(sensing, taken, x_past, P_past)
    for count in range(taken + 1, now + 1):
        at = count % ring.shape[0]
        propagate(x_past, P_past, ring, at, at + 1, reals[IMU_DT], reals[GRAVITY], noise, scratch)
        if count % ints[POSE_EVERY] == 0 and \
                counts[(count // ints[POSE_EVERY]) % counts.shape[0]] == count:
            keep(sensing, count, x_past, P_past)
    x[:] = x_past
    P[:] = P_past


@jit(inline=True)
def raw_step(sensing, imu, first):
    """:meth:`quadmpc.estimation.RawFeedback.step`: the latest pose, velocity over the
    controller sample, rates from the last gyro sample."""
    ints, reals, poses = sensing[INTS], sensing[REALS], sensing[DRAWS][2]
    position, velocity, rotation, rates = sensing[RAW_STATE]
    every, latency = ints[POSE_EVERY], ints[LATENCY]
    latest = (first + imu.shape[0] - latency) // every - 1  # the last pose arrived by now
    if latest >= 0 and (latest + 1) * every + latency > first:  # it arrived in this sample
        z = poses[latest]
        for i in range(3):
            velocity[i] = (z[i] - position[i]) / (imu.shape[0] * reals[IMU_DT])
            position[i] = z[i]
        q = np.empty(4)
        quat_exp(z[3], z[4], z[5], q)
        quat_matrix(q, rotation)
        sensing[OUT][1][:] = z
    if imu.shape[0]:
        rates[:] = imu[imu.shape[0] - 1, :3]
    raw_state(position, velocity, rotation, rates, sensing[OUT][0])


@jit(inline=True)
def take_disturbances(sensing, scale, force, moment):
    """The disturbance channel's estimate as the offset-free cascade takes it
    (``OffsetFreeCascade._estimate``): force (m/s^2) and moment (N m) times ``scale``."""
    estimate = sensing[CHANNEL][4]
    for i in range(3):
        force[i] = estimate[i] * scale[0]
        moment[i] = estimate[3 + i] * scale[1]


@jit(inline=True)
def raw_state(position, velocity, rotation, rates, out):
    """The 12-state of body velocity R' v, ``rates``, ``position`` and the Euler angles of R
    into ``out`` (:func:`quadmpc.estimation.state_from` calls it from Python)."""
    for i in range(3):
        out[i] = rotation[0, i] * velocity[0] + rotation[1, i] * velocity[1] + \
            rotation[2, i] * velocity[2]
        out[3 + i] = rates[i]
        out[6 + i] = position[i]
    out[9] = math.atan2(rotation[2, 1], rotation[2, 2])
    out[10] = -math.asin(max(-1.0, min(1.0, rotation[2, 0])))
    out[11] = math.atan2(rotation[1, 0], rotation[0, 0])
