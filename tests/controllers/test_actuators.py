"""Real actuators: the motor lag in the models of lpv-mpc-of and the LQR (issue 19).

Each tracker but the paper's flies both presets with motor dynamics on at the preset's own
lag (the Crazyflie's 72 ms among them); the lag model is what makes the difference (with it
off the same flights fail); the rotor limits hold where narrowed limits make them bind (the
compiled lag model against its readable twin: tests/test_twins.py).
"""

from dataclasses import replace

import numpy as np
import pytest

from quadmpc import builtin, simulate
from quadmpc.controllers.lpv_mpc._actuator_mpc_kernel import lag_qp_data
from quadmpc.controllers.lpv_mpc.actuator_mpc import lag_model_matrices
from quadmpc.model.linearization import discretize
from quadmpc.model.mixer import inverse_mixing_matrix
from quadmpc.model.params import RPM_TO_RAD_S, preset
from quadmpc.model.dynamics import plant_constants
from quadmpc.plants import PlantSettings

RNG = np.random.default_rng(7)


def real_vehicle(name, vehicle, controller, duration=20.0, **faults):
    """``name`` flown by ``controller`` on ``vehicle`` with its motors' own lag."""
    s = builtin(name)
    return replace(s, params=preset(vehicle), plant=PlantSettings(motor_dynamics=True),
                   controller=controller, duration=duration,
                   faults=replace(s.faults, **faults))


CASES = [(vehicle, controller, name)
         for vehicle, names in (("hummingbird", ("circle", "helix", "circle-disturbed",
                                                 "helix-disturbed")),
                                ("crazyflie", ("circle", "helix")))
         for controller in ("lpv-mpc-of", "lqr", "lqr-i", "se3") for name in names]


TRACKING_BOUND = {  # (controller, disturbed): m, the worst axis's RMSE after 5 s
    ("lpv-mpc-of", False): 1.2e-6, ("lpv-mpc-of", True): 5e-3,
    ("lqr", False): 2e-4, ("lqr", True): 0.035,
    ("lqr-i", False): 1.7e-4, ("lqr-i", True): 7.5e-3,
    ("se3", False): 5.6e-4, ("se3", True): 0.05,
}
"""3x the largest measured over the vehicles and paths (2026-12-24, this module's CASES:
lpv-mpc-of 4.0e-7 / 1.6e-3 disturbed, lqr 6.5e-5 / 1.1e-2, lqr-i 5.4e-5 / 2.4e-3, se3
1.8e-4 / 3.8e-2, where 3x would pass 5 cm: kept at 5 cm, 1.3x). One bound for every
tracker would hide a change of lpv-mpc-of 10^5 times its error."""


@pytest.mark.slow
@pytest.mark.parametrize("vehicle,controller,name", CASES)
def test_every_tracker_but_the_papers_flies_its_preset_motor_lag(vehicle, controller, name):
    result = simulate(real_vehicle(name, vehicle, controller))
    assert result.status == "ok", result.reason
    worst = max(result.rmse(5.0)[axis] for axis in "xyz")
    bound = TRACKING_BOUND[controller, name.endswith("-disturbed")]
    assert worst < bound, (vehicle, controller, name, result.rmse(5.0))


@pytest.mark.slow
@pytest.mark.parametrize("controller,switch", [("lpv-mpc-of", "offset_free"), ("lqr-i", "lqr")])
def test_without_the_lag_model_the_crazyflie_flips(controller, switch):
    """The negative control: the same tracker, rates and tuning, the lag left out."""
    s = real_vehicle("circle", "crazyflie", controller, duration=10.0)
    blind = replace(s, **{switch: replace(getattr(s, switch), motor_model=False)})
    assert simulate(s).status == "ok"
    assert simulate(blind).status == "failed"


@pytest.mark.slow
@pytest.mark.parametrize("vehicle", ["hummingbird", "crazyflie"])
def test_lpv_mpc_of_flies_a_20_ms_delay_at_its_presets_lag(vehicle):
    result = simulate(real_vehicle("circle", vehicle, "lpv-mpc-of", control_delay=0.02))
    assert result.status == "ok"
    assert max(result.rmse(10.0)[axis] for axis in "xyz") < 0.01


def test_condensed_cost_predicts_what_the_model_flies():
    """H, f of the compiled step against a brute-force rollout of the discrete model: the
    cost of any plan is 0.5 dU'H dU + f'dU + const, and f is the cost's gradient at 0."""
    p = preset("hummingbird")
    c, horizon, period, tau = plant_constants(p), 6, 0.02, 0.05
    x, moments = RNG.normal(size=6) * 0.1, RNG.normal(size=3) * 0.01
    u_prev, d = RNG.normal(size=3) * 0.01, RNG.normal(size=3) * 1e-3
    refs = RNG.normal(size=3 * horizon) * 0.1
    w_y, w_u = RNG.uniform(1, 10, 3 * horizon), RNG.uniform(1, 10, 3 * horizon)
    minv = np.eye(4)
    H, f, _, _ = lag_qp_data(c, x, moments, u_prev, d, 100.0, p.weight, refs, w_y, w_u,
                             period, tau, horizon, minv, 0.01)
    A, G = lag_model_matrices(p, x[1], x[3], 100.0, tau)
    Phi, Gamma = discretize(A, G, period)

    def cost(plan):
        inertia = np.array([p.ixx, p.iyy, p.izz])
        z, u, total = np.concatenate([x, moments / inertia]), u_prev.copy(), 0.0
        for i in range(horizon):
            u = u + plan[3 * i:3 * i + 3]
            z = Phi @ z + Gamma[:, :3] @ u + Gamma[:, 3:] @ d
            e = z[[0, 2, 4]] - refs[3 * i:3 * i + 3]
            total += 0.5 * (e * w_y[3 * i:3 * i + 3]) @ e
            total += 0.5 * (plan[3 * i:3 * i + 3] * w_u[3 * i:3 * i + 3]) @ plan[3 * i:3 * i + 3]
        return total

    zero = cost(np.zeros(3 * horizon))
    for _ in range(3):
        plan = RNG.normal(size=3 * horizon) * 0.01
        np.testing.assert_allclose(cost(plan) - zero, 0.5 * plan @ H @ plan + f @ plan,
                                   rtol=1e-9)


