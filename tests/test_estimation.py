"""Issue 10: sensors and the EKF in the loop (consistency, accuracy, biases, zero noise)."""

import math

import numpy as np
import pytest
from scipy.stats import chi2, ttest_1samp

from quadmpc.environment.paper_disturbance import DisturbanceSettings
from quadmpc.estimation import DisturbanceEstimator, EstimatorSettings
from quadmpc.estimation.ekf import Ekf
from quadmpc.controllers.lpv_mpc.disturbance_observer import OffsetFreeSettings
from quadmpc.controllers.registry import make_controller
from quadmpc.scenarios import builtin, scenario_from_table, simulate
from quadmpc.estimation.sensors import SensorSettings
from quadmpc.validation import ConfigError

EKF = EstimatorSettings(kind="ekf")


def _attitude_error(log):
    e = log.estimate[:, 9:12] - log.state[:, 9:12]
    return (e + math.pi) % (2.0 * math.pi) - math.pi


def test_nees_is_consistent_over_50_seeds():
    """At t = 25 s the sum of the 50 flights' NEES is chi-square with 50 x 15 degrees of
    freedom if the filter is consistent: its mean must lie in the two-sided 95 % bounds."""
    scenario = builtin("circle-disturbed").with_(controller="lqr-i", estimator=EKF,
                                                 duration=25.5)
    k = 250
    nees = [simulate(scenario, seed=seed).log.nees[k] for seed in range(50)]
    dof = 15 * 50
    low, high = chi2.ppf(0.025, dof) / 50, chi2.ppf(0.975, dof) / 50
    assert low <= np.mean(nees) <= high, (low, np.mean(nees), high)


def test_accuracy_on_the_disturbed_circle_and_feedback_quality():
    truth = simulate(builtin("circle-disturbed").with_(controller="lpv-mpc-of"), seed=0)
    ekf = simulate(builtin("circle-disturbed").with_(controller="lpv-mpc-of", estimator=EKF),
                   seed=0)
    raw = simulate(builtin("circle-disturbed").with_(
        controller="lpv-mpc-of", estimator=EstimatorSettings(kind="raw")), seed=0)
    log = ekf.log
    position = np.sqrt(np.mean((log.estimate[:, 6:9] - log.state[:, 6:9]) ** 2))
    attitude = math.degrees(np.sqrt(np.mean(_attitude_error(log) ** 2)))
    assert position <= 3e-3 and attitude <= 0.3
    norm = lambda r: math.sqrt(sum(r.rmse()[a] ** 2 for a in "xyz"))  # noqa: E731
    assert ekf.status == "ok" and norm(ekf) <= 2.0 * norm(truth)
    assert raw.status == "failed" or norm(raw) > norm(ekf)


ZERO_NOISE = SensorSettings(gyro_noise_density=0.0, accel_noise_density=0.0,
                            gyro_bias_walk=0.0, accel_bias_walk=0.0, gyro_bias_sigma=0.0,
                            accel_bias_sigma=0.0, pose_position_sigma=0.0,
                            pose_attitude_sigma=0.0)
CONSTANT = DisturbanceSettings(enabled=True, force_earth=(0.1, -0.08, 0.05),
                               moment_body=(1e-3, -1e-3, 5e-4), noise_sigma=(0.0, 0.0, 0.0, 0.0))


def test_zero_noise_reproduces_the_true_state():
    zero = ZERO_NOISE
    log = simulate(builtin("circle-disturbed").with_(controller="lqr-i", sensors=zero,
                                                     estimator=EKF, duration=20.0)).log
    error = log.estimate - log.state
    error[:, 9:12] = _attitude_error(log)
    assert np.abs(error[log.t >= 1.0]).max() <= 1e-6


