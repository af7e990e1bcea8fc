"""Differential flatness of the quadrotor (SPEC section 13; Mellinger & Kumar, ICRA 2011).

The flat outputs — position and yaw with their derivatives (position to snap, yaw to its
second derivative) — fix the thrust, the attitude, the body rates and the body angular
accelerations of a rigid quadrotor that follows them exactly, without drag or disturbance:

- thrust direction ``z_B = (a + g e_z) / c`` with the mass-normalised thrust
  ``c = ||a + g e_z||`` (m/s^2); ``U1 = m c``;
- the ZYX Euler angles (the plant's, :mod:`quadmpc.model.state`): with the yaw given,
  ``u = Rz(-psi) z_B = [cos(phi) sin(theta), -sin(phi), cos(phi) cos(theta)]``;
- their rates from the jerk (``c z_B' = j - c' z_B``, ``c' = z_B . j``) and their
  second derivatives from the snap, by differentiating the same identities exactly;
- body rates and angular accelerations from the Euler rates (eq 3's inverse).

Everything is closed form (no finite differences), so each quantity is exact to rounding;
``tests/model/test_flatness.py`` checks them against finite differences of the lower ones
and against the plant's own equations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .state import N_STATES, POSITION, EULER, BODY_RATES, BODY_VELOCITY


@dataclass(frozen=True)
class FlatOutputs:
    """A reference's flat outputs at one instant (earth frame, z up).

    Attributes
    ----------
    position, velocity, acceleration, jerk, snap : ndarray (3,)
        m, m/s, m/s^2, m/s^3, m/s^4.
    yaw, yaw_rate, yaw_acceleration : float
        rad, rad/s, rad/s^2.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    snap: np.ndarray
    yaw: float
    yaw_rate: float
    yaw_acceleration: float


@dataclass(frozen=True)
class FlatState:
    """What a rigid quadrotor flying the flat outputs exactly has at that instant.

    Attributes
    ----------
    thrust_per_mass, thrust_per_mass_rate : float
        c = U1 / m (m/s^2) and its rate (m/s^3).
    euler, euler_rates, euler_accelerations : ndarray (3,)
        [phi, theta, psi] (rad) and their first and second time derivatives.
    body_rates, body_accelerations : ndarray (3,)
        [p, q, r] (rad/s) and their rates (rad/s^2).
    """

    thrust_per_mass: float
    thrust_per_mass_rate: float
    euler: np.ndarray
    euler_rates: np.ndarray
    euler_accelerations: np.ndarray
    body_rates: np.ndarray
    body_accelerations: np.ndarray


def thrust_per_mass(acceleration, gravity: float):
    """``||a + g e_z||`` (m/s^2) for accelerations shaped (3,) or (3, n)."""
    a = np.asarray(acceleration, float)
    return np.sqrt(a[0] ** 2 + a[1] ** 2 + (a[2] + gravity) ** 2)


def tilt(acceleration, gravity: float):
    """Angle (rad) between the thrust axis ``a + g e_z`` and the vertical, (3,) or (3, n)."""
    a = np.asarray(acceleration, float)
    return np.arccos(np.clip((a[2] + gravity) / thrust_per_mass(a, gravity), -1.0, 1.0))


def _rotate_z(angle: float, v: np.ndarray) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


def _ez_cross(v: np.ndarray) -> np.ndarray:
    """``np.cross([0, 0, 1], v)`` by the same products (bit for bit), without its overhead
    (70 % of :func:`flat_state`'s time, which the feasibility check calls per instant)."""
    return np.array([0.0 * v[2] - v[1], v[0] - 0.0 * v[2], 0.0 * v[1] - 0.0 * v[0]])


def _thrust_axis_derivatives(f: FlatOutputs, gravity: float):
    """c, c', c'' and z_B, z_B', z_B'' from ``c z_B = a + g e_z`` differentiated twice."""
    force = f.acceleration + np.array([0.0, 0.0, gravity])
    c = float(np.linalg.norm(force))
    if c < 1e-9:
        raise ValueError("free fall: the reference's acceleration is -g, the attitude is free")
    z = force / c
    c1 = float(z @ f.jerk)
    z1 = (f.jerk - c1 * z) / c
    c2 = float(z1 @ f.jerk + z @ f.snap)
    z2 = (f.snap - c2 * z - 2.0 * c1 * z1) / c
    return (c, c1), (z, z1, z2)


def _euler_from_axis(u, u1, u2):
    """phi, theta and their two derivatives from u = [c(phi) s(theta), -s(phi), c(phi) c(theta)]."""
    rho2 = u[0] ** 2 + u[2] ** 2
    rho = math.sqrt(rho2)
    theta = math.atan2(u[0], u[2])
    cross1 = u1[0] * u[2] - u[0] * u1[2]
    theta1 = cross1 / rho2
    dot1 = u[0] * u1[0] + u[2] * u1[2]
    theta2 = ((u2[0] * u[2] - u[0] * u2[2]) * rho2 - cross1 * 2.0 * dot1) / rho2 ** 2
    phi = math.atan2(-u[1], rho)
    rho1 = dot1 / rho
    rho2nd = (u1[0] ** 2 + u[0] * u2[0] + u1[2] ** 2 + u[2] * u2[2]) / rho - rho1 ** 2 / rho
    # |u| = 1, so phi' = -u1_y rho + u_y rho' and phi'' = -u2_y rho + u_y rho''
    phi1 = -u1[1] * rho + u[1] * rho1
    phi2 = -u2[1] * rho + u[1] * rho2nd
    return (phi, theta), (phi1, theta1), (phi2, theta2)


