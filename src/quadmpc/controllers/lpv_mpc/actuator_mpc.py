"""The actuator-aware attitude model: eq 25-26 with the motor lag (SPEC section 12).

Real rotors lag their command, ``Omega' = (Omega_cmd - Omega) / tau``, and so do the
small-signal moments they give. This model appends those moments, per unit inertia
(angular accelerations ``m_k / I_k``, rad/s^2), to the six states of eq 25-26; they follow
the commanded moments with the lag, and a moment disturbance acts on the rates at once.
:func:`lag_model_matrices` is the readable twin of
:func:`quadmpc.controllers.lpv_mpc._actuator_mpc_kernel.lag_model`; the compiled step,
condensing and QP are in that module (docs/controllers.md, "Real actuators").
"""

from __future__ import annotations

import numpy as np

from .attitude_mpc import lpv_matrices
from ...model.params import QuadrotorParams


def lag_model_matrices(p: QuadrotorParams, phi_dot: float, theta_dot: float, omega_net: float,
                       tau: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous actuator-aware model: A (9x9) and G (9x6) = [commanded moments (N m),
    moment disturbance (N m)] at the scheduling point (rad/s) with motor lag ``tau`` (s).

    Discretize with :func:`quadmpc.model.linearization.discretize` (ZOH of
    [[A, G], [0, 0]]).
    """
    A6, B6 = lpv_matrices(p, phi_dot, theta_dot, omega_net)
    A = np.zeros((9, 9))
    A[:6, :6], A[6:, 6:] = A6, -np.eye(3) / tau
    A[[1, 3, 5], [6, 7, 8]] = 1.0  # m_k / I_k is the angular acceleration it gives
    G = np.zeros((9, 6))
    G[6:, :3], G[:6, 3:] = B6[[1, 3, 5]] / tau, B6
    return A, G
