"""Rotor mixing, paper eq 12-14: rotor speeds <-> inputs U1..U4.

Rotors 1 and 3 spin counter-clockwise, 2 and 4 clockwise. With ``w = Omega**2``
(rad^2/s^2) the map ``U = M w`` is linear and invertible (SPEC section 2).
The matrix is built from the rotor positions and spin directions
(:func:`rotor_geometry`): for rotor i at (x_i, y_i), thrust Ct Omega_i^2 along +z
gives the moments ``r_i x F``: U2 += Ct y_i Omega_i^2, U3 -= Ct x_i Omega_i^2, and
its drag torque -s_i Cq Omega_i^2 about z (s_i = +1 for a rotor spinning about +z).
For the '+' layout this is eq 13-14 entry for entry.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .._numba.jit import jit
from .params import QuadrotorParams


SPIN = np.array([1.0, -1.0, 1.0, -1.0])
"""Spin direction of each rotor about body +z (rotors 1, 3 counter-clockwise seen from above)."""


def rotor_geometry(p: QuadrotorParams) -> np.ndarray:
    """Rotor hub positions (4, 3) in the body frame (m) for ``p.layout``."""
    arm = p.arm_length
    if p.layout == "+":  # exact zeros, so that M is eq 14 to the last bit
        xy = [(arm, 0.0), (0.0, arm), (-arm, 0.0), (0.0, -arm)]
    else:
        d = arm / np.sqrt(2.0)
        xy = [(d, d), (-d, d), (-d, -d), (d, -d)]
    return np.array([[x, y, 0.0] for x, y in xy])


@lru_cache(maxsize=64)
def _mixing(p: QuadrotorParams) -> tuple[np.ndarray, np.ndarray]:
    ct, cq = p.thrust_factor, p.torque_factor
    r = rotor_geometry(p)
    m = np.array([
        [ct, ct, ct, ct],              # eq 13: U1 = Ct sum Omega_i^2
        ct * r[:, 1],                  # eq 14: U2 = Ct l (Omega2^2 - Omega4^2) for '+'
        -ct * r[:, 0],                 # eq 14: U3 = Ct l (Omega3^2 - Omega1^2) for '+'
        -cq * SPIN,                    # eq 14: U4 = Cq (-O1^2 + O2^2 - O3^2 + O4^2)
    ])
    m_inv = np.linalg.inv(m)
    m.setflags(write=False)
    m_inv.setflags(write=False)
    return m, m_inv


def mixing_matrix(p: QuadrotorParams) -> np.ndarray:
    """M such that ``U = M Omega^2`` (eq 13-14); read-only 4x4."""
    return _mixing(p)[0]


def inverse_mixing_matrix(p: QuadrotorParams) -> np.ndarray:
    """M^-1 such that ``Omega^2 = M^-1 U``; read-only 4x4."""
    return _mixing(p)[1]


def inputs_from_rotor_speeds(p: QuadrotorParams, omega: np.ndarray,
                             efficiency: np.ndarray | None = None) -> np.ndarray:
    """Inputs [U1 (N), U2, U3, U4 (N m)] from rotor speeds ``omega`` (rad/s), eq 13-14.

    ``efficiency`` (4,) scales each rotor's thrust and torque (a damaged rotor).
    """
    omega = np.asarray(omega, dtype=float)
    squared = omega * omega if efficiency is None else efficiency * omega * omega
    return mixing_matrix(p) @ squared


def rotor_speeds_squared(p: QuadrotorParams, inputs: np.ndarray) -> np.ndarray:
    """Omega_i^2 (rad^2/s^2) demanded by ``inputs``; negative means unrealisable."""
    return inverse_mixing_matrix(p) @ np.asarray(inputs, dtype=float)


def rotor_speeds_from_inputs(p: QuadrotorParams, inputs: np.ndarray) -> np.ndarray:
    """Rotor speeds (rad/s) that produce ``inputs`` exactly.

    A negative Omega_i^2 (a rotor asked to push down) is returned as
    ``-sqrt(|Omega_i^2|)`` so that it shows as out of range instead of vanishing.
    """
    w = rotor_speeds_squared(p, inputs)
    return np.copysign(np.sqrt(np.abs(w)), w)


@jit
def net_rotor_speed(omega: np.ndarray) -> float:
    """Omega = Omega1 - Omega2 + Omega3 - Omega4 (rad/s), eq 12."""
    return float(omega[0] - omega[1] + omega[2] - omega[3])


@jit(inline=True)
def rotor_inputs(mix, spin, omega, inputs):
    """The inputs U (4,) of rotors spinning at ``omega`` (rad/s) through the mixer ``mix``
    (eq 13-14, ``mix @ omega^2``) into ``inputs``, for compiled callers; returns the net
    rotor speed of eq 12, ``sum(spin_i omega_i)`` (rad/s; ``spin`` is :data:`SPIN`)."""
    net = 0.0
    for row in range(4):
        acc = 0.0
        for i in range(4):
            acc += mix[row, i] * omega[i] * omega[i]
        inputs[row] = acc
        net += spin[row] * omega[row]
    return net


def thrust_range(p: QuadrotorParams) -> tuple[float, float]:
    """Total thrust (N) the rotors can give with zero moments: 4 Ct Omega_min^2 .. max^2."""
    return (4.0 * p.thrust_factor * p.rotor_min**2, 4.0 * p.thrust_factor * p.rotor_max**2)


def limit_thrust(p: QuadrotorParams, u1: float) -> tuple[float, bool]:
    """Clamp U1 (N) to what the rotors can give (SPEC section 5).

    Returns
    -------
    (float, bool)
        The limited thrust and whether it was changed.
    """
    lo, hi = thrust_range(p)
    limited = min(max(u1, lo), hi)
    return limited, limited != u1


def saturate_rotor_speeds(p: QuadrotorParams, omega: np.ndarray) -> np.ndarray:
    """What the motors can actually spin: ``omega`` clipped to the rotor limits (rad/s)."""
    return np.minimum(np.maximum(omega, p.rotor_min), p.rotor_max)
