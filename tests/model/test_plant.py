import math

import numpy as np
import pytest

from quadmpc.model import mixer
from quadmpc.controllers.lpv_mpc.attitude_mpc import lpv_matrices
from quadmpc.model.dynamics import (earth_velocity, euler_rates, integrate, rotation_matrix,
                                    state_derivative)
from quadmpc.model.state import P, PHI, PSI, Q, R, THETA, W, Z, state_at_rest

NO_FORCE, NO_WRENCH = np.zeros(3), np.zeros(6)


def deriv(params, state, inputs, omega_net=0.0, force_earth=NO_FORCE, wrench=NO_WRENCH):
    return state_derivative(params, state, np.asarray(inputs, float), omega_net,
                            force_earth, wrench)


def test_hover_rotor_speeds_give_zero_derivative(params):
    speeds = np.full(4, params.hover_rotor_speed)
    inputs = mixer.inputs_from_rotor_speeds(params, speeds)
    state = state_at_rest([1.0, -2.0, 5.0], yaw=0.7)
    d = deriv(params, state, inputs, mixer.net_rotor_speed(speeds))
    assert np.max(np.abs(d)) <= 1e-9
    assert params.hover_rotor_speed / (2 * math.pi / 60) == pytest.approx(4740, abs=5)


def test_free_fall_accelerates_at_g(params):
    state = state_at_rest([0.0, 0.0, 100.0], yaw=0.3)
    assert deriv(params, state, np.zeros(4))[W] == pytest.approx(-params.gravity, abs=1e-12)
    after = integrate(params, state, np.zeros(4), 0.0, NO_FORCE, NO_WRENCH, 2.0, 0.01)
    assert after[Z] == pytest.approx(100.0 - 0.5 * params.gravity * 4.0, abs=1e-9)
    assert earth_velocity(after)[2] == pytest.approx(-params.gravity * 2.0, abs=1e-9)


def test_pure_roll_moment_gives_p_dot(params):
    state = state_at_rest([0, 0, 5])
    d = deriv(params, state, [params.weight, 2e-3, 0.0, 0.0])
    assert d[P] == pytest.approx(2e-3 / params.ixx, rel=1e-12)
    assert d[Q] == 0.0 and d[R] == 0.0


def test_mpc_model_has_the_plants_gyroscopic_term(params):
    omega_net, rate = 80.0, 0.3
    level = state_at_rest([0, 0, 5])
    A, _ = lpv_matrices(params, 0.0, 0.0, omega_net)
    pitching = level.copy()
    pitching[Q] = rate  # at level attitude theta_dot = q
    p_dot = deriv(params, pitching, [params.weight, 0, 0, 0], omega_net)[P]
    assert p_dot != 0.0 and p_dot == pytest.approx(A[1, 3] * rate, rel=1e-12)
    rolling = level.copy()
    rolling[P] = rate
    q_dot = deriv(params, rolling, [params.weight, 0, 0, 0], omega_net)[Q]
    assert q_dot != 0.0 and q_dot == pytest.approx(A[3, 1] * rate, rel=1e-12)


def _angular_momentum(params, state, omega_net):
    """Total angular momentum about the centre of mass, earth frame: R (I w + Jtp Omega z)."""
    body = np.array(params.inertia) * state[3:6] + np.array([0.0, 0.0, params.jtp * omega_net])
    return rotation_matrix(*state[9:12]) @ body


@pytest.mark.parametrize("omega_net", [400.0, -650.0])
def test_torque_free_spin_conserves_total_angular_momentum(omega_net):
    """No moment acts (thrust and gravity pass through the centre of mass), the rotors
    spin unevenly (Omega != 0): R (I w + h) must stay constant (SPEC 2, gyroscopic sign).
    A large Jtp makes the gyroscopic term matter; the old sign conserved R (I w - h)."""
    from quadmpc.model.params import QuadrotorParams

    p = QuadrotorParams(jtp=3e-5)
    s0 = state_at_rest([0.0, 0.0, 5.0])
    s0[3:6] = [0.8, -0.5, 1.5]  # rad/s, about all three (unequal) axes
    inputs = np.array([p.weight, 0.0, 0.0, 0.0])
    L0 = _angular_momentum(p, s0, omega_net)
    s = s0
    for _ in range(100):  # 10 s
        s = integrate(p, s, inputs, omega_net, np.zeros(3), np.zeros(6), 0.1, 0.002)
        assert abs(s[THETA]) < 1.3  # away from the Euler singularity
    drift = np.linalg.norm(_angular_momentum(p, s, omega_net) - L0) / np.linalg.norm(L0)
    assert drift <= 1e-9
    assert np.linalg.norm(s[3:6] - s0[3:6]) > 0.1  # the body really tumbled


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_rotation_is_orthonormal_and_zyx(rng):
    for phi, theta, psi in rng.uniform(-1.4, 1.4, size=(20, 3)):
        Rm = rotation_matrix(phi, theta, psi)
        assert np.allclose(Rm.T @ Rm, np.eye(3), atol=1e-14)
        assert np.linalg.det(Rm) == pytest.approx(1.0, abs=1e-14)
        assert np.allclose(Rm, _rz(psi) @ _ry(theta) @ _rx(phi), atol=1e-14)


def test_attitude_derivative_is_eq3(params):
    state = state_at_rest([0, 0, 5])
    state[PHI], state[THETA], state[PSI] = 0.2, -0.3, 1.0
    state[P], state[Q], state[R] = 0.1, -0.2, 0.3
    d = deriv(params, state, [params.weight, 0, 0, 0])
    phi, theta = 0.2, -0.3
    T = np.array([[1, math.sin(phi) * math.tan(theta), math.cos(phi) * math.tan(theta)],
                  [0, math.cos(phi), -math.sin(phi)],
                  [0, math.sin(phi) / math.cos(theta), math.cos(phi) / math.cos(theta)]])
    expected = T @ np.array([0.1, -0.2, 0.3])
    assert np.allclose(d[PHI:PSI + 1], expected, atol=1e-15)
    assert np.allclose(euler_rates(state), expected, atol=1e-15)


def test_earth_force_disturbance_enters_rotated(params):
    state = state_at_rest([0, 0, 5], yaw=math.pi / 2)
    hover = [params.weight, 0, 0, 0]
    d = deriv(params, state, hover, force_earth=np.array([0.1, 0.0, 0.0]))
    # +x earth is -y body when yawed by 90 degrees
    assert d[1] == pytest.approx(-0.1 / params.mass, abs=1e-12)
    assert d[0] == pytest.approx(0.0, abs=1e-12)
    body = deriv(params, state, hover, wrench=np.array([0, 0, 0, 1e-3, 0, 0]))
    assert body[P] == pytest.approx(1e-3 / params.ixx, rel=1e-12)
