"""The plants compared open loop: the same rotor commands, no controller to correct them.

quadmpc's plant (the object, and the compiled plant side the simulator flies) and RotorPy's
``Multirotor`` get the same rotor-speed command sequence, the same wind (mean, Dryden
turbulence and a gust, held over each sample) and the same eq 15-16 disturbance, with
every effect on: first-order motors and rotor aerodynamics. Closed loop, a controller
corrects a wrong constant away (an offset-free one all of it); open loop, a wrong constant
shows in the states. Measured (seed 0 for wind and disturbance, seed 3 for the commands,
2 s): the two plants agree to 1.7e-7 in every state (RK4 at 1 ms against RK45 at rtol
1e-10), while a 1 % change of any one aerodynamic constant or of the motor time constant in
quadmpc's plant moves some state by 3e-4 or more (the smallest: the parasitic drag along z,
3.1e-4 m/s), so the tolerances below leave a margin of 30 or more on either side.
"""

from dataclasses import replace

import numpy as np
import pytest

from quadmpc.controllers.interface import ControlCommand
from quadmpc.environment.faults import FaultSettings
from quadmpc.environment.paper_disturbance import DisturbanceSettings
from quadmpc.environment.wind import WindSettings
from quadmpc.model.mixer import mixing_matrix
from quadmpc.model.params import QuadrotorParams
from quadmpc.model.state import state_at_rest
from quadmpc.plants import PlantSettings
from quadmpc.plants.rigid_body import RigidBodyPlant
from quadmpc.simulation.flight import PlantSide

pytest.importorskip("rotorpy")

SAMPLE, STEP, SECONDS = 0.02, 0.001, 2.0
"""Command period (s), quadmpc's RK4 step (s), length of the comparison (s)."""

FULL = PlantSettings(motor_dynamics=True, rotor_aero=True)
WIND = WindSettings(enabled=True, mean_speed=4.0, mean_heading_deg=-35.0,
                    turbulence="moderate", gust_amplitude=2.0, gust_start=0.5,
                    gust_duration=1.0, gust_direction=(0.3, 0.2, -0.4), sample_time=SAMPLE)
"""Airspeeds of 3 to 7 m/s, so that every aerodynamic term matters; one value per sample
(RotorPy holds the wind over each of its steps)."""

TOLERANCE = {"velocity": 1e-5, "rates": 1e-5, "position": 1e-5, "attitude": 1e-5,
             "rotor speeds": 1e-6}
"""Largest difference allowed per group of states (m/s, rad/s, m, rad, rad/s); the plants
agree to 1.7e-7 and a 1 % error moves some state by 3e-4 (module docstring)."""

GROUPS = {"velocity": slice(0, 3), "rates": slice(3, 6), "position": slice(6, 9),
          "attitude": slice(9, 12), "rotor speeds": slice(12, 16)}


def rotor_commands(params: QuadrotorParams, seed: int = 3) -> np.ndarray:
    """(n, 4) rotor speeds (rad/s): hover plus 2 % white steps each sample, so that the
    motors are always catching up (their lag matters) and the vehicle rolls, pitches and
    yaws a little without tumbling within the comparison."""
    rng = np.random.default_rng(seed)
    n = round(SECONDS / SAMPLE)
    return params.hover_rotor_speed * (1.0 + 0.02 * rng.standard_normal((n, 4)))


def fly_open_loop(params: QuadrotorParams, plant=None) -> np.ndarray:
    """(n, 16) state and rotor speeds after each sample of :func:`rotor_commands`, flown
    by the simulator's plant side (``plant=None``: quadmpc's plant through its compiled
    sample; else the given plant object), from rest at hover speed."""
    side = PlantSide(params, FaultSettings(), WIND, DisturbanceSettings(enabled=True),
                     SECONDS, 0, SAMPLE, STEP, plant=FULL if plant is None else plant)
    side.plant.reset(state_at_rest([0.0, 0.0, 5.0]), np.full(4, params.hover_rotor_speed))
    mix = mixing_matrix(params)
    rows = []
    for k, speeds in enumerate(rotor_commands(params)):
        state, spinning, *_ = side.advance(k * SAMPLE, ControlCommand(inputs=mix @ speeds**2))
        rows.append(np.concatenate([state, spinning]))
    return np.array(rows)


def differences(ours: np.ndarray, theirs: np.ndarray) -> dict[str, float]:
    """Largest absolute difference per group of :data:`GROUPS`."""
    return {name: float(np.abs(ours[:, cols] - theirs[:, cols]).max())
            for name, cols in GROUPS.items()}


@pytest.fixture(scope="module")
def rotorpy_flight() -> np.ndarray:
    from quadmpc.plants.rotorpy_backend import RotorPyPlant

    params = QuadrotorParams()
    return fly_open_loop(params, RotorPyPlant(params, FULL))


@pytest.fixture(scope="module")
def object_flight() -> np.ndarray:
    params = QuadrotorParams()
    return fly_open_loop(params, RigidBodyPlant(params, FULL, plant_step=STEP))


@pytest.mark.slow  # RotorPy's flight: 7 s of solve_ivp
def test_the_flight_exercises_every_effect(rotorpy_flight):
    """The comparison means something: the vehicle moved, turned and the motors lagged."""
    assert np.abs(rotorpy_flight[-1, 6:9] - [0.0, 0.0, 5.0]).max() > 1.0  # blown away
    assert np.abs(rotorpy_flight[:, 9:11]).max() > 0.2  # rolled or pitched over 11 deg
    commanded = rotor_commands(QuadrotorParams())
    assert np.abs(rotorpy_flight[:, 12:16] - commanded).max() > 0.1  # the motors lag


@pytest.mark.slow  # RotorPy's flight: 7 s of solve_ivp
def test_quadmpc_plant_object_flies_rotorpys_states(rotorpy_flight, object_flight):
    found = differences(object_flight, rotorpy_flight)
    assert all(found[name] <= TOLERANCE[name] for name in GROUPS), found


def test_compiled_plant_side_flies_the_plant_objects_states(object_flight):
    """The sample as the simulator flies quadmpc's plant (one compiled call per sample:
    mixer, disturbance, wind, motors, RK4) against the plant object called from Python."""
    compiled = fly_open_loop(QuadrotorParams())
    assert np.abs(compiled - object_flight).max() <= 1e-9


@pytest.mark.slow  # RotorPy's flight: 7 s of solve_ivp
@pytest.mark.parametrize("field", ["rotor_drag", "inflow_drag", "translational_lift",
                                   "parasitic_drag", "motor_time_constant"])
def test_one_percent_of_a_constant_shows(rotorpy_flight, field):
    """The tolerances catch a 1 % error: each constant's own 1 % (each parasitic drag axis
    in turn) makes quadmpc's plant leave RotorPy's by more than a tolerance."""
    base = QuadrotorParams()
    if field == "parasitic_drag":
        changes = [tuple(c * (1.01 if i == axis else 1.0)
                         for i, c in enumerate(base.parasitic_drag)) for axis in range(3)]
    else:
        changes = [getattr(base, field) * 1.01]
    for value in changes:
        params = replace(base, **{field: value})
        found = differences(fly_open_loop(params, RigidBodyPlant(params, FULL, STEP)),
                            rotorpy_flight)
        assert any(found[name] > TOLERANCE[name] for name in GROUPS), (field, value, found)
