"""``lpv-mpc-of``'s Delta-u weight on the applied moment when the control delay is predicted
(:func:`quadmpc.controllers.lpv_mpc.lag_rule.predicted_delay_weights`, docs/controllers.md,
item 6)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from quadmpc.controllers.lpv_mpc.cascade import OffsetFreeCascade
from quadmpc.controllers.lpv_mpc.disturbance_observer import OffsetFreeSettings
from quadmpc.controllers.lpv_mpc.lag_rule import applied_change_factor
from quadmpc.controllers.registry import make_controller
from quadmpc.environment.faults import FaultSettings
from quadmpc.model.params import preset
from quadmpc.scenarios import load_scenario, simulate

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.parametrize("tau, step", [(0.072, 0.02), (0.005, 0.02), (0.03, 0.01)])
def test_the_factor_is_the_energy_of_the_applied_changes_of_a_command_step(tau, step):
    """A unit command step through the sampled first-order lag: the squares of the applied
    moment's per-step changes sum to the factor (and the changes to the step)."""
    a = math.exp(-step / tau)
    applied = 1.0 - a ** np.arange(0, 2000)  # the applied moment at each step after it
    changes = np.diff(np.concatenate([[0.0], applied]))
    assert changes.sum() == pytest.approx(1.0)
    assert applied_change_factor(tau, step) == pytest.approx(np.sum(changes**2), rel=1e-12)
    assert applied_change_factor(0.0, step) == 1.0  # no lag: the commanded change is applied


def _mpc_r(vehicle: str, delay: float, motors: bool = True, **settings) -> np.ndarray:
    params = preset(vehicle)
    cascade = OffsetFreeCascade(params, settings=replace(OffsetFreeSettings(), **settings),
                                control_delay=delay, motor_dynamics=motors)
    inertia = np.array([params.ixx, params.iyy, params.izz])
    return np.asarray(cascade.mpc_settings.r) * inertia**2  # back to per angular acceleration


def test_the_weight_moves_only_when_the_state_is_predicted_over_a_delay():
    """Crazyflie (72 ms, the state predicted) with a delay: R times the factor at its 20 ms
    step; without the delay, with ``delay_state = false``, on a plant whose rotors do not
    lag (``[plant] motor_dynamics = false``, as the registry tells the cascade) or on the
    Hummingbird (5 ms: not predicted) R as set, so the paper-speed Hummingbird and every
    flight without a delay fly as before."""
    r = np.array(OffsetFreeSettings().attitude_r)
    np.testing.assert_allclose(_mpc_r("crazyflie", 0.02),
                               r * applied_change_factor(0.072, 0.02), rtol=1e-12)
    np.testing.assert_allclose(_mpc_r("crazyflie", 0.01),
                               r * applied_change_factor(0.072, 0.02), rtol=1e-12)
    for vehicle, delay, extra in (("crazyflie", 0.0, {}), ("crazyflie", 0.02,
                                                            {"delay_state": False}),
                                  ("hummingbird", 0.02, {}),
                                  ("crazyflie", 0.02, {"motors": False})):
        np.testing.assert_allclose(_mpc_r(vehicle, delay, **extra), r, rtol=1e-12)
    factor = r * applied_change_factor(0.072, 0.02)
    np.testing.assert_allclose(_mpc_r("crazyflie", 0.0, applied_change_weight=True), factor,
                               rtol=1e-12)  # forced on: also without a delay
    np.testing.assert_allclose(_mpc_r("crazyflie", 0.02, applied_change_weight=False), r,
                               rtol=1e-12)
    params = preset("crazyflie")  # the Python default is [plant]'s: rotors that do not lag
    assert OffsetFreeCascade(params, control_delay=0.02).mpc_settings.r == \
        OffsetFreeCascade(params, control_delay=0.02, motor_dynamics=False).mpc_settings.r
    real = load_scenario(EXAMPLES / "crazyflie-real.toml").with_(
        controller="lpv-mpc-of", faults=FaultSettings(control_delay=0.01))
    ideal = real.with_(plant=replace(real.plant, motor_dynamics=False))
    r_real, r_ideal = (np.asarray(make_controller(s).mpc_settings.r) for s in (real, ideal))
    np.testing.assert_allclose(r_real, r_ideal * applied_change_factor(0.072, 0.02),
                               rtol=1e-12)  # the scenario's plant reaches the cascade


def test_the_applied_weight_catches_the_weak_rotor_sooner():
    """The real-vehicle sweep's hardest Crazyflie cell (examples/real-vehicle-crazyflie.toml:
    rotor 1 at 85 %, model errors, state noise, 20 ms), its first second, where the whole
    flight's RMSE is made: the scaled weight (the default) holds the position closer than the
    same flight with ``applied_change_weight = false`` (R as set; measured over 40 s, seeds
    0-9: mean 3-D RMSE 0.0158 against 0.0294 m)."""
    faults = FaultSettings(rotor_efficiency=(0.85, 1.0, 1.0, 1.0), mass_error_pct=10.0,
                           inertia_error_pct=15.0, thrust_factor_error_pct=-5.0,
                           state_noise=(0.002, 0.005, 0.002, 0.01), control_delay=0.02)
    s = load_scenario(EXAMPLES / "crazyflie-real.toml").with_(
        controller="lpv-mpc-of", duration=1.0, faults=faults)
    commanded = s.with_(offset_free=replace(s.offset_free, applied_change_weight=False))
    p = s.model_params
    inertia = np.array([p.ixx, p.iyy, p.izz])
    factor = applied_change_factor(p.motor_time_constant, 0.02)
    flown = make_controller(s).mpc_settings.r  # what the default flies: R f / I^2
    np.testing.assert_allclose(flown, np.asarray(s.offset_free.attitude_r) * factor
                               / inertia**2, rtol=1e-12)
    applied, old = simulate(s, seed=0), simulate(commanded, seed=0)
    assert applied.status == "ok" and old.status == "ok"
    err = {k: math.hypot(*(r.rmse()[a] for a in "xyz")) for k, r in (("new", applied),
                                                                       ("old", old))}
    assert err["new"] < 0.75 * err["old"]
