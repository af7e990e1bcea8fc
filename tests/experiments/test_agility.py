"""``quadmpc agility``: each tracker flies the path faster until it leaves the threshold; the
envelope is the last cell within it; bad arguments are one line, exit 2, nothing written."""

import json
from pathlib import Path

import pytest

import quadmpc.experiments.agility as agility_module
from quadmpc.cli import main
from quadmpc.experiments.agility import AgilitySettings, envelope, path_demand, cell_scenario
from quadmpc.scenarios import builtin, load_scenario
from quadmpc.validation import ConfigError

FIGURE_8 = str(Path(__file__).resolve().parents[2] / "examples" / "agility-hummingbird.toml")


def test_the_path_demand_is_the_figure_8s():
    """Peak horizontal acceleration of the 2 m lemniscate (SPEC section 13): 0.171 / 0.684 /
    1.539 g at 0.1 / 0.2 / 0.3 Hz; peak speed A w sqrt(2) at the crossing."""
    base = load_scenario(FIGURE_8)
    for f, g in ((0.1, 0.171), (0.2, 0.684), (0.3, 1.539)):
        speed, acceleration = path_demand(cell_scenario(base, f, AgilitySettings()))
        assert acceleration == pytest.approx(g, abs=1e-3)
        assert speed == pytest.approx(2.0 * 2 * 3.141592653589793 * f * 2**0.5, rel=1e-6)


def fake_cells(rmse_by_frequency, status="ok"):
    def fly(scenario, controller, frequency, settings, found=None):
        rmse = rmse_by_frequency[frequency]
        return {"frequency": frequency, "peak_speed": 10 * frequency,
                "peak_acceleration_g": frequency, "status": "ok" if rmse is not None else
                status, "reason": "", "rmse": {a: rmse for a in "xyz"}}
    return fly


@pytest.mark.parametrize("every_cell", [False, True])
def test_the_envelope_is_the_last_cell_within_the_threshold(monkeypatch, every_cell):
    """Stops at the first cell outside (a cell back within it later does not count); with
    every_cell the rest is flown too, the envelope unchanged."""
    rmse = {0.1: 0.01, 0.2: 0.04, 0.3: 0.06, 0.4: 0.03}
    monkeypatch.setattr(agility_module, "fly_cell", fake_cells(rmse))
    settings = AgilitySettings(frequencies=(0.3, 0.1, 0.4, 0.2), every_cell=every_cell)
    out = envelope(builtin("lemniscate"), "se3", settings)
    assert out["max_speed"] == pytest.approx(2.0) and out["max_acceleration_g"] == 0.2
    assert [c["frequency"] for c in out["cells"]] == ([0.1, 0.2, 0.3, 0.4] if every_cell
                                                      else [0.1, 0.2, 0.3])


def test_a_tracker_lost_in_the_first_cell_has_no_envelope(monkeypatch):
    monkeypatch.setattr(agility_module, "fly_cell", fake_cells({0.1: None, 0.2: 0.01}, "lost"))
    out = envelope(builtin("lemniscate"), "se3", AgilitySettings(frequencies=(0.1, 0.2)))
    assert out["max_speed"] is None and out["max_acceleration_g"] is None
    assert len(out["cells"]) == 1 and out["cells"][0]["status"] == "lost"


@pytest.mark.parametrize("argv, words", [
    (["--threshold", "0"], "--threshold"),
    (["--threshold", "nan"], "--threshold"),
    (["--frequencies", "0.1,-0.2"], "--frequencies"),
    (["--frequencies", "0.1,0.1"], "--frequencies"),
    (["--frequencies", "99"], "--frequencies"),
    (["--controllers", "lqr-i,warp"], "--controllers"),
    (["--controllers", "se3,se3"], "--controllers"),
    (["--scenario-is-hover"], "frequency"),
])
def test_bad_arguments_are_one_line_exit_2_nothing_written(argv, words, tmp_path, capsys):
    out = tmp_path / "never"
    scenario = FIGURE_8
    if argv == ["--scenario-is-hover"]:
        scenario, argv = "hover", []
    code = main(["agility", scenario, "--controllers", "lqr-i", *argv, "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and words in err
    assert not out.exists()


def test_settings_refuse_a_window_longer_than_the_flight():
    with pytest.raises(ConfigError, match="settling"):
        AgilitySettings(duration=5.0, settle=5.0)


def test_agility_flies_and_writes_the_envelope(tmp_path, capsys, monkeypatch):
    """lqr-i tracks the 0.1 Hz figure-8 within 5 cm (it measured 0.007 m) and not the
    6.2 g one at 0.6 Hz (no rotor can): its envelope is the 0.1 Hz cell's demand. Each
    cell's path is checked once, for its warning and its demands alike."""
    import quadmpc.experiments.feasibility as feasibility

    checked, check = [], feasibility.check
    monkeypatch.setattr(feasibility, "check", lambda s: checked.append(s.label) or check(s))
    code = main(["agility", FIGURE_8, "--controllers", "lqr-i", "--frequencies", "0.6,0.1",
                 "--json", "--quiet", "--out", str(tmp_path)])
    assert code == 0
    captured = capsys.readouterr()
    printed = json.loads(captured.out)
    assert "lemniscate at 0.6 Hz: the path is infeasible" in captured.err  # per cell
    report = json.loads((tmp_path / "agility.json").read_text())
    assert printed == report
    entry = report["controllers"]["lqr-i"]
    slow, fast = entry["cells"]
    assert slow["status"] == "ok" and max(slow["rmse"].values()) <= 0.05
    assert fast["status"] != "ok" and fast["rmse"]["x"] is None
    assert entry["max_speed"] == slow["peak_speed"]
    assert entry["max_acceleration_g"] == slow["peak_acceleration_g"]
    assert {"frequency", "peak_speed", "peak_acceleration_g", "status", "rmse"} <= set(slow)
    assert (tmp_path / "figures" / "agility.png").stat().st_size > 1000
    assert "agility" in (tmp_path / "report.html").read_text()
    assert len(checked) == 2  # one per frequency (it was two per cell: warning, then demand)
