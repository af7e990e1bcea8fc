"""Issue 10: sensors and the EKF in the loop (consistency, accuracy, biases, zero noise)."""

import math

import numpy as np
import pytest
from scipy.stats import chi2, ttest_1samp

from quadmpc.environment.paper_disturbance import DisturbanceSettings
from quadmpc.estimation import DisturbanceEstimator, EstimatorSettings
from quadmpc.estimation.ekf import Ekf
from quadmpc.controllers.lpv_mpc.disturbance_observer import OffsetFreeSettings
from quadmpc.controllers.registry import CONTROLLERS, make_controller
from quadmpc.scenarios import builtin, scenario_from_table, simulate
from quadmpc.estimation.sensors import SensorSettings
from quadmpc.validation import ConfigError

EKF = EstimatorSettings(kind="ekf")


def _attitude_error(log):
    e = log.estimate[:, 9:12] - log.state[:, 9:12]
    return (e + math.pi) % (2.0 * math.pi) - math.pi


class Tuned(Ekf):
    """The EKF with every noise it assumes (IMU densities, pose variances) times ``scale``
    (1: the sensors' own), keeping the innovations' NIS sums: ``scale`` != 1 is a mistuned
    filter, the negative control. ``ignore_latency`` fuses each late pose as if current."""

    def __init__(self, scale: float = 1.0, ignore_latency: bool = False):
        super().__init__(EKF)
        self.scale, self.ignore_latency = scale, ignore_latency
        self.nis_sum, self.poses, self.last_added = 0.0, 0, 0.0

    def reset(self, state, sensors):
        super().reset(state, sensors)
        self.noise, self.variances = self.noise * self.scale, self.variances * self.scale

    def step(self, imu, poses):
        out = super().step(imu, poses)
        self.last_added = 0.0
        if poses:  # last_nis is the mean over this sample's poses (6 dof each)
            self.last_added = self.last_nis * len(poses)
            self.nis_sum += self.last_added
            self.poses += len(poses)
        return out

    def _fuse(self, age, z):
        super()._fuse(0 if self.ignore_latency else age, z)


SEEDS = range(10)