def test_a_constant_gyro_bias_is_found_within_10_percent_in_20_s():
    biased = SensorSettings(gyro_bias=(0.02, 0.0, 0.0), gyro_bias_sigma=0.0, gyro_bias_walk=0.0)
    log = simulate(builtin("circle").with_(
        controller="lqr-i", sensors=biased, duration=20.0,
        estimator=EstimatorSettings(kind="ekf", gyro_bias_sigma=0.03))).log
    assert log.bias_estimate[-1, 0] == pytest.approx(0.02, rel=0.10)


def test_latency_is_fused_at_the_time_of_measurement():
    late = SensorSettings(pose_latency=0.03)
    result = simulate(builtin("circle-disturbed").with_(controller="lqr-i", sensors=late,
                                                        estimator=EKF, duration=30.0))
    assert result.status == "ok"
    assert 10.0 < np.nanmean(result.log.nees) < 20.0  # 15 if consistent: roughly so


def test_every_controller_flies_on_the_estimate():
    from quadmpc.controllers.registry import CONTROLLERS

    for name in CONTROLLERS:
        result = simulate(builtin("circle").with_(controller=name, estimator=EKF,
                                                  duration=30.0))
        assert result.status == "ok", (name, result.reason)
        assert max(result.rmse(10.0)[a] for a in "xyz") < 0.02


class HoldFirst:
    """A user's estimator: reports the first state forever (the example of docs/estimation.md
    does better; this one checks only that any object with the interface flies)."""

    name = "hold"

    def reset(self, state, sensors):
        self.state = np.array(state, float)

    def step(self, imu, poses):
        return self.state


def test_a_users_estimator_flies_from_python():
    result = simulate(builtin("hover").with_(duration=2.0), estimator=HoldFirst())
    assert np.all(result.log.estimate == result.log.estimate[0])


