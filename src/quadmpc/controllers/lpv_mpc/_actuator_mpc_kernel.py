"""Compiled inner step of the actuator-aware attitude MPC: eq 25-35 with the motor lag.

The paper's model (eq 25-26) lets U2..U4 act on the rates at once. Real rotors lag: per
rotor ``Omega' = (Omega_cmd - Omega) / tau``, and the small-signal thrust and moments obey
the same first-order lag with the same tau (SPEC section 12). So the prediction model
carries the moments the rotors give now, ``m``, as three more states::

    z = [phi, phi', theta, theta', psi, psi', m2/Ixx, m3/Iyy, m4/Izz]
    z' = [[A, I], [0, -I/tau]] z + [0; B/tau] u + [B; 0] d

with A, B of eq 25-26 at the scheduling point, u the commanded moments and d the estimated
moment disturbance (acting at once, not through the rotors). The whole model is
discretized by zero-order hold (:func:`zoh_block`, exact), condensed in output space with
the cumulative step responses of eq 33, and solved as the same Delta-u QP with the rotor
rows on the *commanded* rotor speeds at every horizon step. The rotor speeds the model
predicts spinning are convex combinations of the commanded ones and of those spinning now
(a first-order lag is an average), so they stay inside the limits whenever the commands do
and the rotors spin inside them now: no further rows are needed (docs/controllers.md,
``tests/controllers/test_actuators.py`` checks it). The readable twin is
:func:`quadmpc.controllers.lpv_mpc.actuator_mpc.lag_model_matrices` with
``scipy.linalg.expm``.
"""

from __future__ import annotations

import math

import numpy as np

from ..._numba.jit import jit
from ._attitude_mpc_kernel import lpv_model, mpc_step, rotor_bounds, solve_and_move, \
    toeplitz_cost

N_LAG_STATES = 9
"""Attitude states and the three moments the rotors give now."""
LARGE_ANGLE = 6
"""Index of the flag in the MPC's constants ``c`` (a 7th entry after
:func:`quadmpc.model.dynamics.plant_constants`' six): nonzero, the lag model maps the body
angular accelerations to the Euler angles' through eq 3 at the current attitude
(:func:`euler_rate_matrix`) and adds eq 3's own drift (:func:`euler_drift_moment`);
absent or zero, the paper's axis-by-axis map."""
CONTROL_DELAY = 7
"""Index of the control delay (s) in the MPC's constants ``c`` (an 8th entry, after
:data:`LARGE_ANGLE`'s): positive, the references are moved that far along the horizon and,
with :data:`DELAY_STATE`, the lag model's initial state is predicted over it
(:func:`predicted_with_block`); absent or zero, neither."""
DELAY_STATE = 8
"""Index of the flag (a 9th entry): nonzero, the initial state is predicted over the delay."""
_TAYLOR_TERMS = 14
_SCALED_NORM = 0.5


@jit
def lag_model(c, x, omega_net, tau):
    """(A 9x9, G 9x6) of the lag-augmented model: G = [input columns, disturbance columns].

    ``c`` is [m, g, Ixx, Iyy, Izz, Jtp]; ``x`` the 6 attitude states (for the scheduling
    rates), ``tau`` the motor time constant (s). The lag states are the spinning moments
    per unit inertia, ``m_k / I_k`` (rad/s^2): so A's entries stay O(1/tau) on any
    airframe (1/I is 6e4 on the Crazyflie) and the matrix exponential needs few squarings.
    """
    A6, _ = lpv_model(c, x, omega_net)  # eq 25-26's six states, then the lag
    A = np.zeros((N_LAG_STATES, N_LAG_STATES))
    for row in range(6):
        for col in range(6):
            A[row, col] = A6[row, col]
    inertia = (c[2], c[3], c[4])
    T = euler_rate_matrix(x[0], x[2]) if large_angle(c) else np.eye(3)
    G = np.zeros((N_LAG_STATES, 6))
    for k in range(3):
        for j in range(3):
            A[2 * k + 1, 6 + j] = T[k, j]                # the spinning moments act on the rates
            G[2 * k + 1, 3 + j] = T[k, j] / inertia[j]   # the disturbance acts at once
        A[6 + k, 6 + k] = -1.0 / tau
        G[6 + k, k] = 1.0 / (tau * inertia[k])  # the command drives the lag
    return A, G


