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
import time
from dataclasses import replace

import numpy as np

from ._cascade_kernel import (HOLD, MAX_ACCEL, MAX_CLOSING, MAX_TILT, PHI_REF, PREVIEW, RAMP,
                              THETA_REF, THRUST_LEAD, U1, CascadeArrays, CascadeFlight,
                              cascade_sample, horizon_references,
                              led_thrust, mpc_state, record_outer_step, yaw_on_reference_branch)
from ._preview_kernel import MEMORY_SIZE, agile_position_law, preview_references
from .attitude_mpc import AttitudeMpc, MpcSettings
from ..interface import ControlCommand
from ...model.mixer import (limit_thrust, net_rotor_speed, rotor_speeds_from_inputs,
                            saturate_rotor_speeds, thrust_range)
from ...model.disturbance_estimate import DisturbanceEstimate
from .disturbance_observer import DisturbanceObserver, OffsetFreeSettings
from .lag_rule import lag_aware, predicted_delay_weights
from ...model.params import QuadrotorParams
from ...model.dynamics import earth_velocity
from .position import PositionSettings, continuous_gains, discrete_error_gains, position_control
from ...model.state import PHI, POSITION, THETA
from ...trajectories import Trajectory
from ...validation import ConfigError


def outer_inner_ratio(position: PositionSettings, mpc: MpcSettings,
                      field: str = "position.period") -> int:
    """Inner samples per outer sample; a ConfigError naming ``field`` unless it is a whole
    number >= 1."""
    ratio = position.period / mpc.period
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ConfigError(f"{field}: {position.period:g} s must be a whole multiple "
                          f"of mpc.period {mpc.period:g} s")
    return int(round(ratio))


