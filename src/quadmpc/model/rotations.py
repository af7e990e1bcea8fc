"""Unit quaternions (scalar first, body to earth) for the sensors and the estimator.

Compiled helpers: products, the exponential and logarithm maps between rotation
vectors and quaternions, the rotation matrix, and the quaternion of the ZYX
Euler angles of :mod:`quadmpc.model.state` (R = Rz(psi) Ry(theta) Rx(phi), eq 2).
"""

from __future__ import annotations

import math

from .._numba.jit import jit


@jit(inline=True)
def quat_multiply(a, b, out):
    """out = a * b (scalar first)."""
    w = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    x = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    y = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    z = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]
    out[0], out[1], out[2], out[3] = w, x, y, z


@jit(inline=True)
def quat_exp(vx, vy, vz, out):
    """Exp of the rotation vector (rad) as a unit quaternion."""
    angle = math.sqrt(vx * vx + vy * vy + vz * vz)
    half = 0.5 * angle
    k = 0.5 - angle * angle / 48.0 if angle < 1e-6 else math.sin(half) / angle
    out[0], out[1], out[2], out[3] = math.cos(half), k * vx, k * vy, k * vz


@jit
def quat_log(q, out):
    """The rotation vector (rad) of the unit quaternion q (the short way round)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    k = 2.0 / w if s < 1e-9 else 2.0 * math.atan2(s, w) / s
    out[0], out[1], out[2] = k * x, k * y, k * z


@jit
def quat_matrix(q, R):
    """R (3x3, body to earth) of the unit quaternion q."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@jit
def quat_from_euler(phi, theta, psi, out):
    """The quaternion of R = Rz(psi) Ry(theta) Rx(phi)."""
    cf, sf = math.cos(0.5 * phi), math.sin(0.5 * phi)
    ct, st = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cp, sp = math.cos(0.5 * psi), math.sin(0.5 * psi)
    out[0] = cp * ct * cf + sp * st * sf
    out[1] = cp * ct * sf - sp * st * cf
    out[2] = cp * st * cf + sp * ct * sf
    out[3] = sp * ct * cf - cp * st * sf
