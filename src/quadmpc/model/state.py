"""Named indices into the 12-element plant state (SPEC section 2).

State ``s = [u, v, w, p, q, r, x, y, z, phi, theta, psi]``: body velocities (m/s),
body rates (rad/s), earth position (m, z up), ZYX Euler angles (rad).
"""

from __future__ import annotations

import numpy as np

U, V, W = 0, 1, 2
P, Q, R = 3, 4, 5
X, Y, Z = 6, 7, 8
PHI, THETA, PSI = 9, 10, 11
N_STATES = 12

BODY_VELOCITY = slice(U, W + 1)
BODY_RATES = slice(P, R + 1)
POSITION = slice(X, Z + 1)
EULER = slice(PHI, PSI + 1)

STATE_NAMES = ("u", "v", "w", "p", "q", "r", "x", "y", "z", "phi", "theta", "psi")


def state_at_rest(position, yaw: float = 0.0) -> np.ndarray:
    """A level state at rest at ``position`` (m) with heading ``yaw`` (rad)."""
    s = np.zeros(N_STATES)
    s[POSITION] = position
    s[PSI] = yaw
    return s