@jit(inline=True)
def large_angle(c):
    """Whether the MPC's constants ask for the large-angle model (:data:`LARGE_ANGLE`)."""
    return c.shape[0] > LARGE_ANGLE and c[LARGE_ANGLE] != 0.0


@jit(inline=True)
def control_delay(c):
    """The control delay (s) the MPC's constants ask to predict over (:data:`CONTROL_DELAY`)."""
    return c[CONTROL_DELAY] if c.shape[0] > CONTROL_DELAY else 0.0


@jit(inline=True)
def held_step(Phi, Gamma, z, u_prev, disturbance, out):
    """``out = Phi z + Gamma [u_prev; disturbance]``: one step of the lag model (ZOH) with the
    commands held at ``u_prev`` (3,) and the moment disturbance (3,) constant."""
    for s in range(z.shape[0]):
        acc = 0.0
        for col in range(z.shape[0]):
            acc += Phi[s, col] * z[col]
        for k in range(3):
            acc += Gamma[s, k] * u_prev[k] + Gamma[s, 3 + k] * disturbance[k]
        out[s] = acc


@jit
def predicted_with_block(Phi_d, Gamma_d, z, u_prev, disturbance, refs, delay, period, horizon,
                         state):
    """(z, refs): the lag model's state ``delay`` (s) ahead (with ``state``; else ``z``
    itself) and the references moved as far; ``(Phi_d, Gamma_d)`` is the delay's ZOH block
    (:func:`zoh_block` over ``delay``, or :func:`zoh_blocks`; read only with ``state``).

    A command reaches the rotors ``delay`` late; until then the one commanded last sample,
    ``u_prev``, drives them (exactly so for ``delay <= period``, as the delay line flies it:
    :func:`quadmpc.environment.faults.delay_split`; a longer delay is predicted with
    ``u_prev`` throughout). So the plan starts where the vehicle will be when its first
    command arrives: ``z(t + d) = e^(A d) z + int_0^d e^(A s) ds G [u_prev; d_m]`` (the model
    scheduled now, zero-order hold, exact for it). The references (N, 3 flat) are
    interpolated along the horizon by ``d / period`` steps, the last extrapolated.
    """
    ahead = z.copy()
    if state:
        held_step(Phi_d, Gamma_d, z, u_prev, disturbance, ahead)
    frac = delay / period
    moved = refs.copy()
    for i in range(horizon if horizon > 1 else 0):
        a, b = (i, i + 1) if i + 1 < horizon else (i - 1, i)  # the last: extrapolated
        for r in range(3):
            moved[3 * i + r] = refs[3 * i + r] + frac * (refs[3 * b + r] - refs[3 * a + r])
    return ahead, moved


@jit
def euler_rate_matrix(phi, theta):
    """T of eq 3 (3x3): ZYX Euler rates = T(phi, theta) body rates."""
    sf, cf, ct, tt = math.sin(phi), math.cos(phi), math.cos(theta), math.tan(theta)
    T = np.zeros((3, 3))
    T[0, 0], T[0, 1], T[0, 2] = 1.0, sf * tt, cf * tt
    T[1, 1], T[1, 2] = cf, -sf
    T[2, 1], T[2, 2] = sf / ct, cf / ct
    return T


