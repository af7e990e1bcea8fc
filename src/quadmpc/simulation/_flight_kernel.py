"""A whole flight of built-in blocks on quadmpc's own plant as one compiled call.

:func:`quadmpc.simulation.flight.fly` wires Figure 2's blocks sample by sample in Python, for any
controller, plant, trajectory and estimator. When every block of a flight is a built-in
one with a compiled twin (a built-in trajectory; ``lpv-mpc`` or ``lpv-mpc-of`` with the
compiled MPC, ``se3``, ``lqr`` or ``lqr-i``; quadmpc's plant, its motors and rotor
aerodynamics included; the true state, or the sensors with the EKF or raw feedback,
:mod:`quadmpc.estimation._sensing_kernel`, on the paper plant),
the same loop runs here instead: the reference comes from a table
computed before the flight (:meth:`quadmpc.trajectories.Trajectory.table`), and each
sample calls the kernels the Python loop calls: the envelope check, the controller (the
offset-free observer, :func:`quadmpc.controllers.lpv_mpc.disturbance_observer.observer_update`, and
the cascade's inner sample, :func:`quadmpc.controllers.lpv_mpc._cascade_kernel.cascade_sample`; the
geometric law, :func:`quadmpc.controllers.baselines.se3.geometric_control`; or
:func:`quadmpc.controllers.baselines.lqr.lqr_law`) and the plant side
(:func:`quadmpc.plants._rigid_body_kernel.advance_plant_side`), writing the log's arrays in place.
``tests/test_twins.py`` checks both loops fly the same numbers.
"""

from __future__ import annotations

import math
from collections import namedtuple
from typing import NamedTuple

import numpy as np

from ..controllers.lpv_mpc._cascade_kernel import (MASS, PHI_REF, THETA_REF, cascade_sample,
                                                   yaw_on_reference_branch)
from .._numba.jit import clock_us, jit
from ..model.mixer import SPIN, rotor_inputs
from ..controllers.lpv_mpc.disturbance_observer import measured_outputs, observer_update
from ..controllers.baselines.lqr import lqr_law
from ..controllers.baselines.se3 import euler_from_rotation, geometric_control
from ..model.dynamics import rotate_to_earth, rotation_matrix
from ..environment.paper_disturbance import DisturbanceArrays
from ..plants._rigid_body_kernel import PlantSideArrays, PlantWork, advance_plant_side
from ..estimation._sensing_kernel import INTS, KIND, NONE, feed, observed, take_disturbances

INSIDE, NOT_FINITE, TOO_TILTED, TOO_FAR, LOST = range(5)
"""Verdicts of :func:`outside_envelope` and :func:`envelope_verdict`."""
TILT, FAR, TRACKING, TRACKING_SAMPLES = range(4)
"""Layout of the envelope array (4,): largest tilt (deg), position error (m), tracking error
(m), and the samples in a row the tracking error may exceed its bound
(:meth:`quadmpc.simulation.flight.Envelope.as_array`)."""
SAMPLE, VERDICT, BEYOND = range(3)
"""Layout of the progress array (3,) int64: the sample reached, its verdict, and the samples in
a row (up to it) whose position error exceeded the tracking bound."""

COMMAND, ATTITUDE, SOLVE, FALLEN_BACK, THRUST_LIMITED, DISTURBANCE = 0, 4, 7, 8, 9, 10
COMMAND_SIZE = 16
"""Layout of a command record (16,): what a controller decided at one sample, as the delay
line holds it and the log takes it: inputs (4), attitude reference (3), solve time (us),
fallback and thrust-limit flags, disturbance estimate (6; NaN when it makes none)."""


LogColumns = namedtuple("LogColumns", (
    "state velocity attitude_ref inputs applied_inputs rotor_speeds force_earth wrench_body wind "
    "solve_us step_us fallback u1_limited disturbance_estimate estimate bias_estimate bias_true "
    "estimate_sigma pose_measurement nees nis wind_force wind_moment"))
LogColumns.__doc__ = """The :class:`~quadmpc.simulation.results.FlightLog` arrays the kernels
write, by the log's own field names (:func:`log_columns`)."""


