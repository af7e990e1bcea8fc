import math

import numpy as np
import pytest

from quadmpc.controllers.lpv_mpc.position import PositionSettings, error_gains, position_control
from quadmpc.model.thrust_vector import attitude_references, total_thrust
from quadmpc.trajectories import ReferenceSample


def test_gains_place_the_poles():
    k1, k2 = error_gains((-1.0, -2.0))
    # e_ddot = k1 e + k2 e_dot -> s^2 - k2 s - k1 with roots -1, -2
    assert sorted(np.roots([1.0, -k2, -k1]).real) == pytest.approx([-2.0, -1.0])


def test_hover_reference_gives_weight_and_level(params):
    ref = ReferenceSample(np.array([0, 0, 5.0]), np.zeros(3), np.zeros(3), 0.3)
    u1, phi, theta = position_control(PositionSettings(), params.mass, params.gravity,
                                      np.array([0, 0, 5.0]), np.zeros(3), ref)
    assert u1 == pytest.approx(params.weight, rel=1e-12)
    assert phi == pytest.approx(0.0, abs=1e-15) and theta == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("yaw", [0.1, 0.9, 2.0, 3.0, 4.2, 5.0, 6.1, -1.0, 8.0])
def test_references_invert_eq17(yaw, rng, params):
    # With U1 from eq 21 and the angles of eq 22-24, eq 17 must give back v.
    for v in rng.uniform([-1.5, -1.5, -2.0], [1.5, 1.5, 2.0], size=(10, 3)):
        phi, theta = attitude_references(v, yaw, params.gravity, max_tilt=1.5)
        u1 = total_thrust(v[2], phi, theta, params.mass, params.gravity)
        cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
        cp, sp = math.cos(yaw), math.sin(yaw)
        direction = np.array([cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct])
        acc = direction * u1 / params.mass
        acc[2] -= params.gravity
        assert np.allclose(acc, v, atol=1e-10)


def test_positive_x_error_pitches_forward(params):
    ref = ReferenceSample(np.array([1.0, 0, 5.0]), np.zeros(3), np.zeros(3), 0.0)
    _, phi, theta = position_control(PositionSettings(), params.mass, params.gravity,
                                     np.array([0, 0, 5.0]), np.zeros(3), ref)
    assert theta > 0 and phi == pytest.approx(0.0, abs=1e-15)
