"""The motor lag lpv-mpc-of predicts with is the vehicle's: in a flight on motors lagging at
the preset's own time constant, the MPC's one-step prediction of the moments the rotors give
(its lag states, from the very arguments its compiled step is called with) is what the rotors
then give.

The moments' one-step change is what the lag governs (``m+ = u + (m - u) exp(-T / tau)``):
a model lag 10 % off moves the prediction by ~8 % of that change, while the model's own error
(the rotors' lag acts on the speeds, the moments go with their squares) is below 0.1 %.
"""

import numpy as np
import pytest

from quadmpc import builtin, simulate
from quadmpc.controllers.lpv_mpc._actuator_mpc_kernel import lag_model, zoh_block
from quadmpc.controllers.lpv_mpc._cascade_kernel import mpc_state
from quadmpc.controllers.registry import make_controller
from quadmpc.model.mixer import net_rotor_speed
from quadmpc.model.params import preset
from quadmpc.plants import PlantSettings

MOMENTS = slice(6, 9)
"""The lag states of the MPC's model: the moments the rotors give, per unit inertia."""


def one_step_moment_errors(result, arguments, tau_scale=1.0):
    """(prediction errors, actual changes) of the lag states over the flight, (n, 3) each.

    Log row k holds the state at t_k, the command of t_k and what the rotors give at the
    end of the sample, so the moments spinning at t_k are row k - 1's. From 1 s on: the
    start from rest asks for moment steps large enough for the squares to show (0.7 %)."""
    constants, _, _, _, period, _, _, _, _, _, _, tau, _ = arguments
    log, inertia = result.log, np.asarray(constants[2:5])
    errors, changes = [], []
    for k in np.flatnonzero(log.t >= 1.0)[:-1]:
        x = mpc_state(log.state[k])
        A, G = lag_model(constants, x, net_rotor_speed(log.rotor_speeds[k]), tau * tau_scale)
        Phi, Gamma = zoh_block(A, G, period)
        z = np.concatenate([x, log.applied_inputs[k - 1, 1:4] / inertia])
        predicted = Phi @ z + Gamma[:, :3] @ log.inputs[k, 1:4] \
            + Gamma[:, 3:] @ log.disturbance_estimate[k, 3:6]
        actual = log.applied_inputs[k, 1:4] / inertia
        errors.append(predicted[MOMENTS] - actual)
        changes.append(actual - z[MOMENTS])
    return np.array(errors), np.array(changes)


def relative_error(errors, changes) -> float:
    """RMS prediction error over RMS change, all three moments together."""
    return float(np.sqrt(np.mean(errors**2) / np.mean(changes**2)))


VEHICLES = {"crazyflie": preset("crazyflie"),
            "hummingbird, 50 ms motors": preset("hummingbird", motor_time_constant=0.05)}
"""Vehicles whose lag matters at the MPC's 20 ms prediction step (the Crazyflie's own 72 ms;
the Hummingbird's own 5 ms is over within a step: 10 % off moves the moments 0.8 %)."""


@pytest.fixture(scope="module", params=list(VEHICLES))
def lagging_flight(request):
    """lpv-mpc-of on the circle (5 s), the motors lagging at the vehicle's time constant:
    the flight and its controller's step arguments."""
    s = builtin("circle").with_(controller="lpv-mpc-of", params=VEHICLES[request.param],
                                plant=PlantSettings(motor_dynamics=True), duration=5.0)
    controller = make_controller(s)
    result = simulate(s, controller=controller)
    return request.param, result, controller.mpc.kernel_arguments()


def test_the_mpcs_moment_prediction_is_what_the_lagging_rotors_give(lagging_flight):
    """Within 0.5 % of the moments' change per step (measured: 0.085 % on the Crazyflie, 0.006 %
    on the Hummingbird); the vehicle's lag 10 % off in the MPC's model leaves 8 %."""
    vehicle, result, arguments = lagging_flight
    assert result.status == "ok", result.reason
    errors, changes = one_step_moment_errors(result, arguments)
    assert np.sqrt(np.mean(changes**2)) > 0.0  # the rotors do change their moments
    assert relative_error(errors, changes) < 0.005, vehicle


@pytest.mark.parametrize("scale", [0.9, 1.1])
def test_a_model_lag_10_percent_off_is_seen(lagging_flight, scale):
    """The negative control: the same check with the model's lag scaled fails by far."""
    vehicle, result, arguments = lagging_flight
    errors, changes = one_step_moment_errors(result, arguments, scale)
    assert relative_error(errors, changes) > 0.05
