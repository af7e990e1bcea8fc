"""The agile lpv-mpc-of: flatness preview, thrust-margin tilt limit, the large-angle model.

The preview's references are checked against the flat map (:mod:`quadmpc.model.flatness`),
the thrust-vector limit where it binds, the large-angle drift against a finite difference of
eq 3, and the whole at speed: on the fast figure-8 the preview flies several times closer
than the held references, and the paper's ``lpv-mpc`` flies its pinned bits
(tests/paper_pins.py) whatever the agile settings. The lag rule is checked on both presets
and where it binds (the real Crazyflie at 0.3 Hz), the delay prediction and the drag model
against their exact references.
"""

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from quadmpc.controllers.lpv_mpc._actuator_mpc_kernel import (euler_drift_moment,
                                                              euler_rate_matrix)
from quadmpc.controllers.lpv_mpc._preview_kernel import (CORRECTION, MEMORY_SIZE,
                                                         agile_position_law,
                                                         limit_thrust_vector,
                                                         preview_references)
from quadmpc.controllers.lpv_mpc.disturbance_observer import OffsetFreeSettings
from quadmpc.model.dynamics import rotation_matrix
from quadmpc.model.flatness import flat_state
from quadmpc.model.params import preset
from quadmpc.scenarios import builtin, load_scenario, simulate
from quadmpc.trajectories import Lemniscate
import quadmpc.simulation.flight as simulator
from paper_pins import NAMES, PINS, SEED, column_hashes, pinned_flights


G = 9.81
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_preview_references_are_the_reference_attitude_over_the_horizon():
    """With no feedback correction, each horizon instant's roll and pitch are the flat map's
    (the attitude a rigid quadrotor flying the path exactly has there)."""
    path = Lemniscate(amplitude=2.0, frequency=0.3, yaw=0.0)
    times = np.linspace(1.0, 1.2, 10)
    accelerations = np.array([path.sample(t).acceleration for t in times])
    yaws = np.array([path.yaw_at(t) for t in times])
    refs = preview_references(np.zeros(MEMORY_SIZE), accelerations, yaws, G, 1e9,
                              math.radians(89.0))
    expected = np.array([flat_state(path.flat_outputs(t), G).euler for t in times])
    assert np.ptp(expected[:, 0]) > 0.2  # the attitude moves over the horizon
    np.testing.assert_allclose(refs, expected, atol=1e-12)


def test_the_feedback_correction_moves_every_horizon_reference():
    memory = np.zeros(MEMORY_SIZE)
    memory[CORRECTION + 1] = -2.0  # the position loop asks for 2 m/s^2 towards -y
    refs = preview_references(memory, np.zeros((3, 3)), np.zeros(3), G, 1e9, 1.0)
    np.testing.assert_allclose(refs[:, 0], math.atan(2.0 / G))  # roll right, as eq 23
    np.testing.assert_allclose(refs[:, 1:], 0.0)


def test_the_thrust_limit_keeps_the_vertical_and_shortens_the_horizontal():
    v = np.array([30.0, 0.0, 2.0])
    limited = limit_thrust_vector(v, G, 20.0, math.radians(80.0))
    assert limited[2] == v[2]  # vertical first
    assert math.hypot(limited[0], limited[2] + G) == pytest.approx(20.0)
    assert limited[0] > 0.0 and limited[1] == 0.0
    tilted = limit_thrust_vector(v, G, 1e3, math.radians(45.0))
    assert math.atan2(tilted[0], tilted[2] + G) == pytest.approx(math.radians(45.0))
    inside = np.array([1.0, -1.0, 0.5])
    np.testing.assert_array_equal(limit_thrust_vector(inside, G, 20.0, 1.0), inside)
    climbing = limit_thrust_vector(np.array([5.0, 0.0, 25.0]), G, 20.0, 1.0)
    np.testing.assert_array_equal(climbing, [0.0, 0.0, 20.0 - G])  # all of it vertical


