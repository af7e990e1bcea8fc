"""``faults.control_delay`` between controller samples with sensors and an estimator in the
loop: the command still acts from t + delay exactly, while the IMU reads the true state at
its own instants (a split sample is flown segment by segment between the IMU instants and
the switch, ``simulation.delay_line.sensed_segments``)."""

import numpy as np
import pytest

import quadmpc.simulation.flight as simulator
from quadmpc.environment.faults import FaultSettings
from quadmpc.estimation import EstimatorSettings
from quadmpc.model.mixer import rotor_speeds_from_inputs
from quadmpc.scenarios import builtin, simulate
from quadmpc.simulation.delay_line import sensed_segments

from test_delay import Recorder, Scripted, arrival

EKF = EstimatorSettings(kind="ekf")


def test_segments_cut_at_every_imu_instant_and_at_the_switch():
    segments = sensed_segments(0.007, 0.02, 0.002)
    assert [s[0] for s in segments[1:]] == [s[1] for s in segments[:-1]]  # contiguous
    assert segments[0][0] == 0.0 and segments[-1][1] == 0.02
    assert sum(at_imu for *_, at_imu in segments) == 10  # every IMU instant, once
    assert [s[1] for s in segments if not s[3]] == [0.007]  # the switch, not an IMU instant
    assert all(second == (start >= 0.007) for start, _, second, _ in segments)
    on_instant = sensed_segments(0.006, 0.02, 0.002)  # the switch falls on an IMU instant
    assert len(on_instant) == 10 and all(at_imu for *_, at_imu in on_instant)


@pytest.mark.parametrize("sample_time, delay", [(0.1, 0.015), (0.1, 0.137), (0.01, 0.003),
                                                (0.01, 0.007)])
def test_with_the_ekf_a_pure_delay_shifts_the_command_by_exactly_the_delay(sample_time,
                                                                           delay):
    scenario = builtin("hover").with_(duration=0.5, estimator=EKF,
                                      faults=FaultSettings(control_delay=delay))
    params, at = scenario.params, 0.2
    plant = Recorder()
    simulate(scenario, controller=Scripted(params, sample_time, at), plant=plant)
    hover = rotor_speeds_from_inputs(params, np.array([params.weight, 0.0, 0.0, 0.0]))
    assert arrival(plant.calls, hover) == pytest.approx(at + delay, abs=1e-12)
    assert sum(duration for _, duration, _ in plant.calls) == pytest.approx(0.5, abs=1e-12)


def test_the_sensors_do_not_change_what_the_plant_flies():
    """A controller blind to the estimate: quadmpc's plant flies the same delayed commands
    with the IMU and EKF in the loop as without them (the same 1 ms RK4 grid): a switch
    anywhere but at 7 ms into the sample would move the roll rate by ~1e-4 rad/s."""
    base = builtin("hover").with_(duration=0.5, plant_step=0.001,
                                  faults=FaultSettings(control_delay=0.007))
    flights = [simulate(s, controller=Scripted(base.params, 0.01, 0.2, size=2e-3))
               for s in (base, base.with_(estimator=EKF))]
    assert [f.status for f in flights] == ["ok", "ok"]
    blind, sensed = (f.log.state for f in flights)
    assert np.abs(blind[:, 3]).max() > 1e-3  # it rolled
    assert np.abs(blind - sensed).max() <= 1e-12


def test_on_the_ekf_a_delay_is_felt_at_its_length_and_both_paths_agree(monkeypatch):
    base = builtin("circle-disturbed").with_(controller="lqr-i", duration=2.0, estimator=EKF)
    runs = {d: simulate(base.with_(faults=FaultSettings(control_delay=d)), seed=1)
            for d in (0.014, 0.015, 0.016)}
    assert all(r.status == "ok" for r in runs.values())
    ends = [r.log.state[-1] for r in runs.values()]
    assert not np.allclose(ends[0], ends[1], rtol=0, atol=1e-9)
    assert not np.allclose(ends[1], ends[2], rtol=0, atol=1e-9)
    monkeypatch.setattr(simulator, "COMPILE_FLIGHTS", False)  # the sample-by-sample loop
    monkeypatch.setattr(simulator, "FUSE_PLANT_SIDE", False)  # every block from Python
    blocks = simulate(base.with_(faults=FaultSettings(control_delay=0.015)), seed=1)
    assert blocks.status == "ok"
    for name in ("state", "inputs", "rotor_speeds", "estimate"):
        a, b = getattr(runs[0.015].log, name), getattr(blocks.log, name)
        assert np.allclose(a, b, rtol=0.0, atol=1e-12 * max(1.0, np.abs(b).max())), name