@jit
def euler_drift_moment(c, x):
    """The moment (N m, body) whose angular acceleration through T gives eq 3's own drift:
    Euler accelerations are ``T w' + T' w``; the model carries ``T w'``, so ``T' w`` enters
    as the moment ``J T^-1 T' w`` beside the disturbance estimate. ``x`` is the MPC state
    (angles and Euler rates); ``w = T^-1`` (Euler rates)."""
    phi, dphi, theta, dtheta, dpsi = x[0], x[1], x[2], x[3], x[5]
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    # body rates from the Euler rates (eq 3 inverted)
    q = cf * dtheta + sf * ct * dpsi
    r = -sf * dtheta + cf * ct * dpsi
    ct2 = ct * ct
    drift = np.empty(3)  # T' w
    drift[0] = (cf * st / ct * dphi + sf / ct2 * dtheta) * q \
        + (-sf * st / ct * dphi + cf / ct2 * dtheta) * r
    drift[1] = -sf * dphi * q - cf * dphi * r
    drift[2] = (cf * ct * dphi + sf * st * dtheta) / ct2 * q \
        + (-sf * ct * dphi + cf * st * dtheta) / ct2 * r
    # J T^-1 drift, with T^-1 = [[1, 0, -st], [0, cf, sf ct], [0, -sf, cf ct]]
    out = np.empty(3)
    out[0] = c[2] * (drift[0] - st * drift[2])
    out[1] = c[3] * (cf * drift[1] + sf * ct * drift[2])
    out[2] = c[4] * (-sf * drift[1] + cf * ct * drift[2])
    return out


@jit(inline=True)
def taylor_terms(norm):
    """Terms of the exponential's series at the scaled norm ``norm`` = nu (<= 1/2): the fewest
    t whose first omitted term is bounded, in both blocks, as the 15th is at nu = 1/2.

    The k-th term of the top block row is ``[(A h)^k, (A h)^(k-1) G h] / k!``, so the first
    omitted one (k = t + 1) is at most ``nu^(t+1) / (t+1)!`` in Phi and
    ``nu^t ||G h|| / (t+1)!`` in Gamma: 1/nu times Phi's bound, relative to ``||G h||``. At
    nu = 1/2 and :data:`_TAYLOR_TERMS` = 14 terms Gamma's is ``2 L``, L = 0.5^15 / 15!
    (2.3e-17, Phi's there). So the series stops at ``nu^t / (t+1)! <= 2 L``, which bounds
    Gamma's omitted term by ``2 L ||G h||`` and Phi's by ``2 L nu <= L``; at most
    :data:`_TAYLOR_TERMS`."""
    limit = 2.0 * _SCALED_NORM ** (_TAYLOR_TERMS + 1) / math.gamma(_TAYLOR_TERMS + 2.0)
    terms, nxt = 1, norm / 2.0
    while terms < _TAYLOR_TERMS and nxt > limit:
        terms += 1
        nxt *= norm / (terms + 1)
    return terms


@jit
def zoh_block(A, G, period):
    """(Phi, Gamma) = (e^(A T), int_0^T e^(A s) ds G): exp([[A, G], [0, 0]] T) by scaling and
    squaring a Taylor series of its top block row.

    With Z = [[A, G], [0, 0]], the top row of Z^k is [A^k, A^(k-1) G], so the series needs
    only n x (n + m) products; squaring [[Phi, Gamma], [0, I]] gives [[Phi^2, Phi Gamma +
    Gamma], [0, I]]. ``A T`` is scaled below norm 1/2, where 14 terms reach 1e-17; a smaller
    norm stops the series as soon as its first omitted term is bounded, in Phi and in Gamma,
    as at 1/2 (:func:`taylor_terms`), so every block is as exact as at 1/2.
    """
    n, m = G.shape
    norm = 0.0
    for i in range(n):
        row = 0.0
        for j in range(n):
            row += abs(A[i, j])
        norm = max(norm, row * period)
    squarings = 0
    while norm > _SCALED_NORM:
        norm *= 0.5
        squarings += 1
    h = period / 2.0**squarings
    width = n + m
    total = np.zeros((n, width))
    term = np.zeros((n, width))
    for i in range(n):
        total[i, i] = 1.0
        for j in range(n):
            term[i, j] = A[i, j] * h
        for j in range(m):
            term[i, n + j] = G[i, j] * h
    nxt = np.empty((n, width))
    terms = taylor_terms(norm)
    for k in range(2, terms + 2):
        for i in range(n):
            for j in range(width):
                total[i, j] += term[i, j]
        if k == terms + 1:
            break  # the next term is not added: not formed
        for i in range(n):
            for j in range(width):
                acc = 0.0
                for c in range(n):
                    acc += A[i, c] * term[c, j]
                nxt[i, j] = acc * h / k
        term, nxt = nxt, term
    for _ in range(squarings):
        for i in range(n):
            for j in range(width):
                acc = total[i, j] if j >= n else 0.0
                for c in range(n):
                    acc += total[i, c] * total[c, j]
                nxt[i, j] = acc
        total, nxt = nxt, total
    return total[:, :n].copy(), total[:, n:].copy()


