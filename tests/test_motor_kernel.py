"""Issue 23: flights with the plant's motor dynamics (symmetric and spin-up/spin-down motors,
rate limits, rotor aerodynamics) fly as one compiled call, at 50 Hz and 500 Hz, with
command delays, and fly the numbers of the sample-by-sample loop; the motors' state is
carried from sample to sample."""

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

import quadmpc.simulation.flight as simulator
from quadmpc.environment.faults import FaultSettings
from quadmpc.environment.wind import WindSettings
from quadmpc.estimation import EstimatorSettings
from quadmpc.model.mixer import mixing_matrix, saturate_rotor_speeds
from quadmpc.model.params import preset
from quadmpc.plants import PlantSettings
from quadmpc.scenarios import builtin, simulate
from flight_checks import assert_same_flight

pytestmark = pytest.mark.skipif(not simulator.COMPILE_FLIGHTS,
                                reason="compiled flights need numba and a POSIX clock")

SYMMETRIC = PlantSettings(motor_dynamics=True)
ASYMMETRIC = PlantSettings(motor_dynamics=True, motor_time_constant_up=0.0125,
                           motor_time_constant_down=0.025)  # RotorS's motors
RATES = {"50 Hz": 0.02, "500 Hz": 0.002}
DELAYS = {("none", "50 Hz"): 0.0, ("none", "500 Hz"): 0.0, ("split", "50 Hz"): 0.01,
          ("split", "500 Hz"): 0.003}
"""Command delays (s): none, or between samples (half a 50 Hz sample, 1.5 at 500 Hz), where
the motors' state passes from one part of a sample to the next."""


def at_rate(scenario, period: float):
    """``scenario`` with each controller's (inner) sample at ``period`` s."""
    return scenario.with_(offset_free=replace(scenario.offset_free, inner_period=period),
                          lqr=replace(scenario.lqr, sample_time=period),
                          se3=replace(scenario.se3, sample_time=period))


def real_vehicle(vehicle: str, controller: str, motors: PlantSettings, rate: str,
                 delay: str = "none"):
    """A disturbed flight of ``controller`` on ``vehicle``'s preset with ``motors``: the paper's
    disturbance on the Hummingbird, a mass error and light turbulence on the Crazyflie (the
    paper's disturbance is sized for the Hummingbird); a command delay of :data:`DELAYS`."""
    period = RATES[rate]
    base = builtin("circle-disturbed") if vehicle == "hummingbird" else builtin("circle").with_(
        wind=WindSettings(enabled=True, mean_speed=1.0, turbulence="light"))
    scenario = base.with_(params=preset(vehicle), controller=controller, plant=motors,
                          duration=8.0 if period == 0.02 else 2.0,
                          faults=FaultSettings(control_delay=DELAYS[delay, rate],
                                               mass_error_pct=0.0 if vehicle == "hummingbird"
                                               else 5.0))
    return at_rate(scenario, period)




def both_loops(scenario, monkeypatch, seed=3):
    """The flight as one compiled call (checked to be taken) and sample by sample."""
    taken = []
    original = simulator._fly_compiled
    monkeypatch.setattr(simulator, "_fly_compiled", lambda *a: taken.append(1) or original(*a))
    compiled = simulate(scenario, seed=seed)
    assert taken, "the flight did not fly as one compiled call"
    monkeypatch.setattr(simulator, "COMPILE_FLIGHTS", False)
    by_sample = simulate(scenario, seed=seed)
    monkeypatch.setattr(simulator, "COMPILE_FLIGHTS", True)
    return compiled, by_sample


MATRIX = list(itertools.product(("lpv-mpc-of", "lqr-i", "se3"), ("hummingbird", "crazyflie"),
                                ("symmetric", "asymmetric"), tuple(RATES), ("none", "split")))
QUICK = {("lpv-mpc-of", "hummingbird", "asymmetric", "500 Hz", "split"),
         ("lpv-mpc-of", "crazyflie", "symmetric", "50 Hz", "split"),
         ("lqr-i", "hummingbird", "symmetric", "500 Hz", "none"),
         ("lqr-i", "crazyflie", "asymmetric", "50 Hz", "split"),
         ("se3", "hummingbird", "symmetric", "50 Hz", "split"),
         ("se3", "crazyflie", "asymmetric", "500 Hz", "split")}
"""The quick loop's share of :data:`MATRIX`: every controller on both presets, both motor
models, both rates and the split delay; the rest run with the slow tests."""


@pytest.mark.parametrize("case", [c if c in QUICK else pytest.param(c, marks=pytest.mark.slow)
                                  for c in MATRIX], ids=lambda c: "-".join(map(str, c)))
