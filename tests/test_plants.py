"""Issue 12: the plant interface, motor dynamics, rotor aerodynamics, RotorPy, presets."""

import math

import numpy as np
import pytest

from quadmpc.model.mixer import mixing_matrix, rotor_geometry
from quadmpc.model.params import PRESETS, QuadrotorParams, preset
from quadmpc.plants import Plant, PlantSettings, PlantStep
from quadmpc.plants.rigid_body import RigidBodyPlant, _stage
from quadmpc.model.mixer import SPIN
from quadmpc.model.dynamics import plant_constants
from quadmpc.controllers.registry import CONTROLLERS
from quadmpc.scenarios import builtin, scenario_from_table, simulate
from quadmpc.model.state import state_at_rest
from quadmpc.validation import ConfigError

def test_plus_layout_is_eq_13_14_entry_for_entry(params):
    ct, cq, arm = params.thrust_factor, params.torque_factor, params.arm_length
    expected = np.array([[ct, ct, ct, ct], [0, ct * arm, 0, -ct * arm],
                         [-ct * arm, 0, ct * arm, 0], [-cq, cq, -cq, cq]])
    assert np.array_equal(mixing_matrix(params), expected)


def test_x_layout_moments_come_from_the_rotor_positions():
    p = QuadrotorParams(layout="x")
    r = rotor_geometry(p)
    assert np.allclose(np.linalg.norm(r[:, :2], axis=1), p.arm_length)
    w = np.array([1.0, 0.0, 0.0, 0.0]) * 1e5  # rotor 1 alone, front-left
    u = mixing_matrix(p) @ w
    assert u[1] > 0 and u[2] < 0  # lifts the left (+roll) and the front (-pitch)


@pytest.mark.parametrize("name", sorted(PRESETS))
@pytest.mark.parametrize("controller", sorted(CONTROLLERS))
def test_every_controller_flies_the_circle_on_every_preset(name, controller):
    result = simulate(builtin("circle").with_(controller=controller, params=preset(name),
                                              duration=40.0))
    assert result.status == "ok", result.reason
    assert max(result.rmse(20.0)[k] for k in "xyz") < 0.01


def test_presets_are_chosen_in_toml_and_refused_when_unknown():
    s = scenario_from_table({"params": {"preset": "crazyflie", "mass": 0.03}})
    assert s.params.layout == "x" and s.params.mass == 0.03 and s.params.ixx == 1.657171e-5
    with pytest.raises(ConfigError, match="params.preset"):
        scenario_from_table({"params": {"preset": "bebop"}})


def test_the_simulator_flies_any_object_with_the_plant_interface():
    class Frozen:
        """A plant that never moves: the simple complete example of docs/model.md."""

        name = "frozen"

        def reset(self, state, rotor_speeds):
            self.state, self.rotor_speeds = np.array(state, float), np.array(rotor_speeds)

        def advance(self, commanded_speeds, duration, wind, force_earth, wrench_body):
            return PlantStep(self.state, self.rotor_speeds, np.zeros(4))

    plant = Frozen()
    assert isinstance(plant, Plant)
    result = simulate(builtin("hover").with_(duration=2.0), plant=plant)
    assert result.status == "ok" and np.all(result.log.state == result.log.state[0])


def test_motor_step_reaches_63_percent_at_one_time_constant(params):
    tau = params.motor_time_constant
    plant = RigidBodyPlant(params, PlantSettings(motor_dynamics=True), plant_step=tau / 50)
    start = params.hover_rotor_speed
    plant.reset(state_at_rest([0, 0, 5]), np.full(4, start))
    step = plant.advance(np.full(4, start + 100.0), tau, np.zeros((50, 3)), np.zeros(3),
                         np.zeros(6))
    fraction = (step.rotor_speeds - start) / 100.0
    assert fraction == pytest.approx(np.full(4, 1 - math.exp(-1)), abs=0.02 * (1 - math.exp(-1)))


def test_motor_rate_limit_binds(params):
    plant = RigidBodyPlant(params, PlantSettings(motor_dynamics=True, motor_rate_limit=1000.0),
                           plant_step=0.001)
    start = params.hover_rotor_speed
    plant.reset(state_at_rest([0, 0, 5]), np.full(4, start))
    step = plant.advance(np.full(4, start + 300.0), 0.1, np.zeros((100, 3)), np.zeros(3),
                         np.zeros(6))
    assert step.rotor_speeds == pytest.approx(np.full(4, start + 100.0), rel=1e-9)  # 1000 x 0.1


