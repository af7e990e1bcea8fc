"""Compiled kernels of the error-state EKF (docs/estimation.md has the equations).

Nominal state x (16): position p (earth, m), velocity v (earth, m/s), attitude
quaternion q (scalar first, body to earth), gyro bias b_g (rad/s), accelerometer
bias b_a (m/s^2). Error state (15): dp, dv, dtheta (local: R = R_hat Exp(dtheta)),
db_g, db_a. Per IMU sample, with w = gyro - b_g and f = accel - b_a:

    q+ = q Exp(w h),  a = R(q Exp(w h / 2)) f - g z,  p+ = p + v h + a h^2 / 2,  v+ = v + a h
    F = I + E,  E[p, v] = h I,  E[v, theta] = -R [f]x h,  E[v, b_a] = -R h,
                E[theta, theta] = -[w]x h,  E[theta, b_g] = -h I
    P+ = F P F' + Q h,  Q = diag(0, s_a^2 I, s_g^2 I, w_g^2 I, w_a^2 I)

``F P F' = P + EP + (EP)' + E (EP)'`` is formed from E's five blocks (no 15x15
products). A pose update measures p and R: residual [p_m - p, Log(R^T R_m)],
``H`` picks dp and dtheta, ``K = P H' S^-1``, ``P -= K H P`` (formed through the
Cholesky factor of S, :func:`pose_update`).
"""

from __future__ import annotations

import math

import numpy as np

from .._numba.jit import jit
from .._numba.linalg import cholesky, lower_solve
from ..model.dynamics import rotate_to_earth
from ..model.rotations import quat_exp, quat_from_euler, quat_log, quat_matrix, quat_multiply

N_NOMINAL, N_ERROR = 16, 15
P_, V_, Q_, BG_, BA_ = 0, 3, 6, 10, 13          # nominal slices start
DP, DV, DTH, DBG, DBA = 0, 3, 6, 9, 12         # error slices start


@jit(inline=True)
def _e_times(M, N, W, h, X, out):
    """out = E X for the error-transition part E of the module docstring (X is 15 x 15)."""
    for c in range(N_ERROR):
        for i in range(3):
            out[DP + i, c] = h * X[DV + i, c]
            acc_v, acc_t = 0.0, 0.0
            for j in range(3):
                acc_v += M[i, j] * X[DTH + j, c] + N[i, j] * X[DBA + j, c]
                acc_t += W[i, j] * X[DTH + j, c]
            out[DV + i, c] = acc_v
            out[DTH + i, c] = acc_t - h * X[DBG + i, c]
            out[DBG + i, c] = 0.0
            out[DBA + i, c] = 0.0