def test_the_thrust_axis_is_tracked_at_the_measured_yaw():
    """Yawed 0.5 rad off its reference, the outer sample's roll and pitch still point the
    thrust axis (with the measured yaw) along the wanted acceleration, and so do the
    horizon's."""
    memory = np.zeros(MEMORY_SIZE)
    k1, k2 = np.full(3, -4.0), np.full(3, -3.0)
    error = np.array([0.3, -0.2, 0.1])
    acceleration = np.array([2.0, -1.0, 0.5])
    yaw_ref, yaw = 0.2, 0.7
    u1, phi, theta = agile_position_law(np.zeros(3), np.zeros(3), error, np.zeros(3),
                                        acceleration, yaw_ref, yaw, k1, k2, np.zeros(3), 1.0,
                                        G, 1.2, math.inf, 1e3, memory)
    wanted = acceleration - k1 * error + np.array([0.0, 0.0, G])
    axis = rotation_matrix(phi, theta, yaw)[:, 2]
    np.testing.assert_allclose(axis * u1, wanted, atol=1e-12)
    refs = preview_references(memory, acceleration[None, :], np.array([yaw_ref]), G, 1e3, 1.2)
    np.testing.assert_allclose(rotation_matrix(refs[0, 0], refs[0, 1], yaw)[:, 2],
                               wanted / np.linalg.norm(wanted), atol=1e-12)


def test_the_large_angle_drift_is_eq_3s_own():
    """T J^-1 (the drift moment) = T' w: the Euler accelerations eq 3 adds to T w'."""
    c = np.array([1.0, G, 0.01, 0.02, 0.03, 0.0, 1.0])
    rng = np.random.default_rng(1)
    for _ in range(5):
        phi, theta, psi = rng.uniform(-1.0, 1.0, 3)
        w = rng.uniform(-3.0, 3.0, 3)
        eta_dot = euler_rate_matrix(phi, theta) @ w
        x = np.array([phi, eta_dot[0], theta, eta_dot[1], psi, eta_dot[2]])
        h = 1e-6
        rate = (euler_rate_matrix(phi + h * eta_dot[0], theta + h * eta_dot[1])
                - euler_rate_matrix(phi - h * eta_dot[0], theta - h * eta_dot[1])) / (2 * h)
        drift = euler_drift_moment(c, x) / c[2:5]
        np.testing.assert_allclose(euler_rate_matrix(phi, theta) @ drift, rate @ w,
                                   atol=1e-8)


@pytest.fixture(scope="module")
def fast_figure_eight():
    """The Crazyflie's 0.3 Hz figure-8 (1.5 g, 82 % of its thrust) for 8 s, with the preview
    and with the held references of before."""
    base = builtin("lemniscate")  # benchmarks/agile_grid.py's ideal Crazyflie cell, shorter
    s = base.with_(controller="lpv-mpc-of", params=preset("crazyflie"), duration=8.0,
                   start="on-path", trajectory=Lemniscate(amplitude=2.0, frequency=0.3,
                                                          altitude=base.trajectory.altitude,
                                                          yaw=0.0),
                   disturbance=replace(base.disturbance, enabled=False))
    held = s.with_(offset_free=replace(s.offset_free, preview=False,
                                       large_angle_model=False))
    return simulate(s), simulate(held)


def test_the_preview_reaches_the_mpc_at_speed(fast_figure_eight):
    preview, held = fast_figure_eight
    assert preview.status == "ok" and held.status == "ok"
    worst = max(preview.rmse(5.0)[a] for a in "xyz")
    assert worst < 0.05  # measured 0.014 m on this 8 s flight
    assert worst < 0.2 * max(held.rmse(5.0)[a] for a in "xyz")  # held: 0.86 m


@pytest.mark.skipif(not simulator.COMPILE_FLIGHTS,
                    reason="pinned on the compiled flight (numba and a POSIX clock)")
@pytest.mark.parametrize("name", NAMES)
def test_the_papers_cascade_flies_its_pinned_bits_whatever_the_agile_settings(name):
    """Every log column of the paper's lpv-mpc, 10 s, hashed against tests/data (written by
    tests/paper_pins.py): any change of the paper's numbers fails here, and so does an agile
    setting reaching the paper's cascade."""
    pinned = json.loads(PINS.read_text())[name]
    scenario = pinned_flights()[name]
    agile = scenario.with_(offset_free=OffsetFreeSettings(preview=False, thrust_margin=0.5,
                                                          max_tilt_deg=10.0,
                                                          large_angle_model=False))
    for flown in (scenario, agile):
        result = simulate(flown, seed=SEED)
        assert result.status == "ok", result.reason
        hashes = column_hashes(result)
        assert [c for c in pinned if hashes.get(c) != pinned[c]] == [] and hashes == pinned


