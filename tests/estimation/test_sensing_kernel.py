"""A flight on the sensors and the EKF (or raw feedback) as one compiled call: the same random
streams drawn in the same order as the sample-by-sample loop, the estimator carried on, a
user's estimator flown from Python. Bit for bit the loop's numbers: tests/test_twins.py."""


import numpy as np
import pytest

import quadmpc.simulation.flight as simulator
from quadmpc.controllers.registry import make_controller
from quadmpc.estimation import EstimatorSettings
from quadmpc.estimation._sensing_kernel import numpy_sum
from quadmpc.estimation._sensing_setup import sensing_arguments
from quadmpc.estimation.ekf import Ekf
from quadmpc.estimation.sensors import SensorSettings, Sensors
from quadmpc.scenarios import builtin, simulate

pytestmark = pytest.mark.skipif(not simulator.COMPILE_FLIGHTS,
                                reason="compiled flights need numba and a POSIX clock")

EKF = EstimatorSettings(kind="ekf")
LATE = SensorSettings(pose_latency=0.03)
BASE = builtin("circle-disturbed").with_(duration=8.0)


def test_a_different_seed_flies_other_draws_the_same_seed_the_same(monkeypatch):
    scenario = BASE.with_(controller="lqr-i", sensors=LATE, estimator=EKF).with_(duration=2.0)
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
    scenario = BASE.with_(controller="lpv-mpc-of", estimator=EKF).with_(duration=3.0)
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