_MAX_COMPOSED = 4
"""Largest whole number of delays per period :func:`zoh_blocks` composes."""


@jit
def zoh_blocks(A, G, period, delay):
    """(Phi, Gamma) over ``period`` and (Phi_d, Gamma_d) over ``delay`` (:func:`zoh_block`).

    When the period is a whole number k of delays (the 10 and 20 ms delays at the 20 ms inner
    period), the period's block is the delay's composed k times, ``Phi = Phi_d^k`` and
    ``Gamma_(j+1)d = Gamma_d + Phi_d Gamma_jd`` (the integral split at d), exact up to
    rounding, so the step pays one series instead of two; otherwise both are computed.
    """
    ratio = period / delay
    k = int(round(ratio))
    if k < 1 or k > _MAX_COMPOSED or abs(ratio - k) > 1e-9:
        Phi, Gamma = zoh_block(A, G, period)
        Phi_d, Gamma_d = zoh_block(A, G, delay)
        return Phi, Gamma, Phi_d, Gamma_d
    Phi_d, Gamma_d = zoh_block(A, G, delay)
    Phi, Gamma = Phi_d.copy(), Gamma_d.copy()
    n, m = Gamma_d.shape
    nxt_phi, nxt_gamma = np.empty((n, n)), np.empty((n, m))
    for _ in range(k - 1):
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for c in range(n):
                    acc += Phi_d[i, c] * Phi[c, j]
                nxt_phi[i, j] = acc
            for j in range(m):
                acc = Gamma_d[i, j]
                for c in range(n):
                    acc += Phi_d[i, c] * Gamma[c, j]
                nxt_gamma[i, j] = acc
        Phi, nxt_phi = nxt_phi, Phi
        Gamma, nxt_gamma = nxt_gamma, Gamma
    return Phi, Gamma, Phi_d, Gamma_d


@jit
def lag_predictions(Phi, Gamma, z, u_prev, disturbance, refs, horizon):
    """Step responses and free-response error over the horizon (output space, eq 33).

    ``blocks[i] = C sum_{l<=i} Phi^l B_d`` (the blocks of G) and ``err`` the free response
    (commands held at ``u_prev``, the disturbance constant) minus the references.
    """
    n = Phi.shape[0]
    blocks = np.empty((horizon, 3, 3))
    err = np.empty(3 * horizon)
    free, nxt = z.copy(), np.empty(n)
    rows, rows_next = np.zeros((3, n)), np.empty((3, n))  # C Phi^i
    for r in range(3):
        rows[r, 2 * r] = 1.0
    for i in range(horizon):
        for r in range(3):
            for k in range(3):
                acc = blocks[i - 1, r, k] if i > 0 else 0.0
                for s in range(n):
                    acc += rows[r, s] * Gamma[s, k]
                blocks[i, r, k] = acc
            for col in range(n):
                acc = 0.0
                for s in range(n):
                    acc += rows[r, s] * Phi[s, col]
                rows_next[r, col] = acc
        rows, rows_next = rows_next, rows
        held_step(Phi, Gamma, free, u_prev, disturbance, nxt)
        free, nxt = nxt, free
        for r in range(3):
            err[3 * i + r] = free[2 * r] - refs[3 * i + r]
    return blocks, err