class LpvMpcCascade:
    """Feedback-linearization position control + LPV-MPC attitude control (the paper).

    With the default ``mpc.solver = "compiled"`` each inner sample after the trajectory
    lookups is one compiled call
    (:func:`quadmpc.controllers.lpv_mpc._cascade_kernel.cascade_sample`); with another solver the
    same steps run block by block (:meth:`_step_blocks`). Both keep the cascade's state in one array
    (``_memory``: U1, the roll/pitch references, the previous ones, the last outer instant).
    """

    name = "lpv-mpc"

    def __init__(self, params: QuadrotorParams, position: PositionSettings = PositionSettings(),
                 mpc: MpcSettings = MpcSettings(), motor_lag: float = 0.0,
                 large_angle: bool = False, control_delay: float = 0.0,
                 delay_state: bool = False):
        self._ratio = outer_inner_ratio(position, mpc)
        self.params, self.position, self.mpc_settings = params, position, mpc
        self._mode = {"hold": HOLD, "ramp": RAMP, "preview": PREVIEW}[mpc.reference]
        self._ramp = self._mode == RAMP  # horizon references ramped on, else held
        self.sample_time = mpc.period
        self.mpc = AttitudeMpc(params, mpc, motor_lag, large_angle, control_delay, delay_state)
        self._gains = continuous_gains(position)  # (k1, k2) per axis; the paper's design
        self._tick = 0
        self._memory = np.zeros(MEMORY_SIZE)
        self._vehicle = np.array([params.mass, params.gravity, math.radians(position.max_tilt_deg),
                                  *thrust_range(params), position.period, math.inf, math.inf, 0.0])
        self._no_reference = np.zeros(9)

    def reset(self, state: np.ndarray, rotor_speeds: np.ndarray) -> None:
        self.mpc.reset()
        self._tick = 0
        phi, theta = float(state[PHI]), float(state[THETA])
        self._memory[:] = 0.0
        self._memory[:5] = (self.params.weight, phi, theta, phi, theta)

    def _estimate(self, state: np.ndarray, rotor_speeds: np.ndarray) -> DisturbanceEstimate | None:
        """The disturbance believed to act now; the paper's cascade estimates none."""
        return None

    def _outer_step(self, t: float, state: np.ndarray, trajectory: Trajectory,
                    estimate: DisturbanceEstimate | None) -> None:
        p = self.params
        if self._mode == PREVIEW:
            ref, v = trajectory.sample(t), self._vehicle
            u1, phi_ref, theta_ref = agile_position_law(
                np.asarray(state[POSITION], float), earth_velocity(state), ref.position,
                ref.velocity, ref.acceleration, float(ref.yaw), float(state[11]), *self._gains,
                _ZERO3 if estimate is None else np.asarray(estimate.acceleration, float),
                p.mass, p.gravity, v[MAX_TILT], v[MAX_CLOSING], v[MAX_ACCEL], self._memory)
            step = self.mpc_settings.stride * self.sample_time  # the horizon's first instant
            u1 = led_thrust(u1, self._memory, ref.acceleration,
                            trajectory.sample(t + step).acceleration, step, v)
            record_outer_step(self._memory, u1, phi_ref, theta_ref, t)
            return
        u1, phi_ref, theta_ref = position_control(
            self.position, p.mass, p.gravity, state[POSITION], earth_velocity(state),
            trajectory.sample(t), self._gains,
            None if estimate is None else estimate.acceleration, self._vehicle[MAX_CLOSING])
        record_outer_step(self._memory, u1, phi_ref, theta_ref, t)

    def _horizon(self, t: float, trajectory: Trajectory) -> tuple[list, list]:
        """The horizon instants t + i Ts, i = 1..N (exactly the simulator's sample instants)
        and the yaw references there."""
        k, ts = round(t / self.sample_time), self.sample_time
        stride = self.mpc_settings.stride
        times = [(k + (i + 1) * stride) * ts for i in range(self.mpc_settings.horizon)]
        return times, [trajectory.yaw_at(ti) for ti in times]

    def horizon_references(self, t: float, trajectory: Trajectory) -> np.ndarray:
        """[phi, theta, psi] references (rad) at t + i Ts, i = 1..N (SPEC section 5)."""
        times, yaws = self._horizon(t, trajectory)
        if self._mode == PREVIEW:
            v = self._vehicle
            return preview_references(self._memory,
                                      self._horizon_accelerations(times, trajectory),
                                      np.array(yaws), self.params.gravity, v[MAX_ACCEL],
                                      v[MAX_TILT])
        return horizon_references(self._memory, np.array(times), np.array(yaws),
                                  self._ramp, self.position.period)

    def _horizon_accelerations(self, times: list, trajectory: Trajectory) -> np.ndarray:
        """The reference's acceleration (N, 3; m/s^2) at ``times`` for the preview, else
        zeros (unread)."""
        if self._mode != PREVIEW:
            return np.zeros((len(times), 3))
        return np.array([trajectory.sample(ti).acceleration for ti in times], float)

    def step(self, t: float, state: np.ndarray, rotor_speeds: np.ndarray,
             trajectory: Trajectory) -> ControlCommand:
        yaw_now = trajectory.yaw_at(t)
        state = yaw_on_reference_branch(np.asarray(state, float), yaw_now)
        estimate = self._estimate(state, rotor_speeds)
        outer = self._tick % self._ratio == 0
        self._tick += 1
        if self.mpc.fused:
            u1, limited, moments, solve_us, fallback = self._step_compiled(
                t, state, rotor_speeds, trajectory, yaw_now, estimate, outer)
        else:
            u1, limited, moments, solve_us, fallback = self._step_blocks(
                t, state, rotor_speeds, trajectory, estimate, outer)
        m = self._memory
        return ControlCommand(
            inputs=np.array([u1, *moments]),
            attitude_ref=np.array([m[PHI_REF], m[THETA_REF], yaw_now]),
            solve_us=solve_us, fallback=fallback, u1_limited=limited,
            disturbance_estimate=None if estimate is None else np.concatenate(
                [self.params.mass * estimate.acceleration, estimate.moment]))

    def flight_kernel_arguments(self) -> tuple | None:
        """``("cascade", horizon, arguments)``: the kernel, the reference samples it needs
        past the flight's end and the arguments of
        :func:`quadmpc.simulation._flight_kernel.fly_cascade` to fly this cascade as one compiled
        call, or None when the MPC has no compiled twin (another solver). The arrays are advanced in
        place; :meth:`after_compiled_flight` takes up the rest."""
        if not self.mpc.fused or type(self) not in (LpvMpcCascade, OffsetFreeCascade):
            return None  # a subclass may change any step: it flies sample by sample
        observer = self._observer_arguments()
        idle = observer is None  # the kernel's types stay fixed: an idle observer's arrays
        if idle:
            observer = DisturbanceObserver(self.params, OffsetFreeSettings(),
                                           self.sample_time).kernel_arguments()
        cascade, u_prev = self._cascade_arrays()
        stride = self.mpc_settings.stride
        return "cascade", self.mpc_settings.horizon * stride, CascadeFlight(
            self._ratio, stride, cascade, u_prev, not idle, observer, self._source_scales())

    def _cascade_arrays(self) -> tuple[CascadeArrays, np.ndarray]:
        """:func:`cascade_sample`'s record of this cascade, and the moments acting now."""
        c, u_prev, mpc = self.mpc.kernel_parts()
        return CascadeArrays(self._mode, self._memory, *self._gains, self._vehicle, c, mpc), u_prev

    def _observer_arguments(self) -> tuple | None:
        return None  # the paper's cascade estimates no disturbance

    def _source_scales(self) -> np.ndarray:
        """The scales of the force and moment estimates taken from the estimator, or (0,)
        when the cascade takes none from it."""
        return np.zeros(0)

    def after_compiled_flight(self, samples: int, u_prev: np.ndarray, fallbacks: int) -> None:
        """A compiled flight took ``samples`` steps, ending on ``u_prev`` with ``fallbacks``
        QP fallbacks: the controller carries on from there."""
        self._tick += samples
        self.mpc.commit(u_prev, fallbacks)

    def _step_blocks(self, t, state, rotor_speeds, trajectory, estimate, outer):
        """The inner sample block by block: position law, thrust limit, MPC step."""
        if outer:
            self._outer_step(t, state, trajectory, estimate)
        u1, limited = limit_thrust(self.params, float(self._memory[U1]))
        out = self.mpc.step(mpc_state(state), net_rotor_speed(rotor_speeds),
                            u1, self.horizon_references(t, trajectory),
                            None if estimate is None else estimate.moment, rotor_speeds)
        return u1, limited, out.moments.tolist(), out.solve_us, out.fallback

    def _step_compiled(self, t, state, rotor_speeds, trajectory, yaw_now, estimate, outer):
        """The inner sample as one compiled call after the trajectory lookups."""
        if outer:
            ref = trajectory.sample(t)
            reference = np.concatenate([ref.position, ref.velocity, ref.acceleration])
        else:
            reference = self._no_reference
        times, yaws = self._horizon(t, trajectory)
        accelerations = self._horizon_accelerations(times, trajectory)
        force, moment = (_ZERO3, _ZERO3) if estimate is None else \
            (np.asarray(estimate.acceleration, float), np.asarray(estimate.moment, float))
        window = (reference, yaw_now, np.array(times), np.array(yaws), accelerations)
        cascade, u_prev = self._cascade_arrays()
        started = time.perf_counter()
        u1, limited, u, du, status, self.mpc.last_iterations = cascade_sample(
            state, np.asarray(rotor_speeds, float), outer, t, window, force, moment, u_prev,
            cascade)
        solve_us = (time.perf_counter() - started) * 1e6
        self.mpc.commit(u, int(status != 1))
        return u1, bool(limited), u.tolist(), solve_us, status != 1


