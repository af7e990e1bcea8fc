"""Issue 12: the plant interface, motor dynamics, rotor aerodynamics, RotorPy, presets."""

import math

import numpy as np
import pytest

from quadmpc.model.mixer import mixing_matrix, rotor_geometry
from quadmpc.model.params import PRESETS, QuadrotorParams, preset
from quadmpc.plants import Plant, PlantSettings, PlantStep
from quadmpc.plants.rigid_body import RigidBodyPlant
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


PEERS = ("nmpc", "tinympc")  # flown from Python, sample by sample: slow, as in test_peers.py


@pytest.mark.parametrize("name", sorted(PRESETS))
@pytest.mark.parametrize("controller", [pytest.param(c, marks=pytest.mark.slow) if c in PEERS
                                        else c for c in sorted(CONTROLLERS)])
def test_every_controller_flies_the_circle_on_every_preset(name, controller):
    # the steady window from 20 s: half a lap (to 40 s), or 5 s for the NMPC, each of whose
    # samples is an optimisation from Python (its error there is below 1e-5 m on both
    # presets over either window, 2026-12-24: 5 s tell as much)
    duration = 25.0 if controller == "nmpc" else 40.0
    result = simulate(builtin("circle").with_(controller=controller, params=preset(name),
                                              duration=duration))
    assert result.status == "ok", result.reason
    assert max(result.rmse(20.0)[k] for k in "xyz") < 0.01


def test_presets_are_chosen_in_toml_and_refused_when_unknown():
    s = scenario_from_table({"params": {"preset": "crazyflie", "mass": 0.03}})
    assert s.params.layout == "x" and s.params.mass == 0.03 and s.params.ixx == 1.657171e-5
    with pytest.raises(ConfigError, match="params.preset"):
        scenario_from_table({"params": {"preset": "bebop"}})


def test_the_simulator_flies_any_object_with_the_plant_interface():
    """On a moving reference (the circle): a plant object that wraps quadmpc's own plant
    flies exactly the built-in flight and is called once per sample; a frozen plant
    stays put (while the built-in plant moves), and a heavier wrapped plant flies a
    different path: the simulator flies what ``plant=`` gives it."""

    class Frozen:
        """A plant that never moves: the simple complete example of docs/model.md."""

        name = "frozen"

        def reset(self, state, rotor_speeds):
            self.state, self.rotor_speeds = np.array(state, float), np.array(rotor_speeds)

        def advance(self, commanded_speeds, duration, wind, force_earth, wrench_body):
            return PlantStep(self.state, self.rotor_speeds, np.zeros(4))

    class Wrapped:
        """quadmpc's own plant behind the interface, counting its calls."""

        name = "wrapped"

        def __init__(self, params):
            self.inner, self.calls = RigidBodyPlant(params), 0

        def reset(self, state, rotor_speeds):
            self.inner.reset(state, rotor_speeds)

        def advance(self, commanded_speeds, duration, wind, force_earth, wrench_body):
            self.calls += 1
            return self.inner.advance(commanded_speeds, duration, wind, force_earth,
                                      wrench_body)

    scenario = builtin("circle").with_(duration=5.0)
    builtin_flight = simulate(scenario)
    frozen, same = Frozen(), Wrapped(scenario.params)
    heavy = Wrapped(QuadrotorParams(mass=1.1 * scenario.params.mass))
    assert isinstance(frozen, Plant) and isinstance(same, Plant)
    still = simulate(scenario, plant=frozen)
    wrapped = simulate(scenario, plant=same)
    heavier = simulate(scenario, plant=heavy)
    assert still.status == wrapped.status == heavier.status == builtin_flight.status == "ok"
    assert np.all(still.log.state == still.log.state[0])
    moved = np.abs(builtin_flight.log.state[:, 6:9] - still.log.state[0, 6:9]).max()
    assert moved > 0.1  # the built-in plant flew off along the circle
    assert same.calls == len(wrapped.log.t) == len(builtin_flight.log.t)
    assert np.abs(wrapped.log.state - builtin_flight.log.state).max() <= 1e-12
    assert np.abs(wrapped.log.inputs - builtin_flight.log.inputs).max() <= 1e-12
    assert np.abs(heavier.log.state[:, 6:9] - builtin_flight.log.state[:, 6:9]).max() > 1e-3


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


def _euler_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body-to-earth rotation of ZYX Euler angles (rad), independently of the package."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()