@jit(inline=True)
def lag_qp_data(c, x, spinning_moments, u_prev, disturbance, omega_net, u1, refs, w_y, w_u,
                period, tau, horizon, minv_scaled, lower_sq_scaled):
    """H, f and the rotor bounds of one actuator-aware inner step.

    Parameters
    ----------
    x : ndarray (6,)
        [phi, phi', theta, theta', psi, psi'] (rad, rad/s).
    spinning_moments : ndarray (3,)
        U2..U4 (N m) the rotors give now.
    u_prev : ndarray (3,)
        The moments commanded last sample (N m); the rotor rows bound the new commands.
    disturbance : ndarray (3,)
        Estimated moment disturbance (N m).
    tau : float
        Motor time constant of the model (s).
    """
    A, G = lag_model(c, x, omega_net, tau)
    delay = control_delay(c)
    predict = delay > 0.0 and c.shape[0] > DELAY_STATE and c[DELAY_STATE] != 0.0
    if predict:  # the delay's block too, composed into the period's when it can be
        Phi, Gamma, Phi_d, Gamma_d = zoh_blocks(A, G, period, delay)
    else:
        Phi, Gamma = zoh_block(A, G, period)
        Phi_d, Gamma_d = Phi, Gamma  # unread
    z = np.empty(N_LAG_STATES)
    for k in range(6):
        z[k] = x[k]
    for k in range(3):
        z[6 + k] = spinning_moments[k] / c[2 + k]
    if large_angle(c):
        disturbance = disturbance + euler_drift_moment(c, x)
    if delay > 0.0:
        z, refs = predicted_with_block(Phi_d, Gamma_d, z, u_prev, disturbance, refs, delay,
                                       period, horizon, predict)
    blocks, err = lag_predictions(Phi, Gamma, z, u_prev, disturbance, refs, horizon)
    H, f = toeplitz_cost(blocks, err, w_y, w_u, horizon)
    lower, upper = rotor_bounds(u1, u_prev, minv_scaled, lower_sq_scaled, horizon)
    return H, f, lower, upper


@jit(inline=True)
def spinning_moments_of(mixing, spinning):
    """U2..U4 (N m) of rotors spinning at ``spinning`` (rad/s): eq 13-14's moment rows."""
    out = np.empty(3)
    for row in range(3):
        acc = 0.0
        for i in range(4):
            acc += mixing[row + 1, i] * spinning[i] * spinning[i]
        out[row] = acc
    return out


@jit(inline=True)
def attitude_step(c, x, spinning, u_prev, moment, omega_net, u1, refs, mpc):
    """One inner step of either attitude MPC in one compiled call: the paper's model
    (:func:`quadmpc.controllers.lpv_mpc._attitude_mpc_kernel.mpc_step`, the moment estimate
    added to the held inputs)
    when ``mpc.tau`` is 0, else the actuator-aware one on the rotors ``spinning`` (rad/s);
    ``mpc`` is :class:`~quadmpc.controllers.lpv_mpc._attitude_mpc_kernel.MpcArrays`.

    Returns (u (3,), dU (3N,) or zeros after a fallback, QP status, iterations).
    """
    w_y, w_u, period, euler, horizon, minv_scaled, lower_sq_scaled, rows, mixing, tau, \
        max_iterations = mpc
    if tau <= 0.0:
        return mpc_step(c, x, u_prev, u_prev + moment, omega_net, u1, refs, mpc)
    H, f, lower, upper = lag_qp_data(c, x, spinning_moments_of(mixing, spinning), u_prev,
                                     moment, omega_net, u1, refs, w_y, w_u, period, tau,
                                     horizon, minv_scaled, lower_sq_scaled)
    return solve_and_move(H, f, rows, lower, upper, u_prev, u1, minv_scaled, lower_sq_scaled,
                          max_iterations)
