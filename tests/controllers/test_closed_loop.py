"""Whole flights of the paper's scenarios (SPEC section 7)."""

import copy
import dataclasses

import numpy as np
import pytest

from quadmpc.scenarios import builtin, simulate

STEADY_OFFSET = 0.1 / (0.698 * 2.0)  # constant 0.1 N against k1 = 2 /s^2: 0.072 m per axis


@pytest.fixture(scope="module")
def flights():
    names = ("circle", "circle-disturbed", "helix", "helix-disturbed")
    return {n: simulate(builtin(n), seed=7) for n in names}


@pytest.mark.parametrize("name", ["circle", "helix"])
def test_undisturbed_tracking(flights, name):
    result = flights[name]
    assert result.status == "ok"
    rmse = result.rmse()
    # only the start-from-rest transient contributes: 0.0067 m measured in y
    assert max(rmse["x"], rmse["y"], rmse["z"]) < 0.02
    steady = result.rmse(20.0)
    assert max(steady["x"], steady["y"], steady["z"]) < 1e-4


@pytest.mark.parametrize("name", ["circle-disturbed", "helix-disturbed"])
def test_disturbed_tracking(flights, name):
    rmse = flights[name].rmse()
    assert max(rmse["x"], rmse["y"], rmse["z"]) < 0.1
    # the FL loop has no integral action: the constant force leaves this offset
    assert rmse["x"] == pytest.approx(STEADY_OFFSET, rel=0.15)


def test_rotor_speeds_stay_in_limits_on_disturbed_helix(flights):
    result = flights["helix-disturbed"]
    p, log = result.params, result.log
    free = ~log.u1_limited
    assert np.all(log.rotor_speeds[free] >= p.rotor_min - 1e-3)
    assert np.all(log.rotor_speeds[free] <= p.rotor_max + 1e-3)
    assert result.metrics()["qp_fallbacks"] == 0


def test_rotor_limits_hold_when_they_bind():
    from quadmpc.model.params import QuadrotorParams

    # a take-off from the ground with rotor limits close to hover: the QP must bind
    narrow = QuadrotorParams(rotor_min_rpm=4000.0, rotor_max_rpm=5600.0)
    scenario = builtin("helix-takeoff").with_(params=narrow, duration=30.0)
    result = simulate(scenario)
    log, p = result.log, narrow
    free = ~log.u1_limited
    speeds = log.rotor_speeds[free]
    assert np.all(speeds >= p.rotor_min - 1e-2) and np.all(speeds <= p.rotor_max + 1e-2)
    at_limit = (speeds < p.rotor_min + 0.5) | (speeds > p.rotor_max - 0.5)
    assert at_limit.any(axis=1).sum() >= 3  # the constraints were really active
    assert log.u1_limited.any()  # and the climb asked for more thrust than available


def test_halving_the_plant_step_changes_rmse_by_under_one_percent():
    base = builtin("circle-disturbed")
    coarse = simulate(base, seed=3).rmse()
    fine = simulate(base.with_(plant_step=base.plant_step / 2), seed=3).rmse()
    for key in ("x", "y", "z"):
        assert abs(fine[key] / coarse[key] - 1) < 0.01
    clean = builtin("circle")
    a, b = simulate(clean).rmse(), simulate(clean.with_(plant_step=clean.plant_step / 2)).rmse()
    for key in ("x", "y", "z"):
        assert abs(b[key] / a[key] - 1) < 0.01


def test_same_seed_same_numbers_different_seed_different_noise():
    s = builtin("circle-disturbed").with_(duration=20.0)
    a, b, c = simulate(s, seed=11), simulate(s, seed=11), simulate(s, seed=12)
    assert a.status == b.status == c.status == "ok"
    assert np.array_equal(a.log.state, b.log.state)
    assert np.array_equal(a.log.wrench_body, b.log.wrench_body)
    assert not np.allclose(a.log.wrench_body, c.log.wrench_body)
    assert not np.array_equal(a.log.state, c.log.state)


def test_noise_has_the_requested_snr():
    s = builtin("circle-disturbed")
    log = simulate(s, seed=5).log
    noise_u1 = log.wrench_body[:, 2]
    snr = 10 * np.log10(np.mean(log.inputs[:, 0] ** 2) / np.var(noise_u1))
    assert snr == pytest.approx(30.0, abs=0.5)
    assert np.std(noise_u1) == pytest.approx(0.22, abs=0.02)  # SPEC section 6


