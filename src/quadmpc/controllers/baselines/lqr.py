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
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
from scipy.linalg import solve_discrete_are

from ..interface import ControlCommand
from ...validation import bounded, validate
from ...model.params import QuadrotorParams
from ..._numba.jit import jit
from ...model.dynamics import rotate_to_earth
from ...model.thrust_vector import attitude_references, total_thrust
from ...model.state import X
from ...trajectories import Trajectory
from ...model.linearization import discretize, hover_jacobians


@dataclass(frozen=True)
class LqrSettings:
    """LQR design by Bryson's rule: each weight is 1 / (largest acceptable value)^2.

    Attributes
    ----------
    sample_time : float
        Controller sample time (s); the default equals the MPC's inner period.
    integral : bool
        Add integrals of the position error to the state (rejects constant forces).
    motor_model : bool
        Model the motor lag ``params.motor_time_constant``: the four inputs the rotors give
        now join the state, ``u_a' = (u - u_a) / tau`` (the same model option as
        ``lpv-mpc-of``'s, docs/controllers.md), and the gain feeds them back, as the model
        predicts them from the commands.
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

    sample_time: float = bounded(0.02, ge=1e-3, le=1.0)
    integral: bool = False
    motor_model: bool = True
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


def scaled_to_airframe(s: LqrSettings, p: QuadrotorParams) -> LqrSettings:
    """The input limits of ``s`` (set for the default airframe, the Hummingbird) scaled to
    ``p``'s mass and inertia, so that they ask for the same accelerations on any airframe."""
    base = QuadrotorParams()
    return replace(s, max_thrust_deviation=s.max_thrust_deviation * p.mass / base.mass,
                   max_moment=s.max_moment * p.ixx / base.ixx,
                   max_yaw_moment=s.max_yaw_moment * p.izz / base.izz)


def lagged_model(A: np.ndarray, B: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """The continuous model with the inputs the rotors give, ``u_a``, as four more states:
    ``x' = A x + B u_a``, ``u_a' = (u - u_a) / tau`` (SPEC section 12)."""
    n, m = B.shape
    A_lag = np.block([[A, B], [np.zeros((m, n)), -np.eye(m) / tau]])
    return A_lag, np.vstack([np.zeros((n, m)), np.eye(m) / tau])


def design_lqr(p: QuadrotorParams, s: LqrSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K, Ad, Bd): discrete gain and model, u = -K e; the error state is the 12 of the
    plant, then the integral states if enabled, then the 4 lagged inputs if modelled."""
    A, B = hover_jacobians(p)
    Ad, Bd = discretize(A, B, s.sample_time)
    n = Ad.shape[0]
    if s.integral:
        Ad = np.block([[Ad, np.zeros((n, 3))],
                       [s.sample_time * np.eye(3, n, X), np.eye(3)]])
        Bd = np.vstack([Bd, np.zeros((3, 4))])
    Q, Rw = bryson_weights(s)
    if s.motor_model:
        A_lag, B_lag = lagged_model(A, B, p.motor_time_constant)
        Phi, Gamma = discretize(A_lag, B_lag, s.sample_time)
        m, k = Bd.shape[1], Ad.shape[0]
        Ad_full = np.zeros((k + m, k + m))
        Ad_full[:k, :k] = Ad
        Ad_full[:n, :n], Ad_full[:n, k:] = Phi[:n, :n], Phi[:n, n:]
        Ad_full[k:, k:] = Phi[n:, n:]
        Ad, Bd = Ad_full, np.vstack([Gamma[:n], np.zeros((k - n, m)), Gamma[n:]])
        Q = np.block([[Q, np.zeros((k, m))], [np.zeros((m, k)), np.zeros((m, m))]])
    P = solve_discrete_are(Ad, Bd, Q, Rw)
    K = np.linalg.solve(Rw + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    return K, Ad, Bd


@jit(inline=True)
def _clipped_into(v, limit, out, at):
    """out[at:at+3] = ``v`` (3,) scaled down to norm ``limit`` if it is longer."""
    norm = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    scale = 1.0 if norm <= limit else limit / norm
    for i in range(3):
        out[at + i] = v[i] * scale


@jit(inline=True)
def _heading_frame_into(yaw, v, out, at):
    """out[at:at+3] = Rz(yaw)^T ``v``: an earth vector in the reference's heading frame."""
    c, s = math.cos(yaw), math.sin(yaw)
    out[at], out[at + 1], out[at + 2] = c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]


class LqrArrays(NamedTuple):
    """What :func:`lqr_law` takes of the tracker (:meth:`LqrTracker.flight_kernel_arguments`);
    ``integral`` and ``applied`` are advanced in place."""

    gain: np.ndarray
    """The LQR gain (4, 12 + 3 with integral action + 4 with the motor model)."""
    integral: np.ndarray
    """The integral of the clipped position error (3,) (m s)."""
    mass: float
    gravity: float
    position_limit: float
    """The position error's clip (m)."""
    velocity_limit: float
    """The velocity error's clip (m/s)."""
    sample_time: float
    applied: np.ndarray
    """The inputs the model's rotors give now (4,) (with the motor model)."""
    decay: float
    """``exp(-T / tau)`` of the motor model."""
    lagged: bool
    """Whether the motor model closes the loop."""


