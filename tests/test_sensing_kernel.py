"""Issue 23: a flight on the sensors and the EKF (or raw feedback) as one compiled call flies
bit for bit the numbers of the sample-by-sample loop (its reference twin), with pose latency
and the disturbance channel, from the same random streams drawn in the same order."""


import numpy as np
import pytest

import quadmpc.simulation.flight as simulator
from quadmpc.controllers.registry import make_controller
from quadmpc.environment.faults import FaultSettings
from quadmpc.estimation import EstimatorSettings
from quadmpc.estimation._sensing_kernel import numpy_sum
from quadmpc.estimation._sensing_setup import sensing_arguments
from quadmpc.estimation.ekf import Ekf
from quadmpc.estimation.sensors import SensorSettings, Sensors
from quadmpc.scenarios import builtin, simulate
from quadmpc.simulation.flight import Envelope
from flight_checks import assert_same_flight

pytestmark = pytest.mark.skipif(not simulator.COMPILE_FLIGHTS,
                                reason="compiled flights need numba and a POSIX clock")

EKF = EstimatorSettings(kind="ekf")
LATE = SensorSettings(pose_latency=0.03)
BASE = builtin("circle-disturbed").with_(duration=8.0)
CASES = {
    "ekf, lpv-mpc": BASE.with_(estimator=EKF),
    "ekf, disturbance channel into lpv-mpc-of": BASE.with_(controller="lpv-mpc-of",
                                                           estimator=EKF),
    "ekf, poses 30 ms late, lqr-i": BASE.with_(controller="lqr-i", sensors=LATE, estimator=EKF),
    "ekf, late poses and the channel, lpv-mpc-of, a delay of 2 samples": BASE.with_(
        controller="lpv-mpc-of", sensors=SensorSettings(pose_latency=0.046, pose_rate=250.0),
        estimator=EKF, faults=FaultSettings(control_delay=0.04)),
    "ekf without the channel, lqr": BASE.with_(
        controller="lqr", estimator=EstimatorSettings(kind="ekf", disturbances=False)),
    "raw, lqr-i": BASE.with_(controller="lqr-i", estimator=EstimatorSettings(kind="raw")),
    "raw, late poses, lpv-mpc": BASE.with_(sensors=LATE,
                                           estimator=EstimatorSettings(kind="raw")),
    "ekf, leaves the envelope": BASE.with_(controller="lqr-i", estimator=EKF,
                                           envelope=Envelope(max_position_error=0.004)),
}


def both_loops(scenario, monkeypatch, seed=5, **kw):
    taken = []
    for name, kernel in dict(simulator.KERNELS).items():
        def spy(*args, kernel=kernel):
            taken.append(True)
            return kernel(*args)
        monkeypatch.setitem(simulator.KERNELS, name, spy)
    compiled = simulate(scenario, seed=seed, **kw)
    assert taken, "the compiled flight was not taken"
    monkeypatch.setattr(simulator, "COMPILE_SENSING", False)
    taken.clear()
    by_sample = simulate(scenario, seed=seed, **kw)
    assert not taken
    monkeypatch.setattr(simulator, "COMPILE_SENSING", True)
    return compiled, by_sample


@pytest.mark.parametrize("name", list(CASES))
def test_the_compiled_sensing_flight_is_the_sample_by_sample_one_bit_for_bit(name, monkeypatch):
    compiled, by_sample = both_loops(CASES[name], monkeypatch)
    assert_same_flight(compiled, by_sample, rtol=0.0)  # bit for bit
    assert np.array_equal(compiled.unit_noise, by_sample.unit_noise)


def test_the_cases_reach_what_they_are_named_for(monkeypatch):
    """The equivalence above covers the NEES and NIS columns, late poses, the channel's
    estimates in the cascade, the raw feedback and an early stop."""
    ekf = simulate(CASES["ekf, lpv-mpc"], seed=5).log
    assert np.isfinite(ekf.nees).all() and np.isfinite(ekf.nis[1:]).all()
    assert 1.0 < np.mean(ekf.nees) < 100.0 and np.isfinite(ekf.bias_estimate).all()
    channel = simulate(CASES["ekf, disturbance channel into lpv-mpc-of"], seed=5).log
    assert np.abs(channel.disturbance_estimate).max() > 0.0
    late = simulate(CASES["ekf, poses 30 ms late, lqr-i"], seed=5).log
    assert np.isnan(late.nis[:1]).all() and np.isfinite(late.nis[2:]).all()
    raw = simulate(CASES["raw, lqr-i"], seed=5).log
    assert np.isnan(raw.nees).all() and np.isfinite(raw.pose_measurement[1:]).all()
    stopped = simulate(CASES["ekf, leaves the envelope"], seed=5)
    assert stopped.status == "failed" and "position error" in stopped.reason


