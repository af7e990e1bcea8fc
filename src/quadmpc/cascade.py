"""The paper's controller (Figure 2): FL position loop (0.4 s) over LPV-MPC attitude (0.1 s),
and its offset-free variant.

Every ``outer period / inner period`` inner samples the position controller
refreshes U1 and the roll/pitch references; every inner sample the attitude
MPC computes U2..U4 with the full horizon (it never shrinks inside an outer
period). :class:`LpvMpcCascade` is the paper's design, unchanged.
:class:`OffsetFreeCascade` keeps that architecture and fixes its two measured
weaknesses (SPEC section 11): the outer gains are designed for the sampled
loop, and a disturbance observer feeds its force estimate to the thrust vector
and its moment estimate to the MPC's prediction (so the QP still holds the
rotor limits with the compensation inside it).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .attitude_mpc import AttitudeMpc, MpcSettings
from .controller import ControlCommand
from .mixer import limit_thrust, net_rotor_speed
from .observer import DisturbanceEstimate, DisturbanceObserver, OffsetFreeSettings
from .params import QuadrotorParams
from .plant import earth_velocity, euler_rates
from .position import PositionSettings, discrete_error_gains, position_control
from .state import PHI, POSITION, PSI, THETA
from .trajectories import Trajectory
from .validation import ConfigError


def outer_inner_ratio(position: PositionSettings, mpc: MpcSettings,
                      field: str = "position.period") -> int:
    """Inner samples per outer sample; a ConfigError naming ``field`` unless it is a whole
    number >= 1."""
    ratio = position.period / mpc.period
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ConfigError(f"{field}: {position.period:g} s must be a whole multiple "
                          f"of mpc.period {mpc.period:g} s")
    return int(round(ratio))


def yaw_on_reference_branch(state: np.ndarray, yaw_ref: float) -> np.ndarray:
    """``state`` with its yaw moved by whole turns to within pi of ``yaw_ref``.

    An estimator or a quaternion reports yaw in (-pi, pi]; the MPC's model and
    references live on the reference's continuous branch. The state is returned
    unchanged (the same object) when it is already there.
    """
    gap = float(state[PSI]) - yaw_ref
    if abs(gap) <= math.pi:
        return state
    moved = np.array(state, float)
    moved[PSI] -= 2.0 * math.pi * round(gap / (2.0 * math.pi))
    return moved


class LpvMpcCascade:
    """Feedback-linearization position control + LPV-MPC attitude control (the paper)."""

    name = "lpv-mpc"

    def __init__(self, params: QuadrotorParams, position: PositionSettings = PositionSettings(),
                 mpc: MpcSettings = MpcSettings()):
        self._ratio = outer_inner_ratio(position, mpc)
        self.params, self.position, self.mpc_settings = params, position, mpc
        self.sample_time = mpc.period
        self.mpc = AttitudeMpc(params, mpc)
        self._gains = None  # the paper's continuous gains (position.continuous_gains)
        self._tick = 0
        self._u1 = params.weight
        self._att = self._prev_att = (0.0, 0.0)
        self._outer_time = 0.0

    def reset(self, state: np.ndarray, rotor_speeds: np.ndarray) -> None:
        self.mpc.reset()
        self._tick = 0
        self._u1 = self.params.weight
        self._att = self._prev_att = (float(state[PHI]), float(state[THETA]))
        self._outer_time = 0.0

    def _estimate(self, state: np.ndarray, rotor_speeds: np.ndarray) -> DisturbanceEstimate | None:
        """The disturbance believed to act now; the paper's cascade estimates none."""
        return None

    def _outer_step(self, t: float, state: np.ndarray, trajectory: Trajectory,
                    estimate: DisturbanceEstimate | None) -> None:
        p = self.params
        u1, phi_ref, theta_ref = position_control(
            self.position, p.mass, p.gravity, state[POSITION], earth_velocity(state),
            trajectory.sample(t), self._gains,
            None if estimate is None else estimate.acceleration)
        self._prev_att, self._att = self._att, (phi_ref, theta_ref)
        self._u1, self._outer_time = u1, t

    def horizon_references(self, t: float, trajectory: Trajectory) -> np.ndarray:
        """[phi, theta, psi] references (rad) at t + i Ts, i = 1..N (SPEC section 5)."""
        n, ts = self.mpc_settings.horizon, self.sample_time
        k = round(t / ts)
        (phi, theta), (phi_prev, theta_prev) = self._att, self._prev_att
        ramp = self.mpc_settings.reference == "ramp"
        refs = np.empty((n, 3))
        for i in range(n):
            ti = (k + i + 1) * ts  # exactly the simulator's sample instants
            frac = (ti - self._outer_time) / self.position.period if ramp else 0.0
            refs[i] = (phi + frac * (phi - phi_prev), theta + frac * (theta - theta_prev),
                       trajectory.yaw_at(ti))
        return refs

    def step(self, t: float, state: np.ndarray, rotor_speeds: np.ndarray,
             trajectory: Trajectory) -> ControlCommand:
        yaw_now = trajectory.yaw_at(t)
        state = yaw_on_reference_branch(state, yaw_now)
        estimate = self._estimate(state, rotor_speeds)
        if self._tick % self._ratio == 0:
            self._outer_step(t, state, trajectory, estimate)
        self._tick += 1
        u1, limited = limit_thrust(self.params, self._u1)
        phi_dot, theta_dot, psi_dot = euler_rates(state).tolist()
        x = np.array([state[PHI], phi_dot, state[THETA], theta_dot, state[PSI], psi_dot])
        out = self.mpc.step(x, net_rotor_speed(rotor_speeds), u1,
                            self.horizon_references(t, trajectory),
                            None if estimate is None else estimate.moment)
        m2, m3, m4 = out.moments.tolist()
        return ControlCommand(
            inputs=np.array([u1, m2, m3, m4]),
            attitude_ref=np.array([*self._att, yaw_now]),
            solve_us=out.solve_us, fallback=out.fallback, u1_limited=limited,
            disturbance_estimate=None if estimate is None else np.concatenate(
                [self.params.mass * estimate.acceleration, estimate.moment]))


