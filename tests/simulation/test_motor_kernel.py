"""Issue 23: flights with the plant's motor dynamics (symmetric and spin-up/spin-down motors,
rate limits, rotor aerodynamics) fly as one compiled call, at 50 Hz and 500 Hz, with
command delays (the numbers of the sample-by-sample loop: tests/test_twins.py); the motors'
state is carried from sample to sample."""

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

import quadmpc.simulation.flight as simulator
from quadmpc.estimation import EstimatorSettings
from quadmpc.model.mixer import mixing_matrix, saturate_rotor_speeds
from quadmpc.scenarios import builtin, simulate
from flight_checks import ASYMMETRIC, RATES, SYMMETRIC, real_vehicle

pytestmark = pytest.mark.skipif(not simulator.COMPILE_FLIGHTS,
                                reason="compiled flights need numba and a POSIX clock")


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
    quadmpc._numba.precompile, serves them all)."""
    kernel = simulator.KERNELS["cascade"]
    simulate(builtin("circle").with_(controller="lpv-mpc-of", duration=0.2))
    before = kernel.signatures[:]
    for motors in (SYMMETRIC, replace(ASYMMETRIC, motor_rate_limit=2e4, rotor_aero=True)):
        for rate, delay in itertools.product(RATES, ("none", "split")):
            simulate(real_vehicle("hummingbird", "lpv-mpc-of", motors, rate, delay).with_(
                duration=0.2))
    assert kernel.signatures == before and len(before) >= 1