def log_columns(log) -> LogColumns:
    """``log``'s arrays (shared, not copied) the compiled flight writes in place."""
    return LogColumns(*(getattr(log, name) for name in LogColumns._fields))


class PlantArguments(NamedTuple):
    """The plant side of a compiled flight
    (:meth:`quadmpc.simulation.flight.PlantSide.kernel_arguments`)."""

    side: PlantSideArrays
    """:func:`advance_plant_side`'s arrays fixed over the flight."""
    disturbance: DisturbanceArrays
    """The disturbance generator's arrays, advanced in place."""
    h: float
    """The RK4 step (s)."""
    n_sub: int
    """RK4 steps per sample."""
    work: PlantWork
    noise: np.ndarray
    """The measurement noise (n_steps, 12) added to what the controller sees, or (0, 12)."""
    delay_line: np.ndarray
    """The delay line of command records (d, 16), or (0, 16)."""
    delay_split: tuple
    """``(switch instant, rest of the sample, n1, n2, wind1, path1, wind2, path2)`` of a
    delay that is not whole samples (:func:`fly_split`; n2 = 0 when it is)."""
    sensing: tuple
    """The sensors and estimator (:mod:`quadmpc.estimation._sensing_kernel`; idle on the
    true state)."""


@jit
def outside_envelope(state, reference_position, max_tilt_deg, max_position_error):
    """Which bound of the divergence envelope ``state`` (12,) breaks, or INSIDE (0)."""
    total = 0.0
    for i in range(12):
        total += state[i]
    if not math.isfinite(total):
        return NOT_FINITE
    if math.degrees(max(abs(state[9]), abs(state[10]))) > max_tilt_deg:
        return TOO_TILTED
    error = 0.0
    for i in range(3):
        error += (state[6 + i] - reference_position[i]) ** 2
    return TOO_FAR if math.sqrt(error) > max_position_error else INSIDE


@jit
def envelope_verdict(state, reference_position, envelope, progress):
    """:func:`outside_envelope` for the bounds of ``envelope`` (4,), then the tracking bound:
    ``progress[BEYOND]`` counts the samples in a row whose position error exceeds
    ``envelope[TRACKING]``; more than ``envelope[TRACKING_SAMPLES]`` of them is LOST. Both loops
    of a flight call this, so they stop at the same sample."""
    verdict = outside_envelope(state, reference_position, envelope[TILT], envelope[FAR])
    if verdict != INSIDE:
        return verdict
    error = 0.0
    for i in range(3):
        error += (state[6 + i] - reference_position[i]) ** 2
    progress[BEYOND] = progress[BEYOND] + 1 if math.sqrt(error) > envelope[TRACKING] else 0
    return LOST if progress[BEYOND] > envelope[TRACKING_SAMPLES] else INSIDE


@jit(inline=True)
def observe(observer, k, state, spinning, force, moment):
    """The offset-free observer's step
    (:meth:`quadmpc.controllers.lpv_mpc.disturbance_observer.DisturbanceObserver.update`) at sample
    ``k``: its estimate into ``force`` (m/s^2) and ``moment`` (N m)."""
    previous, y_hat, d_hat = observer.previous, observer.y_hat, observer.d_hat
    if k == 0:  # the first measurement starts the observer
        measured_outputs(state, y_hat)
        d_hat[:] = 0.0
    else:
        inputs = np.empty(4)
        net = rotor_inputs(observer.mixing, SPIN, spinning, inputs)
        observer_update(observer, state, inputs, net)
    previous[:] = state
    force[:] = d_hat[:3]
    moment[:] = d_hat[3:]


@jit(inline=True)
def sensed(k, state, plant, log):
    """What the controller sees at sample ``k``: the estimator's estimate (logged with its
    consistency) when sensors are in the loop, else the state, plus the plant side's
    pre-drawn measurement noise (``faults.state_noise``) when there is any."""
    sensing = plant.sensing
    if sensing[INTS][KIND] != NONE:
        log.nees[k], log.nis[k] = observed(sensing, state, log.estimate[k], log.bias_estimate[k],
                                           log.bias_true[k], log.estimate_sigma[k],
                                           log.pose_measurement[k])
        return log.estimate[k].copy()
    noise = plant.noise
    return state + noise[k] if noise.shape[0] > 0 else state