@jit
def propagate(x, P, imu, start, stop, h, gravity, noise, scratch):
    """Propagate the nominal state ``x`` and covariance ``P`` through ``imu[start:stop]``.

    ``noise`` = [gyro density^2, accel density^2, gyro walk^2, accel walk^2];
    ``scratch`` is a (2, 15, 15) work array.
    """
    q, dq, qm = np.empty(4), np.empty(4), np.empty(4)
    R, M, N, W = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.zeros((3, 3))
    EP, G = scratch[0], scratch[1]
    for k in range(start, stop):
        wx, wy, wz = imu[k, 0] - x[BG_], imu[k, 1] - x[BG_ + 1], imu[k, 2] - x[BG_ + 2]
        fx, fy, fz = imu[k, 3] - x[BA_], imu[k, 4] - x[BA_ + 1], imu[k, 5] - x[BA_ + 2]
        for i in range(4):
            q[i] = x[Q_ + i]
        quat_matrix(q, R)
        quat_exp(0.5 * h * wx, 0.5 * h * wy, 0.5 * h * wz, dq)
        quat_multiply(q, dq, qm)
        quat_matrix(qm, M)  # R at mid-sample, for the specific force
        ax = M[0, 0] * fx + M[0, 1] * fy + M[0, 2] * fz
        ay = M[1, 0] * fx + M[1, 1] * fy + M[1, 2] * fz
        az = M[2, 0] * fx + M[2, 1] * fy + M[2, 2] * fz - gravity
        x[P_] += h * x[V_] + 0.5 * h * h * ax
        x[P_ + 1] += h * x[V_ + 1] + 0.5 * h * h * ay
        x[P_ + 2] += h * x[V_ + 2] + 0.5 * h * h * az
        x[V_] += h * ax
        x[V_ + 1] += h * ay
        x[V_ + 2] += h * az
        quat_exp(h * wx, h * wy, h * wz, dq)
        quat_multiply(q, dq, qm)
        norm = math.sqrt(qm[0] ** 2 + qm[1] ** 2 + qm[2] ** 2 + qm[3] ** 2)
        for i in range(4):
            x[Q_ + i] = qm[i] / norm
        # E blocks: -R [f]x h, -R h, -[w]x h
        for i in range(3):
            M[i, 0] = -h * (R[i, 1] * fz - R[i, 2] * fy)
            M[i, 1] = -h * (R[i, 2] * fx - R[i, 0] * fz)
            M[i, 2] = -h * (R[i, 0] * fy - R[i, 1] * fx)
            for j in range(3):
                N[i, j] = -h * R[i, j]
        W[0, 1], W[0, 2], W[1, 0] = h * wz, -h * wy, -h * wz
        W[1, 2], W[2, 0], W[2, 1] = h * wx, h * wy, -h * wx
        _e_times(M, N, W, h, P, EP)
        _e_times(M, N, W, h, EP.T, G)
        for i in range(N_ERROR):
            for j in range(i, N_ERROR):
                value = 0.5 * (P[i, j] + P[j, i]) + EP[i, j] + EP[j, i] + G[i, j]
                P[i, j] = value
                P[j, i] = value
        for i in range(3):
            P[DV + i, DV + i] += noise[1] * h
            P[DTH + i, DTH + i] += noise[0] * h
            P[DBG + i, DBG + i] += noise[2] * h
            P[DBA + i, DBA + i] += noise[3] * h


@jit
def run_interval(x, P, imu, arrival_index, poses, h, gravity, noise, variances, scratch):
    """Propagate through all of ``imu`` (n, 6), fusing ``poses[j]`` (m, 6) right after
    sample ``arrival_index[j]`` (sorted); returns the sum of their NIS."""
    start, nis = 0, 0.0
    for j in range(arrival_index.shape[0]):
        stop = arrival_index[j] + 1
        propagate(x, P, imu, start, stop, h, gravity, noise, scratch)
        start = stop
        nis += pose_update(x, P, poses[j], variances)
    propagate(x, P, imu, start, imu.shape[0], h, gravity, noise, scratch)
    return nis


@jit
def controller_state(x, rates, out):
    """The 12-state of :mod:`quadmpc.model.state` from the nominal state ``x`` and body ``rates``:
    body velocity R^T v, rates, position, ZYX Euler angles (yaw in (-pi, pi])."""
    R = np.empty((3, 3))
    quat_matrix(x[Q_:Q_ + 4], R)
    for i in range(3):
        out[i] = R[0, i] * x[V_] + R[1, i] * x[V_ + 1] + R[2, i] * x[V_ + 2]
        out[3 + i] = rates[i]
        out[6 + i] = x[P_ + i]
    out[9] = math.atan2(R[2, 1], R[2, 2])
    out[10] = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    out[11] = math.atan2(R[1, 0], R[0, 0])


@jit
def log_row(x, P, state, gyro_bias, accel_bias, bias_out, sigma_out):
    """One controller sample's estimation log: bias estimates (6), 1-sigma of position and
    attitude (6); returns the NEES against the true ``state`` and biases."""
    for i in range(3):
        bias_out[i] = x[BG_ + i]
        bias_out[3 + i] = x[BA_ + i]
        sigma_out[i] = math.sqrt(P[DP + i, DP + i])
        sigma_out[3 + i] = math.sqrt(P[DTH + i, DTH + i])
    velocity = np.empty(3)
    rotate_to_earth(state, state[0], state[1], state[2], velocity, 0)
    return nees(x, P, state, velocity, gyro_bias, accel_bias)


