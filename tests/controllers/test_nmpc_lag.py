"""The lag-aware NMPC: its model is the plant with lagging motors (open loop), the lag is exact
however short, it flies the real Crazyflie where the lag-blind one flips, and a take-off far
from the path no longer flips it."""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("casadi")

from quadmpc.controllers.baselines.nmpc import NmpcSettings, shooting_function  # noqa: E402
from quadmpc.environment.faults import FaultSettings  # noqa: E402
from quadmpc.model.params import preset  # noqa: E402
from quadmpc.plants import PlantSettings  # noqa: E402
from quadmpc.plants.rigid_body import RigidBodyPlant  # noqa: E402
from quadmpc.scenarios import builtin, load_scenario, simulate  # noqa: E402
from quadmpc.simulation.metrics import flight_metrics  # noqa: E402

CRAZYFLIE = preset("crazyflie")
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
MOVING = np.array([0.5, -0.3, 0.2, 0.3, -0.2, 0.1, 1.0, 2.0, 5.0, 0.1, -0.15, 0.4])


def test_the_lagged_model_flies_as_the_plant_with_motor_dynamics_open_loop():
    """One 0.05 s interval from rotors away from their command: the NMPC's prediction and the
    plant (motor_dynamics on, its own RK4 at 1 ms) agree to RK4's error; the lag-blind model,
    whose rotors jump to the command, does not."""
    p, ts = CRAZYFLIE, 0.05
    spinning = np.array([0.9, 1.05, 0.95, 1.1]) * p.hover_rotor_speed
    command = np.array([1.1, 0.9, 1.05, 0.97])
    plant = RigidBodyPlant(p, PlantSettings(motor_dynamics=True), plant_step=0.001)
    plant.reset(MOVING, spinning)
    truth = plant.advance(command * p.hover_rotor_speed, ts, np.zeros((50, 3)), np.zeros(3),
                          np.zeros(6))
    lagged = np.asarray(shooting_function(p, ts, 2, p.motor_time_constant)(
        np.concatenate([MOVING, spinning / p.hover_rotor_speed]), command)).ravel()
    blind = np.asarray(shooting_function(p, ts, 2)(MOVING, command)).ravel()
    assert np.allclose(lagged[12:] * p.hover_rotor_speed, truth.rotor_speeds, rtol=1e-9)
    lag_error = np.abs(lagged[:12] - truth.state).max()
    assert lag_error < 1e-4
    assert np.abs(blind - truth.state).max() > 20 * lag_error


def test_a_lag_far_shorter_than_the_step_is_exact_and_stable():
    """5 ms motors in 25 ms RK4 steps (explicit RK4 on the lag would diverge: h / tau = 5)."""
    p, tau = preset("hummingbird"), 0.005
    x = np.concatenate([np.zeros(12), np.full(4, 0.9)])
    x[8] = 5.0
    out = np.asarray(shooting_function(p, 0.05, 2, tau)(x, np.ones(4))).ravel()
    assert np.allclose(out[12:], 1.0 - 0.1 * math.exp(-0.05 / tau), rtol=0, atol=1e-15)


@pytest.mark.slow
def test_the_lag_aware_nmpc_flies_the_real_crazyflie_where_the_blind_one_flips():
    """The issue's real Crazyflie (72 ms motors, rotor aero, 10 ms delay), figure-8 at 0.2 Hz
    from on the path: the lag-blind NMPC flips within a second; the lag-aware one tracks."""
    base = load_scenario(EXAMPLES / "agility-crazyflie-real.toml")
    cell = base.with_(controller="nmpc", start="on-path", duration=4.0, steady_from=1.0,
                      trajectory=replace(base.trajectory, frequency=0.2))
    aware = simulate(cell)
    blind = simulate(cell.with_(nmpc=NmpcSettings(motor_model=False, control_delay=0.0)))
    assert aware.status == "ok"
    assert max(flight_metrics(aware, 1.0)["rmse_steady"][a] for a in "xyz") < 0.1
    assert blind.status == "failed" and "tilt" in blind.reason and blind.failed_at < 1.5


@pytest.mark.slow
def test_the_take_off_catch_up_is_bounded():
    """helix-takeoff starts 5.4 m from the path: with the reference moved to within 1 m the
    NMPC stays below 30 deg of tilt; with no bound it flips (80.6 deg at 0.65 s)."""
    takeoff = builtin("helix-takeoff").with_(controller="nmpc", duration=3.0)
    bounded = simulate(takeoff)
    assert bounded.status == "ok"
    assert np.degrees(np.abs(bounded.log.state[:, 9:11]).max()) < 30.0
    free = simulate(takeoff.with_(nmpc=NmpcSettings(max_reference_distance=1e6)))
    assert free.status == "failed" and "tilt" in free.reason


@pytest.mark.slow
def test_the_control_delay_is_predicted_over():
    """60 ms of delay (more than a 50 ms sample, so split): compensated, the NMPC tracks the
    circle (its RMSE is the start from rest, 2.8 cm; < 0.1 mm after 3 s of a 10 s flight);
    flying as if there were none, it flips within a second."""
    delayed = builtin("circle").with_(controller="nmpc", duration=2.0,
                                      faults=FaultSettings(control_delay=0.06))
    compensated = simulate(delayed)
    assert compensated.status == "ok"
    assert max(flight_metrics(compensated, 0.0)["rmse"][a] for a in "xyz") < 0.05
    blind = simulate(delayed.with_(nmpc=NmpcSettings(control_delay=0.0)))
    assert blind.status == "failed" and "tilt" in blind.reason


def test_the_predicted_start_is_where_the_vehicle_is_when_the_command_lands():
    """With 100 ms of delay (two samples) the state the NMPC solves from at sample k is the
    plant's state at sample k + 2, to the integrators' difference."""
    from quadmpc.controllers.registry import make_controller

    delayed = builtin("circle").with_(controller="nmpc", duration=2.0,
                                      faults=FaultSettings(control_delay=0.1))
    controller, starts = make_controller(delayed), []
    solve_from = controller._start
    controller._start = lambda *args: starts.append(solve_from(*args)) or starts[-1]
    flight = simulate(delayed, controller=controller)
    assert flight.status == "ok"
    predicted, flown = np.array(starts)[:-2], flight.log.state[2:]
    assert np.abs(predicted - flown).max() < 1e-4
    assert np.abs(flight.log.state[:-2] - flown).max() > 1e-2  # the delay matters