def _logged_nis(sensors: SensorSettings, log) -> tuple[float, int]:
    """(NIS sum, poses) from a flight's log: row k holds the mean NIS of the poses that
    arrived in sample k - 1 (the last sample's poses, never logged, are left out)."""
    n = round(sensors.imu_rate * (log.t[1] - log.t[0]))
    every = round(sensors.imu_rate / sensors.pose_rate)
    latency = round(sensors.pose_latency * sensors.imu_rate)
    due_by = lambda c: np.maximum(0, (c - latency) // every)  # noqa: E731  poses arrived
    k = np.arange(len(log.t) - 1)
    arrived = due_by((k + 1) * n) - due_by(k * n)
    fused = arrived > 0
    return float(np.sum(log.nis[1:][fused] * arrived[fused])), int(arrived.sum())


@pytest.fixture(scope="module")
def consistency():
    """Per noise scale, per seed: (time-averaged NEES over the whole flight, NIS sum, poses
    fused) on the disturbed circle with lqr-i on the EKF (25 s). The EKF as built in flies
    the compiled flight (its NEES and NIS read from the log); the mistuned ones, subclasses,
    fly sample by sample."""
    scenario = builtin("circle-disturbed").with_(controller="lqr-i", estimator=EKF,
                                                 duration=25.0)
    out = {}
    for scale in (1.0, 0.1, 10.0):
        rows = []
        for seed in SEEDS:
            if scale == 1.0:
                result = simulate(scenario, seed=seed)
                nis_sum, poses = _logged_nis(scenario.sensors, result.log)
            else:
                ekf = Tuned(scale)
                result = simulate(scenario, seed=seed, estimator=ekf)
                nis_sum, poses = ekf.nis_sum, ekf.poses
            assert result.status == "ok"
            rows.append((np.nanmean(result.log.nees), nis_sum, poses))
        out[scale] = np.array(rows)
    return out


def test_the_logged_nis_counts_the_poses_the_filter_fused():
    """:func:`_logged_nis` (the compiled flight's NIS, from the log) counts every pose the
    filter fused but the last sample's, on time and late."""
    for sensors in (SensorSettings(), SensorSettings(pose_latency=0.034)):
        scenario = builtin("circle-disturbed").with_(controller="lqr-i", estimator=EKF,
                                                     sensors=sensors, duration=2.0)
        ekf = Tuned(1.0)
        simulate(scenario, seed=0, estimator=ekf)
        nis_sum, poses = _logged_nis(sensors, simulate(scenario, seed=0).log)
        assert ekf.poses - poses == 2  # 10 IMU samples per 0.02 s, a pose every 5
        # the same flight (Tuned(1.0) is the built-in filter): all but the last sample's
        assert nis_sum == pytest.approx(ekf.nis_sum - ekf.last_added, rel=1e-12)
        assert ekf.last_added > 0


def _nees_bounds(seeds: int) -> tuple[float, float]:
    """Two-sided 95 % bounds on the mean over ``seeds`` flights of the time-averaged
    15-state NEES. Each flight's time average has mean 15 if the filter is consistent; its
    samples are correlated in time (the biases' errors last the whole flight), so its
    spread lies between that of N independent chi-square(15) samples and that of one: the
    bounds of chi-square(15 x seeds) / seeds are those of perfectly correlated samples,
    the widest (N x 15 degrees of freedom would hold only for white errors)."""
    return chi2.ppf(0.025, 15 * seeds) / seeds, chi2.ppf(0.975, 15 * seeds) / seeds


@pytest.mark.slow
def test_time_averaged_nees_is_consistent_and_a_mistuned_filter_is_not(consistency):
    low, high = _nees_bounds(len(SEEDS))
    mean = {scale: rows[:, 0].mean() for scale, rows in consistency.items()}
    assert low <= mean[1.0] <= high, (low, mean[1.0], high)
    assert mean[0.1] > high  # assumes 10x less noise: overconfident
    assert mean[10.0] < low  # assumes 10x more: too cautious


def _nis_test(nis_sum: float, poses: int) -> tuple[float, float, float]:
    """(low, mean NIS per pose, high): the innovations of a consistent filter are white, so
    the sum of the NIS of all poses of all flights is chi-square(6 x poses): two-sided 95 %."""
    dof = 6 * poses
    return chi2.ppf(0.025, dof) / poses, nis_sum / poses, chi2.ppf(0.975, dof) / poses


@pytest.mark.slow
def test_nis_over_every_pose_is_consistent_and_a_mistuned_filter_is_not(consistency):
    verdicts = {}
    for scale, rows in consistency.items():
        low, mean, high = _nis_test(rows[:, 1].sum(), int(rows[:, 2].sum()))
        verdicts[scale] = "low" if mean < low else "high" if mean > high else "ok"
    assert verdicts == {1.0: "ok", 0.1: "high", 10.0: "low"}, verdicts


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


@pytest.mark.slow
def test_latency_is_fused_at_the_time_of_measurement():
    """Poses 30 ms late: fused at the instant they were taken, the NIS of every pose of four
    flights lies in its chi-square bounds and the time-averaged NEES in its own; fused as if
    current (the negative control), both are rejected. The built-in EKF flies the compiled
    flight, the negative control (a subclass) sample by sample."""
    late = SensorSettings(pose_latency=0.03)
    scenario = builtin("circle-disturbed").with_(controller="lqr-i", sensors=late,
                                                 estimator=EKF, duration=25.0)
    seeds = range(4)
    verdicts = {}
    for ignore in (False, True):
        nees, nis_sum, poses = [], 0.0, 0
        for seed in seeds:
            if ignore:
                ekf = Tuned(ignore_latency=ignore)
                result = simulate(scenario, seed=seed, estimator=ekf)
                fused = ekf.nis_sum, ekf.poses
            else:
                result = simulate(scenario, seed=seed)
                fused = _logged_nis(late, result.log)
            assert result.status == "ok"
            nees.append(np.nanmean(result.log.nees))
            nis_sum, poses = nis_sum + fused[0], poses + fused[1]
        low, mean, high = _nis_test(nis_sum, poses)
        nees_low, nees_high = _nees_bounds(len(seeds))
        verdicts[ignore] = (low <= mean <= high, nees_low <= np.mean(nees) <= nees_high)
    assert verdicts == {False: (True, True), True: (False, False)}, verdicts


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_controller_flies_on_the_estimate(name):
    """A case per controller: one that cannot run (a peer without its package) is its own
    failure or skip and hides none of the others."""
    result = simulate(builtin("circle").with_(controller=name, estimator=EKF, duration=30.0))
    assert result.status == "ok", (name, result.reason)
    assert max(result.rmse(10.0)[a] for a in "xyz") < 0.02


class HoldFirst:
    """A user's estimator: reports the first state forever (the example of docs/estimation.md
    does better; this one checks that the controller flies on what the object returns)."""

    name = "hold"

    def reset(self, state, sensors):
        self.state = np.array(state, float)

    def step(self, imu, poses):
        return self.state


class Relay:
    """A user's estimator that relays the built-in EKF: must fly exactly the EKF's flight."""

    name = "relay"

    def __init__(self):
        self.inner, self.calls = Ekf(EKF), 0

    def reset(self, state, sensors):
        self.inner.reset(state, sensors)

    def step(self, imu, poses):
        self.calls += 1
        return self.inner.step(imu, poses)


def test_a_users_estimator_flies_from_python():
    """On the circle: relaying the EKF from a user's object flies the EKF's flight exactly;
    holding the first state, the controller flies blind and loses the vehicle."""
    scenario = builtin("circle").with_(controller="lqr-i", duration=4.0)
    truth = simulate(scenario, seed=1)
    ekf = simulate(scenario.with_(estimator=EKF), seed=1)
    relay = Relay()
    relayed = simulate(scenario, estimator=relay, seed=1)
    assert truth.status == ekf.status == relayed.status == "ok"
    assert relay.calls == len(relayed.log.t)
    assert np.array_equal(relayed.log.state, ekf.log.state)
    assert np.array_equal(relayed.log.estimate, ekf.log.estimate)
    held = simulate(scenario, estimator=HoldFirst(), seed=1)
    assert np.all(held.log.estimate == held.log.estimate[0])
    # fed a constant state the controller flies blind: it loses the vehicle (truth-fed, the
    # same flight is fine), so the estimator's output is what the controller acts on
    assert held.status == "failed" and "tilt" in held.reason
    assert held.failed_at < scenario.duration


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


@pytest.mark.slow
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


def _oracle(scale: float):
    """The EKF's state estimate with ``scale`` times the true constant disturbance."""
    from quadmpc.model.disturbance_estimate import DisturbanceEstimate

    mass = builtin("circle").params.mass

    class Oracle(Ekf):
        calls = 0

        def observe_inputs(self, params, rotor_speeds):
            self.calls += 1

        @property
        def disturbance(self):
            return DisturbanceEstimate(scale * np.array(CONSTANT.force_earth) / mass,
                                       scale * np.array(CONSTANT.moment_body))

    return Oracle(EKF)


def test_a_users_disturbance_estimator_is_what_lpv_mpc_of_compensates():
    """On the circle under a constant disturbance, lpv-mpc-of fed an oracle's estimate: the
    true constant leaves no late offset (< 2 mm), none (zero) or twice it leave offsets five
    times larger and of opposite signs: the controller acts on the estimate it is given."""
    scenario = builtin("circle").with_(controller="lpv-mpc-of", disturbance=CONSTANT,
                                      duration=30.0, estimator=EKF)
    offsets = {}
    for scale in (1.0, 0.0, 2.0):
        oracle = _oracle(scale)
        result = simulate(scenario, estimator=oracle, seed=0)
        log = result.log
        assert result.status == "ok" and oracle.calls == len(log.t)
        force = scale * np.array(CONSTANT.force_earth)
        assert np.allclose(log.disturbance_estimate[:, :3], force, rtol=1e-12, atol=0.0)
        late = log.t >= 20.0
        offsets[scale] = np.mean(log.state[late, 6:9] - log.ref_position[late], axis=0)
    assert np.linalg.norm(offsets[1.0]) < 2e-3
    assert np.linalg.norm(offsets[0.0]) > 5 * np.linalg.norm(offsets[1.0])
    assert np.linalg.norm(offsets[2.0]) > 5 * np.linalg.norm(offsets[1.0])
    assert offsets[0.0] @ offsets[2.0] < 0.0  # too little and too much err opposite ways
