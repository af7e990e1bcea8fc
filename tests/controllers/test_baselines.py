import math

import numpy as np
import pytest

from quadmpc.controllers.baselines import LqrSettings, LqrTracker, Se3Tracker
from quadmpc.model.linearization import hover_jacobians, numeric_jacobians
from quadmpc.controllers.baselines.lqr import design_lqr
from quadmpc.environment.paper_disturbance import DisturbanceSettings
from quadmpc.scenarios import builtin, simulate
from quadmpc.simulation.flight import fly
from quadmpc.model.state import PHI, POSITION, state_at_rest
from quadmpc.trajectories import Hover


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5])
def test_hover_jacobians_match_finite_differences(params, yaw):
    A, B = hover_jacobians(params, yaw)
    state = state_at_rest([1.0, 2.0, 5.0], yaw)
    A_num, B_num = numeric_jacobians(params, state, np.array([params.weight, 0, 0, 0]))
    assert np.allclose(A, A_num, atol=1e-6)
    assert np.allclose(B, B_num, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("integral", [False, True])
@pytest.mark.parametrize("sample_time", [0.1, 0.02])
def test_lqr_closed_loop_is_stable(params, integral, sample_time):
    K, Ad, Bd = design_lqr(params, LqrSettings(integral=integral, sample_time=sample_time))
    radius = np.max(np.abs(np.linalg.eigvals(Ad - Bd @ K)))
    assert radius < 1.0
    open_loop = np.max(np.abs(np.linalg.eigvals(Ad)))
    assert open_loop >= 1.0 - 1e-12  # the plant itself is not (integrators)


@pytest.mark.parametrize("controller", ["lqr", "lqr-i", "se3"])
def test_hover_holds(controller):
    result = simulate(builtin("hover").with_(controller=controller, duration=10.0))
    assert result.status == "ok"
    assert np.max(np.abs(result.log.state[:, 6:9] - [0.0, 0.0, 5.0])) < 1e-9


@pytest.mark.parametrize("controller,limit", [("lqr", 0.01), ("se3", 0.015)])
def test_undisturbed_circle(controller, limit):
    # measured: lqr 0.0031 m, se3 0.0060 m, all of it the start-up transient
    rmse = simulate(builtin("circle").with_(controller=controller)).rmse()
    assert max(rmse["x"], rmse["y"], rmse["z"]) < limit
    steady = simulate(builtin("circle").with_(controller=controller, duration=40.0)).rmse(20.0)
    assert max(steady["x"], steady["y"], steady["z"]) < 1e-3


def test_se3_recovers_from_a_30_degree_tilt(params):
    start = state_at_rest([0.0, 0.0, 5.0])
    start[PHI] = math.radians(30.0)
    result = fly(params, Hover(), Se3Tracker(params), start, 6.0)
    assert result.status == "ok"
    log = result.log
    late = log.t >= 4.0
    assert np.max(np.abs(np.degrees(log.state[late, PHI]))) < 0.5
    assert np.max(np.linalg.norm(log.state[late][:, POSITION] - [0, 0, 5], axis=1)) < 0.2


def test_lqr_integral_removes_the_constant_force_offset():
    plain = simulate(builtin("circle-disturbed").with_(controller="lqr"), seed=2).rmse(20.0)
    integral = simulate(builtin("circle-disturbed").with_(controller="lqr-i"), seed=2).rmse(20.0)
    assert integral["x"] < 0.2 * plain["x"]


def test_lqr_survives_a_take_off():
    result = simulate(builtin("helix-takeoff").with_(controller="lqr"))
    assert result.status == "ok" and result.rmse(20.0)["z"] < 1e-3


def test_every_controller_meets_the_same_disturbance():
    fixed = DisturbanceSettings(enabled=True, noise_sigma=(0.2, 1e-4, 1e-4, 5e-5))
    scenario = builtin("circle-disturbed").with_(disturbance=fixed, duration=10.0)
    logs = {c: simulate(scenario.with_(controller=c), seed=9) for c in ("lpv-mpc", "lqr", "se3")}
    ref = logs["lpv-mpc"]
    for name, result in logs.items():
        assert np.array_equal(result.unit_noise, ref.unit_noise)
        stride = int(round(0.1 / (result.log.t[1] - result.log.t[0])))
        assert np.array_equal(result.log.wrench_body[::stride], ref.log.wrench_body), name
        assert np.array_equal(result.log.force_earth[::stride], ref.log.force_earth), name
    # at a fixed SNR the noise follows each controller's own signal; the draws are still shared
    snr = builtin("circle-disturbed").with_(duration=10.0)
    a = simulate(snr.with_(controller="lqr"), seed=9)
    b = simulate(snr.with_(controller="lpv-mpc"), seed=9)
    assert np.array_equal(a.unit_noise, b.unit_noise)


@pytest.mark.parametrize("controller", ["lqr", "se3"])
def test_baselines_reproducible_per_seed(controller):
    s = builtin("circle-disturbed").with_(controller=controller, duration=5.0)
    a, b, other = simulate(s, seed=4), simulate(s, seed=4), simulate(s, seed=5)
    assert a.status == b.status == other.status == "ok"
    assert np.array_equal(a.log.state, b.log.state)
    assert not np.array_equal(a.log.state, other.log.state)


def test_lqr_name_tells_integral(params):
    assert LqrTracker(params).name == "lqr"
    assert LqrTracker(params, LqrSettings(integral=True)).name == "lqr-i"
