"""Feasibility before flight (quadmpc.experiments.feasibility, ``quadmpc check``): the
agility grid's demands against an independent computation, the verdict where each limit
binds, and the command line."""

import json
import math

import numpy as np
import pytest

from quadmpc.cli import main
from quadmpc.experiments.feasibility import check, warn
from quadmpc.model.params import preset
from quadmpc.plants import PlantSettings
from quadmpc.scenarios import builtin
from quadmpc.trajectories import Hover, Lemniscate

GRID = {0.1: (0.171, 1.015), 0.2: (0.684, 1.212), 0.3: (1.539, 1.836)}
"""Lemniscate A = 2 m: peak horizontal acceleration (g), thrust-to-weight (SPEC section 13)."""


def figure_8(frequency, **changes):
    return builtin("lemniscate").with_(
        trajectory=Lemniscate(amplitude=2.0, frequency=frequency, yaw=0.0), duration=10.0,
        **changes)


def independent(frequency, g=9.81):
    """Peak |a| / g and thrust-to-weight of x = A sin wt, y = (A/2) sin 2wt, by the closed
    form on a grid of 1e6 instants over one lap."""
    w, a = 2 * math.pi * frequency, 2.0
    t = np.linspace(0.0, 1.0 / frequency, 1_000_001)
    ax, ay = -a * w * w * np.sin(w * t), -2 * a * w * w * np.sin(2 * w * t)
    horizontal = np.hypot(ax, ay)
    return horizontal.max() / g, np.sqrt(horizontal**2 + g * g).max() / g


@pytest.mark.parametrize("frequency", GRID)
def test_the_agility_grid_demands_match_the_spec_and_an_independent_computation(frequency):
    result = check(figure_8(frequency)).as_json()
    accel, ratio = independent(frequency)
    assert result["peak_acceleration_g"] == pytest.approx(GRID[frequency][0], rel=0.01)
    assert result["thrust_to_weight"] == pytest.approx(GRID[frequency][1], rel=0.01)
    assert result["peak_acceleration_g"] == pytest.approx(accel, rel=1e-4)
    assert result["thrust_to_weight"] == pytest.approx(ratio, rel=1e-4)
    assert result["verdict"] in ("feasible", "marginal", "infeasible")


def test_a_hover_demands_the_hover_and_nothing_more():
    s = builtin("hover").with_(trajectory=Hover(altitude=1.0), duration=5.0)
    r = check(s)
    assert r.verdict == "feasible" and not r.reasons
    assert r.demand("thrust_to_weight").peak == pytest.approx(1.0, abs=1e-12)
    assert r.demand("tilt_deg").peak == pytest.approx(0.0, abs=1e-9)
    hover_rpm = s.params.hover_rotor_speed * 60 / (2 * math.pi)
    for name in ("rotor_speed_high_rpm", "rotor_speed_low_rpm"):
        assert r.demand(name).peak == pytest.approx(hover_rpm, rel=1e-9)


def test_beyond_the_rotors_is_infeasible_and_near_them_marginal():
    beyond = check(figure_8(0.6))  # thrust-to-weight 6.2 against the Hummingbird's 3.29
    assert beyond.verdict == "infeasible"
    assert beyond.demand("thrust_to_weight").peak == pytest.approx(6.238, rel=0.01)
    assert any(r.startswith("thrust_to_weight") for r in beyond.reasons)
    assert beyond.demand("thrust_to_weight").limit == pytest.approx(3.29, rel=0.01)
    # the Crazyflie gives 2.25: 0.3 Hz uses 82 % of it
    near = check(figure_8(0.3, params=preset("crazyflie")))
    assert near.verdict == "marginal"
    assert any(r.startswith("thrust_to_weight at 8") for r in near.reasons)
    # 0.2 Hz on the Hummingbird: 34.4 deg of tilt, under the position loop's 35 deg clamp
    assert check(figure_8(0.2)).verdict == "feasible"
    tilted = check(figure_8(0.2, position=builtin("circle").position.__class__(
        max_tilt_deg=30.0)))
    assert tilted.verdict == "marginal" and "max_tilt_deg 30" in tilted.reasons[0]