def body_rates_from_euler(euler, euler_rates, euler_accelerations):
    """[p, q, r] (rad/s) and their rates (rad/s^2) from ZYX Euler angles and derivatives
    (the inverse of eq 3, and its time derivative)."""
    phi, theta, _ = euler
    d_phi, d_theta, d_psi = euler_rates
    dd_phi, dd_theta, dd_psi = euler_accelerations
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    rates = np.array([d_phi - st * d_psi,
                      cf * d_theta + sf * ct * d_psi,
                      -sf * d_theta + cf * ct * d_psi])
    accelerations = np.array([
        dd_phi - ct * d_theta * d_psi - st * dd_psi,
        -sf * d_phi * d_theta + cf * dd_theta + cf * ct * d_phi * d_psi
        - sf * st * d_theta * d_psi + sf * ct * dd_psi,
        -cf * d_phi * d_theta - sf * dd_theta - sf * ct * d_phi * d_psi
        - cf * st * d_theta * d_psi + cf * ct * dd_psi])
    return rates, accelerations


def flat_state(f: FlatOutputs, gravity: float) -> FlatState:
    """The thrust, attitude and rates that fly the flat outputs ``f`` exactly.

    Parameters
    ----------
    f : FlatOutputs
    gravity : float
        g (m/s^2).

    Raises
    ------
    ValueError
        In free fall (``a = -g e_z``) or with the thrust axis horizontal (pitch +-90 deg),
        where the ZYX angles are singular.
    """
    (c, c1), (z, z1, z2) = _thrust_axis_derivatives(f, gravity)
    psi, d_psi, dd_psi = f.yaw, f.yaw_rate, f.yaw_acceleration
    # u = Rz(-psi) z: u' = Rz(-psi) z' - psi' e_z x u, and once more for u''
    u = _rotate_z(-psi, z)
    rz1 = _rotate_z(-psi, z1)
    u1 = rz1 - d_psi * _ez_cross(u)
    u2 = (_rotate_z(-psi, z2) - d_psi * _ez_cross(rz1)
          - dd_psi * _ez_cross(u) - d_psi * _ez_cross(u1))
    if u[0] ** 2 + u[2] ** 2 < 1e-12:
        raise ValueError("the thrust axis is horizontal: pitch is +-90 deg, ZYX is singular")
    (phi, theta), (d_phi, d_theta), (dd_phi, dd_theta) = _euler_from_axis(u, u1, u2)
    euler = np.array([phi, theta, psi])
    euler_rates = np.array([d_phi, d_theta, d_psi])
    euler_accelerations = np.array([dd_phi, dd_theta, dd_psi])
    rates, accelerations = body_rates_from_euler(euler, euler_rates, euler_accelerations)
    return FlatState(c, c1, euler, euler_rates, euler_accelerations, rates, accelerations)


def rotor_inputs_on_path(f: FlatOutputs, mass: float, inertia, rotor_inertia: float = 0.0,
                         net_rotor_speed: float = 0.0, gravity: float = 9.81,
                         state: FlatState | None = None) -> np.ndarray:
    """[U1 (N), U2, U3, U4 (N m)] that fly ``f`` exactly: ``U1 = m c`` and eq 11 solved for
    the moments, ``U = I w' + w x (I w) + w x h`` (h the rotors' momentum along z_B).
    ``state``: ``flat_state(f, gravity)`` when the caller has it already."""
    s = flat_state(f, gravity) if state is None else state
    ixx, iyy, izz = inertia
    p, q, r = s.body_rates
    dp, dq, dr = s.body_accelerations
    return np.array([mass * s.thrust_per_mass,
                     ixx * dp - (iyy - izz) * q * r + rotor_inertia * q * net_rotor_speed,
                     iyy * dq - (izz - ixx) * p * r - rotor_inertia * p * net_rotor_speed,
                     izz * dr - (ixx - iyy) * p * q])


def rotor_speeds_on_path(f: FlatOutputs, params, state: FlatState | None = None,
                         limit: bool = False, passes: int = 3) -> np.ndarray:
    """Rotor speeds (rad/s) whose thrust and moments fly ``f`` exactly
    (:func:`rotor_inputs_on_path` with ``params``' nominal mass, inertia and rotors).

    The gyroscopic term of the moments depends on the net rotor speed, i.e. on the speeds
    themselves: a fixed point, iterated ``passes`` times from the hover speeds (the term
    is small, so each pass gains orders of magnitude). ``limit``: each pass clipped to the
    rotors' range (the speeds a flight can start from); otherwise a demand beyond the
    rotors shows as it is (what the feasibility check reports). ``state``:
    ``flat_state(f, params.gravity)`` when the caller has it already.
    """
    from .mixer import net_rotor_speed, rotor_speeds_from_inputs

    p = params
    state = flat_state(f, p.gravity) if state is None else state
    speeds = np.full(4, p.hover_rotor_speed)
    for _ in range(passes):
        inputs = rotor_inputs_on_path(f, p.mass, (p.ixx, p.iyy, p.izz), p.jtp,
                                      net_rotor_speed(speeds), p.gravity, state=state)
        speeds = rotor_speeds_from_inputs(p, inputs)
        if limit:
            speeds = np.clip(speeds, p.rotor_min, p.rotor_max)
    return speeds


def state_on_path(f: FlatOutputs, gravity: float) -> np.ndarray:
    """The 12-state (:mod:`quadmpc.model.state`) of a vehicle flying ``f`` exactly: the
    reference's position, its velocity in the body frame, the flat attitude and rates."""
    from .dynamics import rotation_matrix

    s = flat_state(f, gravity)
    state = np.zeros(N_STATES)
    state[POSITION] = f.position
    state[EULER] = s.euler
    state[BODY_RATES] = s.body_rates
    state[BODY_VELOCITY] = rotation_matrix(*s.euler).T @ f.velocity
    return state