def test_dataframe_has_every_logged_signal(flights):
    df = flights["circle"].to_dataframe()
    assert len(df) == 1000
    for col in ("t", "x", "x_ref", "psi_ref", "U1", "rotor4_rpm", "dist_mz_body", "qp_fallback"):
        assert col in df.columns
    assert df["t"].iloc[-1] == pytest.approx(99.9)


def test_parquet_log_reads_back_as_the_dataframe(flights, tmp_path):
    import pandas as pd

    result = copy.deepcopy(flights["circle"])
    # boolean columns are written as packed bits: an irregular pattern catches the bit order,
    # a length that is no multiple of 8 the last byte
    result.log.fallback[[0, 3, 8, 9, 10, 995]] = True
    result.log.u1_limited[1::7] = True
    for rows in (len(result.log.t), 997):
        cut = dataclasses.replace(result, log=result.log.truncated(rows))
        cut.to_parquet(tmp_path / "log.parquet")
        pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "log.parquet"),
                                      cut.to_dataframe())


def test_lemniscate_and_hover_fly(flights):
    lem = simulate(builtin("lemniscate"))
    assert lem.status == "ok" and max(lem.rmse(20.0).values()) < 0.01
    hover = simulate(builtin("hover").with_(duration=20.0))
    assert np.max(np.abs(hover.log.state[:, 6:9] - [0, 0, 5])) < 1e-9


def test_a_numerical_failure_is_recorded_not_raised():
    from quadmpc.controllers.lpv_mpc.cascade import LpvMpcCascade

    scenario = builtin("circle")

    class Breaks(LpvMpcCascade):
        def step(self, t, state, rotor_speeds, trajectory):
            if t >= 2.0:
                raise ZeroDivisionError("float division by zero")
            return super().step(t, state, rotor_speeds, trajectory)

    result = simulate(scenario, controller=Breaks(scenario.params))
    assert result.status == "failed" and result.failed_at == pytest.approx(2.0)
    assert "ZeroDivisionError" in result.reason
    assert len(result.log.t) == 20 and result.metrics()["status"] == "failed"


def test_ramp_references_extrapolate_the_outer_loop():
    from quadmpc.controllers.lpv_mpc.attitude_mpc import MpcSettings
    from quadmpc.controllers.lpv_mpc.cascade import LpvMpcCascade

    scenario = builtin("circle")
    ramp = LpvMpcCascade(scenario.params, scenario.position, MpcSettings(reference="ramp"))
    ramp._memory[:6] = (scenario.params.weight, 0.04, -0.02, 0.0, 0.0, 0.8)  # U1, refs, before
    refs = ramp.horizon_references(0.8, scenario.trajectory)
    # slope (0.04 - 0) per 0.4 s, continued to t = 0.9 .. 1.2 s
    assert refs[:, 0] == pytest.approx([0.05, 0.06, 0.07, 0.08])
    assert refs[:, 1] == pytest.approx([-0.025, -0.03, -0.035, -0.04])
    assert refs[3, 2] == pytest.approx(scenario.trajectory.yaw_at(1.2))
    result = simulate(scenario.with_(mpc=MpcSettings(reference="ramp")))
    assert result.status == "ok" and max(result.rmse().values()) < 0.05


def test_simulate_flies_a_controller_by_name_as_the_cli_does():
    from quadmpc.controllers.registry import make_controller
    from quadmpc.model.params import ConfigError

    s = builtin("circle-disturbed").with_(duration=2.0)
    by_name = simulate(s, controller="se3")
    named = simulate(s.with_(controller="se3"))
    by_object = simulate(s, controller=make_controller(s.with_(controller="se3")))
    assert by_name.status == named.status == by_object.status == "ok"
    assert np.array_equal(by_name.log.state, named.log.state)
    assert np.array_equal(by_name.log.state, by_object.log.state)
    assert not np.array_equal(by_name.log.state, simulate(s).log.state)  # not lpv-mpc
    with pytest.raises(ConfigError) as raised:
        simulate(s, controller="se4")
    with pytest.raises(ConfigError) as cli:
        s.with_(controller="se4")
    assert str(raised.value) == str(cli.value) and "\n" not in str(raised.value)
