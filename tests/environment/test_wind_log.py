"""The air's force on the body is logged (``wind_force``, N, earth frame; ``wind_moment``, N m,
body, with the rotor aerodynamics) on every flight path and drawn in the disturbance figure
beside the paper's disturbance and the estimate."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import quadmpc.simulation.flight as simulator
from quadmpc.environment.faults import FaultSettings
from quadmpc.environment.paper_disturbance import DisturbanceSettings
from quadmpc.environment.wind import WindSettings
from quadmpc.estimation import EstimatorSettings
from quadmpc.model.dynamics import state_derivative
from quadmpc.plants import PlantSettings
from quadmpc.scenarios import builtin, simulate
from flight_checks import assert_same_flight

SPEED, HEADING = 3.0, 30.0  # m/s, deg: a steady wind, no turbulence, no gust
STEADY = WindSettings(enabled=True, mean_speed=SPEED, mean_heading_deg=HEADING)
GUSTY = WindSettings(enabled=True, mean_speed=2.0, mean_heading_deg=-40.0, turbulence="light",
                     gust_amplitude=2.0, gust_start=1.0, gust_duration=1.0)
CALM = builtin("hover").with_(duration=4.0, controller="lpv-mpc-of",
                              disturbance=DisturbanceSettings(enabled=False))


@pytest.fixture(scope="module")
def hovering():
    """lpv-mpc-of hovering 4 s in a steady 3 m/s wind, the paper's disturbance off."""
    flight = simulate(CALM.with_(wind=STEADY), seed=3)
    assert flight.status == "ok", flight.reason
    return flight


def drag_from_the_log(log, gains):
    """The drag law evaluated anew from the logged state and wind: a = R^T (w - v_earth),
    F_body = k |a| a, F_earth = R F_body (R = Rz(psi) Ry(theta) Rx(phi))."""
    phi, theta, psi = log.state[:, 9], log.state[:, 10], log.state[:, 11]
    R = Rotation.from_euler("ZYX", np.column_stack([psi, theta, phi])).as_matrix()
    air = np.einsum("nji,nj->ni", R, log.wind - log.velocity)
    return np.einsum("nij,nj->ni", R, gains * np.abs(air) * air)


def test_the_logged_wind_force_is_the_drag_of_the_air_past_the_hovering_body(hovering):
    log, gains = hovering.log, STEADY.drag_gains
    assert np.allclose(log.force_earth, 0.0)  # only the wind acts
    assert np.allclose(log.wind_force, drag_from_the_log(log, gains), rtol=1e-12, atol=1e-15)
    # its size and sign: hovering (v ~ 0, level) the wind pushes downwind with k w^2
    w = SPEED * np.array([np.cos(np.radians(HEADING)), np.sin(np.radians(HEADING)), 0.0])
    expected = gains * np.abs(w) * w
    assert np.abs(log.wind_force[-10:] - expected).max() < 0.05 * np.abs(expected).max()
    assert log.wind_force[-1, 0] > 0.0 and log.wind_force[-1, 1] > 0.0
    assert np.abs(log.wind_force[:, 0]).min() > 0.1 * expected[0]
    assert np.all(log.wind_moment == 0.0)  # the body drag acts at the centre of mass


def test_the_logged_wind_force_is_what_the_plant_feels(hovering):
    """The plant's own eq 11 with the wind minus without it, times the mass, is the drag
    (body frame): the column is the force the plant applied, not a second opinion."""
    log, p = hovering.log, hovering.params
    for k in (0, 7, len(log.t) - 1):
        s, inputs = log.state[k], log.applied_inputs[k]
        still = state_derivative(p, s, inputs, 0.0, np.zeros(3), np.zeros(6))
        windy = state_derivative(p, s, inputs, 0.0, np.zeros(3), np.zeros(6), log.wind[k],
                                 STEADY.drag_gains)
        body = p.mass * (windy[0:3] - still[0:3])
        R = Rotation.from_euler("ZYX", s[[11, 10, 9]]).as_matrix()
        assert np.allclose(R @ body, log.wind_force[k], rtol=1e-9, atol=1e-12)


def test_with_rotor_aerodynamics_the_wrench_is_rotorpys_aerodynamic_wrench():
    """RotorPy's own rotor model (``compute_body_wrench`` with aero minus without) at the
    logged state, wind and the rotor speeds spinning at the sample's start."""
    pytest.importorskip("rotorpy")
    from rotorpy.vehicles.multirotor import Multirotor

    from quadmpc.model.mixer import rotor_speeds_from_inputs
    from quadmpc.plants.rotorpy_backend import rotorpy_params

    scenario = builtin("hover").with_(duration=1.0, controller="lqr", wind=STEADY,
                                      disturbance=DisturbanceSettings(enabled=False),
                                      plant=PlantSettings(motor_dynamics=True, rotor_aero=True))
    flight = simulate(scenario, seed=1)
    assert flight.status == "ok"
    p, log = flight.params, flight.log
    theirs = {aero: Multirotor(rotorpy_params(p), aero=aero) for aero in (True, False)}
    for k in (1, 10, len(log.t) - 1):
        s = log.state[k]
        R = Rotation.from_euler("ZYX", s[[11, 10, 9]]).as_matrix()
        spinning = rotor_speeds_from_inputs(p, log.applied_inputs[k - 1])  # end of k - 1
        airspeed = R.T @ (log.velocity[k] - log.wind[k])
        (f1, m1), (f0, m0) = (theirs[a].compute_body_wrench(s[3:6], spinning, airspeed)
                              for a in (True, False))
        assert np.allclose(log.wind_force[k], R @ (f1 - f0), rtol=1e-6, atol=1e-9)
        assert np.allclose(log.wind_moment[k], m1 - m0, rtol=1e-6, atol=1e-12)
    assert np.abs(log.wind_moment).max() > 0.0 and np.abs(log.wind_force).max() > 0.1


