"""6-DoF nonlinear quadrotor plant, paper eq 1-16 as corrected in SPEC section 2.

The plant is integrated in continuous time with classical fourth-order
Runge-Kutta at a fixed step (``docs/decisions.md`` gives the convergence
evidence for the default 0.01 s). Inputs, rotor speeds and disturbances are
held constant over one call to :func:`integrate`.
"""

from __future__ import annotations

import math

import numpy as np

from .._numba.jit import jit, plain
from .params import QuadrotorParams
from .state import N_STATES


@jit
def rotation_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body-to-earth rotation R = Rz(psi) Ry(theta) Rx(phi), eq 2 (corrected).

    Parameters
    ----------
    phi, theta, psi : float
        Roll, pitch, yaw (rad).
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([
        [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
        [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
        [-st, sf * ct, cf * ct],
    ])


@jit(inline=True)
def rotate_to_earth(s, vx, vy, vz, out, at):
    """out[at:at+3] = R(phi, theta, psi) [vx, vy, vz] (eq 2, body to earth), R from ``s``."""
    cf, sf = math.cos(s[9]), math.sin(s[9])
    ct, st = math.cos(s[10]), math.sin(s[10])
    cp, sp = math.cos(s[11]), math.sin(s[11])
    out[at] = ct * cp * vx + (sf * st * cp - cf * sp) * vy + (cf * st * cp + sf * sp) * vz
    out[at + 1] = ct * sp * vx + (sf * st * sp + cf * cp) * vy + (cf * st * sp - sf * cp) * vz
    out[at + 2] = -st * vx + sf * ct * vy + cf * ct * vz


@jit(inline=True)
def rotate_to_body(s, vx, vy, vz, out, at):
    """out[at:at+3] = R(phi, theta, psi)^T [vx, vy, vz] (earth to body), R from ``s``."""
    cf, sf = math.cos(s[9]), math.sin(s[9])
    ct, st = math.cos(s[10]), math.sin(s[10])
    cp, sp = math.cos(s[11]), math.sin(s[11])
    out[at] = ct * cp * vx + ct * sp * vy - st * vz
    out[at + 1] = (sf * st * cp - cf * sp) * vx + (sf * st * sp + cf * cp) * vy + sf * ct * vz
    out[at + 2] = (cf * st * cp + sf * sp) * vx + (cf * st * sp - sf * cp) * vy + cf * ct * vz


@jit
def euler_rates(state: np.ndarray) -> np.ndarray:
    """[phi_dot, theta_dot, psi_dot] (rad/s) of ``state``, eq 3 (T of eq 4 times omega)."""
    p, q, r = state[3], state[4], state[5]
    phi, theta = state[9], state[10]
    cf, sf, ct = math.cos(phi), math.sin(phi), math.cos(theta)
    lateral = sf * q + cf * r
    out = np.empty(3)
    out[0], out[1], out[2] = p + lateral * math.tan(theta), cf * q - sf * r, lateral / ct
    return out


def earth_velocity(state: np.ndarray) -> np.ndarray:
    """xi_dot = R V (m/s), eq 1."""
    return _earth_velocity(np.asarray(state, float))


@jit
def _earth_velocity(s):
    out = np.empty(3)
    rotate_to_earth(s, s[0], s[1], s[2], out, 0)
    return out


def state_derivative(p: QuadrotorParams, state: np.ndarray, inputs: np.ndarray,
                     omega_net: float, force_earth: np.ndarray, wrench_body: np.ndarray,
                     wind: np.ndarray | None = None, drag: np.ndarray | None = None) -> np.ndarray:
    """Time derivative of the 12-state, eq 1, 3 and 11 with eq 15-16 disturbances.

    Parameters
    ----------
    p : QuadrotorParams
    state : ndarray, shape (12,)
        See :mod:`quadmpc.model.state`.
    inputs : ndarray, shape (4,)
        U1 (N), U2, U3, U4 (N m) actually produced by the rotors.
    omega_net : float
        Omega = Omega1 - Omega2 + Omega3 - Omega4 (rad/s), eq 12.
    force_earth : ndarray, shape (3,)
        Disturbance force in the earth frame (N); rotated into the body frame
        here, at the current attitude, and added to d1.
    wrench_body : ndarray, shape (6,)
        Disturbance [d1 force (N), d2 moment (N m)] in the body frame, eq 15-16.
    wind : ndarray (3,), optional
        Wind velocity, earth frame (m/s).
    drag : ndarray (3,), optional
        Drag gains k_i = 0.5 rho C_D A per body axis (kg/m): the air moving at
        ``a = R^T wind - V`` past the body pushes with ``k_i |a_i| a_i`` (N), added to d1.
    """
    out = np.empty(N_STATES)
    _derivative(plant_constants(p), np.asarray(state, float), np.asarray(inputs, float),
                float(omega_net), np.asarray(force_earth, float),
                np.asarray(wrench_body, float),
                np.zeros(3) if wind is None else np.asarray(wind, float),
                np.zeros(3) if drag is None else np.asarray(drag, float), out)
    return out


def plant_constants(p: QuadrotorParams) -> np.ndarray:
    """[m, g, Ixx, Iyy, Izz, Jtp]: what the compiled kernels need of ``p``."""
    return np.array([p.mass, p.gravity, p.ixx, p.iyy, p.izz, p.jtp])


@jit(inline=True)
def _derivative(c, s, inputs, omega_net, fe, wb, wind, drag, out):
    """Kernel of :func:`state_derivative`; writes into ``out``."""
    cf, sf = math.cos(s[9]), math.sin(s[9])
    ct, st = math.cos(s[10]), math.sin(s[10])
    cp, sp = math.cos(s[11]), math.sin(s[11])
    derivative_at_attitude(c, s, cf, sf, ct, st, cp, sp, inputs, omega_net, fe, wb, wind, drag,
                           out)


@jit(inline=True)
def euler_equations(c, p, q, r, inputs, omega_net, mx, my, mz):
    """Body angular acceleration (rad/s^2) of eq 11 at rates p, q, r with the moments
    U2..U4 of ``inputs`` and a disturbance (mx, my, mz) (N m): I w' = -w x (I w) - w x h
    + U + d, the gyroscopic torque -w x h with h = Jtp Omega z_body (SPEC 2, corrected sign)."""
    ixx, iyy, izz, jtp = c[2], c[3], c[4], c[5]
    return (((iyy - izz) * q * r - jtp * q * omega_net + inputs[1] + mx) / ixx,
            ((izz - ixx) * p * r + jtp * p * omega_net + inputs[2] + my) / iyy,
            ((ixx - iyy) * p * q + inputs[3] + mz) / izz)


@jit(inline=True)
def derivative_at_attitude(c, s, cf, sf, ct, st, cp, sp, inputs, omega_net, fe, wb, wind,
                           drag, out):
    """:func:`_derivative` with the attitude's cosines and sines (phi, theta, psi) given, for
    kernels that need them for more than eq 11 (the rotor aerodynamics)."""
    m, g = c[0], c[1]
    u, v, w, pr, qr, rr = s[0], s[1], s[2], s[3], s[4], s[5]
    r00, r01, r02 = ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp
    r10, r11, r12 = ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp
    r20, r21, r22 = -st, sf * ct, cf * ct
    # d1 = R^T f_earth + body part (eq 15)
    d1x = r00 * fe[0] + r10 * fe[1] + r20 * fe[2] + wb[0]
    d1y = r01 * fe[0] + r11 * fe[1] + r21 * fe[2] + wb[1]
    d1z = r02 * fe[0] + r12 * fe[1] + r22 * fe[2] + wb[2]
    # drag on the air velocity relative to the body (zero without wind settings)
    ax = r00 * wind[0] + r10 * wind[1] + r20 * wind[2] - u
    ay = r01 * wind[0] + r11 * wind[1] + r21 * wind[2] - v
    az = r02 * wind[0] + r12 * wind[1] + r22 * wind[2] - w
    d1x += drag[0] * abs(ax) * ax
    d1y += drag[1] * abs(ay) * ay
    d1z += drag[2] * abs(az) * az
    out[0] = v * rr - w * qr + g * st + d1x / m                       # eq 11
    out[1] = w * pr - u * rr - g * ct * sf + d1y / m
    out[2] = u * qr - v * pr - g * ct * cf + (inputs[0] + d1z) / m
    out[3], out[4], out[5] = euler_equations(c, pr, qr, rr, inputs, omega_net, wb[3], wb[4],
                                             wb[5])
    out[6] = r00 * u + r01 * v + r02 * w                                # eq 1
    out[7] = r10 * u + r11 * v + r12 * w
    out[8] = r20 * u + r21 * v + r22 * w
    out[9] = pr + (sf * qr + cf * rr) * st / ct                         # eq 3-4
    out[10] = cf * qr - sf * rr
    out[11] = (sf * qr + cf * rr) / ct


def model_derivative(c, s, inputs, omega_net, cos, sin) -> list:
    """eq 1, 3 and 11 in still air without disturbance, for any scalar backend.

    The source of the compiled kernel (:func:`derivative_at_attitude`) run as plain
    Python (:func:`quadmpc._numba.jit.plain`), so scalars that only know + - * / and ``abs``
    (casadi SX/MX) evaluate the very equations the plant flies: the nonlinear MPC's model.

    Parameters
    ----------
    c : sequence
        :func:`plant_constants`.
    s, inputs : indexable
        The state (12) and U1 (N), U2..U4 (N m), of the backend's scalars.
    omega_net : scalar
        Omega of eq 12 (rad/s).
    cos, sin : callable
        The backend's cosine and sine.

    Returns
    -------
    list of 12 scalars
        ds/dt.
    """
    out = [None] * N_STATES
    still, free = [0.0] * 3, [0.0] * 6
    plain(derivative_at_attitude)(c, s, cos(s[9]), sin(s[9]), cos(s[10]), sin(s[10]),
                                  cos(s[11]), sin(s[11]), inputs, omega_net, still, free, still,
                                  still, out)
    return out


derivative_kernel = _derivative
"""The compiled eq 1, 3, 11 (+ eq 15-16): ``(constants, state, inputs, Omega, f_earth,
wrench_body, wind, drag, out)``, for blocks that evaluate the model often (the observer)."""


@jit
def rk4_trajectory(c, state, inputs, omega_net, fe, wb, h, n, wind, drag, out):
    """``n`` RK4 steps of size ``h``, inputs held, ``wind[i]`` (m/s) held over step i;
    ``out[i]`` (n + 1, 12) receives the state after i steps (out[0] = ``state``)."""
    k1, k2, k3, k4 = (np.empty(12), np.empty(12), np.empty(12), np.empty(12))
    tmp = np.empty(12)
    for i in range(12):
        out[0, i] = state[i]
    for step in range(n):
        s = out[step]
        air = wind[step]
        _derivative(c, s, inputs, omega_net, fe, wb, air, drag, k1)
        for i in range(12):
            tmp[i] = s[i] + 0.5 * h * k1[i]
        _derivative(c, tmp, inputs, omega_net, fe, wb, air, drag, k2)
        for i in range(12):
            tmp[i] = s[i] + 0.5 * h * k2[i]
        _derivative(c, tmp, inputs, omega_net, fe, wb, air, drag, k3)
        for i in range(12):
            tmp[i] = s[i] + h * k3[i]
        _derivative(c, tmp, inputs, omega_net, fe, wb, air, drag, k4)
        for i in range(12):
            out[step + 1, i] = s[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@jit
def _rk4(c, state, inputs, omega_net, fe, wb, h, n, wind, drag):
    """``n`` RK4 steps of size ``h``, inputs held, ``wind[i]`` (m/s) held over step i."""
    out = np.empty((n + 1, 12))
    rk4_trajectory(c, state, inputs, omega_net, fe, wb, h, n, wind, drag, out)
    return out[n].copy()


def substeps(duration: float, step: float) -> int:
    """How many equal RK4 steps of at most ``step`` cover ``duration``."""
    return max(1, int(math.ceil(duration / step - 1e-9)))


def integrate(p: QuadrotorParams, state: np.ndarray, inputs: np.ndarray, omega_net: float,
              force_earth: np.ndarray, wrench_body: np.ndarray, duration: float,
              step: float, constants: np.ndarray | None = None,
              wind: np.ndarray | None = None, drag: np.ndarray | None = None) -> np.ndarray:
    """Advance ``state`` by ``duration`` (s) with RK4 steps of at most ``step`` (s).

    Inputs and disturbances are held over the interval (zero-order hold).
    ``constants`` (from :func:`plant_constants`) may be passed to skip rebuilding
    them; ``wind`` (n_substeps, 3) gives the wind held over each RK4 step and
    ``drag`` the drag gains (see :func:`state_derivative`).
    """
    n = substeps(duration, step)
    c = plant_constants(p) if constants is None else constants
    if wind is None:
        wind, drag = np.zeros((n, 3)), np.zeros(3)
    return _rk4(c, np.asarray(state, float), np.asarray(inputs, float), float(omega_net),
                np.asarray(force_earth, float), np.asarray(wrench_body, float),
                duration / n, n, np.asarray(wind, float), np.asarray(drag, float))
