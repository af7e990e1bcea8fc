"""Issue 19: RotorS-style motors in quadmpc's plant -- a spin-up and a spin-down time constant
-- solved exactly (checked against scipy's ODE solver of the per-rotor equation), symmetric
motors unchanged, RotorPy refusing (the compiled kernel against its Python twin on flights:
tests/test_twins.py)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from quadmpc.model.params import QuadrotorParams
from quadmpc.plants import PlantSettings
from quadmpc.plants.rigid_body import RigidBodyPlant, motor_speeds
from quadmpc.scenarios import builtin, simulate
from quadmpc.validation import ConfigError

UP, DOWN = 0.0125, 0.025  # RotorS's motors (SPEC section 12)


def ode_speeds(omega0, cmd, rate_limit, t):
    """The per-rotor ODE Omega' = clip((cmd - Omega) / tau, -L, L), tau by the gap's sign,
    integrated by scipy (RK45, tight tolerances)."""
    def rhs(_, w):
        tau = np.where(cmd - w >= 0.0, UP, DOWN)
        return np.clip((cmd - w) / tau, -rate_limit, rate_limit)
    return solve_ivp(rhs, (0.0, t), omega0, rtol=1e-11, atol=1e-9, max_step=t / 200).y[:, -1]


@pytest.mark.parametrize("rate_limit", [math.inf, 2e4])
@pytest.mark.parametrize("t", [0.005, 0.0125, 0.04])
def test_spin_up_and_spin_down_follow_the_ode(rate_limit, t):
    omega0 = np.array([500.0, 500.0, 700.0, 650.0])
    cmd = np.array([800.0, 520.0, 400.0, 640.0])  # two rotors up, two down, big and small
    exact = np.empty(4)
    motor_speeds(omega0, cmd, UP, DOWN, rate_limit, t, exact)
    assert exact == pytest.approx(ode_speeds(omega0, cmd, rate_limit, t), abs=1e-6)
    up, down = exact[0] - omega0[0], omega0[2] - exact[2]
    if rate_limit == math.inf:  # the up rotor closes more of its gap than the down one
        assert up / 300.0 == pytest.approx(1 - math.exp(-t / UP), rel=1e-12)
        assert down / 300.0 == pytest.approx(1 - math.exp(-t / DOWN), rel=1e-12)


def test_the_rate_limited_ramp_binds_on_both_sides():
    omega0, cmd, out = np.full(4, 600.0), np.array([900.0, 300.0, 900.0, 300.0]), np.empty(4)
    motor_speeds(omega0, cmd, UP, DOWN, 1000.0, 0.1, out)  # the ramp lasts the whole 0.1 s
    assert out == pytest.approx([700.0, 500.0, 700.0, 500.0], rel=1e-12)


def asymmetric(controller="se3", **plant):
    return builtin("circle-disturbed").with_(
        controller=controller, duration=3.0, plant=PlantSettings(
            motor_dynamics=True, motor_time_constant_up=UP, motor_time_constant_down=DOWN,
            **plant))


def test_the_symmetric_case_is_the_single_time_constant():
    params = QuadrotorParams()
    tau = params.motor_time_constant
    same = simulate(asymmetric().with_(plant=PlantSettings(
        motor_dynamics=True, motor_time_constant_up=tau, motor_time_constant_down=tau)))
    single = simulate(asymmetric().with_(plant=PlantSettings(motor_dynamics=True)))
    slow_down = simulate(asymmetric())
    assert same.status == single.status == slow_down.status == "ok"
    assert np.array_equal(same.log.state, single.log.state)
    assert not np.allclose(slow_down.log.rotor_speeds, single.log.rotor_speeds)


def test_asymmetric_motors_are_refused_where_they_cannot_act():
    with pytest.raises(ConfigError, match="plant.motor_time_constant_up"):
        PlantSettings(motor_time_constant_up=UP)  # motors off: it would do nothing
    pytest.importorskip("rotorpy")
    from quadmpc.plants.rotorpy_backend import RotorPyPlant

    with pytest.raises(ConfigError, match="plant.motor_time_constant_up: RotorPy"):
        RotorPyPlant(QuadrotorParams(), PlantSettings(
            kind="rotorpy", motor_dynamics=True, motor_time_constant_up=UP,
            motor_time_constant_down=DOWN))
    RotorPyPlant(QuadrotorParams(), PlantSettings(  # equal constants: one RotorPy constant
        kind="rotorpy", motor_dynamics=True, motor_time_constant_up=UP,
        motor_time_constant_down=UP))


def test_rigid_body_plant_reports_its_constants():
    plant = RigidBodyPlant(QuadrotorParams(), asymmetric().plant)
    assert (plant._tau_up, plant._tau_down) == (UP, DOWN)