_ZERO3 = np.zeros(3)


def offset_free_mpc(mpc: MpcSettings, settings: OffsetFreeSettings,
                    params: QuadrotorParams, delay: float = 0.0,
                    lagging_rotors: bool = False) -> MpcSettings:
    """The attitude MPC settings of ``lpv-mpc-of``: its own inner period, horizon (s) and
    weights, the rest from ``[mpc]``. The roll/pitch/yaw Delta-u weights are per unit of
    angular acceleration, ``r_k / I_k^2`` (so one tuning means the same on every airframe),
    times the applied-change factor when ``[offset_free] applied_change_weight`` resolves on
    for the control delay ``delay`` (s) and ``lagging_rotors`` (``[plant] motor_dynamics``;
    :func:`.lag_rule.predicted_delay_weights`)."""
    period = settings.inner_period or mpc.period
    settings = lag_aware(settings, params, period)  # the horizon only: no outer period read
    step = settings.prediction_period
    step = None if step is None else period * max(1, round(step / period))  # whole samples
    weights = predicted_delay_weights(settings, params, step or period, delay, lagging_rotors)
    inertia = np.array([params.ixx, params.iyy, params.izz])
    r = tuple(float(v) for v in np.asarray(weights) / inertia**2)
    horizon = settings.horizon_time if settings.horizon_time is not None else mpc.horizon_time
    reference = "preview" if settings.preview else mpc.reference
    return replace(mpc, period=period, prediction_period=step, horizon_time=horizon,
                   q=settings.attitude_q, r=r, s=settings.attitude_s, reference=reference)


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
                 settings: OffsetFreeSettings = OffsetFreeSettings(),
                 control_delay: float = 0.0, rotor_aero: bool = False,
                 motor_dynamics: bool = False):
        """``control_delay`` (s), ``rotor_aero`` and ``motor_dynamics``: the scenario's
        delay and whether its plant has rotor aerodynamics and lagging rotors (the defaults
        are ``[faults]``' and ``[plant]``'s), followed unless ``settings.control_delay``,
        ``settings.drag_model`` or ``settings.applied_change_weight`` says otherwise
        (:func:`.lag_rule.predicted_delay_weights`)."""
        outer = replace(position, period=settings.outer_period or position.period)
        settings = lag_aware(settings, params, outer.period)  # what flies (SPEC section 13)
        delay = control_delay if settings.control_delay is None else settings.control_delay
        super().__init__(params, outer, offset_free_mpc(mpc, settings, params, delay,
                                                        motor_dynamics),
                         params.motor_time_constant if settings.motor_model else 0.0,
                         settings.large_angle_model, delay, bool(settings.delay_state))
        self.settings = settings
        k_xy = discrete_error_gains(settings.poles_xy, outer.period)
        k_z = discrete_error_gains(settings.poles_z, outer.period)
        self._gains = (np.array([k_xy[0], k_xy[0], k_z[0]]), np.array([k_xy[1], k_xy[1], k_z[1]]))
        drag = rotor_aero if settings.drag_model is None else settings.drag_model
        self.observer = DisturbanceObserver(params, settings, self.sample_time, drag)
        self._vehicle[MAX_CLOSING] = settings.max_closing_speed
        if settings.preview:  # the tilt and thrust the preview may ask for (SPEC section 13)
            self._vehicle[MAX_TILT] = math.radians(settings.max_tilt_deg)
            self._vehicle[MAX_ACCEL] = settings.thrust_margin * thrust_range(params)[1] \
                / params.mass
            if settings.thrust_lead and settings.motor_model:  # U1 led by the motor lag
                self._vehicle[THRUST_LEAD] = params.motor_time_constant
        self._source = None
        self._predicted = None
        self._motor_decay = math.exp(-self.sample_time / params.motor_time_constant)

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
        predicted = self.settings.rotor_speeds == "predicted"
        self._predicted = np.array(rotor_speeds, float) if predicted else None

    def step(self, t: float, state: np.ndarray, rotor_speeds: np.ndarray,
             trajectory: Trajectory) -> ControlCommand:
        """The cascade's sample; with ``rotor_speeds = "predicted"`` the observer and the MPC
        take the rotor speeds from the motor model driven by the commands instead of from
        the rotors (``Omega+ = Omega_cmd + (Omega - Omega_cmd) exp(-T / tau)``, exact for
        a command held over the sample)."""
        if self._predicted is None:
            return super().step(t, state, rotor_speeds, trajectory)
        command = super().step(t, state, self._predicted, trajectory)
        commanded = saturate_rotor_speeds(self.params,
                                          rotor_speeds_from_inputs(self.params, command.inputs))
        self._predicted = commanded + (self._predicted - commanded) * self._motor_decay
        return command

    def flight_kernel_arguments(self) -> tuple | None:
        """As the paper cascade's; with the estimator's disturbances the compiled flight takes
        them from the compiled estimator (the flight flies from Python when the estimator has
        no compiled twin)."""
        if self._predicted is not None:  # flown from Python
            return None
        return super().flight_kernel_arguments()

    def _observer_arguments(self) -> tuple | None:
        return None if self._source is not None else self.observer.kernel_arguments()

    def _source_scales(self) -> np.ndarray:
        if self._source is None:
            return np.zeros(0)
        return np.array([float(self.settings.estimate_force),
                         float(self.settings.estimate_moment)])

    def after_compiled_flight(self, samples: int, u_prev: np.ndarray, fallbacks: int) -> None:
        super().after_compiled_flight(samples, u_prev, fallbacks)
        if self._source is None:
            self.observer.absorb()

    def _estimate(self, state: np.ndarray, rotor_speeds: np.ndarray) -> DisturbanceEstimate:
        if self._source is None:
            return self.observer.update(state, rotor_speeds)
        d, s = self._source.disturbance, self.settings
        return DisturbanceEstimate(d.acceleration * s.estimate_force,
                                   d.moment * s.estimate_moment)
