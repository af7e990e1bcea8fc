"""The motor-lag rule of ``lpv-mpc-of`` (``[offset_free] lag_rule``, docs/controllers.md):
its vertical poles, vertical force estimate, horizon, thrust lead and delay prediction
derived from the vehicle's motor time constant, and the attitude MPC's Delta-u weight on the
moment the rotors apply when the delay is predicted (SPEC section 13)."""

from __future__ import annotations

import math
from dataclasses import replace

from ...model.params import QuadrotorParams
from .disturbance_observer import OffsetFreeSettings


LAG_SEPARATION = 2.0
"""The vertical loop's fastest pole is at most 1 / (this x the motor time constant): half
the motors' corner frequency."""
HORIZON_LAGS = 5.0
"""The attitude MPC's horizon spans at least this many motor time constants."""


def lag_aware(settings: OffsetFreeSettings, params: QuadrotorParams,
              outer_period: float) -> OffsetFreeSettings:
    """``settings`` with the motor-lag rule applied (``lag_rule``, ``thrust_lead = None``).

    U1 reaches the thrust through the rotors' first-order lag ``tau``, so the vertical
    loop is a double integrator behind a pole at ``-1/tau``: its own poles must sit well
    inside that one or the loop rings at about the motors' corner (docs/controllers.md). So
    the vertical poles are slowed (both by one factor, their ratio kept) until the fastest
    is at most ``1 / (LAG_SEPARATION tau)``, and the vertical force estimate's time constant
    is shortened by the square of that factor (the poles' product, the loop's stiffness, falls
    by it: a disturbance changing at a rate d' leaves an error ``tau_o d' / (p1 p2)`` behind
    the observer, which is kept); the horizon spans at least ``HORIZON_LAGS tau``
    (rounded up to whole prediction steps: the lag's step response is within 1 % there, so
    the MPC sees every command it plans take effect); and U1 is led by the lag when the lag
    is not small against the outer period (``tau >= outer_period``: the thrust then arrives
    a whole outer sample late or more), and then only is the attitude MPC's initial state
    predicted over the control delay (``delay_state = None``). A vehicle with fast motors (the
    Hummingbird's 5 ms against the defaults' -12 rad/s and 0.2 s) keeps every setting as it
    is.
    """
    tau = params.motor_time_constant
    lead = settings.thrust_lead
    slow = settings.motor_model and tau >= outer_period - 1e-12
    out = replace(settings, thrust_lead=bool(slow if lead is None else lead),
                  delay_state=bool(slow if settings.delay_state is None
                                   else settings.delay_state))
    if not (settings.lag_rule and settings.motor_model):
        return out
    fastest = max(abs(p) for p in settings.poles_z)
    cap = 1.0 / (LAG_SEPARATION * tau)
    if fastest > cap * (1.0 + 1e-9):  # the tolerance: applied again, the rule changes nothing
        slower = cap / fastest
        # the stiffness k1 = p1 p2 falls by slower^2; a disturbance's rate d' leaves the
        # error tau_o d' / k1 behind the observer: speeding the observer by slower^2 keeps it
        vertical = settings.vertical_force_time_constant or settings.force_time_constant
        # not below the setting's own bound (a force_time_constant under ~3 ms would fall under)
        out = replace(out, poles_z=tuple(p * slower for p in settings.poles_z),
                      vertical_force_time_constant=max(vertical * slower**2, 1e-3))
    if settings.horizon_time is not None:
        step = settings.prediction_period or settings.inner_period or 0.0
        needed = HORIZON_LAGS * tau
        if step > 0.0:
            needed = step * math.ceil(needed / step - 1e-9)
        if needed > settings.horizon_time:
            out = replace(out, horizon_time=needed)
    return out


def applied_change_factor(tau: float, step: float) -> float:
    """``(1 - a) / (1 + a)``, ``a = exp(-step / tau)``: the energy of the per-step changes of
    the moment a first-order lag ``tau`` (s) applies after one step of its command, per unit
    of the command's step squared (``step``: the MPC's prediction step, s). 1 without a lag.

    A command step ``du`` reaches the rotors as the changes ``du (1 - a) a^j``, j = 0, 1, ...
    (their sum is ``du``); their squares sum to ``du^2 (1 - a) / (1 + a)``. This is not the
    weight a penalty R on the applied moment's change puts on the horizon's commanded moves:
    that is the Toeplitz matrix ``R (1 - a) / (1 + a) a^|i-j|`` over the moves i, j (for 18
    steps, tau = 72 ms, T = 20 ms: 0.80 R on equal moves, 0.023 R on alternating ones, its
    diagonal 0.138 R on both). The factor is that matrix's diagonal alone: a retune of R by a
    single step's energy, not R moved onto the applied moment.
    """
    if tau <= 0.0 or step <= 0.0:
        return 1.0
    a = math.exp(-step / tau)
    return (1.0 - a) / (1.0 + a)


def predicted_delay_weights(settings: OffsetFreeSettings, params: QuadrotorParams,
                            step: float, delay: float,
                            lagging_rotors: bool = False) -> tuple[float, float, float]:
    """The attitude MPC's Delta-u weights (``attitude_r``), times
    :func:`applied_change_factor` when ``settings.applied_change_weight`` is true or, None,
    when the gate holds: the plant's rotors lag (``lagging_rotors``, ``[plant]
    motor_dynamics``), the MPC models the lag (``motor_model``) and its initial state is
    predicted over a control delay (``delay_state`` resolved, ``delay`` > 0 s); else as set.

    The gate makes the weight a step at ``delay`` > 0: R falls by the factor (7.2 x for the
    Crazyflie) from any delay on. Without the prediction the MPC plans each command one
    delay early and asks again every sample for the correction its commands in flight
    already carry; the defaults' R was chosen with that extra gain, and the retuned R is
    what measured better with the prediction (docs/controllers.md, item 6). On a plant
    without the lag the model assumes it failed the Crazyflie's ideal figure-8 cells.
    """
    on = settings.applied_change_weight
    if on is None:
        on = (lagging_rotors and settings.motor_model and bool(settings.delay_state)
              and delay > 0.0)
    if not on:
        return tuple(settings.attitude_r)
    factor = applied_change_factor(params.motor_time_constant, step)
    return tuple(float(r) * factor for r in settings.attitude_r)
