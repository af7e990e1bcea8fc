import numpy as np
import pytest

from quadmpc.model import mixer
from quadmpc.model.params import PAPER_TABLE1_THRUST_FACTOR, ConfigError, QuadrotorParams


def test_inputs_rotor_speeds_round_trip(params, rng):
    for _ in range(50):
        omega = rng.uniform(params.rotor_min, params.rotor_max, 4)
        inputs = mixer.inputs_from_rotor_speeds(params, omega)
        back = mixer.rotor_speeds_from_inputs(params, inputs)
        assert np.allclose(back, omega, rtol=0, atol=1e-9)
        again = mixer.inputs_from_rotor_speeds(params, back)
        assert np.allclose(again, inputs, rtol=1e-12, atol=1e-15)


def test_mixing_matches_eq13_14(params):
    omega = np.array([400.0, 450.0, 500.0, 550.0])
    w = omega**2
    ct, cq, arm = params.thrust_factor, params.torque_factor, params.arm_length
    expected = [ct * w.sum(), ct * arm * (w[1] - w[3]), ct * arm * (w[2] - w[0]),
                cq * (-w[0] + w[1] - w[2] + w[3])]
    assert np.allclose(mixer.inputs_from_rotor_speeds(params, omega), expected, rtol=1e-13)
    assert mixer.net_rotor_speed(omega) == pytest.approx(400 - 450 + 500 - 550)


def test_unrealisable_input_shows_as_negative_speed(params):
    speeds = mixer.rotor_speeds_from_inputs(params, [0.1, 0.05, 0.0, 0.0])
    assert speeds.min() < 0


def test_limit_thrust(params):
    lo, hi = mixer.thrust_range(params)
    assert mixer.limit_thrust(params, 100.0) == (hi, True)
    assert mixer.limit_thrust(params, 0.0) == (lo, True)
    assert mixer.limit_thrust(params, params.weight) == (params.weight, False)
    assert hi / params.weight == pytest.approx(3.29, abs=0.01)


def test_paper_printed_thrust_factor_is_refused_with_the_shortfall():
    with pytest.raises(ConfigError, match=r"params.thrust_factor: cannot hover.*short"):
        QuadrotorParams(thrust_factor=PAPER_TABLE1_THRUST_FACTOR)


@pytest.mark.parametrize("field,value,match", [
    ("ixx", -0.1, "params.ixx"),
    ("mass", 0.0, "params.mass"),
    ("rotor_max_rpm", 1000.0, "params.rotor_max_rpm"),
    ("rotor_min_rpm", 6000.0, "params.rotor_min_rpm: cannot hover"),
])
def test_bad_parameters_are_named(field, value, match):
    with pytest.raises(ConfigError, match=match):
        QuadrotorParams(**{field: value})
