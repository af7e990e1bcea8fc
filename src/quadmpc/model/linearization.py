"""The plant of :mod:`quadmpc.model.dynamics` linearized about hover, for model-based baselines.

At hover (level, at rest, equal rotor speeds so Omega = 0) the Jacobians of
eq 1, 3 and 11 reduce to gravity tilting the thrust (u_dot = g theta,
v_dot = -g phi), the inputs acting through m and the inertias, and the
kinematics xi_dot = Rz(psi0) V, eta_dot = omega. The tests check every entry
against central differences of :func:`quadmpc.model.dynamics.state_derivative`.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from .params import QuadrotorParams
from .state import N_STATES, P, PHI, PSI, Q, R, THETA, U, V, W, X, Y, Z


def hover_jacobians(p: QuadrotorParams, yaw: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(A 12x12, B 12x4) of ds/dt about hover at heading ``yaw`` (rad), input U - [mg, 0, 0, 0]."""
    A = np.zeros((N_STATES, N_STATES))
    B = np.zeros((N_STATES, 4))
    A[U, THETA] = p.gravity            # u_dot = ... + g sin(theta)
    A[V, PHI] = -p.gravity             # v_dot = ... - g cos(theta) sin(phi)
    c, s = math.cos(yaw), math.sin(yaw)
    A[X, U], A[X, V] = c, -s           # xi_dot = R V at level attitude
    A[Y, U], A[Y, V] = s, c
    A[Z, W] = 1.0
    A[PHI, P] = A[THETA, Q] = A[PSI, R] = 1.0  # eta_dot = T omega at level attitude
    B[W, 0] = 1.0 / p.mass
    B[P, 1], B[Q, 2], B[R, 3] = 1.0 / p.ixx, 1.0 / p.iyy, 1.0 / p.izz
    return A, B


def numeric_jacobians(p: QuadrotorParams, state: np.ndarray, inputs: np.ndarray,
                      step: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference Jacobians of the plant at (``state``, ``inputs``), for checking."""
    from .mixer import net_rotor_speed, rotor_speeds_from_inputs
    from .dynamics import state_derivative

    zero3, zero6 = np.zeros(3), np.zeros(6)

    def f(s, u):
        return state_derivative(p, s, u, net_rotor_speed(rotor_speeds_from_inputs(p, u)),
                                zero3, zero6)

    A = np.column_stack([(f(state + step * e, inputs) - f(state - step * e, inputs)) / (2 * step)
                         for e in np.eye(N_STATES)])
    scales = np.array([1.0, 1e-3, 1e-3, 1e-3])  # moments are ~1e3 times smaller than thrust
    B = np.column_stack([(f(state, inputs + step * sc * e) - f(state, inputs - step * sc * e))
                         / (2 * step * sc) for sc, e in zip(scales, np.eye(4))])
    return A, B


def discretize(A: np.ndarray, B: np.ndarray, period: float,
               method: str = "zoh") -> tuple[np.ndarray, np.ndarray]:
    """(A_d, B_d) of ``x' = A x + B u`` with ``u`` held over ``period`` (s), eq 27:
    zero-order hold (matrix exponential) or forward Euler."""
    n, m = B.shape
    if method == "euler":
        return np.eye(n) + period * A, period * B
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    phi = expm(block * period)
    return phi[:n, :n], phi[:n, n:]