@pytest.mark.parametrize("speed", [1.0, 3.5])
@pytest.mark.parametrize("direction", [(1, 0, 0), (0.6, 0.8, 0), (0.5, 0.5, -0.7)])
def test_rotor_drag_matches_rotorpy(speed, direction):
    """The aerodynamic wrench (rotor drag, inflow, translational lift, parasitic drag, and
    their moments) against RotorPy's ``compute_body_wrench`` at a tilted attitude, non-zero
    body rates, wind and unequal rotor speeds: forces and moments within 1e-12 relative
    (the two evaluate the same sums in another order: they agree to rounding)."""
    from rotorpy.vehicles.multirotor import Multirotor

    from quadmpc.plants.rigid_body import _aero_wrench
    from quadmpc.plants.rotorpy_backend import rotorpy_params

    params = QuadrotorParams()
    phi, theta, psi = 0.3, -0.25, 1.1
    s = np.zeros(12)
    s[0:3] = speed * np.array(direction) / np.linalg.norm(direction)  # body velocity
    s[3:6] = (0.8, -0.6, 1.2)                                         # body rates
    s[9:12] = (phi, theta, psi)
    wind = np.array([1.5, -2.0, 0.4])
    omega = params.hover_rotor_speed * np.array([0.9, 1.05, 1.1, 0.95])
    aero = np.array([params.rotor_drag, params.inflow_drag, params.translational_lift,
                     *params.parasitic_drag])
    ours = np.empty(6)
    _aero_wrench(s, math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                 math.cos(psi), math.sin(psi), omega, np.ascontiguousarray(rotor_geometry(params)),
                 aero, wind, np.zeros(6), ours)
    airspeed = s[0:3] - _euler_matrix(phi, theta, psi).T @ wind
    with_aero = Multirotor(rotorpy_params(params), aero=True)
    without = Multirotor(rotorpy_params(params), aero=False)
    f1, m1 = with_aero.compute_body_wrench(s[3:6], omega, airspeed)
    f0, m0 = without.compute_body_wrench(s[3:6], omega, airspeed)
    force, moment = f1 - f0, m1 - m0  # the aerodynamic part: thrust and drag torque cancel
    assert np.linalg.norm(ours[:3] - force) <= 1e-12 * np.linalg.norm(force)
    assert np.linalg.norm(ours[3:] - moment) <= 1e-12 * np.linalg.norm(moment)
    assert np.linalg.norm(force) > 0.05 * speed and np.linalg.norm(moment) > 1e-4  # real ones


def _motor_reference(omega0, cmd, tau, limit, times):
    """``Omega' = clip((cmd - Omega) / tau, -L, L)`` integrated by scipy's solve_ivp."""
    from scipy.integrate import solve_ivp

    def rhs(_, w):
        return np.clip((cmd - w) / tau, -limit, limit)

    solution = solve_ivp(rhs, (0.0, times[-1]), omega0, method="DOP853", t_eval=times,
                         rtol=1e-12, atol=1e-9, max_step=tau / 20)
    assert solution.success
    return solution.y.T


@pytest.mark.parametrize("limit", [math.inf, 2e4, 1000.0])
def test_motor_model_matches_solve_ivp_on_both_branches(params, limit):
    """The exact motor solution (:func:`motor_speeds`) against an ODE solver over 8 time
    constants past the end of the slowest ramp: rotors spinning up and down by gaps far
    beyond ``L tau`` (a ramp at the rate limit, then the exponential) and within it (the
    exponential alone), to 1e-6 rad/s."""
    from quadmpc.plants.rigid_body import motor_speeds

    tau = params.motor_time_constant
    hover = params.hover_rotor_speed
    omega0 = np.full(4, hover)
    cmd = hover + np.array([300.0, -250.0, 2.0, -1.0])
    ramp = (300.0 - limit * tau) / limit if math.isfinite(limit) else 0.0
    times = np.linspace(0.0, ramp + 8 * tau, 401)[1:]
    ours = np.empty((len(times), 4))
    for k, t in enumerate(times):
        motor_speeds(omega0, cmd, tau, tau, limit, t, ours[k])
    theirs = _motor_reference(omega0, cmd, tau, limit, times)
    assert np.abs(ours - theirs).max() <= 1e-6
    if math.isfinite(limit) and limit < 1e4:  # the ramp binds: both branches were taken
        rate = np.diff(ours[:, 0]) / np.diff(times)
        assert np.isclose(rate[:50], limit, rtol=1e-9).all() and rate[-1] < 0.01 * limit


def test_the_plant_ramps_then_approaches_the_command_exponentially(params):
    """The plant's rotors through a rate-limited ramp into the exponential approach, flown in
    1 ms samples (each restarting the exact solution from where the last ended), against
    solve_ivp: the samples join up, and the branch switch falls where the gap is ``L tau``."""
    tau, limit = params.motor_time_constant, 1000.0
    plant = RigidBodyPlant(params, PlantSettings(motor_dynamics=True, motor_rate_limit=limit),
                           plant_step=0.001)
    start = np.full(4, params.hover_rotor_speed)
    cmd = start + np.array([120.4, -120.4, 3.0, 0.0])
    plant.reset(state_at_rest([0, 0, 5]), start)
    times = np.arange(1, 151) * 0.001  # the ramp ends at 0.1154 s, inside a sample
    speeds = []
    for _ in times:
        speeds.append(plant.advance(cmd, 0.001, np.zeros((1, 3)), np.zeros(3),
                                    np.zeros(6)).rotor_speeds)
    theirs = _motor_reference(start, cmd, tau, limit, times)
    assert np.abs(np.array(speeds) - theirs).max() <= 1e-6
    gap = np.abs(cmd[0] - np.array(speeds)[:, 0])
    assert gap[times < 0.114].min() > limit * tau and gap[-1] < 0.01 * limit * tau


@pytest.mark.slow
def test_rotorpy_backend_agrees_with_quadmpc_over_a_10_s_circle():
    """10 s of the paper's 100 s: the largest gap over the whole 100 s flight, 1.8e-7 m, is
    at 0.18 s, and the first 10 s hold it (measured 2026-12-24)."""
    scenario = builtin("circle-disturbed").with_(controller="lqr-i", duration=10.0)
    ours = simulate(scenario)
    theirs = simulate(scenario.with_(plant=PlantSettings(kind="rotorpy")))
    assert ours.status == theirs.status == "ok"
    assert np.abs(ours.log.state[:, 6:9] - theirs.log.state[:, 6:9]).max() <= 1e-4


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
