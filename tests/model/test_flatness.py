"""Differential flatness (quadmpc.model.flatness) and the on-path start.

The flat map is checked against the plant's own equations (the state it gives, moved
along the path, must have the derivative the plant's eq 1, 3, 11 give it under the inputs
it gives) and each derivative against finite differences of the quantity below it.
"""

import math

import numpy as np
import pytest

from quadmpc.model.dynamics import earth_velocity, state_derivative
from quadmpc.model.flatness import (flat_state, rotor_inputs_on_path, state_on_path,
                                    thrust_per_mass, tilt)
from quadmpc.model.params import preset
from quadmpc.scenarios import builtin
from quadmpc.trajectories import Circle, Helix, Lemniscate, Trajectory

PATHS = {
    "figure-8 0.3 Hz heading": Lemniscate(amplitude=2.0, frequency=0.3, yaw="heading"),
    "figure-8 0.2 Hz yaw 0": Lemniscate(amplitude=2.0, frequency=0.2, yaw=0.0),
    "helix 0.2 Hz heading": Helix(radius=1.5, frequency=0.2, climb_time=10.0),
    "circle 0.1 Hz yaw 0.7": Circle(radius=2.0, frequency=0.1, yaw=0.7),
}
H = 1e-5  # s: central differences, error ~h^2 * (fourth derivative) ~ 1e-9 here


def _flat_at(path, t):
    return flat_state(path.flat_outputs(t), 9.81)


@pytest.mark.parametrize("name", PATHS)
def test_each_derivative_is_the_rate_of_the_one_below(name):
    path = PATHS[name]
    for t in np.random.default_rng(3).uniform(0.3, 8.0, 6):
        now, before, after = _flat_at(path, t), _flat_at(path, t - H), _flat_at(path, t + H)
        for value, rate in (("euler", "euler_rates"), ("euler_rates", "euler_accelerations"),
                            ("body_rates", "body_accelerations"),
                            ("thrust_per_mass", "thrust_per_mass_rate")):
            numeric = (np.asarray(getattr(after, value)) - getattr(before, value)) / (2 * H)
            np.testing.assert_allclose(getattr(now, rate), numeric, rtol=1e-5, atol=1e-6,
                                       err_msg=f"{rate} at t = {t:.3f}")


@pytest.mark.parametrize("name", PATHS)
def test_the_flat_state_moves_as_the_plant_equations_say(name):
    """d/dt state_on_path(t) = f(state_on_path(t), U_on_path(t)): the map is the plant's."""
    p = preset("crazyflie")
    path = PATHS[name]
    for t in np.random.default_rng(4).uniform(0.3, 8.0, 6):
        state = state_on_path(path.flat_outputs(t), p.gravity)
        numeric = (state_on_path(path.flat_outputs(t + H), p.gravity)
                   - state_on_path(path.flat_outputs(t - H), p.gravity)) / (2 * H)
        spin = 1200.0  # rad/s of net rotor speed: the gyroscopic term must cancel too
        inputs = rotor_inputs_on_path(path.flat_outputs(t), p.mass, (p.ixx, p.iyy, p.izz),
                                      p.jtp, spin, p.gravity)
        model = state_derivative(p, state, inputs, spin, np.zeros(3), np.zeros(6))
        np.testing.assert_allclose(model, numeric, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(earth_velocity(state), path.kinematics(t)[1], atol=1e-12)


@pytest.mark.parametrize("name", PATHS)
def test_the_built_in_jerk_and_snap_are_the_rates_of_the_acceleration(name):
    path = PATHS[name]
    for t in (0.0, 1.3, 4.7):
        exact = path.higher_derivatives(t)
        numeric = Trajectory.higher_derivatives(path, t)  # the base class's differences
        for got, want in zip(exact, numeric):
            np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)