class OffsetFreeCascade(LpvMpcCascade):
    """``lpv-mpc-of``: the paper's architecture, offset-free (docs/controllers.md).

    The outer gains place the *sampled* loop's eigenvalues at exp(p T) for its
    actual period; the observer's force estimate is subtracted from the virtual
    acceleration (so the thrust vector cancels it) and its moment estimate is
    added to the MPC's predicted inputs (so the QP cancels it within the rotor limits).
    """

    name = "lpv-mpc-of"

    def __init__(self, params: QuadrotorParams, position: PositionSettings = PositionSettings(),
                 mpc: MpcSettings = MpcSettings(),
                 settings: OffsetFreeSettings = OffsetFreeSettings()):
        outer = replace(position, period=settings.outer_period or position.period)
        super().__init__(params, outer, replace(mpc, q=settings.attitude_q, r=settings.attitude_r,
                                                s=settings.attitude_s))
        self.settings = settings
        k_xy = discrete_error_gains(settings.poles_xy, outer.period)
        k_z = discrete_error_gains(settings.poles_z, outer.period)
        self._gains = (np.array([k_xy[0], k_xy[0], k_z[0]]), np.array([k_xy[1], k_xy[1], k_z[1]]))
        self.observer = DisturbanceObserver(params, settings, mpc.period)
        self._source = None

    def take_disturbances_from(self, estimator) -> None:
        """Fly on ``estimator``'s disturbance estimates (a
        :class:`~quadmpc.estimation.DisturbanceEstimator`) instead of the own observer's, as
        ``offset_free.disturbance_source`` allows; None: the own observer."""
        if estimator is None and self.settings.disturbance_source == "estimator":
            raise ValueError("offset_free.disturbance_source = 'estimator' needs an estimator "
                             "of disturbances (estimator.kind = 'ekf' with disturbances on)")
        use = self.settings.disturbance_source != "observer" and estimator is not None
        self._source = estimator if use and estimator.disturbance is not None else None

    def reset(self, state: np.ndarray, rotor_speeds: np.ndarray) -> None:
        super().reset(state, rotor_speeds)
        self.observer.reset(None)

    def _estimate(self, state: np.ndarray, rotor_speeds: np.ndarray) -> DisturbanceEstimate:
        if self._source is None:
            return self.observer.update(state, rotor_speeds)
        d, s = self._source.disturbance, self.settings
        return DisturbanceEstimate(d.acceleration * s.estimate_force,
                                   d.moment * s.estimate_moment)