@pytest.mark.parametrize("plant", [PlantSettings(), PlantSettings(motor_dynamics=True)])
def test_without_wind_the_column_is_zero(plant):
    flight = simulate(builtin("circle-disturbed").with_(duration=2.0, plant=plant), seed=1)
    assert flight.status == "ok"
    assert np.all(flight.log.wind_force == 0.0) and np.all(flight.log.wind_moment == 0.0)
    assert np.any(flight.log.force_earth != 0.0)  # the paper's disturbance still acts


TWINS = {
    "paper plant, gusty": builtin("circle-disturbed").with_(wind=GUSTY),
    "motors and rotor aerodynamics, lqr-i": builtin("helix").with_(
        controller="lqr-i", wind=GUSTY,
        plant=PlantSettings(motor_dynamics=True, rotor_aero=True)),
    "rotor aerodynamics without motor lag, se3": pytest.param(builtin("circle").with_(
        controller="se3", wind=GUSTY, plant=PlantSettings(rotor_aero=True)),
        marks=pytest.mark.slow),
    "split delay, motors, lpv-mpc-of": builtin("circle-disturbed").with_(
        controller="lpv-mpc-of", wind=GUSTY, plant=PlantSettings(motor_dynamics=True),
        faults=FaultSettings(control_delay=0.015)),
    "EKF, lqr": pytest.param(builtin("circle").with_(
        controller="lqr", wind=GUSTY, estimator=EstimatorSettings(kind="ekf")),
        marks=pytest.mark.slow),
}


@pytest.mark.skipif(not simulator.COMPILE_FLIGHTS, reason="compiled flights need numba")
@pytest.mark.parametrize("scenario", list(TWINS.values()), ids=list(TWINS))
def test_every_flight_path_logs_the_same_wind_force(scenario, monkeypatch):
    """Compiled flight, sample by sample with the fused plant side, every block from Python
    (every log column compared, ``wind_force`` among them)."""
    scenario = scenario.with_(duration=2.0)
    compiled = simulate(scenario, seed=2)
    monkeypatch.setattr(simulator, "COMPILE_FLIGHTS", False)
    fused = simulate(scenario, seed=2)
    monkeypatch.setattr(simulator, "FUSE_PLANT_SIDE", False)
    blocks = simulate(scenario, seed=2)
    assert compiled.status == fused.status == blocks.status == "ok"
    assert np.abs(blocks.log.wind_force).max(axis=0)[:2].min() > 1e-3  # it blows
    assert_same_flight(compiled, fused)
    assert_same_flight(compiled, blocks)


@pytest.mark.slow
def test_the_rotorpy_plant_logs_its_wind_force():
    pytest.importorskip("rotorpy")
    scenario = builtin("hover").with_(duration=1.0, controller="lqr", wind=STEADY,
                                      disturbance=DisturbanceSettings(enabled=False))
    ours = simulate(scenario, seed=1)
    theirs = simulate(scenario.with_(plant=PlantSettings(kind="rotorpy")), seed=1)
    assert ours.status == theirs.status == "ok"
    assert np.allclose(theirs.log.wind_force, drag_from_the_log(theirs.log, STEADY.drag_gains),
                       rtol=1e-12, atol=1e-15)
    assert np.allclose(theirs.log.wind_force, ours.log.wind_force, rtol=1e-4, atol=1e-6)


def lines_by_gid(fig, gid):
    return [line for ax in fig.axes for line in ax.get_lines() if line.get_gid() == gid]


def test_the_disturbance_figure_draws_the_logged_wind_force(hovering):
    from quadmpc.outputs import plots

    fig = plots.disturbance_estimate(hovering)
    log = hovering.log
    wind = lines_by_gid(fig, "wind force")
    total = lines_by_gid(fig, "applied total force")
    assert len(wind) == len(total) == 3  # one per force axis
    for axis in range(3):
        assert np.array_equal(wind[axis].get_xdata(), log.t)
        assert np.array_equal(wind[axis].get_ydata(), log.wind_force[:, axis])
        assert np.array_equal(total[axis].get_ydata(),
                              log.force_earth[:, axis] + log.wind_force[:, axis])
    assert np.abs(wind[0].get_ydata()).max() > 0.05
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "wind's force (drag on the body)" in labels
    assert not any("not drawn" in label for label in labels)
    assert not lines_by_gid(fig, "wind moment")  # the body drag makes none
    plots.plt.close(fig)


def test_the_figure_draws_the_airs_moment_when_there_is_one():
    from quadmpc.outputs import plots

    flight = plots._flat_flight()
    flight.log.wind_moment[:] = (2e-4, -1e-4, 0.0)
    flight.log.wrench_body[:, 3:] = 1e-3
    fig = plots.disturbance_estimate(flight)
    wind, total = lines_by_gid(fig, "wind moment"), lines_by_gid(fig, "applied total moment")
    assert len(wind) == len(total) == 3
    for axis in range(3):
        assert np.array_equal(wind[axis].get_ydata(), flight.log.wind_moment[:, axis])
        assert np.array_equal(total[axis].get_ydata(), 1e-3 + flight.log.wind_moment[:, axis])
    assert not lines_by_gid(fig, "wind force")
    plots.plt.close(fig)


def test_without_wind_the_figure_draws_the_paper_disturbance_alone():
    from quadmpc.outputs import plots

    calm = plots._flat_flight()
    fig = plots.disturbance_estimate(calm)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels[0] == "applied (constant part)"
    assert not lines_by_gid(fig, "wind force") and not lines_by_gid(fig, "wind moment")
    plots.plt.close(fig)
