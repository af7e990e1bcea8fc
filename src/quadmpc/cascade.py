"""The paper's controller (Figure 2): FL position loop (0.4 s) over LPV-MPC attitude (0.1 s).

Every ``outer period / inner period`` inner samples the position controller
refreshes U1 and the roll/pitch references; every inner sample the attitude
MPC computes U2..U4 with the full horizon (it never shrinks inside an outer
period).
"""

from __future__ import annotations

import numpy as np

from .attitude_mpc import AttitudeMpc, MpcSettings
from .controller import ControlCommand
from .mixer import limit_thrust, net_rotor_speed
from .params import ConfigError, QuadrotorParams
from .plant import earth_velocity, euler_rates
from .position import PositionSettings, position_control
from .state import PHI, POSITION, PSI, THETA
from .trajectories import Trajectory


def outer_inner_ratio(position: PositionSettings, mpc: MpcSettings) -> int:
    """Inner samples per outer sample; a ConfigError unless it is a whole number >= 1."""
    ratio = position.period / mpc.period
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ConfigError(f"position.period: {position.period:g} s must be a whole multiple "
                          f"of mpc.period {mpc.period:g} s")
    return int(round(ratio))


class LpvMpcCascade:
    """Feedback-linearization position control + LPV-MPC attitude control."""

    name = "lpv-mpc"

    def __init__(self, params: QuadrotorParams, position: PositionSettings = PositionSettings(),
                 mpc: MpcSettings = MpcSettings()):
        self._ratio = outer_inner_ratio(position, mpc)
        self.params, self.position, self.mpc_settings = params, position, mpc
        self.sample_time = mpc.period
        self.mpc = AttitudeMpc(params, mpc)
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

    def _outer_step(self, t: float, state: np.ndarray, trajectory: Trajectory) -> None:
        p = self.params
        u1, phi_ref, theta_ref = position_control(
            self.position, p.mass, p.gravity, state[POSITION], earth_velocity(state),
            trajectory.sample(t))
        self._prev_att, self._att = self._att, (phi_ref, theta_ref)
        self._u1, self._outer_time = u1, t

    def horizon_references(self, t: float, trajectory: Trajectory) -> np.ndarray:
        """[phi, theta, psi] references (rad) at t + i Ts, i = 1..N (SPEC section 5)."""
        n, ts = self.mpc_settings.horizon, self.sample_time
        k = round(t / ts)
        (phi, theta), (phi_prev, theta_prev) = self._att, self._prev_att
        ramp = self.mpc_settings.reference == "ramp"
        refs = []
        for i in range(n):
            ti = (k + i + 1) * ts  # exactly the simulator's sample instants
            frac = (ti - self._outer_time) / self.position.period if ramp else 0.0
            refs += [phi + frac * (phi - phi_prev), theta + frac * (theta - theta_prev),
                     trajectory.yaw_at(ti)]
        return np.array(refs).reshape(n, 3)

    def step(self, t: float, state: np.ndarray, rotor_speeds: np.ndarray,
             trajectory: Trajectory) -> ControlCommand:
        if self._tick % self._ratio == 0:
            self._outer_step(t, state, trajectory)
        self._tick += 1
        u1, limited = limit_thrust(self.params, self._u1)
        phi_dot, theta_dot, psi_dot = euler_rates(state).tolist()
        x = np.array([state[PHI], phi_dot, state[THETA], theta_dot, state[PSI], psi_dot])
        out = self.mpc.step(x, net_rotor_speed(rotor_speeds), u1,
                            self.horizon_references(t, trajectory))
        m2, m3, m4 = out.moments.tolist()
        return ControlCommand(
            inputs=np.array([u1, m2, m3, m4]),
            attitude_ref=np.array([*self._att, trajectory.yaw_at(t)]),
            solve_us=out.solve_us, fallback=out.fallback, u1_limited=limited)

