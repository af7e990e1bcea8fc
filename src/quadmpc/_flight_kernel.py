"""A whole flight of the cascade on quadmpc's own plant as one compiled call.

:func:`quadmpc.simulator.fly` wires Figure 2's blocks sample by sample in Python, for any
controller, plant, trajectory and estimator. When every block of a flight is a built-in
one with a compiled twin (a built-in trajectory, ``lpv-mpc`` or ``lpv-mpc-of`` with the
compiled MPC, the paper plant, no sensors, state noise or command delay), the same loop
runs here instead: the reference comes from a table computed before the flight
(:meth:`quadmpc.trajectories.Trajectory.table`), and each sample calls the same kernels
the Python loop calls: the envelope check, the offset-free observer
(:func:`quadmpc.observer.observer_update`), the cascade's inner sample
(:func:`quadmpc._cascade_kernel.cascade_sample`) and the plant side
(:func:`quadmpc.plant_sample.plant_sample`), writing the log's arrays in place.
``tests/test_flight_kernel.py`` checks both loops fly the same numbers.
"""

from __future__ import annotations

import math

import numpy as np

from ._cascade_kernel import PHI_REF, THETA_REF, cascade_sample, yaw_on_reference_branch
from ._jit import clock_us, jit
from .observer import measured_outputs, observer_update
from .plant import rotate_to_earth
from .plant_sample import plant_sample

INSIDE, NOT_FINITE, TOO_TILTED, TOO_FAR = range(4)
"""Verdicts of :func:`outside_envelope`."""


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
def observe(observer, k, state, spinning, force, moment):
    """The offset-free observer's step (:meth:`quadmpc.observer.DisturbanceObserver.update`)
    at sample ``k``: its estimate into ``force`` (m/s^2) and ``moment`` (N m)."""
    c, previous, y_hat, d_hat, l1, l2, scale, mix, period = observer
    if k == 0:  # the first measurement starts the observer
        measured_outputs(state, y_hat)
        d_hat[:] = 0.0
    else:
        inputs = np.zeros(4)
        for i in range(4):
            for j in range(4):
                inputs[i] += mix[i, j] * spinning[j] * spinning[j]
        observer_update(c, previous, state, inputs, spinning[0] - spinning[1] + spinning[2]
                        - spinning[3], period, y_hat, d_hat, l1, l2, scale)
    previous[:] = state
    force[:] = d_hat[:3]
    moment[:] = d_hat[3:]


@jit
def fly_cascade(n_steps, ts, ratio, ramp, kinematics, yaws, envelope, state, spinning,
                cascade, use_observer, observer, plant_static, h, n_sub, plant_env, log,
                progress):
    """Fly ``n_steps`` samples of ``ts`` s; the arrays passed are advanced in place.

    Parameters
    ----------
    kinematics, yaws : ndarray (n_steps + N + 1, 9), (n_steps + N + 1,)
        The reference at every sample instant k ts, then N more (the last horizon).
    envelope : ndarray (2,)
        Largest tilt (deg) and position error (m).
    state, spinning : ndarray (12,), (4,)
        The plant's state and its rotors' speeds (rad/s).
    cascade : tuple
        ``(memory, k1, k2, vehicle, c, u_prev, w_y, w_u, period, euler, horizon,
        minv_scaled, lower_sq_scaled, rows)`` of :func:`cascade_sample`.
    use_observer, observer
        Whether the offset-free observer runs, and its arrays (see :func:`observe`).
    plant_static, h, n_sub, plant_env
        :func:`plant_sample`'s arguments before and after the state.
    log : tuple of ndarray
        Rows to fill: state, velocity, attitude reference, inputs, applied inputs,
        commanded rotor speeds, disturbance force (earth) and wrench (body), wind, solve
        and step times (us), fallback, U1 limited, disturbance estimate.
    progress : ndarray (2,) int64
        Receives the sample reached and its envelope verdict (the sample a numerical
        error stopped at, if one is raised).

    Returns
    -------
    (u_prev (3,), number of QP fallbacks)
    """
    memory, k1, k2, vehicle, c, u_prev, w_y, w_u, period, euler, horizon, minv_scaled, \
        lower_sq, rows = cascade
    states, velocity, attitude_ref, inputs_log, applied, commanded, force_log, wrench_log, \
        wind_log, solve_us, step_us, fallback, limited_log, estimate_log = log
    path, out, wrench, force_earth = plant_env[-2], plant_env[-1], plant_env[-4], plant_env[-6]
    clock, inputs = np.zeros(2, np.int64), np.empty(4)
    force, moment = np.zeros(3), np.zeros(3)
    fallbacks = 0
    for k in range(n_steps):
        progress[0] = k
        progress[1] = outside_envelope(state, kinematics[k], envelope[0], envelope[1])
        if progress[1] != INSIDE:
            return u_prev, fallbacks
        t = k * ts
        started = clock_us(clock)
        seen = yaw_on_reference_branch(state, yaws[k])
        if use_observer:
            observe(observer, k, seen, spinning, force, moment)
        horizon_times = np.arange(k + 1, k + 1 + horizon) * ts
        solve_start = clock_us(clock)
        u1, limited, u, _, status = cascade_sample(
            seen, spinning[0] - spinning[1] + spinning[2] - spinning[3], k % ratio == 0, t,
            kinematics[k], yaws[k], horizon_times, yaws[k + 1:k + 1 + horizon], ramp, memory,
            k1, k2, force, moment, vehicle, c, u_prev, w_y, w_u, period, euler, horizon,
            minv_scaled, lower_sq, rows)
        now = clock_us(clock)
        solve_us[k], step_us[k] = now - solve_start, now - started
        u_prev = u
        fallbacks += status != 1
        inputs[0], inputs[1], inputs[2], inputs[3] = u1, u[0], u[1], u[2]
        states[k] = state
        rotate_to_earth(state, state[0], state[1], state[2], velocity[k], 0)
        attitude_ref[k, 0], attitude_ref[k, 1], attitude_ref[k, 2] = \
            memory[PHI_REF], memory[THETA_REF], yaws[k]
        inputs_log[k] = inputs
        fallback[k], limited_log[k] = status != 1, limited
        if use_observer:
            estimate_log[k, 0:3] = vehicle[0] * force
            estimate_log[k, 3:6] = moment
        plant_sample(t, inputs, *plant_static, state, h, n_sub, *plant_env)
        commanded[k], spinning[:], applied[k], wind_log[k] = out[0:4], out[4:8], out[8:12], \
            out[12:15]
        force_log[k], wrench_log[k] = force_earth, wrench
        state[:] = path[n_sub]
    progress[0], progress[1] = n_steps, INSIDE
    return u_prev, fallbacks