def test_rotor_limits_hold_where_narrowed_limits_bind():
    """A Hummingbird whose rotors may spin only within 10 % of hover, its motors lagging 50 ms,
    on the disturbed circle: the commands reach the narrowed limits (they bind) and neither
    commands nor the lagging rotors leave them."""
    s = real_vehicle("circle-disturbed", "hummingbird", "lpv-mpc-of", duration=10.0)
    s = replace(s, params=replace(s.params, motor_time_constant=0.05))
    hover = s.params.hover_rotor_speed
    hover_rpm = hover / RPM_TO_RAD_S
    narrow = replace(s.params, rotor_min_rpm=0.9 * hover_rpm, rotor_max_rpm=1.1 * hover_rpm)
    result = simulate(replace(s, params=narrow))
    df = result.to_dataframe()
    commanded = df[[f"rotor{i}_rpm" for i in range(1, 5)]].to_numpy() * RPM_TO_RAD_S
    applied = df[[f"U{i}_applied" for i in range(1, 5)]].to_numpy()
    spinning = np.sqrt(applied[1:] @ inverse_mixing_matrix(narrow).T)  # what the rotors gave
    tolerance = 1e-6 * hover
    assert result.status == "ok"
    assert commanded.max() >= narrow.rotor_max - 1e-3 * hover  # the limits bind
    assert commanded.max() <= narrow.rotor_max + tolerance
    assert commanded.min() >= narrow.rotor_min - tolerance
    assert spinning.max() <= narrow.rotor_max + tolerance
    assert spinning.min() >= narrow.rotor_min - tolerance


@pytest.mark.slow
def test_predicted_rotor_speeds_are_the_spinning_ones_when_the_model_is_right():
    """With the plant's motors exactly the model's, the rotor speeds the cascade predicts
    from its commands are those the rotors spin: the flight is the measured one; with a weak
    rotor (the model now wrong) it still flies, the observer taking up the difference."""
    s = real_vehicle("circle", "crazyflie", "lpv-mpc-of", duration=10.0)
    measured = simulate(s)
    blind = replace(s, offset_free=replace(s.offset_free, rotor_speeds="predicted"))
    predicted = simulate(blind)
    assert measured.status == predicted.status == "ok"
    np.testing.assert_allclose(predicted.log.state, measured.log.state, atol=1e-6)
    weak = simulate(replace(blind, faults=replace(blind.faults,
                                                  rotor_efficiency=(0.8, 1.0, 1.0, 1.0))))
    assert weak.status == "ok" and max(weak.rmse(5.0)[a] for a in "xyz") < 0.01


@pytest.mark.slow
@pytest.mark.parametrize("inner,outer", [(0.002, 0.01), (0.01, 0.01), (0.1, 0.1)])
@pytest.mark.parametrize("vehicle", ["hummingbird", "crazyflie"])
def test_lpv_mpc_of_flies_every_rate_from_2_ms_to_0_1_s(vehicle, inner, outer):
    """The same tuning at 500, 100 and 10 Hz: the prediction step stays 20 ms (at 0.1 s it is
    the inner period), so the horizon stays 0.2 s and the weights mean the same."""
    s = real_vehicle("circle", vehicle, "lpv-mpc-of", duration=6.0)
    s = replace(s, offset_free=replace(s.offset_free, inner_period=inner, outer_period=outer),
                plant_step=min(s.plant_step, inner))
    result = simulate(s)
    assert result.status == "ok"
    assert max(result.rmse(3.0)[axis] for axis in "xyz") < 0.01


def test_the_prediction_step_is_whole_samples_and_sets_the_horizon():
    from quadmpc.controllers.lpv_mpc.attitude_mpc import MpcSettings
    from quadmpc.validation import ConfigError

    mpc = MpcSettings(period=0.002, prediction_period=0.02, horizon_time=0.2)
    assert (mpc.stride, mpc.horizon, mpc.model_period) == (10, 10, 0.02)
    with pytest.raises(ConfigError, match="mpc.prediction_period"):
        MpcSettings(period=0.02, prediction_period=0.03)
    with pytest.raises(ConfigError, match="mpc.horizon_time"):
        MpcSettings(period=0.002, horizon_time=0.2)  # 100 steps