@pytest.mark.parametrize("table,field", [
    ({"sensors": {"imu_rate": 105.0, "pose_rate": 35.0}, "estimator": {"kind": "ekf"}},
     "sensors.imu_rate"),
    ({"sensors": {"pose_rate": 70.0}, "estimator": {"kind": "ekf"}}, "sensors.pose_rate"),
    ({"sensors": {"gyro_noise_density": -1e-4}}, "sensors.gyro_noise_density"),
    ({"sensors": {"pose_latency": 0.0031}}, "sensors.pose_latency"),
    ({"duration": 5.0, "sensors": {"pose_latency": 6.0}, "estimator": {"kind": "ekf"}},
     "sensors.pose_latency"),
    ({"estimator": {"kind": "ukf"}}, "estimator.kind"),
])
def test_bad_sensor_settings_name_the_field(table, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        scenario_from_table(table)


def test_a_plant_that_cannot_record_is_flown_one_imu_period_at_a_time():
    from quadmpc.plants import PlantSettings

    scenario = builtin("circle").with_(controller="lqr-i", estimator=EKF, duration=5.0)
    recorded = simulate(scenario)
    chunked = simulate(scenario.with_(plant=PlantSettings(motor_dynamics=True)))
    assert chunked.status == "ok" and 5.0 < np.nanmean(chunked.log.nees) < 40.0
    # the same sensors, a slightly different plant (motor lag): close, not equal
    difference = np.abs(chunked.log.state[:, 6:9] - recorded.log.state[:, 6:9]).max()
    assert 0 < difference < 0.01


def _disturbance_error(seed: int, sensors: SensorSettings) -> np.ndarray:
    """[force (N, earth), moment (N m, body)] error of the EKF's estimate after a 20 s
    circle under a constant disturbance (the controller does not use it)."""
    scenario = builtin("circle").with_(controller="lqr-i", disturbance=CONSTANT,
                                       duration=20.0, estimator=EKF, sensors=sensors)
    ekf = Ekf(EKF)
    assert isinstance(ekf, DisturbanceEstimator)
    simulate(scenario, estimator=ekf, seed=seed)
    d = ekf.disturbance
    return np.concatenate([scenario.params.mass * d.acceleration - CONSTANT.force_earth,
                           d.moment - CONSTANT.moment_body])


def test_the_ekf_estimates_the_disturbances_exactly_without_noise():
    error = _disturbance_error(0, ZERO_NOISE)
    assert np.abs(error[:3]).max() <= 1e-7 * 0.1 and np.abs(error[3:]).max() <= 1e-7 * 1e-3


def test_the_ekf_estimates_the_disturbances_without_bias_over_20_seeds():
    """With the default sensors the estimate errors of 20 flights must have zero mean (a
    t-test per channel at 1 %, Bonferroni over the six) and an RMS within 5 % of the size
    of the force and of the moment."""
    errors = np.array([_disturbance_error(seed, SensorSettings()) for seed in range(20)])
    assert np.all(ttest_1samp(errors, 0.0).pvalue > 0.01 / 6)
    rms = np.sqrt(np.mean(errors ** 2, axis=0))
    assert np.linalg.norm(rms[:3]) <= 0.05 * np.linalg.norm(CONSTANT.force_earth)
    assert np.linalg.norm(rms[3:]) <= 0.05 * np.linalg.norm(CONSTANT.moment_body)


def test_the_offset_free_cascade_takes_its_disturbances_from_the_ekf():
    """One estimator, not two: the cascade's own observer never runs, the EKF's estimate is
    what it compensates, and no steady offset is left (mean error over 10 s, noisy sensors)."""
    scenario = builtin("hover").with_(controller="lpv-mpc-of", disturbance=CONSTANT,
                                      duration=40.0, estimator=EKF)
    controller, ekf = make_controller(scenario), Ekf(EKF)
    log = simulate(scenario, controller=controller, estimator=ekf).log
    assert np.all(controller.observer._d_hat == 0.0)
    late = log.t >= 30.0
    compensated = np.mean(log.disturbance_estimate[late], axis=0)
    assert compensated[:3] == pytest.approx(CONSTANT.force_earth, abs=0.1 * 0.1)
    assert compensated[3:] == pytest.approx(CONSTANT.moment_body, abs=0.1 * 1e-3)
    offset = np.mean(log.state[late, 6:9] - log.ref_position[late], axis=0)
    assert np.linalg.norm(offset) < 2e-3
    own = simulate(scenario.with_(offset_free=OffsetFreeSettings(disturbance_source="observer")),
                   controller=(observed := make_controller(scenario.with_(
                       offset_free=OffsetFreeSettings(disturbance_source="observer")))))
    assert own.status == "ok" and np.any(observed.observer._d_hat != 0.0)


@pytest.mark.parametrize("table", [
    {"offset_free": {"disturbance_source": "ekf"}},
    {"controller": "lpv-mpc-of", "offset_free": {"disturbance_source": "estimator"}},
    {"controller": "lpv-mpc-of", "offset_free": {"disturbance_source": "estimator"},
     "estimator": {"kind": "ekf", "disturbances": False}},
])
def test_a_disturbance_source_that_cannot_be_met_is_refused(table):
    with pytest.raises(ConfigError, match=r"offset_free\.disturbance_source"):
        scenario_from_table(table)


def test_a_users_disturbance_estimator_is_what_lpv_mpc_of_compensates():
    from quadmpc.model.disturbance_estimate import DisturbanceEstimate

    mass = builtin("hover").params.mass

    class Oracle(Ekf):
        """The EKF's state estimate, the true constant disturbance."""

        calls = 0

        def observe_inputs(self, params, rotor_speeds):
            Oracle.calls += 1

        @property
        def disturbance(self):
            return DisturbanceEstimate(np.array(CONSTANT.force_earth) / mass,
                                       np.array(CONSTANT.moment_body))

    scenario = builtin("hover").with_(controller="lpv-mpc-of", disturbance=CONSTANT,
                                      duration=5.0, estimator=EKF)
    log = simulate(scenario, estimator=Oracle(EKF)).log
    assert Oracle.calls == len(log.t)
    assert np.allclose(log.disturbance_estimate[:, :3], CONSTANT.force_earth, rtol=1e-12)
    assert np.allclose(log.disturbance_estimate[:, 3:], CONSTANT.moment_body, rtol=1e-12)