@jit(inline=True)
def send(k, t, command, step_us, state, spinning, plant, log):
    """Sample ``k``'s command record through the delay line (``faults.control_delay``: the
    record of ``len(line)`` samples ago comes out), into the log, and flown; when the
    delay is not whole samples, the next record in the line takes over at the switch
    instant (:func:`quadmpc.environment.faults.delay_split`, :func:`fly_split`)."""
    line, split = plant.delay_line, plant.delay_split
    applied = command
    if line.shape[0] > 0:
        slot = k % line.shape[0]
        applied = line[slot].copy()
        line[slot] = command
        if split[3] > 0:
            then = line[(k + 1) % line.shape[0]]
            log_command(k, applied, step_us, log)
            fly_split(k, t, applied[COMMAND:COMMAND + 4], then[COMMAND:COMMAND + 4], state,
                      spinning, plant, log)
            return
    log_command(k, applied, step_us, log)
    fly_sample(k, t, applied[COMMAND:COMMAND + 4], state, spinning, plant, log)


@jit(inline=True)
def log_command(k, applied, step_us, log):
    """Sample ``k``'s command record (the one flying from the sample's start) into the log."""
    log.inputs[k] = applied[COMMAND:COMMAND + 4]
    log.attitude_ref[k] = applied[ATTITUDE:ATTITUDE + 3]
    log.solve_us[k], log.step_us[k] = applied[SOLVE], step_us
    log.fallback[k], log.u1_limited[k] = applied[FALLEN_BACK] != 0.0, \
        applied[THRUST_LIMITED] != 0.0
    log.disturbance_estimate[k] = applied[DISTURBANCE:DISTURBANCE + 6]


@jit(inline=True)
def fly_sample(k, t, inputs, state, spinning, plant, log):
    """Log sample ``k``'s state (at ``t``) and what the plant side does with ``inputs``,
    then fly the plant side over the sample: ``state`` and ``spinning`` move on."""
    disturbance, out, path, n_sub = plant.disturbance, plant.work.out, plant.work.path, \
        plant.n_sub
    log.state[k] = state
    rotate_to_earth(state, state[0], state[1], state[2], log.velocity[k], 0)
    advance_plant_side(t, inputs, plant.side, disturbance, plant.side.disturbance_on, state,
                       spinning, plant.h, n_sub, plant.work)
    log.rotor_speeds[k], log.applied_inputs[k], log.wind[k] = out[0:4], out[8:12], out[12:15]
    log.force_earth[k], log.wrench_body[k] = disturbance.force_earth, disturbance.wrench
    log.wind_force[k], log.wind_moment[k] = out[15:18], out[18:21]
    spinning[:] = out[4:8]
    state[:] = path[n_sub]
    sensing = plant.sensing
    if sensing[INTS][KIND] != NONE:  # the RK4 steps fall on the IMU instants
        feed(sensing, path, spinning)


@jit(inline=True)
def fly_split(k, t, first, then, state, spinning, plant, log):
    """:func:`fly_sample` for a sample split by the delay: ``first`` inputs until the
    switch (``split[0]`` s in), ``then`` after it, each part on its own RK4 steps; one
    disturbance draw; the log takes the first part's commanded speeds, wind and the air's
    wrench (as :meth:`quadmpc.simulation.flight.PlantSide.advance` does)."""
    side, disturbance, out = plant.side, plant.disturbance, plant.work.out
    a, rest, n1, n2, wind1, path1, wind2, path2 = plant.delay_split
    log.state[k] = state
    rotate_to_earth(state, state[0], state[1], state[2], log.velocity[k], 0)
    advance_plant_side(t, first, side, disturbance, side.disturbance_on, state, spinning,
                       a / n1, n1, (wind1, path1, out))
    log.rotor_speeds[k], log.wind[k] = out[0:4], out[12:15]
    log.wind_force[k], log.wind_moment[k] = out[15:18], out[18:21]
    advance_plant_side(t + a, then, side, disturbance, False, path1[n1], out[4:8], rest / n2,
                       n2, (wind2, path2, out))
    log.applied_inputs[k] = out[8:12]
    log.force_earth[k], log.wrench_body[k] = disturbance.force_earth, disturbance.wrench
    spinning[:] = out[4:8]
    state[:] = path2[n2]


