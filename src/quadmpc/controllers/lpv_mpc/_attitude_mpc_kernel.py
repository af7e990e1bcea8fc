"""Compiled inner step of the attitude MPC: eq 25-34 and the rotor bounds in one pass.

The same mathematics as the readable functions of :mod:`quadmpc.controllers.lpv_mpc.attitude_mpc`
(``lpv_matrices`` -> ``model.linearization.discretize`` -> ``prediction_matrices`` ->
``condensed_cost`` -> ``rotor_constraint_bounds``), written as loops over the
small fixed-size arrays so numba can compile it; ``tests/controllers/test_kernels.py``
checks it against those functions (ZOH against ``scipy.linalg.expm``).

Zero-order hold uses the structure of the augmented block matrix: with
Z = [[A, B], [0, 0]] T, Z^k = [[(AT)^k, (AT)^(k-1) B T], [0, 0]], so
A_d = sum (AT)^k / k! and B_d = T sum (AT)^k / (k+1)! B, summed until the
terms fall below 1e-18 (A contains the unit integrators, so ||AT|| ~ Ts).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..._numba.jit import jit
from ..._numba.linalg import lu_solve
from ._qp_kernel import MAX_ITERATIONS, solve_qp

_SERIES_TOLERANCE = 1e-18
_MAX_TERMS = 40


@jit
def discretize_attitude(A, B, period, euler):
    """(A_d, B_d) by zero-order hold (the series of the module docstring) or forward Euler.

    ZOH uses the structure eq 25-26 give A and B: each angle integrates its rate
    (A[angle, rate] = I), the rates couple among themselves (W, 3 x 3) and the inputs
    act on the rates (B_w). Then A^k = [[0, W^(k-1)], [0, W^k]] in (angles, rates), and with
    ``S_p = sum_j (W T)^j / (j + p)!``::

        A_d = [[I, T S_1], [0, S_0]],   B_d = [[T^2 S_2 B_w], [T S_1 B_w]]

    three 3 x 3 series instead of the 6 x 6 one (the same sums, regrouped).
    """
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
    wt = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            wt[i, j] = A[2 * i + 1, 2 * j + 1] * period
    term, nxt = np.eye(3), np.empty((3, 3))
    s0, s1, s2 = np.eye(3), np.eye(3), 0.5 * np.eye(3)  # their j = 0 terms
    for k in range(1, _MAX_TERMS):
        largest = 0.0
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for c in range(3):
                    acc += term[i, c] * wt[c, j]
                nxt[i, j] = acc / k
                largest = max(largest, abs(nxt[i, j]))
        for i in range(3):
            for j in range(3):
                term[i, j] = nxt[i, j]
                s0[i, j] += term[i, j]
                s1[i, j] += term[i, j] / (k + 1)
                s2[i, j] += term[i, j] / ((k + 1) * (k + 2))
        if largest < _SERIES_TOLERANCE:
            break
    for i in range(3):
        for j in range(3):
            Ad[2 * i, 2 * j + 1] = period * s1[i, j]
            Ad[2 * i + 1, 2 * j + 1] = s0[i, j]
        for j in range(m):
            top, bottom = 0.0, 0.0
            for c in range(3):
                top += s2[i, c] * B[2 * c + 1, j]
                bottom += s1[i, c] * B[2 * c + 1, j]
            Bd[2 * i, j] = period * period * top
            Bd[2 * i + 1, j] = period * bottom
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
    """H and f of eq 32-34 in output space (see ``attitude_mpc.prediction_matrices``).

    Only the three angle rows of A_d^i are needed (C picks states 0, 2, 4):
    ``P_i = C A_d^i`` (3 x 6), the step responses ``B_i = sum_{j<=i} P_j B_d`` (the blocks of
    the lower block-Toeplitz G, ``G[i, j] = B_(i-j)``) and the free response
    ``P_(i+1) x + B_i u_prev``; H = G' W G + W_u is summed block by block from them.
    """
    ny = 3
    blocks = np.empty((horizon, ny, 3))
    err = np.empty(ny * horizon)            # free response - reference
    rows, nxt = np.zeros((ny, 6)), np.empty((ny, 6))
    for r in range(ny):
        rows[r, 2 * r] = 1.0                # P_0 = C
    for i in range(horizon):
        for r in range(ny):
            for k in range(3):
                acc = blocks[i - 1, r, k] if i > 0 else 0.0
                for c in range(6):
                    acc += rows[r, c] * Bd[c, k]
                blocks[i, r, k] = acc
            for c in range(6):
                acc = 0.0
                for s in range(6):
                    acc += rows[r, s] * Ad[s, c]
                nxt[r, c] = acc
        for r in range(ny):
            acc = 0.0
            for c in range(6):
                rows[r, c] = nxt[r, c]
                acc += nxt[r, c] * x[c]
            for k in range(3):
                acc += blocks[i, r, k] * u_prev[k]
            err[ny * i + r] = acc - refs[ny * i + r]
    return cost_from_step_responses(blocks, err, w_y, w_u, horizon)


@jit(inline=True)
def cost_gradient(blocks, err, w_y, horizon):
    """f = G' W err of eq 34 (G the lower block-Toeplitz matrix of the step-response blocks,
    ``G[i, j] = blocks[i - j]``), shared by both ways of forming H."""
    ny = 3
    f = np.zeros(3 * horizon)
    for a in range(horizon):
        for i in range(a, horizon):
            for r in range(ny):
                wr = w_y[ny * i + r]
                for k in range(3):
                    f[3 * a + k] += wr * blocks[i - a, r, k] * err[ny * i + r]
    return f


@jit(inline=True)
def cost_from_step_responses(blocks, err, w_y, w_u, horizon):
    """H = G' W G + W_u and f = G' W err of eq 34 from the step-response blocks of the lower
    block-Toeplitz G (``G[i, j] = blocks[i - j]``) and the free-response error ``err``."""
    ny, n = 3, 3 * horizon
    H = np.zeros((n, n))
    for a in range(horizon):
        for i in range(a, horizon):          # G[i, a] = B_(i-a) meets row block i
            for r in range(ny):
                wr = w_y[ny * i + r]
                for k in range(3):
                    wg = wr * blocks[i - a, r, k]
                    for b in range(a + 1):
                        for m in range(3):
                            H[3 * a + k, 3 * b + m] += wg * blocks[i - b, r, m]
    for a in range(n):
        for b in range(a):
            H[b, a] = H[a, b]
        H[a, a] += w_u[a]
    return H, cost_gradient(blocks, err, w_y, horizon)


@jit
def toeplitz_cost(blocks, err, w_y, w_u, horizon):
    """:func:`cost_from_step_responses` in O(N^2) block products instead of O(N^3)
    (:func:`toeplitz_hessian`) for the output weight eq 32 builds (Q at every step, S at the
    last); any other weight, or a horizon under 2, takes the direct sum."""
    ny = 3
    for i in range(horizon - 1):
        for r in range(ny):
            if w_y[ny * i + r] != w_y[r]:
                return cost_from_step_responses(blocks, err, w_y, w_u, horizon)
    if horizon < 2:
        return cost_from_step_responses(blocks, err, w_y, w_u, horizon)
    return toeplitz_hessian(blocks, w_y, w_u, horizon), cost_gradient(blocks, err, w_y,
                                                                      horizon)


@jit
def toeplitz_hessian(blocks, w_y, w_u, horizon):
    """H = G' W G + W_u by the block recursion, for W = Q at steps 0..N-2 and S at N-1
    (``w_y``'s first and last three entries; horizon >= 2; the caller checks the structure).

    With ``H[a, b] = sum_(i >= a) B_(i-a)' W_i B_(i-b)`` (a >= b),
    ``H[a, b] = H[a+1, b+1] + B_(N-1-a)' S B_(N-1-b) + B_(N-2-a)' (Q - S) B_(N-2-b)``, from
    the last block row ``H[N-1, b] = B_0' S B_(N-1-b)`` up: the direct sum's H up to rounding.
    """
    n = 3 * horizon
    H = np.zeros((n, n))
    last = 3 * (horizon - 1)
    for b in range(horizon):
        _add_block(H, horizon - 1, b, blocks[0], blocks[horizon - 1 - b], w_y, last, 1.0)
    for a in range(horizon - 2, -1, -1):
        for b in range(a + 1):
            for k in range(3):
                for m in range(3):
                    H[3 * a + k, 3 * b + m] = H[3 * (a + 1) + k, 3 * (b + 1) + m]
            _add_block(H, a, b, blocks[horizon - 1 - a], blocks[horizon - 1 - b], w_y, last,
                       1.0)
            _add_block(H, a, b, blocks[horizon - 2 - a], blocks[horizon - 2 - b], w_y, 0,
                       1.0)
            _add_block(H, a, b, blocks[horizon - 2 - a], blocks[horizon - 2 - b], w_y, last,
                       -1.0)
    for a in range(n):
        for b in range(a):
            H[b, a] = H[a, b]
        H[a, a] += w_u[a]
    return H


@jit(inline=True)
def _add_block(H, a, b, left, right, w_y, at, sign):
    """``H[a, b] += sign left' diag(w_y[at:at+3]) right`` (3x3 blocks)."""
    for r in range(3):
        w = sign * w_y[at + r]
        for k in range(3):
            wl = w * left[r, k]
            for m in range(3):
                H[3 * a + k, 3 * b + m] += wl * right[r, m]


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


@jit(inline=True)
def qp_data(c, x, u_prev, u_free, omega_net, u1, refs, w_y, w_u, period, euler, horizon,
            minv_scaled, lower_sq_scaled):
    """H, f and the rotor bounds of one inner step.

    Parameters
    ----------
    c : ndarray (6,)
        [m, g, Ixx, Iyy, Izz, Jtp] (:func:`quadmpc.model.dynamics.plant_constants`).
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
    Ad, Bd = discretize_attitude(A, B, period, euler)
    H, f = condense(Ad, Bd, x, u_free, refs, w_y, w_u, horizon)
    lower, upper = rotor_bounds(u1, u_prev, minv_scaled, lower_sq_scaled, horizon)
    return H, f, lower, upper


@jit
def safe_moments_scaled(u1, moments, minv_scaled, lower_sq_scaled):
    """The largest alpha * moments (0 <= alpha <= 1) that keeps every rotor inside its limits,
    in the rotor rows scaled by Omega_max^2 (``attitude_mpc.safe_moments``)."""
    alpha = 1.0
    for rotor in range(4):
        base = minv_scaled[rotor, 0] * u1
        d = 0.0
        for k in range(3):
            d += minv_scaled[rotor, k + 1] * moments[k]
        if d > 0.0:
            alpha = min(alpha, (1.0 - base) / d)
        elif d < 0.0:
            alpha = min(alpha, (lower_sq_scaled - base) / d)
    return max(alpha, 0.0) * moments


class MpcArrays(NamedTuple):
    """What :func:`attitude_step` takes of an attitude MPC beyond its state and inputs
    (:meth:`quadmpc.controllers.lpv_mpc.attitude_mpc.AttitudeMpc.kernel_arguments`)."""

    w_y: np.ndarray
    """The output weights' diagonal (3N,)."""
    w_u: np.ndarray
    """The input-rate weights' diagonal (3N,)."""
    period: float
    """The prediction model's sample time (s)."""
    euler: bool
    """Euler discretization (else ZOH)."""
    horizon: int
    minv_scaled: np.ndarray
    """The inverse mixer (4, 4) over the largest rotor speed squared."""
    lower_sq_scaled: float
    """The smallest rotor speed squared over the largest squared."""
    rows: np.ndarray
    """The rotor constraints' rows."""
    mixing: np.ndarray
    """The mixer (4, 4) (the actuator-aware model's spinning moments)."""
    tau: float
    """The motor lag (s) of the actuator-aware model; 0: the paper's model."""
    max_iterations: int
    """The QP's iteration cap (:data:`quadmpc.controllers.lpv_mpc._qp_kernel.MAX_ITERATIONS` by
    default, ``mpc.qp_max_iterations``)."""


@jit(inline=True)
def mpc_step(c, x, u_prev, u_free, omega_net, u1, refs, mpc):
    """The whole inner step in one compiled call: :func:`qp_data`, the QP
    (:func:`quadmpc.controllers.lpv_mpc._qp_kernel.solve_qp` on the rotor ``mpc.rows``), eq 35,
    and the fallback (the unconstrained optimum scaled into the rotor limits) when the QP
    fails; ``mpc`` is :class:`MpcArrays` (its ``mixing`` and ``tau`` unused: the paper's model).

    Returns (u (3,), dU (3N,) or zeros after a fallback, QP status, iterations).
    """
    w_y, w_u, period, euler, horizon, minv_scaled, lower_sq_scaled, rows, _, _, \
        max_iterations = mpc
    H, f, lower, upper = qp_data(c, x, u_prev, u_free, omega_net, u1, refs, w_y, w_u, period,
                                 euler, horizon, minv_scaled, lower_sq_scaled)
    return solve_and_move(H, f, rows, lower, upper, u_prev, u1, minv_scaled, lower_sq_scaled,
                          max_iterations)


@jit(inline=True)
def solve_and_move(H, f, rows, lower, upper, u_prev, u1, minv_scaled, lower_sq_scaled,
                   max_iterations=MAX_ITERATIONS):
    """The QP on the rotor ``rows``, then eq 35's first move, or the fallback when the QP
    fails: (u (3,), dU (3N,) or zeros after a fallback, QP status, iterations)."""
    du, status, iterations, _ = solve_qp(H, f, rows, lower, upper, max_iterations)
    u = np.empty(3)
    if status == 1:
        for k in range(3):
            u[k] = u_prev[k] + du[k]                                        # eq 35
        return u, du, status, iterations
    return fallback_moments(H, f, u_prev, u1, minv_scaled, lower_sq_scaled), np.zeros_like(f), \
        status, iterations


@jit
def fallback_moments(H, f, u_prev, u1, minv_scaled, lower_sq_scaled):
    """When the QP fails: the unconstrained optimum's first move, scaled towards zero moments
    until every rotor is inside its limits (:func:`safe_moments_scaled`)."""
    unconstrained = lu_solve(H, -f)
    u = np.empty(3)
    for k in range(3):
        u[k] = u_prev[k] + unconstrained[k]
    return safe_moments_scaled(u1, u, minv_scaled, lower_sq_scaled)