def test_the_export_refuses_the_agile_cascade_in_one_line(tmp_path, capsys):
    from quadmpc.cli import main

    assert main(["export", "circle", "--controller", "lpv-mpc-of", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("quadmpc: error: offset_free.preview:") and "\n" not in err
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("section, refused", [
    ('[plant]\nmotor_dynamics = true\nrotor_aero = true\n', "offset_free.drag_model"),
    ('[plant]\nmotor_dynamics = true\n[faults]\ncontrol_delay = 0.01\n',
     "offset_free.control_delay")])
def test_the_export_refuses_the_models_its_c_step_lacks(tmp_path, capsys, section, refused):
    """The drag model (a plant with rotor aerodynamics) and the delay prediction (the
    Crazyflie's slow motors with a delay) are not in the C step: one line, nothing written."""
    from quadmpc.cli import main

    toml = tmp_path / "s.toml"
    toml.write_text('base = "circle"\ncontroller = "lpv-mpc-of"\n[params]\npreset = '
                    '"crazyflie"\n[offset_free]\npreview = false\nlarge_angle_model = false\n'
                    + section)
    out = tmp_path / "out"
    assert main(["export", str(toml), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"quadmpc: error: {refused}:") and "\n" not in err
    assert not out.exists() or not any(out.iterdir())


def test_the_thrust_lead_is_the_motor_lag_times_the_paths_thrust_rate():
    from quadmpc.controllers.lpv_mpc._cascade_kernel import THRUST_LEAD, led_thrust

    p, path, t, dt = preset("crazyflie"), Lemniscate(amplitude=2.0, frequency=0.3), 0.4, 0.02
    vehicle = np.array([p.mass, p.gravity, math.radians(70.0), 0.0, 10.0, 0.02, 2.0, 1e3, 0.0])
    a_now, a_next = path.sample(t).acceleration, path.sample(t + dt).acceleration
    memory = np.zeros(MEMORY_SIZE)
    assert led_thrust(0.3, memory, a_now, a_next, dt, vehicle) == 0.3  # no lag: no lead
    vehicle[THRUST_LEAD] = p.motor_time_constant
    lead = led_thrust(0.3, memory, a_now, a_next, dt, vehicle) - 0.3
    jerk = path.higher_derivatives(t + dt / 2)[0]  # the difference is central at t + dt/2
    c = path.sample(t + dt / 2).acceleration + [0.0, 0.0, p.gravity]
    expected = p.mass * p.motor_time_constant * (c @ jerk) / np.linalg.norm(c)
    assert abs(expected) > 0.01 * p.weight  # the path's thrust moves: the lead is not nil
    assert lead == pytest.approx(expected, rel=2e-3)


def test_the_lag_rule_slows_only_the_loops_a_slow_motor_cannot_follow():
    """Hummingbird (5 ms): every setting as set. Crazyflie (72 ms): the vertical poles
    slowed by one factor to 1 / (2 tau), the vertical force estimate sped up by its square, the
    horizon to 5 tau in whole steps, U1 led and the initial state predicted over the control
    delay."""
    from quadmpc.controllers.lpv_mpc.lag_rule import lag_aware

    s = OffsetFreeSettings()
    fast = lag_aware(s, preset("hummingbird"), 0.02)
    assert fast == replace(s, thrust_lead=False, delay_state=False)  # the state not predicted
    cf = preset("crazyflie")
    slow = lag_aware(s, cf, 0.02)
    assert max(abs(p) for p in slow.poles_z) == pytest.approx(1.0 / (2.0 * 0.072))
    assert slow.poles_z[0] / slow.poles_z[1] == pytest.approx(s.poles_z[0] / s.poles_z[1])
    assert slow.horizon_time == pytest.approx(0.36) and slow.thrust_lead is True
    assert slow.poles_xy == s.poles_xy and slow.delay_state is True
    slower = slow.poles_z[1] / s.poles_z[1]  # the stiffness p1 p2 falls by slower^2 ...
    assert slow.vertical_force_time_constant == pytest.approx(s.force_time_constant * slower**2)
    assert slow.force_time_constant == s.force_time_constant  # ... the vertical one keeps it
    assert slow.moment_time_constant == s.moment_time_constant
    assert slow.control_delay is None and fast.control_delay is None  # the scenario's
    assert lag_aware(slow, cf, 0.02) == slow  # applied twice: the same
    off = replace(s, lag_rule=False, thrust_lead=False, delay_state=False)
    assert lag_aware(off, cf, 0.02) == off
    assert lag_aware(replace(s, motor_model=False), cf, 0.02).poles_z == s.poles_z


def test_the_defaults_fly_the_real_crazyflie_at_0_3_hz():
    """benchmarks/agile_grid.py's hardest cell (72 ms motors, rotor aerodynamics, 10 ms of
    delay, 82 % of the largest thrust), 10 s, at the defaults (the lag rule, the drag
    model); without the rule (the poles and horizon of a fast vehicle) it does not fly."""
    from quadmpc.environment.faults import FaultSettings
    from quadmpc.plants import PlantSettings

    base = builtin("lemniscate")
    s = base.with_(controller="lpv-mpc-of", params=preset("crazyflie"), duration=10.0,
                   start="on-path", trajectory=Lemniscate(amplitude=2.0, frequency=0.3,
                                                          altitude=base.trajectory.altitude,
                                                          yaw=0.0),
                   disturbance=replace(base.disturbance, enabled=False),
                   plant=PlantSettings(motor_dynamics=True, rotor_aero=True),
                   faults=FaultSettings(control_delay=0.01))
    ruled = simulate(s)
    unruled = simulate(s.with_(offset_free=replace(s.offset_free, lag_rule=False,
                                                   thrust_lead=False)))
    assert ruled.status == "ok"
    worst = max(ruled.rmse(5.0)[a] for a in "xyz")
    assert worst < 0.05  # measured 0.018 m over 30 s
    assert unruled.status != "ok" or max(unruled.rmse(5.0)[a] for a in "xyz") > 3 * worst


def test_the_faster_force_observer_holds_the_slowed_vertical_loop_in_wind():
    """examples/crazyflie-real.toml (72 ms motors, 3 m/s wind), 15 s: the lag rule's force
    observer's vertical estimate (0.3 s x f^2, f the vertical poles' slow-down) holds the
    altitude closer than the same rule with it left at 0.3 s (measured over 40 s, seeds 0-2:
    z 1.4 against 2.1 mm)."""
    from quadmpc.controllers.lpv_mpc.lag_rule import lag_aware

    s = load_scenario(EXAMPLES / "crazyflie-real.toml").with_(controller="lpv-mpc-of",
                                                               duration=15.0)
    slow = lag_aware(s.offset_free, s.params, 0.02)
    factor = slow.vertical_force_time_constant / s.offset_free.force_time_constant
    assert factor < 0.5  # the rule binds on this vehicle
    kept = s.with_(offset_free=replace(s.offset_free,  # the rule's poles, the old observer
                                       vertical_force_time_constant=0.3 / factor))
    fast, old = simulate(s, seed=0), simulate(kept, seed=0)
    assert fast.status == "ok" and old.status == "ok"
    assert fast.rmse(5.0)["z"] < 0.8 * old.rmse(5.0)["z"]


def test_the_plan_starts_one_control_delay_ahead():
    """The lag model's state over the delay is the matrix exponential's with the last
    command held (or the state itself, without the state prediction); references on a ramp
    move along it by exactly the delay."""
    from scipy.linalg import expm

    from quadmpc.controllers.lpv_mpc._actuator_mpc_kernel import (lag_model,
                                                                  predicted_with_block,
                                                                  zoh_block)
    from quadmpc.model.dynamics import plant_constants

    rng = np.random.default_rng(4)
    c = plant_constants(preset("crazyflie"))
    x = rng.normal(size=6)
    A, G = lag_model(c, x, 300.0, 0.072)
    z, u, d = rng.normal(size=9), rng.normal(size=3) * 1e-4, rng.normal(size=3) * 1e-5
    horizon, period, delay = 6, 0.02, 0.013
    times = period * np.arange(1, horizon + 1)
    refs = np.column_stack([0.1 + 2.0 * times, -0.3 * times, 0.05 + 0.0 * times]).reshape(-1)
    Phi_d, Gamma_d = zoh_block(A, G, delay)
    ahead, moved = predicted_with_block(Phi_d, Gamma_d, z, u, d, refs, delay, period, horizon,
                                        True)
    held, moved_too = predicted_with_block(Phi_d, Gamma_d, z, u, d, refs, delay, period,
                                           horizon, False)
    np.testing.assert_array_equal(held, z)  # the references only (fast motors)
    np.testing.assert_array_equal(moved_too, moved)
    block = np.zeros((15, 15))
    block[:9, :9], block[:9, 9:] = A, G
    M = expm(block * delay)
    np.testing.assert_allclose(ahead, M[:9, :9] @ z + M[:9, 9:] @ np.concatenate([u, d]),
                               rtol=1e-9, atol=1e-12)
    shifted = np.column_stack([0.1 + 2.0 * (times + delay), -0.3 * (times + delay),
                               0.05 + 0.0 * times]).reshape(-1)
    np.testing.assert_allclose(moved, shifted, atol=1e-12)
    assert np.abs(ahead - z).max() > 1e-3  # the delay moves the state


def test_the_period_block_composed_from_the_delay_block_is_the_matrix_exponential():
    """With the period a whole number of delays the step composes the period's ZOH block
    from the delay's (one series instead of two): both blocks match scipy's expm, and a
    delay that does not divide the period takes the two series."""
    from scipy.linalg import expm

    from quadmpc.controllers.lpv_mpc._actuator_mpc_kernel import lag_model, zoh_blocks
    from quadmpc.model.dynamics import plant_constants

    rng = np.random.default_rng(5)
    A, G = lag_model(plant_constants(preset("crazyflie")), rng.normal(size=6), 300.0, 0.072)
    block = np.zeros((15, 15))
    block[:9, :9], block[:9, 9:] = A, G
    for delay in (0.02, 0.01, 0.005, 0.013, 0.03):
        Phi, Gamma, Phi_d, Gamma_d = zoh_blocks(A, G, 0.02, delay)
        for (P, Q), t in (((Phi, Gamma), 0.02), ((Phi_d, Gamma_d), delay)):
            M = expm(block * t)
            np.testing.assert_allclose(P, M[:9, :9], rtol=1e-12, atol=1e-13)
            np.testing.assert_allclose(Q, M[:9, 9:], rtol=1e-12, atol=1e-15)


def test_the_drag_model_is_the_plants_rotor_aerodynamics_at_its_assumptions():
    """With equal rotor speeds, no body rates and still air, the observer's drag model is
    the plant's lumped rotor aerodynamics (plants/rigid_body.py) force for force."""
    from quadmpc.controllers.lpv_mpc.disturbance_observer import (drag_acceleration,
                                                                  drag_constants)
    from quadmpc.model.dynamics import plant_constants
    from quadmpc.model.mixer import rotor_geometry
    from quadmpc.plants.rigid_body import _aero_wrench

    for name in ("hummingbird", "crazyflie"):
        p = preset(name)
        c = np.concatenate([plant_constants(p), drag_constants(p)])
        s = np.zeros(12)
        s[0:3], s[9:12] = (2.5, -1.2, 0.4), (0.3, -0.2, 0.7)
        omega = np.full(4, 1.1 * p.hover_rotor_speed)
        thrust = 4.0 * p.thrust_factor * omega[0] ** 2
        aero = np.array([p.rotor_drag, p.inflow_drag, p.translational_lift,
                         *p.parasitic_drag])
        wrench = np.zeros(6)
        angles = [f(a) for a in s[9:12] for f in (math.cos, math.sin)]
        _aero_wrench(s, *angles, omega, np.ascontiguousarray(rotor_geometry(p)), aero,
                     np.zeros(3), np.zeros(6), wrench)
        model = np.zeros(3)
        drag_acceleration(c, s, thrust, model)
        np.testing.assert_allclose(model, wrench[:3] / p.mass, rtol=1e-9)
        assert np.linalg.norm(model) > 0.05  # m/s^2: a force worth modelling


def test_the_thrust_lead_flies_alike_compiled_and_block_by_block():
    from quadmpc.controllers.lpv_mpc.attitude_mpc import MpcSettings

    base = builtin("lemniscate")  # the ideal Crazyflie at 0.3 Hz: U1 moves by 0.2 N a second
    s = base.with_(controller="lpv-mpc-of", params=preset("crazyflie"), duration=2.0,
                   start="on-path", trajectory=Lemniscate(amplitude=2.0, frequency=0.3,
                                                          altitude=base.trajectory.altitude,
                                                          yaw=0.0),
                   disturbance=replace(base.disturbance, enabled=False))
    s = s.with_(offset_free=replace(s.offset_free, thrust_lead=True))
    compiled = simulate(s)
    blocks = simulate(s.with_(mpc=MpcSettings(solver="daqp")))
    unled = simulate(s.with_(offset_free=replace(s.offset_free, thrust_lead=False)))
    assert compiled.status == blocks.status == unled.status == "ok"
    assert np.abs(compiled.log.state - blocks.log.state).max() <= 1e-9
    assert np.abs(compiled.log.inputs - blocks.log.inputs).max() <= 1e-9
    assert np.abs(compiled.log.inputs[:, 0] - unled.log.inputs[:, 0]).max() > 1e-3  # it leads