@jit
def nees(x, P, state, velocity, gyro_bias, accel_bias):
    """NEES of the 15 error states against the truth (``velocity``: the true earth one), the
    attitude error local like the filter's: R_true = R_hat Exp(e_theta)."""
    q_true, q_inv, dq = np.empty(4), np.empty(4), np.empty(4)
    quat_from_euler(state[9], state[10], state[11], q_true)
    q_inv[0] = x[Q_]
    for i in range(1, 4):
        q_inv[i] = -x[Q_ + i]
    quat_multiply(q_inv, q_true, dq)
    e = np.empty(N_ERROR)
    quat_log(dq, e[DTH:DTH + 3])
    for i in range(3):
        e[DP + i] = state[6 + i] - x[P_ + i]
        e[DV + i] = velocity[i] - x[V_ + i]
        e[DBG + i] = gyro_bias[i] - x[BG_ + i]
        e[DBA + i] = accel_bias[i] - x[BA_ + i]
    return e @ np.linalg.solve(P, e)


@jit
def pose_update(x, P, z, variances):
    """Fold in a pose ``z`` = [p (3), rotation vector (3)]; ``variances`` = [s_p^2, s_theta^2].

    With ``S = L L'`` (Cholesky, 6 x 6) and ``Y = L^-1 H P`` (6 x 15): ``dx = Y' L^-1 r``,
    ``P -= Y' Y`` (symmetric by construction) and the NIS ``r' S^-1 r = |L^-1 r|^2``;
    no LAPACK call (:mod:`quadmpc._numba.linalg`; this runs 100 times a second). Returns the NIS
    (6 degrees of freedom).
    """
    work = np.empty(5 * 4 + 3 * 6 + 6 * 6 + 6 * N_ERROR + N_ERROR)
    q, dq = work[0:4], work[12:16]
    r, w = work[20:26], work[29:35]
    Y = work[74:74 + 6 * N_ERROR].reshape(6, N_ERROR)
    dx = work[74 + 6 * N_ERROR:]
    _pose_residual(x, z, work[0:20], work[26:29], r)
    # H picks dp (rows 0-2 of P) and dtheta (rows 6-8): H P is rows of P
    for i in range(6):
        row = DP + i if i < 3 else DTH + i - 3
        for c in range(N_ERROR):
            Y[i, c] = P[row, c]
    S = work[38:74].reshape(6, 6)  # S = H P H' + V
    for i in range(6):
        for j in range(6):
            S[i, j] = Y[i, DP + j if j < 3 else DTH + j - 3]
        S[i, i] += variances[0] if i < 3 else variances[1]
    L = cholesky(S)
    lower_solve(L, r, w)  # w = L^-1 r
    for c in range(N_ERROR):  # Y = L^-1 H P, column by column, in place
        lower_solve(L, Y[:, c], Y[:, c])
    nis = 0.0
    for i in range(6):
        nis += w[i] * w[i]
    for c in range(N_ERROR):
        acc = 0.0
        for i in range(6):
            acc += Y[i, c] * w[i]
        dx[c] = acc
    for a in range(N_ERROR):
        for b in range(a, N_ERROR):
            acc = 0.0
            for i in range(6):
                acc += Y[i, a] * Y[i, b]
            value = 0.5 * (P[a, b] + P[b, a]) - acc
            P[a, b] = value
            P[b, a] = value
    _inject(x, q, dx, dq, work[16:20])
    return nis


@jit(inline=True)
def _pose_residual(x, z, quats, rot, r):
    """r = [p_m - p, Log(R^T R_m)] of pose ``z``; ``quats`` (20,) work, q (the filter's
    attitude) left in ``quats[0:4]``."""
    q, qz, qi, dq = quats[0:4], quats[4:8], quats[8:12], quats[12:16]
    for i in range(4):
        q[i] = x[Q_ + i]
    quat_exp(z[3], z[4], z[5], qz)
    qi[0], qi[1], qi[2], qi[3] = q[0], -q[1], -q[2], -q[3]
    quat_multiply(qi, qz, dq)
    quat_log(dq, rot)
    for i in range(3):
        r[i] = z[i] - x[P_ + i]
        r[3 + i] = rot[i]


@jit(inline=True)
def _inject(x, q, dx, dq, out):
    """Fold the error-state correction ``dx`` into the nominal state (q <- q Exp(dtheta))."""
    for i in range(3):
        x[P_ + i] += dx[DP + i]
        x[V_ + i] += dx[DV + i]
        x[BG_ + i] += dx[DBG + i]
        x[BA_ + i] += dx[DBA + i]
    quat_exp(dx[DTH], dx[DTH + 1], dx[DTH + 2], dq)
    quat_multiply(q, dq, out)
    norm = math.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)
    for i in range(4):
        x[Q_ + i] = out[i] / norm