def test_a_different_seed_flies_other_draws_the_same_seed_the_same(monkeypatch):
    scenario = CASES["ekf, poses 30 ms late, lqr-i"].with_(duration=2.0)
    a, b = simulate(scenario, seed=5), simulate(scenario, seed=5)
    other = simulate(scenario, seed=6)
    assert np.array_equal(a.log.estimate, b.log.estimate)
    assert np.array_equal(a.log.pose_measurement, b.log.pose_measurement, equal_nan=True)
    assert not np.any(a.log.pose_measurement[1:] == other.log.pose_measurement[1:])
    assert not np.any(a.log.bias_true == other.log.bias_true)


def test_the_streams_are_drawn_per_stream_in_the_loops_order():
    """The pre-drawn noise is what the Python loop draws sample by sample: IMU blocks from
    ``[seed, 3]`` after the six turn-on numbers, pose blocks from ``[seed, 4]``; drawn from
    the other stream, or without the turn-on numbers first, they differ."""
    scenario, seed, n_steps, n_imu = BASE.with_(estimator=EKF), 7, 4, 50
    sensors = Sensors(scenario.sensors, scenario.params.gravity, seed)
    ekf = Ekf(EKF)
    ekf.reset(scenario.initial_state(), sensors)
    imu, pose = sensing_arguments(sensors, ekf, scenario.params, n_steps, 1, n_imu,
                                  scenario.initial_state())[2][:2]
    imu_rng, pose_rng = np.random.default_rng([seed, 3]), np.random.default_rng([seed, 4])
    imu_rng.standard_normal(6)
    expected_imu = np.vstack([imu_rng.standard_normal((n_imu, 12)) for _ in range(n_steps)])
    expected_pose = np.vstack([pose_rng.standard_normal((10, 6)) for _ in range(n_steps)])
    assert np.array_equal(imu, expected_imu) and np.array_equal(pose, expected_pose)
    no_turn_on = np.random.default_rng([seed, 3]).standard_normal((n_steps * n_imu, 12))
    swapped = np.random.default_rng([seed, 4]).standard_normal(imu.shape)
    assert not np.array_equal(imu, no_turn_on) and not np.array_equal(imu, swapped)


def test_the_estimator_carries_on_from_a_compiled_flight(monkeypatch):
    """After the flight the EKF, its channel and the sensors hold what the loop leaves."""
    scenario = CASES["ekf, disturbance channel into lpv-mpc-of"].with_(duration=3.0)
    ends = []
    for compiled in (True, False):
        monkeypatch.setattr(simulator, "COMPILE_SENSING", compiled)
        ekf = Ekf(EKF)
        simulate(scenario, seed=2, estimator=ekf, controller=make_controller(scenario))
        ends.append((ekf.x.copy(), ekf.P.copy(), ekf.disturbance.acceleration,
                     ekf.disturbance.moment, ekf._rates.copy(), ekf.last_nis))
    for a, b in zip(*ends):
        assert np.array_equal(a, b)


def test_a_users_estimator_or_a_subclass_flies_from_python(monkeypatch):
    class Mine(Ekf):
        pass

    taken = []
    kernel = simulator.KERNELS["lqr"]
    monkeypatch.setitem(simulator.KERNELS, "lqr", lambda *a: taken.append(1) or kernel(*a))
    scenario = BASE.with_(controller="lqr", duration=0.5, estimator=EKF)
    simulate(scenario, estimator=Mine(EKF))
    assert not taken
    simulate(scenario, estimator=Ekf(EKF))
    assert taken


@pytest.mark.parametrize("n", [1, 2, 7, 8, 9, 15, 16, 17, 100, 128, 129, 300, 1000])
def test_the_mean_of_the_late_nis_is_numpys_bit_for_bit(n):
    rng = np.random.default_rng(n)
    values = rng.chisquare(6, n) * 10.0 ** rng.uniform(-3.0, 3.0, n)
    assert numpy_sum(values, n) / n == float(np.mean(list(values)))