@jit
def lqr_law(law, state, reference, yaw, yaw_rate):
    """The tracker's step: inputs [U1 (N), U2..U4 (N m)] and the attitude reference (rad).

    ``law`` is the tracker's :class:`LqrArrays`; ``reference`` is [position, velocity,
    acceleration] (9,) at yaw ``yaw`` (rad) turning at ``yaw_rate`` (rad/s), ``state`` the
    12-state seen. The error state is expressed in the heading frame, the
    feed-forward from eq 21-24; with integral action (3 more columns of ``gain``) the
    integral of the clipped position error (3,) is read, then advanced in place; with the
    motor model (``lagged``, 4 last columns) the inputs the model's rotors give now,
    ``applied`` (4,), less the feed-forward, close the loop too, and ``applied`` moves on by
    the lag: ``applied <- decay applied + (1 - decay) inputs``, ``decay = exp(-T / tau)``
    (predicted, so the law needs no rotor-speed measurement).
    """
    gain, integral, mass, gravity, position_limit, velocity_limit, sample_time, applied, \
        decay, lagged = law
    phi_ff, theta_ff = attitude_references(reference[6:9], yaw, gravity)
    errors = np.empty(6)
    for i in range(3):
        errors[i] = state[6 + i] - reference[i]
    rotate_to_earth(state, state[0], state[1], state[2], errors, 3)
    for i in range(3):
        errors[3 + i] -= reference[3 + i]
    clipped = np.empty(6)
    _clipped_into(errors[0:3], position_limit, clipped, 0)
    _clipped_into(errors[3:6], velocity_limit, clipped, 3)
    e = np.empty(gain.shape[1])
    _heading_frame_into(yaw, clipped[3:6], e, 0)
    e[3], e[4], e[5] = state[3], state[4], state[5] - yaw_rate
    _heading_frame_into(yaw, clipped[0:3], e, 6)
    e[9], e[10] = state[9] - phi_ff, state[10] - theta_ff
    gap = state[11] - yaw
    e[11] = gap - 2.0 * math.pi * np.round(gap / (2.0 * math.pi))  # IEEE remainder
    thrust_ff = total_thrust(reference[8], phi_ff, theta_ff, mass, gravity)
    n_lag = 4 if lagged else 0
    if e.shape[0] - n_lag > 12:
        _heading_frame_into(yaw, integral, e, 12)
        for i in range(3):
            integral[i] += sample_time * clipped[i]
    if lagged:
        at = e.shape[0] - 4
        for row in range(4):
            e[at + row] = applied[row]
        e[at] -= thrust_ff
    inputs = np.zeros(4)
    for i in range(4):
        for j in range(e.shape[0]):
            inputs[i] -= gain[i, j] * e[j]
    inputs[0] += thrust_ff
    if lagged:
        for row in range(4):
            applied[row] = decay * applied[row] + (1.0 - decay) * inputs[row]
    return inputs, np.array([phi_ff, theta_ff, yaw])


class LqrTracker:
    """Discrete LQR on the hover linearization with trajectory feed-forward.

    Named ``"lqr"``, or ``"lqr-i"`` with integral action.
    """

    def __init__(self, params: QuadrotorParams, settings: LqrSettings = LqrSettings()):
        self.params, self.settings = params, settings
        self.name = "lqr-i" if settings.integral else "lqr"
        self.sample_time = settings.sample_time
        self.gain, self.model_a, self.model_b = design_lqr(
            params, scaled_to_airframe(settings, params))
        self._integral = np.zeros(3)
        self._applied = np.array([params.weight, 0.0, 0.0, 0.0])
        self._decay = math.exp(-settings.sample_time / params.motor_time_constant)

    def reset(self, state: np.ndarray, rotor_speeds: np.ndarray) -> None:
        self._integral = np.zeros(3)
        self._applied[:] = (self.params.weight, 0.0, 0.0, 0.0)  # the flight starts at hover

    def step(self, t: float, state: np.ndarray, rotor_speeds: np.ndarray,
             trajectory: Trajectory) -> ControlCommand:
        ref = trajectory.sample(t)
        inputs, attitude_ref = lqr_law(
            self._law_arrays(self.gain), np.asarray(state, float), np.concatenate(
                [ref.position, ref.velocity, ref.acceleration]), ref.yaw,
            trajectory.yaw_rate_at(t))
        return ControlCommand(inputs=inputs, attitude_ref=attitude_ref)

    def _law_arrays(self, gain: np.ndarray) -> LqrArrays:
        s, p = self.settings, self.params
        return LqrArrays(gain, self._integral, p.mass, p.gravity, s.position_error_limit,
                         s.velocity_error_limit, self.sample_time, self._applied, self._decay,
                         s.motor_model)

    def flight_kernel_arguments(self) -> tuple | None:
        """``("lqr", 0, arguments)`` of :func:`quadmpc.simulation._flight_kernel.fly_lqr` (as
        :meth:`quadmpc.controllers.lpv_mpc.cascade.LpvMpcCascade.flight_kernel_arguments`); the
        integral and the lagged inputs are advanced in place. None for a subclass (it may
        change the step)."""
        if type(self) is not LqrTracker:
            return None
        return "lqr", 0, self._law_arrays(np.ascontiguousarray(self.gain))

    def after_compiled_flight(self, samples: int, *_) -> None:
        """The integral was advanced in place: nothing to take up."""
