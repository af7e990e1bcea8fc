"""Issue 19: ``faults.control_delay`` is a physical time at the plant's resolution, for every
controller: the command computed at t acts on the rotors from t + delay exactly (not rounded
to the controller's sample), in the Python loop and in the compiled flight alike."""

import numpy as np
import pytest

import quadmpc.simulation.flight as simulator
from quadmpc.controllers.interface import ControlCommand
from quadmpc.environment.faults import FaultSettings, delay_split, delay_steps
from quadmpc.model.mixer import rotor_speeds_from_inputs
from quadmpc.plants import PlantStep
from quadmpc.scenarios import builtin, simulate


class Scripted:
    """A controller whose command is a known function of time: hover, plus a step of
    ``size`` N m on U2 from ``at`` s (it ignores the state)."""

    name = "scripted"

    def __init__(self, params, sample_time, at, size=1e-3):
        self.params, self.sample_time, self.at, self.size = params, sample_time, at, size

    def reset(self, state, rotor_speeds):
        pass

    def step(self, t, state, rotor_speeds, trajectory):
        roll = self.size if t >= self.at - 1e-12 else 0.0
        return ControlCommand(inputs=np.array([self.params.weight, roll, 0.0, 0.0]))


class Recorder:
    """A plant that flies nothing and records, per call, when it starts (s), for how long
    and the rotor speeds commanded."""

    name = "recorder"

    def __init__(self):
        self.calls, self.clock = [], 0.0

    def reset(self, state, rotor_speeds):
        self.state, self.calls, self.clock = np.array(state, float), [], 0.0

    def advance(self, commanded, duration, wind, force_earth, wrench_body):
        self.calls.append((self.clock, duration, np.array(commanded, float)))
        self.clock += duration
        return PlantStep(self.state, np.array(commanded), np.zeros(4))


def arrival(calls, hover_speeds):
    """When the rotors are first commanded away from hover (s)."""
    for start, _, speeds in calls:
        if not np.allclose(speeds, hover_speeds, rtol=0.0, atol=1e-9):
            return start
    return None


@pytest.mark.parametrize("sample_time, delay", [(0.1, 0.0), (0.1, 0.015), (0.1, 0.1),
                                                (0.1, 0.137), (0.01, 0.015), (0.01, 0.003)])
def test_a_pure_delay_shifts_the_command_by_exactly_the_delay(sample_time, delay):
    scenario = builtin("hover").with_(duration=1.0, faults=FaultSettings(control_delay=delay))
    params, at = scenario.params, 0.3
    plant = Recorder()
    simulate(scenario, controller=Scripted(params, sample_time, at), plant=plant)
    hover = rotor_speeds_from_inputs(params, np.array([params.weight, 0.0, 0.0, 0.0]))
    assert arrival(plant.calls, hover) == pytest.approx(at + delay, abs=1e-12)
    flown = sum(duration for _, duration, _ in plant.calls)
    assert flown == pytest.approx(1.0, abs=1e-12)  # the parts cover the flight, no more


def test_the_split_instant_and_the_line_length():
    assert delay_split(0.015, 0.1) == pytest.approx(0.015) and delay_steps(0.015, 0.1) == 1
    assert delay_split(0.135, 0.1) == pytest.approx(0.035) and delay_steps(0.135, 0.1) == 2
    assert delay_split(0.2, 0.1) is None and delay_split(0.0, 0.1) is None
    assert delay_split(0.03, 0.01) is None


@pytest.mark.skipif(not simulator.COMPILE_FLIGHTS, reason="needs compiled flights")
@pytest.mark.parametrize("controller", ["lpv-mpc-of", "lqr", "se3"])
def test_a_delay_between_samples_flies_compiled_and_matches_the_python_loop(controller,
                                                                           monkeypatch):
    scenario = builtin("circle-disturbed").with_(controller=controller, duration=3.0,
                                                 faults=FaultSettings(control_delay=0.007))
    taken = []
    original = simulator._fly_compiled
    monkeypatch.setattr(simulator, "_fly_compiled",
                        lambda *a: taken.append(1) or original(*a))
    compiled = simulate(scenario, seed=1)
    assert taken
    monkeypatch.setattr(simulator, "COMPILE_FLIGHTS", False)
    by_sample = simulate(scenario, seed=1)
    assert compiled.status == by_sample.status == "ok", compiled.reason
    for name in ("state", "inputs", "rotor_speeds", "applied_inputs", "wrench_body"):
        a, b = getattr(compiled.log, name), getattr(by_sample.log, name)
        assert np.allclose(a, b, rtol=0.0, atol=1e-12 * max(1.0, np.abs(b).max())), name


def test_a_delay_within_a_sample_is_felt_in_proportion_to_its_length():
    """The lqr (20 ms samples) on the circle, 2 s: 3, 7 and 15 ms of delay move the
    positions off the undelayed flight by the same amount per second of delay (a small delay
    acts to first order: measured 0.261-0.281 m/s, within 4 % of their mean; bound 10 %), all
    the same way (cosine of the deviations 0.99; bound 0.98). Rounded to a whole sample, or
    a plant step late, the small delays would move the flight far more per second."""
    delays = (0.003, 0.007, 0.015)
    undelayed, *delayed = [simulate(builtin("circle").with_(
        controller="lqr", duration=2.0, faults=FaultSettings(control_delay=d)))
        for d in (0.0, *delays)]
    assert all(r.status == "ok" for r in (undelayed, *delayed))
    deviations = [(r.log.state[:, 6:9] - undelayed.log.state[:, 6:9]).ravel() for r in delayed]
    per_second = np.array([np.linalg.norm(v) / d for v, d in zip(deviations, delays)])
    assert np.all(np.abs(per_second / per_second.mean() - 1.0) < 0.10), per_second
    first, last = deviations[0], deviations[-1]
    assert first @ last / (np.linalg.norm(first) * np.linalg.norm(last)) > 0.98


def test_a_delay_between_samples_with_an_estimator_flies():
    from quadmpc.estimation import EstimatorSettings

    scenario = builtin("hover").with_(duration=1.0, estimator=EstimatorSettings(kind="ekf"),
                                      faults=FaultSettings(control_delay=0.015))
    assert simulate(scenario).status == "ok"  # tests/simulation/test_delay_sensors.py: how it flies
    assert simulate(scenario.with_(faults=FaultSettings(control_delay=0.1))).status == "ok"
