"""LQR tracker: the paper's comparison (Table 3, after Martins et al. 2019).

Martins et al.'s exact design is not available, so this is the standard
construction a practitioner would build: the full 12-state plant linearized
about hover, discretized by zero-order hold at the controller's sample time,
the gain from the discrete algebraic Riccati equation with Bryson's-rule
weights, and a reference state with feed-forward from the trajectory. Errors
are expressed in the reference's heading frame, so one gain designed at yaw 0
serves the whole turning path. An integral of the position error is an option.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from ..attitude_mpc import discretize
from ..controller import ControlCommand
from ..validation import bounded, validate
from ..params import QuadrotorParams
from ..plant import earth_velocity
from ..position import attitude_references, total_thrust
from ..state import BODY_RATES, BODY_VELOCITY, PHI, POSITION, PSI, R, THETA, X
from ..trajectories import Trajectory
from .linearization import hover_jacobians


@dataclass(frozen=True)
class LqrSettings:
    """LQR design by Bryson's rule: each weight is 1 / (largest acceptable value)^2.

    Attributes
    ----------
    sample_time : float
        Controller sample time (s); the default equals the MPC's inner period.
    integral : bool
        Add integrals of the position error to the state (rejects constant forces).
    max_position_error, max_velocity_error : float
        m, m/s.
    max_tilt_error, max_yaw_error : float
        rad.
    max_rate_error : float
        rad/s.
    max_thrust_deviation : float
        N, from the feed-forward thrust.
    max_moment, max_yaw_moment : float
        N m.
    max_integral_error : float
        m s, weight of the integral states when ``integral`` is on.
    position_error_limit, velocity_error_limit : float
        The position (m) and velocity (m/s) errors fed to the gain are clipped
        to these norms, so a far-off start (a take-off) asks for a bounded tilt
        instead of flipping the vehicle on a linear law.
    """

    sample_time: float = bounded(0.1, ge=1e-3, le=1.0)
    integral: bool = False
    max_position_error: float = bounded(0.05, gt=0.0, le=1e3)
    max_velocity_error: float = bounded(0.2, gt=0.0, le=1e3)
    max_tilt_error: float = bounded(0.3, gt=0.0, le=10.0)
    max_yaw_error: float = bounded(0.05, gt=0.0, le=10.0)
    max_rate_error: float = bounded(2.0, gt=0.0, le=1e3)
    max_thrust_deviation: float = bounded(2.0, gt=0.0, le=1e4)
    max_moment: float = bounded(0.1, gt=0.0, le=1e3)
    max_yaw_moment: float = bounded(0.02, gt=0.0, le=1e3)
    max_integral_error: float = bounded(0.05, gt=0.0, le=1e3)
    position_error_limit: float = bounded(0.5, gt=0.0, le=1e4)
    velocity_error_limit: float = bounded(2.0, gt=0.0, le=1e4)

    def __post_init__(self) -> None:
        validate(self, "lqr")


def bryson_weights(s: LqrSettings) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal Q (12 or 15) and R (4) from the largest acceptable errors."""
    per_state = ([s.max_velocity_error] * 3 + [s.max_rate_error] * 3
                 + [s.max_position_error] * 3 + [s.max_tilt_error] * 2 + [s.max_yaw_error])
    if s.integral:
        per_state += [s.max_integral_error] * 3
    per_input = [s.max_thrust_deviation, s.max_moment, s.max_moment, s.max_yaw_moment]
    return np.diag(1.0 / np.square(per_state)), np.diag(1.0 / np.square(per_input))


def design_lqr(p: QuadrotorParams, s: LqrSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K, Ad, Bd): discrete gain and model, u = -K e (with integral states last if enabled)."""
    A, B = hover_jacobians(p)
    Ad, Bd = discretize(A, B, s.sample_time)
    if s.integral:
        n = Ad.shape[0]
        Ad = np.block([[Ad, np.zeros((n, 3))],
                       [s.sample_time * np.eye(3, n, X), np.eye(3)]])
        Bd = np.vstack([Bd, np.zeros((3, 4))])
    Q, Rw = bryson_weights(s)
    P = solve_discrete_are(Ad, Bd, Q, Rw)
    K = np.linalg.solve(Rw + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    return K, Ad, Bd


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    norm = float(np.linalg.norm(v))
    return v if norm <= limit else v * (limit / norm)


def _rz_transpose(yaw: float, v: np.ndarray) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])


class LqrTracker:
    """Discrete LQR on the hover linearization with trajectory feed-forward.

    Named ``"lqr"``, or ``"lqr-i"`` with integral action.
    """

    def __init__(self, params: QuadrotorParams, settings: LqrSettings = LqrSettings()):
        self.params, self.settings = params, settings
        self.name = "lqr-i" if settings.integral else "lqr"
        self.sample_time = settings.sample_time
        self.gain, self.model_a, self.model_b = design_lqr(params, settings)
        self._integral = np.zeros(3)

    def reset(self, state: np.ndarray, rotor_speeds: np.ndarray) -> None:
        self._integral = np.zeros(3)

    def error_state(self, state: np.ndarray, trajectory: Trajectory, t: float):
        """(error vector, clipped earth-frame position error (m), feed-forward U1 (N),
        attitude reference (rad)) at ``t``; the integral states are read, not advanced."""
        p = self.params
        ref = trajectory.sample(t)
        yaw = ref.yaw
        phi_ff, theta_ff = attitude_references(ref.acceleration, yaw, p.gravity)
        u1_ff = total_thrust(ref.acceleration[2], phi_ff, theta_ff, p.mass, p.gravity)
        pos_err = _clip_norm(state[POSITION] - ref.position, self.settings.position_error_limit)
        vel_err = _clip_norm(earth_velocity(state) - ref.velocity,
                             self.settings.velocity_error_limit)
        e = np.empty(12)
        e[BODY_VELOCITY] = _rz_transpose(yaw, vel_err)
        e[BODY_RATES] = state[BODY_RATES]
        e[R] -= trajectory.yaw_rate_at(t)
        e[POSITION] = _rz_transpose(yaw, pos_err)
        e[PHI], e[THETA] = state[PHI] - phi_ff, state[THETA] - theta_ff
        e[PSI] = math.remainder(state[PSI] - yaw, 2.0 * math.pi)
        if self.settings.integral:
            e = np.concatenate([e, _rz_transpose(yaw, self._integral)])
        return e, pos_err, u1_ff, np.array([phi_ff, theta_ff, yaw])

    def step(self, t: float, state: np.ndarray, rotor_speeds: np.ndarray,
             trajectory: Trajectory) -> ControlCommand:
        e, pos_err, u1_ff, attitude_ref = self.error_state(state, trajectory, t)
        if self.settings.integral:
            self._integral += self.sample_time * pos_err
        inputs = -self.gain @ e
        inputs[0] += u1_ff
        return ControlCommand(inputs=inputs, attitude_ref=attitude_ref)