def _aero_force(params, air_velocity, aero: bool) -> np.ndarray:
    """Earth-frame force (N) on a level vehicle at hover speed moving at ``air_velocity``."""
    s = np.zeros(12)
    s[0:3] = air_velocity  # level and yaw 0: body = earth; still air
    omega = np.full(4, params.hover_rotor_speed)
    out = np.empty(12)
    aero_k = np.array([params.rotor_drag, params.inflow_drag, params.translational_lift,
                       *params.parasitic_drag]) * float(aero)
    inputs = mixing_matrix(params) @ omega**2
    _stage(plant_constants(params), s, omega, inputs, float(SPIN @ omega),
           rotor_geometry(params), aero_k, np.zeros(3), np.zeros(6), np.zeros(3),
           np.zeros(3), np.empty(6), out)
    return params.mass * out[0:3]


@pytest.mark.parametrize("speed", [1.0, 2.0, 3.5, 5.0])
@pytest.mark.parametrize("direction", [(1, 0, 0), (0.6, 0.8, 0), (0.5, 0.5, -0.7)])
def test_rotor_drag_matches_rotorpy(speed, direction):
    pytest.importorskip("rotorpy", reason="RotorPy is not installed (pip install quadmpc[rotorpy])")
    from rotorpy.vehicles.multirotor import Multirotor

    from quadmpc.plants.rotorpy_backend import rotorpy_params

    params = QuadrotorParams()
    v = speed * np.array(direction) / np.linalg.norm(direction)
    ours = _aero_force(params, v, True) - _aero_force(params, v, False)
    vehicle = Multirotor(rotorpy_params(params), aero=True)
    omega = np.full(4, params.hover_rotor_speed)
    force, _ = vehicle.compute_body_wrench(np.zeros(3), omega, v)
    theirs = force - np.array([0, 0, 4 * params.thrust_factor * omega[0] ** 2])
    assert np.linalg.norm(ours - theirs) <= 0.1 * np.linalg.norm(theirs)
    assert np.linalg.norm(theirs) > 0.05 * speed  # a real force, not two zeros agreeing


def test_rotorpy_backend_agrees_with_quadmpc_over_a_100_s_circle():
    pytest.importorskip("rotorpy", reason="RotorPy is not installed (pip install quadmpc[rotorpy])")
    scenario = builtin("circle-disturbed").with_(controller="lqr-i")
    ours = simulate(scenario)
    theirs = simulate(scenario.with_(plant=PlantSettings(kind="rotorpy")))
    assert ours.status == theirs.status == "ok"
    assert np.abs(ours.log.state[:, 6:9] - theirs.log.state[:, 6:9]).max() <= 1e-4


def test_motors_and_aero_on_both_backends_agree():
    pytest.importorskip("rotorpy", reason="RotorPy is not installed (pip install quadmpc[rotorpy])")
    full = PlantSettings(motor_dynamics=True, rotor_aero=True)
    scenario = builtin("circle").with_(controller="lpv-mpc-of", duration=20.0, plant=full)
    ours = simulate(scenario)
    theirs = simulate(scenario.with_(plant=PlantSettings(kind="rotorpy", motor_dynamics=True,
                                                         rotor_aero=True)))
    assert ours.status == theirs.status == "ok"
    assert np.abs(ours.log.state[:, 6:9] - theirs.log.state[:, 6:9]).max() <= 1e-3


@pytest.mark.parametrize("table,field", [
    ({"plant": {"kind": "gazebo"}}, "plant.kind"),
    ({"plant": {"motor_rate_limit": -5.0}}, "plant.motor_rate_limit"),
    ({"params": {"motor_time_constant": -0.01}}, "params.motor_time_constant"),
    ({"params": {"rotor_drag": -1.0}}, "params.rotor_drag"),
    ({"params": {"layout": "hex"}}, "params.layout"),
])
def test_bad_plant_settings_name_the_field(table, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        scenario_from_table(table)


def test_rotorpy_missing_is_one_clear_error(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "rotorpy" else real(name, *a))
    with pytest.raises(ConfigError, match="plant.kind: 'rotorpy' needs RotorPy"):
        PlantSettings(kind="rotorpy")