def test_the_motor_lag_binds_on_the_rotor_speeds_rate():
    lagging = figure_8(0.2, plant=PlantSettings(motor_dynamics=True))
    fast = check(lagging).demand("rotor_slew_rpm_s")
    assert fast.limit == pytest.approx((8600 - 1100) / 0.005)
    assert check(figure_8(0.2)).demand("rotor_slew_rpm_s").limit is None  # no lag modelled
    slow_motors = lagging.params.__class__(motor_time_constant=1.5 * 7500 / fast.peak)
    slow = check(lagging.with_(params=slow_motors))
    assert slow.verdict == "infeasible" and slow.reasons[0].startswith("rotor_slew_rpm_s")
    # and the rate is the rate of the rotor speed the path needs
    assert 0.0 < fast.peak < 1e5


def test_warnings_are_one_line_per_distinct_marginal_or_infeasible_path(capsys):
    checks = warn([figure_8(0.6), figure_8(0.6), figure_8(0.1)])
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "infeasible" in err and "flying it anyway" in err
    assert set(checks) == {"lemniscate"}  # the same label once


def test_checks_made_before_are_warned_about_first_and_not_made_again(capsys, monkeypatch):
    import dataclasses

    import quadmpc.experiments.feasibility as feasibility

    made = dataclasses.replace(check(figure_8(0.6)), label="lemniscate at 0.6 Hz")
    checked, checking = [], feasibility.check
    monkeypatch.setattr(feasibility, "check", lambda s: checked.append(s.label) or checking(s))
    out = warn([figure_8(0.6, name="lemniscate at 0.6 Hz"), figure_8(0.6, name="again")],
               checks={"lemniscate at 0.6 Hz": made})
    assert checked == ["again"] and out["lemniscate at 0.6 Hz"] is made
    lines = capsys.readouterr().err.splitlines()
    assert [line.split(":")[2] for line in lines] == [" lemniscate at 0.6 Hz", " again"]
    assert lines[0] == made.warning()


def test_the_checks_recorded_for_compare_and_sweep_show_in_the_report(tmp_path, capsys):
    from quadmpc.outputs.report_html import write_report

    warn([figure_8(0.6), builtin("hover").with_(duration=5.0)], tmp_path / "feasibility.json")
    recorded = json.loads((tmp_path / "feasibility.json").read_text())["paths"]
    assert [c["verdict"] for c in recorded] == ["infeasible", "feasible"]
    page = write_report(tmp_path).read_text()
    assert "What the paths ask of the vehicle" in page and "lemniscate: infeasible" in page


def test_check_prints_json_with_the_named_fields_and_exits_1_when_infeasible(tmp_path, capsys):
    toml = tmp_path / "fast.toml"
    toml.write_text('base = "lemniscate"\nduration = 10.0\n[trajectory]\namplitude = 2.0\n'
                    'frequency = 0.6\nyaw = 0.0\n')
    assert main(["check", str(toml), "--json"]) == 1
    result = json.loads(capsys.readouterr().out)
    assert result["verdict"] == "infeasible"
    assert result["thrust_to_weight"] == pytest.approx(6.238, rel=0.01)
    assert set(result["demands"]) >= {"thrust_to_weight", "tilt_deg", "body_rate_deg_s",
                                      "yaw_rate_deg_s", "rotor_speed_high_rpm"}
    assert main(["check", "hover"]) == 0
    assert "verdict: feasible" in capsys.readouterr().out
    assert main(["check", str(tmp_path / "missing.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.slow
def test_run_writes_the_check_into_summary_json(tmp_path, capsys):
    toml = tmp_path / "course.toml"
    toml.write_text('base = "hover"\nduration = 2.0\ncontroller = "lqr"\n[trajectory]\n'
                    'kind = "waypoints"\nwaypoints = [[0, 0, 1], [1, 0, 1.2], [1, 1, 1]]\n'
                    'speed = 1.0\n')
    assert main(["run", str(toml), "--out", str(tmp_path / "o")]) == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    entry = summary["scenarios"][0]
    assert entry["feasibility"]["verdict"] == "feasible"
    assert entry["feasibility"]["thrust_to_weight"] > 1.0
    config = json.loads(next((tmp_path / "o" / "flights").glob("*.config.json")).read_text())
    assert config["trajectory"]["kind"] == "waypoints"
    assert main(["report", str(tmp_path / "o")]) == 0  # and the report shows the same check
    page = (tmp_path / "o" / "report.html").read_text()
    assert "What the path asks of the vehicle" in page and "rotor_speed_high_rpm" in page
    assert (tmp_path / "o" / "figures" / "hover-lqr_speed3d.png").is_file()