def command_record(command) -> np.ndarray:
    """A :class:`~quadmpc.controllers.interface.ControlCommand` as a command record (the delay
    line's initial hover commands)."""
    record = np.full(COMMAND_SIZE, np.nan)
    record[COMMAND:COMMAND + 4] = command.inputs
    record[ATTITUDE:ATTITUDE + 3] = command.attitude_ref
    record[SOLVE], record[FALLEN_BACK] = command.solve_us, command.fallback
    record[THRUST_LIMITED] = command.u1_limited
    if command.disturbance_estimate is not None:
        record[DISTURBANCE:DISTURBANCE + 6] = command.disturbance_estimate
    return record


@jit
def fly_cascade(n_steps, ts, reference, envelope, state, spinning, controller, plant, log,
                progress):
    """Fly ``n_steps`` samples of ``ts`` s of the cascade; the arrays passed are advanced in
    place.

    Parameters
    ----------
    reference : tuple of ndarray
        Kinematics (n_steps + N + 1, 9), yaw and yaw rate (n_steps + N + 1,) at every
        sample instant k ts, then N more (the last horizon):
        :meth:`quadmpc.trajectories.Trajectory.table`.
    envelope : ndarray (4,)
        Largest tilt (deg), position error (m), tracking error (m) and samples in a row
        beyond it (the ``TILT`` .. ``TRACKING_SAMPLES`` layout).
    state, spinning : ndarray (12,), (4,)
        The plant's state and its rotors' speeds (rad/s).
    controller : CascadeFlight
        Inner samples per outer one and per prediction step, :func:`cascade_sample`'s
        record, the moments acting at the start, the offset-free observer (:func:`observe`)
        and the estimator's scales
        (:class:`quadmpc.controllers.lpv_mpc._cascade_kernel.CascadeFlight`).
    plant : PlantArguments
        The plant side's arrays (:class:`PlantArguments`).
    log : LogColumns
        The log's arrays to fill, by the log's field names (:func:`log_columns`).
    progress : ndarray (3,) int64
        Receives the sample reached and its envelope verdict (the sample a numerical
        error stopped at, if one is raised), and counts the samples beyond the tracking
        bound (the ``SAMPLE`` .. ``BEYOND`` layout).

    Returns
    -------
    (u_prev (3,), number of QP fallbacks)
    """
    kinematics, yaws, _ = reference
    ratio, stride, cascade, u_prev, use_observer, observer, source = controller
    memory, vehicle, horizon = cascade.memory, cascade.vehicle, cascade.mpc.horizon
    clock, command = np.zeros(2, np.int64), np.full(COMMAND_SIZE, np.nan)
    force, moment = np.zeros(3), np.zeros(3)
    fallbacks = 0
    for k in range(n_steps):
        if not inside(k, state, kinematics, envelope, progress):
            return u_prev, fallbacks
        t = k * ts
        started = clock_us(clock)
        seen = yaw_on_reference_branch(sensed(k, state, plant, log), yaws[k])
        if use_observer:
            observe(observer, k, seen, spinning, force, moment)
        elif source.shape[0] > 0:  # the estimator's, scaled by estimate_force, _moment
            take_disturbances(plant.sensing, source, force, moment)
        horizon_times = np.arange(k + stride, k + stride * horizon + 1, stride) * ts
        solve_start = clock_us(clock)
        window = (kinematics[k], yaws[k], horizon_times,
                  yaws[k + stride:k + stride * horizon + 1:stride],
                  kinematics[k + stride:k + stride * horizon + 1:stride, 6:9])
        u1, limited, u, _, status, _ = cascade_sample(seen, spinning, k % ratio == 0, t, window,
                                                      force, moment, u_prev, cascade)
        now = clock_us(clock)
        u_prev = u
        fallbacks += status != 1
        command[COMMAND], command[COMMAND + 1:COMMAND + 4] = u1, u
        command[ATTITUDE], command[ATTITUDE + 1], command[ATTITUDE + 2] = \
            memory[PHI_REF], memory[THETA_REF], yaws[k]
        command[SOLVE], command[FALLEN_BACK], command[THRUST_LIMITED] = \
            now - solve_start, status != 1, limited
        if use_observer or source.shape[0] > 0:
            command[DISTURBANCE:DISTURBANCE + 3] = vehicle[MASS] * force
            command[DISTURBANCE + 3:DISTURBANCE + 6] = moment
        send(k, t, command, now - started, state, spinning, plant, log)
    progress[0], progress[1] = n_steps, INSIDE
    return u_prev, fallbacks