def test_a_flight_with_motors_flies_compiled_and_equals_the_sample_by_sample_loop(
        case, monkeypatch):
    controller, vehicle, motors, rate, delay = case
    scenario = real_vehicle(vehicle, controller, SYMMETRIC if motors == "symmetric"
                            else ASYMMETRIC, rate, delay)
    assert_same_flight(*both_loops(scenario, monkeypatch))


@pytest.mark.parametrize("name,scenario", [
    ("rate limit, rotor aerodynamics, gusts, lpv-mpc",
     builtin("helix-disturbed").with_(duration=20.0, plant=replace(
         ASYMMETRIC, motor_rate_limit=2e4, rotor_aero=True), wind=WindSettings(
         enabled=True, mean_speed=3.0, turbulence="moderate", gust_amplitude=2.0,
         gust_start=5.0, gust_duration=2.0))),
    ("rotor aerodynamics only, rotor faults, lqr",
     builtin("lemniscate-disturbed").with_(controller="lqr", duration=20.0,
                                           plant=PlantSettings(rotor_aero=True),
                                           faults=FaultSettings(rotor_efficiency=(
                                               0.9, 1.0, 1.0, 0.95), control_delay=0.03))),
    ("the lag left out of the model: the Crazyflie flips",
     real_vehicle("crazyflie", "lqr-i", SYMMETRIC, "50 Hz").with_(
         duration=10.0, lqr=replace(builtin("circle").lqr, motor_model=False))),
])
def test_the_other_plant_options_and_a_failure_fly_the_same_compiled(name, scenario,
                                                                     monkeypatch):
    compiled, by_sample = both_loops(scenario, monkeypatch)
    assert_same_flight(compiled, by_sample)
    assert (compiled.status == "failed") == ("flips" in name)


@pytest.mark.parametrize("motors", [SYMMETRIC, ASYMMETRIC], ids=["symmetric", "asymmetric"])
def test_the_motors_state_is_carried_from_sample_to_sample(motors):
    """In the compiled flight the rotors spinning at the end of each sample (recovered from
    the inputs they give, eq 13-14) follow the exact first-order lag from where the last
    sample left them: ``Omega+ = cmd + (Omega - cmd) exp(-T / tau)``, tau by the sign of the
    gap. Motors restarted at the command, or at hover, each sample fail it."""
    scenario = real_vehicle("hummingbird", "lpv-mpc-of", motors, "50 Hz")
    result = simulate(scenario, seed=3)
    assert result.status == "ok"
    p, log, period = scenario.params, result.log, RATES["50 Hz"]
    spinning = np.sqrt(np.linalg.solve(mixing_matrix(p), log.applied_inputs.T).T)
    commanded = saturate_rotor_speeds(p, log.rotor_speeds)
    up, down = motors.motor_time_constants(p)
    before = np.vstack([np.full(4, p.hover_rotor_speed), spinning[:-1]])
    tau = np.where(commanded >= before, up, down)
    expected = commanded + (before - commanded) * np.exp(-period / tau)
    assert np.allclose(spinning, expected, rtol=1e-9, atol=0.0)
    lag = np.abs(spinning - commanded).max()
    assert lag > 1.0  # rad/s: the rotors do lag their commands (the check is not vacuous)
    assert math.isclose(up, 0.0125) or motors is SYMMETRIC


def test_motor_flights_fly_compiled_only_with_the_truth_fed_back(monkeypatch):
    """With sensors and an estimator the extended plant still flies sample by sample (an
    IMU period at a time, as it cannot record the sub-steps)."""
    taken = []
    original = simulator._fly_compiled
    monkeypatch.setattr(simulator, "_fly_compiled", lambda *a: taken.append(1) or original(*a))
    base = builtin("circle").with_(duration=1.0, plant=ASYMMETRIC)
    simulate(base.with_(controller="lpv-mpc-of"))
    assert len(taken) == 1
    simulate(base.with_(controller="lqr-i", estimator=EstimatorSettings(kind="ekf")))
    assert len(taken) == 1


def test_one_compiled_flight_serves_every_plant():
    """The plant's options change values, not types: after a flight on the paper's plant,
    flights with either motor model, a rate limit, rotor aerodynamics, at 50 and 500 Hz,
    with and without a split delay, compile no new flight (so the one the build precompiles,
    quadmpc.precompile, serves them all)."""
    kernel = simulator.KERNELS["cascade"]
    simulate(builtin("circle").with_(controller="lpv-mpc-of", duration=0.2))
    before = kernel.signatures[:]
    for motors in (SYMMETRIC, replace(ASYMMETRIC, motor_rate_limit=2e4, rotor_aero=True)):
        for rate, delay in itertools.product(RATES, ("none", "split")):
            simulate(real_vehicle("hummingbird", "lpv-mpc-of", motors, rate, delay).with_(
                duration=0.2))
    assert kernel.signatures == before and len(before) >= 1
