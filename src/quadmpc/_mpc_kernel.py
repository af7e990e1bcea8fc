"""Compiled inner step of the attitude MPC: eq 25-34 and the rotor bounds in one pass.

The same mathematics as the readable functions of :mod:`quadmpc.attitude_mpc`
(``lpv_matrices`` -> ``discretize`` -> ``prediction_matrices`` ->
``condensed_cost`` -> ``rotor_constraint_bounds``), written as loops over the
small fixed-size arrays so numba can compile it; ``tests/test_kernels.py``
checks it against those functions (ZOH against ``scipy.linalg.expm``).

Zero-order hold uses the structure of the augmented block matrix: with
Z = [[A, B], [0, 0]] T, Z^k = [[(AT)^k, (AT)^(k-1) B T], [0, 0]], so
A_d = sum (AT)^k / k! and B_d = T sum (AT)^k / (k+1)! B, summed until the
terms fall below 1e-18 (A contains the unit integrators, so ||AT|| ~ Ts).
"""

from __future__ import annotations

import numpy as np

from ._jit import jit, matmul

_SERIES_TOLERANCE = 1e-18
_MAX_TERMS = 40


@jit
def discretize(A, B, period, euler):
    """(A_d, B_d) by zero-order hold (the series above) or forward Euler."""
    n, m = B.shape
    Ad = np.eye(n)
    Bd = np.zeros((n, m))
    if euler:
        for i in range(n):
            for j in range(n):
                Ad[i, j] += period * A[i, j]
            for j in range(m):
                Bd[i, j] = period * B[i, j]
        return Ad, Bd
    at = A * period
    term = np.eye(n)
    series = np.eye(n)  # sum (AT)^k / (k+1)!
    for k in range(1, _MAX_TERMS):
        term = matmul(term, at) / k
        Ad += term
        series += term / (k + 1)
        if np.max(np.abs(term)) < _SERIES_TOLERANCE:
            break
    Bd = period * matmul(series, B)
    return Ad, Bd


@jit
def lpv_model(c, x, omega_net):
    """A (6x6), B (6x3) of eq 25-26 from [m, g, Ixx, Iyy, Izz, Jtp], the state and Omega."""
    ixx, iyy, izz, jtp = c[2], c[3], c[4], c[5]
    A = np.zeros((6, 6))
    A[0, 1] = 1.0
    A[2, 3] = 1.0
    A[4, 5] = 1.0
    A[1, 3] = -jtp * omega_net / ixx  # SPEC 2: -omega x h
    A[1, 5] = (iyy - izz) / ixx * x[3]
    A[3, 1] = jtp * omega_net / iyy
    A[3, 5] = (izz - ixx) / iyy * x[1]
    A[5, 1] = (ixx - iyy) / izz * x[3] / 2.0
    A[5, 3] = (ixx - iyy) / izz * x[1] / 2.0
    B = np.zeros((6, 3))
    B[1, 0] = 1.0 / ixx
    B[3, 1] = 1.0 / iyy
    B[5, 2] = 1.0 / izz
    return A, B


@jit
def condense(Ad, Bd, x, u_prev, refs, w_y, w_u, horizon):
    """H and f of eq 32-34 in output space (see ``attitude_mpc.prediction_matrices``)."""
    ny = 3
    blocks = np.zeros((horizon, ny, 3))   # C sum_{j<=i} A_d^j B_d
    free = np.zeros(ny * horizon)          # C A_d^(i+1) x + C S_i u_prev
    power = np.eye(6)
    step_response = np.zeros((6, 3))
    for i in range(horizon):
        step_response = step_response + matmul(power, Bd)
        power = matmul(Ad, power)
        for r in range(ny):
            row = 2 * r  # C picks states 0, 2, 4
            acc = 0.0
            for k in range(6):
                acc += power[row, k] * x[k]
            for k in range(3):
                blocks[i, r, k] = step_response[row, k]
                acc += step_response[row, k] * u_prev[k]
            free[ny * i + r] = acc
    n = 3 * horizon
    G = np.zeros((ny * horizon, n))
    for i in range(horizon):
        for j in range(i + 1):
            for r in range(ny):
                for k in range(3):
                    G[ny * i + r, 3 * j + k] = blocks[i - j, r, k]
    WG = np.empty_like(G)
    for r in range(ny * horizon):
        for k in range(n):
            WG[r, k] = w_y[r] * G[r, k]
    H = np.zeros((n, n))
    f = np.zeros(n)
    err = free - refs
    for r in range(ny * horizon):
        for a in range(n):
            wga = WG[r, a]
            if wga != 0.0:
                f[a] += wga * err[r]
                for b in range(n):
                    H[a, b] += wga * G[r, b]
    for k in range(n):
        H[k, k] += w_u[k]
    return H, f


@jit
def rotor_bounds(u1, u_prev, minv_scaled, lower_sq_scaled, horizon):
    """Bounds on the scaled rotor rows (see ``attitude_mpc.rotor_constraint_bounds``)."""
    lower = np.empty(4 * horizon)
    upper = np.empty(4 * horizon)
    for rotor in range(4):
        base = minv_scaled[rotor, 0] * u1
        for k in range(3):
            base += minv_scaled[rotor, k + 1] * u_prev[k]
        for j in range(horizon):
            lower[4 * j + rotor] = lower_sq_scaled - base
            upper[4 * j + rotor] = 1.0 - base
    return lower, upper


@jit
def qp_data(c, x, u_prev, u_free, omega_net, u1, refs, w_y, w_u, period, euler, horizon,
            minv_scaled, lower_sq_scaled):
    """H, f and the rotor bounds of one inner step.

    Parameters
    ----------
    c : ndarray (6,)
        [m, g, Ixx, Iyy, Izz, Jtp] (:func:`quadmpc.plant.plant_constants`).
    x : ndarray (6,)
        [phi, phi_dot, theta, theta_dot, psi, psi_dot].
    u_prev : ndarray (3,)
        Previous moments (N m): the rotor bounds apply to them.
    u_free : ndarray (3,)
        The moments the free response assumes act: ``u_prev``, plus an estimated
        moment disturbance in the offset-free cascade.
    refs : ndarray (3N,)
        Stacked [phi, theta, psi] references over the horizon.
    w_y, w_u : ndarray (3N,)
        Diagonals of the stacked output and Delta-u weights.
    minv_scaled : ndarray (4, 4)
        M^-1 / Omega_max^2; ``lower_sq_scaled`` is Omega_min^2 / Omega_max^2.

    Returns
    -------
    H (3N, 3N), f (3N,), lower (4N,), upper (4N,)
    """
    A, B = lpv_model(c, x, omega_net)
    Ad, Bd = discretize(A, B, period, euler)
    H, f = condense(Ad, Bd, x, u_free, refs, w_y, w_u, horizon)
    lower, upper = rotor_bounds(u1, u_prev, minv_scaled, lower_sq_scaled, horizon)
    return H, f, lower, upper