@jit
def fly_se3(n_steps, ts, reference, envelope, state, spinning, controller, plant, log,
            progress):
    """:func:`fly_cascade` for the SE(3) tracker (:mod:`quadmpc.controllers.baselines.se3`):
    ``controller`` is ``(constants, gains)`` of its geometric law. Returns (zeros, 0)."""
    kinematics, yaws, yaw_rates = reference
    c, gains = controller
    clock, velocity, command = np.zeros(2, np.int64), np.empty(3), np.full(COMMAND_SIZE, np.nan)
    command[SOLVE:DISTURBANCE] = 0.0
    for k in range(n_steps):
        if not inside(k, state, kinematics, envelope, progress):
            return np.zeros(3), 0
        started = clock_us(clock)
        seen = sensed(k, state, plant, log)
        rotation = rotation_matrix(seen[9], seen[10], seen[11])
        rotate_to_earth(seen, seen[0], seen[1], seen[2], velocity, 0)
        ref = kinematics[k]
        inputs, desired = geometric_control(c, gains, rotation, seen[6:9].copy(), velocity,
                                            seen[3:6].copy(), ref, yaws[k], yaw_rates[k])
        command[COMMAND:COMMAND + 4] = inputs
        command[ATTITUDE:ATTITUDE + 3] = euler_from_rotation(desired)
        send(k, k * ts, command, clock_us(clock) - started, state, spinning, plant, log)
    progress[0], progress[1] = n_steps, INSIDE
    return np.zeros(3), 0


@jit
def fly_lqr(n_steps, ts, reference, envelope, state, spinning, controller, plant, log,
            progress):
    """:func:`fly_se3` for the LQR tracker (:mod:`quadmpc.controllers.baselines.lqr`):
    ``controller`` is the :class:`~quadmpc.controllers.baselines.lqr.LqrArrays` of
    :func:`~quadmpc.controllers.baselines.lqr.lqr_law`; the integral and the lagged inputs
    are advanced in place."""
    kinematics, yaws, yaw_rates = reference
    clock, command = np.zeros(2, np.int64), np.full(COMMAND_SIZE, np.nan)
    command[SOLVE:DISTURBANCE] = 0.0
    for k in range(n_steps):
        if not inside(k, state, kinematics, envelope, progress):
            return np.zeros(3), 0
        started = clock_us(clock)
        inputs, attitude = lqr_law(controller, sensed(k, state, plant, log), kinematics[k],
                                   yaws[k], yaw_rates[k])
        command[COMMAND:COMMAND + 4] = inputs
        command[ATTITUDE:ATTITUDE + 3] = attitude
        send(k, k * ts, command, clock_us(clock) - started, state, spinning, plant, log)
    progress[0], progress[1] = n_steps, INSIDE
    return np.zeros(3), 0


@jit(inline=True)
def inside(k, state, kinematics, envelope, progress):
    """Whether sample ``k`` may fly: ``state`` inside the envelope (else ``progress`` holds
    k and the verdict)."""
    progress[SAMPLE] = k
    progress[VERDICT] = envelope_verdict(state, kinematics[k], envelope, progress)
    return progress[VERDICT] == INSIDE


KERNELS = {"cascade": fly_cascade, "se3": fly_se3, "lqr": fly_lqr}
"""The compiled flights by the name a controller's ``flight_kernel_arguments`` gives."""
