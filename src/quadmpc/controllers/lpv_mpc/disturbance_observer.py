"""Disturbance observer of the offset-free cascade (Pannocchia & Rawlings 2003, SPEC 11).

The prediction model is augmented with integrating disturbances: a force
(earth frame, expressed as an acceleration d_f, m/s^2) on the translational
dynamics and a moment (body frame, d_m, N m) on the rotational dynamics, both
constant between samples (``d+ = d``). Per axis, over one inner sample T::

    y+ = y + b (a_known + d),   d+ = d,   measured: y

with ``y`` the earth velocity (b = T, a_known from eq 11 with the nominal mass
and the thrust the rotors actually gave) or a body rate (b = T / I_axis,
a_known from eq 11's Euler equations with the applied moments, in N m / I). The
known part is evaluated at both ends of the sample and averaged (trapezoid), so
the tilt changing during the sample is not mistaken for a disturbance.

The estimator is a Luenberger observer in current form,
``x_hat = x_pred + L (y - C x_pred)``, whose error obeys ``e+ = (I - L C) A e``.
For this 2-state model the gains that put its eigenvalues at z_y, z_d are
``L1 = 1 - z_y z_d`` and ``L2 = (1 - z_y)(1 - z_d) / b`` (:func:`observer_gains`),
with z = exp(-T / tau) from the time constants of :class:`OffsetFreeSettings`.
Detectability of the augmented pair (:func:`augmented_detectable`) is what
makes the constant disturbance observable; it holds for every axis here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ...model.mixer import inputs_from_rotor_speeds, mixing_matrix, net_rotor_speed
from ...model.params import QuadrotorParams
from ..._numba.jit import jit
from ...model.dynamics import derivative_kernel, plant_constants, rotate_to_earth
from ...model.disturbance_estimate import DisturbanceEstimate, observer_gains
from ...validation import bounded, one_of, validate


DISTURBANCE_SOURCES = ("auto", "observer", "estimator")


@dataclass(frozen=True)
class OffsetFreeSettings:
    """The offset-free cascade ``lpv-mpc-of`` (TOML ``[offset_free]``).

    Attributes
    ----------
    inner_period : float or None
        Attitude MPC sample time (s), 2 ms to 0.1 s; None: ``mpc.period``.
    horizon_time : float or None
        The MPC's horizon (s), rounded to whole prediction steps; None: ``[mpc]``'s horizon.
    prediction_period : float or None
        The MPC's prediction step (s), rounded to whole inner samples: at 500 Hz the MPC
        re-plans every 2 ms over ten 20 ms steps (``mpc.prediction_period``); None: the
        inner period.
    motor_model : bool
        Model the motor lag ``params.motor_time_constant`` in the attitude MPC's prediction
        (:mod:`quadmpc.controllers.lpv_mpc._actuator_mpc_kernel`); off: the paper's model.
    rotor_speeds : str
        Where the observer's known part and the MPC's spinning moments come from:
        ``measured`` (the rotor speeds the plant reports, as ESC telemetry gives them) or
        ``predicted`` (the motor model driven by the commands, for a vehicle that does not
        measure them; flown sample by sample).
    outer_period : float or None
        Position-loop sample time (s), a whole multiple of the inner period; None:
        ``position.period`` (the paper's 0.4 s). Default 0.02 s, the inner period: a loop
        held for 0.4 s cannot reject the paper's thrust noise, redrawn every 0.1 s, nor a
        lagging thrust (docs/controllers.md).
    poles_xy, poles_z : tuple of float
        Continuous-equivalent poles (1/s) of the position error; the gains place the
        sampled loop's eigenvalues at exp(p T) for the actual outer period
        (:func:`quadmpc.controllers.lpv_mpc.position.discrete_error_gains`). z acts through thrust
        directly, x and y through the attitude loop, hence the stiffer z poles.
    attitude_q, attitude_r, attitude_s : tuple of float
        The attitude MPC's weights Q (1/rad^2), R and S for this cascade, per sample of
        0.1 s (:func:`quadmpc.controllers.lpv_mpc.attitude_mpc.weight_matrices`); R weighs
        the change of the commanded angular acceleration, (rad/s^2)^-2, i.e.
        ``R_k / I_k^2`` on Delta u (the paper's Table 2 values stay with ``lpv-mpc``),
        times :func:`.lag_rule.applied_change_factor` when ``applied_change_weight``
        resolves on (the rule, :func:`.lag_rule.predicted_delay_weights`); solver and
        discretization come from ``[mpc]``.
    force_time_constant, moment_time_constant : float
        Time constants (s) of the disturbance estimates' error (observer eigenvalue
        exp(-T / tau)).
    vertical_force_time_constant : float or None
        The vertical force estimate's own time constant (s); None: ``force_time_constant``
        (``lag_rule`` shortens it with the vertical poles, :func:`.lag_rule.lag_aware`).
    state_time_constant : float
        Time constant (s) of the velocity / rate estimates' error.
    estimate_force, estimate_moment : bool
        Switch either compensation off (for ablations).
    disturbance_source : str
        ``auto``: the estimator's disturbance estimates when it makes them (the EKF),
        else this cascade's observer; ``observer``: always the observer; ``estimator``:
        always the estimator's (a flight without one is refused).
    max_closing_speed : float
        Largest speed (m/s) at which the outer loop closes a position error
        (:func:`quadmpc.controllers.lpv_mpc.position.closing_limited_error`); errors that ask for
        less, as in tracking, see the linear law unchanged.
    preview : bool
        Flatness preview (:mod:`quadmpc.controllers.lpv_mpc._preview_kernel`): the roll/pitch
        references at every horizon instant from the reference's acceleration there, the
        thrust vector limited by ``thrust_margin`` and ``max_tilt_deg`` (vertical first)
        instead of each angle by ``position.max_tilt_deg``; off: held over the horizon
        (``mpc.reference``), as before.
    thrust_margin : float
        Fraction of the rotors' largest total thrust the preview may ask for; the rest is
        left for the moments.
    max_tilt_deg : float
        Largest tilt (deg) the preview asks for; below it the tilt is limited by the thrust
        margin alone.
    large_angle_model : bool
        With ``motor_model``: the MPC's prediction maps the body angular accelerations to the
        Euler angles' through eq 3 at the current attitude, with eq 3's own drift
        (:data:`quadmpc.controllers.lpv_mpc._actuator_mpc_kernel.LARGE_ANGLE`), instead of
        axis by axis (exact at hover only).
    thrust_lead : bool or None
        With ``preview`` and ``motor_model``: U1 is led by the motor lag along the reference,
        ``m (c + tau c')`` (:func:`quadmpc.controllers.lpv_mpc._cascade_kernel.led_thrust`);
        None: when the motor lag is at least the outer period (:func:`.lag_rule.lag_aware`).
    lag_rule : bool
        With ``motor_model``: the vertical poles are slowed (both by one factor f) until the
        fastest is at most ``1 / (LAG_SEPARATION tau)``, the vertical force estimate's time
        constant multiplied by f^2, and the horizon is lengthened to at
        least ``HORIZON_LAGS tau`` (whole prediction steps), tau the motor time constant
        (:func:`.lag_rule.lag_aware`, docs/controllers.md); off: the poles and horizon as set.
    control_delay : float or None
        With ``motor_model``: the command delay (s) the attitude MPC looks ahead by: its
        references are moved that far along the horizon and, with ``delay_state``, its
        initial state is predicted over it before each solve
        (:func:`quadmpc.controllers.lpv_mpc._actuator_mpc_kernel.predicted_with_block`);
        None: the scenario's ``[faults] control_delay``; 0: none.
    delay_state : bool or None
        Predict the initial state over ``control_delay`` too; None: with slow motors
        (``tau >= outer period``, as ``thrust_lead``: with the Hummingbird's 5 ms motors the
        state prediction cost accuracy, docs/controllers.md).
    drag_model : bool or None
        The observer's known part carries the rotor drag of ``[params]``
        (:func:`drag_acceleration`), so it integrates only what that model misses and the
        force compensation follows the drag without the observer's lag; None: when the
        plant has rotor aerodynamics (``[plant] rotor_aero``).
    applied_change_weight : bool or None
        The attitude MPC's R scaled by ``(1 - a) / (1 + a)``, ``a = exp(-T / tau)``
        (:func:`.lag_rule.applied_change_factor`, T its prediction step, tau the motor time
        constant): R retuned by the energy of the applied moment's changes after one command
        step (:func:`.lag_rule.predicted_delay_weights`); None: when the plant's rotors lag
        (``[plant] motor_dynamics``) and ``motor_model``, ``delay_state`` and a
        ``control_delay`` > 0 hold (the gate, docs/controllers.md); true: always; false:
        never.
    """

    inner_period: float | None = bounded(0.02, ge=2e-3, le=0.1)
    horizon_time: float | None = bounded(0.2, gt=0.0, le=2.0)
    prediction_period: float | None = bounded(0.02, ge=1e-3, le=1.0)
    motor_model: bool = True
    rotor_speeds: str = "measured"
    outer_period: float | None = bounded(0.02, ge=1e-3, le=10.0)
    poles_xy: tuple[float, float] = bounded((-3.0, -4.5), ge=-100.0, lt=0.0)
    poles_z: tuple[float, float] = bounded((-8.0, -12.0), ge=-100.0, lt=0.0)
    attitude_q: tuple[float, float, float] = bounded((30.0, 30.0, 3.0), ge=0.0, le=1e9)
    attitude_r: tuple[float, float, float] = bounded((1e-5, 1e-5, 4e-5), gt=0.0, le=1e9)
    attitude_s: tuple[float, float, float] = bounded((60.0, 60.0, 6.0), ge=0.0, le=1e9)
    force_time_constant: float = bounded(0.3, ge=1e-3, le=1e4)
    vertical_force_time_constant: float | None = bounded(None, ge=1e-3, le=1e4)
    moment_time_constant: float = bounded(0.3, ge=1e-3, le=1e4)
    state_time_constant: float = bounded(0.05, ge=1e-3, le=1e4)
    estimate_force: bool = True
    estimate_moment: bool = True
    disturbance_source: str = "auto"
    max_closing_speed: float = bounded(2.0, gt=0.0, le=100.0)
    preview: bool = True
    thrust_margin: float = bounded(0.9, gt=0.0, le=1.0)
    max_tilt_deg: float = bounded(70.0, gt=0.0, lt=90.0)
    large_angle_model: bool = True
    thrust_lead: bool | None = None
    lag_rule: bool = True
    control_delay: float | None = bounded(None, ge=0.0, le=1.0)
    delay_state: bool | None = None
    drag_model: bool | None = None
    applied_change_weight: bool | None = None

    def __post_init__(self) -> None:
        one_of(self.disturbance_source, DISTURBANCE_SOURCES, "offset_free.disturbance_source")
        one_of(self.rotor_speeds, ("measured", "predicted"), "offset_free.rotor_speeds")
        validate(self, "offset_free")


def error_matrix(l1: float, l2: float, b: float) -> np.ndarray:
    """(I - L C) A of one axis: the observer's error dynamics, for checking its eigenvalues."""
    A = np.array([[1.0, b], [0.0, 1.0]])
    L = np.array([[l1], [l2]])
    C = np.array([[1.0, 0.0]])
    return (np.eye(2) - L @ C) @ A


def augmented_detectable(A: np.ndarray, Bd: np.ndarray, C: np.ndarray, Cd: np.ndarray) -> bool:
    """Pannocchia & Rawlings' condition: ``rank [[I - A, -Bd], [C, Cd]] = n + n_d``.

    With (A, C) detectable, this makes the augmented system with ``d+ = d`` detectable.
    """
    n, nd = A.shape[0], Bd.shape[1]
    M = np.block([[np.eye(n) - A, -Bd], [C, Cd]])
    return int(np.linalg.matrix_rank(M)) == n + nd


_Z3 = np.zeros(3)
_Z6 = np.zeros(6)


@jit
def measured_outputs(s, out):
    """[earth velocity (m/s), body rates (rad/s)]: what the observer measures of ``s``."""
    rotate_to_earth(s, s[0], s[1], s[2], out, 0)
    out[3], out[4], out[5] = s[3], s[4], s[5]


DRAG = 6
"""First index of the rotor-drag model in the observer's constants ``c`` (after
:func:`quadmpc.model.dynamics.plant_constants`' six): [k_d, k_z, k_h, c_Dx, c_Dy, c_Dz,
k_f] (:func:`drag_constants`); absent, the known part has no drag."""


def drag_constants(params: QuadrotorParams) -> np.ndarray:
    """The rotor-drag coefficients of ``params`` the observer's known part takes
    (:data:`DRAG`): rotor drag, inflow drag, translational lift, parasitic drag, thrust
    factor."""
    return np.array([params.rotor_drag, params.inflow_drag, params.translational_lift,
                     *params.parasitic_drag, params.thrust_factor])


@jit(inline=True)
def drag_acceleration(c, s, thrust, out):
    """Body-frame acceleration (m/s^2) of the rotor aerodynamics on ``s`` into ``out[0:3]``
    (added), the plant's lumped model (``[plant] rotor_aero``) in still air with every rotor
    at the speed that gives ``thrust`` (N) and the hubs at the centre of mass: rotor drag
    ``-sum(Omega) diag(k_d, k_d, k_z) V``, translational lift ``4 k_h (u^2 + v^2) e_z`` and
    parasitic drag ``-|V| diag(c_D) V``. Nothing when ``c`` has no drag model."""
    if c.shape[0] <= DRAG:
        return
    k_d, k_z, k_h = c[DRAG], c[DRAG + 1], c[DRAG + 2]
    u, v, w = s[0], s[1], s[2]
    spin = 2.0 * math.sqrt(max(thrust, 0.0) / c[DRAG + 6])  # sum of 4 equal rotor speeds
    speed = math.sqrt(u * u + v * v + w * w)
    out[0] -= (spin * k_d * u + speed * c[DRAG + 3] * u) / c[0]
    out[1] -= (spin * k_d * v + speed * c[DRAG + 4] * v) / c[0]
    out[2] += (-spin * k_z * w + 4.0 * k_h * (u * u + v * v) - speed * c[DRAG + 5] * w) / c[0]


@jit
def known_derivative(c, s, inputs, omega_net, out):
    """[earth acceleration (m/s^2), body angular acceleration (rad/s^2)] of eq 11
    without disturbance (with the rotor drag when ``c`` carries it,
    :func:`drag_acceleration`): d(RV)/dt = R (V' + w x V)."""
    d = np.empty(12)
    derivative_kernel(c, s, inputs, omega_net, _Z3, _Z6, _Z3, _Z3, d)
    drag_acceleration(c, s, inputs[0], d)
    u, v, w, p, q, r = s[0], s[1], s[2], s[3], s[4], s[5]
    rotate_to_earth(s, d[0] + q * w - r * v, d[1] + r * u - p * w, d[2] + p * v - q * u, out, 0)
    out[3], out[4], out[5] = d[3], d[4], d[5]


class ObserverArrays(NamedTuple):
    """A :class:`DisturbanceObserver`'s arrays, shared (advanced in place): the known part's
    model, the last measurement (12,), the output and disturbance estimates (6,), their gains
    (6,), the scale turning d into the output's rate, the mixer (4, 4), the sample time (s)."""

    constants: np.ndarray
    previous: np.ndarray
    y_hat: np.ndarray
    d_hat: np.ndarray
    l1: np.ndarray
    l2: np.ndarray
    scale: np.ndarray
    mixing: np.ndarray
    period: float


@jit(inline=True)
def observer_update(observer, state, inputs, omega_net):
    """One step of ``observer`` (:class:`ObserverArrays`) in place after the measurement
    ``state`` (12,) of a sample flown with ``inputs`` (4,) at ``omega_net`` (rad/s).

    With a drag model in the constants the known part carries the drag and the observer
    integrates only what the model misses; ``d_hat``'s force stays the *whole* disturbance
    (the modelled drag at ``state`` plus that residual), so its users cancel both."""
    c, previous, y_hat, d_hat, l1, l2, scale, _, period = observer
    k0, k1, y = np.empty(6), np.empty(6), np.empty(6)
    known_derivative(c, previous, inputs, omega_net, k0)
    known_derivative(c, state, inputs, omega_net, k1)
    measured_outputs(state, y)
    drag_then, drag_now = np.zeros(3), np.zeros(3)
    if c.shape[0] > DRAG:
        modelled_drag(c, previous, inputs[0], drag_then)
        modelled_drag(c, state, inputs[0], drag_now)
    for i in range(6):
        residual = d_hat[i] - (drag_then[i] if i < 3 else 0.0)
        predicted = y_hat[i] + period * (0.5 * (k0[i] + k1[i]) + scale[i] * residual)
        err = y[i] - predicted
        y_hat[i] = predicted + l1[i] * err
        d_hat[i] = residual + l2[i] * err + (drag_now[i] if i < 3 else 0.0)


@jit(inline=True)
def modelled_drag(c, s, thrust, out):
    """The modelled drag (:func:`drag_acceleration`) at ``s`` in the earth frame (m/s^2)."""
    body = np.zeros(3)
    drag_acceleration(c, s, thrust, body)
    rotate_to_earth(s, body[0], body[1], body[2], out, 0)


class DisturbanceObserver:
    """Estimates the force and moment disturbances from the measured state and applied inputs."""

    def __init__(self, params: QuadrotorParams, settings: OffsetFreeSettings, period: float,
                 drag: bool = False):
        """``drag``: the known part carries the rotor drag of ``params``
        (:func:`drag_acceleration`)."""
        self.params, self.period = params, period
        self._constants = plant_constants(params)
        if drag:
            self._constants = np.concatenate([self._constants, drag_constants(params)])
        z_y = math.exp(-period / settings.state_time_constant)
        inertia = np.array(params.inertia)
        self._scale = np.concatenate([np.ones(3), 1.0 / inertia])
        z_d = np.repeat([math.exp(-period / settings.force_time_constant),
                         math.exp(-period / settings.moment_time_constant)], 3)
        vertical = settings.vertical_force_time_constant
        if vertical is not None:
            z_d[2] = math.exp(-period / vertical)
        gains = [observer_gains(z_y, z, period * sc) for z, sc in zip(z_d, self._scale)]
        self._l1 = np.array([g[0] for g in gains])
        on = np.repeat([settings.estimate_force, settings.estimate_moment], 3)
        self._l2 = np.where(on, [g[1] for g in gains], 0.0)
        self._mixing = np.array(mixing_matrix(params))
        self.reset(None)

    def reset(self, state: np.ndarray | None) -> None:
        """Start a new flight: no disturbance believed, outputs taken from the first measurement."""
        self._previous = None if state is None else np.array(state, float)
        self._y_hat = np.zeros(6)
        self._d_hat = np.zeros(6)
        if state is not None:
            measured_outputs(self._previous, self._y_hat)
        self.estimate = DisturbanceEstimate(np.zeros(3), np.zeros(3))

    def update(self, state: np.ndarray, rotor_speeds: np.ndarray) -> DisturbanceEstimate:
        """Fold in the measurement ``state`` taken after a sample flown at ``rotor_speeds``."""
        state = np.asarray(state, float)
        if self._previous is None:
            self.reset(state)
            return self.estimate
        observer_update(self._arrays(), state, inputs_from_rotor_speeds(self.params, rotor_speeds),
                        net_rotor_speed(rotor_speeds))
        self._previous = state.copy()
        self.estimate = DisturbanceEstimate(self._d_hat[:3].copy(), self._d_hat[3:].copy())
        return self.estimate

    def kernel_arguments(self) -> ObserverArrays:
        """The observer's arrays for :func:`quadmpc.simulation._flight_kernel.observe`, which
        updates them in place (:meth:`absorb` then refreshes the estimate)."""
        if self._previous is None:
            self._previous = np.zeros(12)
        return self._arrays()

    def _arrays(self) -> ObserverArrays:
        return ObserverArrays(self._constants, self._previous, self._y_hat, self._d_hat,
                              self._l1, self._l2, self._scale, self._mixing, self.period)

    def absorb(self) -> None:
        """Take up a compiled flight's updates of the arrays :meth:`kernel_arguments` gave."""
        self.estimate = DisturbanceEstimate(self._d_hat[:3].copy(), self._d_hat[3:].copy())