def test_demand_of_the_figure_8_matches_the_spec():
    """SPEC 13: A = 2 m lemniscate, peak horizontal g and thrust-to-weight at 0.1-0.3 Hz."""
    t = np.linspace(0.0, 10.0, 200001)
    for f, g_peak, ratio in ((0.1, 0.171, 1.015), (0.2, 0.684, 1.212), (0.3, 1.539, 1.836)):
        acc = Lemniscate(amplitude=2.0, frequency=f).kinematics(t)[2]
        assert np.hypot(acc[0], acc[1]).max() / 9.81 == pytest.approx(g_peak, abs=1.5e-3)
        assert thrust_per_mass(acc, 9.81).max() / 9.81 == pytest.approx(ratio, abs=1.5e-3)
        assert tilt(acc, 9.81).max() == pytest.approx(math.atan(g_peak * 9.81 / 9.81), 1e-3)


def test_an_on_path_start_is_on_the_path_in_motion_with_rotors_that_fly_it():
    s = builtin("circle").with_(trajectory=Lemniscate(amplitude=2.0, frequency=0.3),
                                start="on-path", params=preset("hummingbird"))
    state, speeds = s.initial_state(), s.initial_rotor_speeds()
    pos, vel, acc = s.trajectory.kinematics(0.0)
    np.testing.assert_allclose(state[6:9], pos, atol=1e-12)
    np.testing.assert_allclose(earth_velocity(state), vel, atol=1e-12)
    p = s.params
    model = state_derivative(p, state, p_inputs(p, speeds), speeds @ [1, -1, 1, -1],
                             np.zeros(3), np.zeros(6))
    # the earth acceleration the rotors give equals the path's, to the speeds' rounding
    dt = 1e-6
    moved = state + dt * model
    np.testing.assert_allclose((earth_velocity(moved) - earth_velocity(state)) / dt, acc,
                               atol=1e-3)
    rest = s.with_(start="reference")
    assert np.all(rest.initial_rotor_speeds() == p.hover_rotor_speed)
    assert np.linalg.norm(earth_velocity(rest.initial_state())) == 0.0


def p_inputs(p, speeds):  # noqa: D103
    from quadmpc.model.mixer import inputs_from_rotor_speeds
    return inputs_from_rotor_speeds(p, speeds)


def test_the_rotor_speeds_on_path_are_one_fixed_point_for_start_and_check():
    """The speeds that fly the flat outputs: their thrust and moments (gyroscopic term at
    their own net speed) are the flat map's; the on-path start and the feasibility check
    both take them (the start clipped to the rotors, the check not)."""
    from quadmpc.experiments.feasibility import _state_at
    from quadmpc.model.flatness import rotor_speeds_on_path
    from quadmpc.model.mixer import inputs_from_rotor_speeds

    p = preset("crazyflie")
    s = builtin("circle").with_(trajectory=Lemniscate(amplitude=2.0, frequency=0.3),
                                start="on-path", params=p)
    for t in (0.0, 0.7, 1.9):
        f = s.trajectory.flat_outputs(t)
        speeds = rotor_speeds_on_path(f, p)
        needed = rotor_inputs_on_path(f, p.mass, p.inertia, p.jtp, speeds @ [1, -1, 1, -1],
                                      p.gravity)
        np.testing.assert_allclose(inputs_from_rotor_speeds(p, speeds), needed,
                                   rtol=1e-6, atol=1e-12 * p.weight)  # 3 passes
        np.testing.assert_allclose(_state_at(s, t)[2:], speeds, rtol=1e-12)
    np.testing.assert_array_equal(
        s.initial_rotor_speeds(), rotor_speeds_on_path(s.trajectory.flat_outputs(0.0), p,
                                                       limit=True))
    fast = s.with_(trajectory=Lemniscate(amplitude=2.0, frequency=0.6))  # 6.2 g: no rotor can
    beyond = rotor_speeds_on_path(fast.trajectory.flat_outputs(0.3), p)
    assert beyond.max() > p.rotor_max  # the check sees the demand whole ...
    assert fast.initial_rotor_speeds().max() <= p.rotor_max  # ... the start is clipped
