"""Issue 8: every hostile input is refused in one line (exit 2), nothing is written
outside --out, and interrupted or resumed work stays correct. One test per item."""

import math
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from quadmpc.experiments.campaign import campaign_from_table, load_campaign
from quadmpc.cli import main
from quadmpc.scenarios import builtin, simulate
from quadmpc.simulation.flight import Envelope
from quadmpc.experiments.sweep import ResultStore, sweep
from quadmpc.validation import ConfigError


def _refused(capsys, argv, field):
    """``main(argv)`` exits 2 with one line that names ``field`` and no traceback."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert field in err, err
    assert "Traceback" not in err and err.count("\n") == 1, err


def _toml(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return str(path)


def _files_under(folder: Path) -> set[Path]:
    return {p for p in folder.rglob("*")}


# 1. names never leave --out
@pytest.mark.parametrize("name", ["../../escaped", "", "a/b", "x" * 300, ".hidden"])
@pytest.mark.slow
def test_1_scenario_names_become_safe_file_names(tmp_path, name):
    scenario = _toml(tmp_path, f'name = "{name}"\nduration = 1.0\n')
    out = tmp_path / "o" / "x"
    assert main(["run", scenario, "--out", str(out)]) == 0
    assert {p.name for p in (tmp_path / "o").iterdir()} == {"x"}
    flights = list((out / "flights").iterdir())
    assert flights and all(not p.name.startswith(".") and len(p.name) < 120 for p in flights)
    assert all(p.resolve().is_relative_to(out.resolve()) for p in _files_under(out))


# 2. a resumed sweep notices changed settings
def test_2_resume_with_changed_settings_flies_again(tmp_path, capsys):
    def campaign(pct):
        return campaign_from_table({"name": "c", "seeds": 1, "duration": 3.0,
                                    "grid": {"scenario": ["hover"], "fault": ["x"]},
                                    "fault": {"x": {"mass_error_pct": pct}}})

    first = sweep(campaign(0.0), tmp_path, workers=1, progress=False).rows()
    capsys.readouterr()
    second = sweep(campaign(30.0), tmp_path, workers=1, progress=False).rows()
    assert "1 stored flights were flown with other settings" in capsys.readouterr().err
    assert len(second) == 1 and len(ResultStore(tmp_path).read()) == 1
    # a 30 % heavier plant than the model sags: the stored row is the new flight's
    assert second["rmse_z"].iloc[0] > 10 * first["rmse_z"].iloc[0]


# 3. a scenario file's own wind/faults stand when the grid has no such axis
def test_3_scenario_file_tables_stand_without_an_axis(tmp_path):
    _toml(tmp_path, """
        base = "circle"
        [wind]
        enabled = true
        mean_speed = 4.0
        [faults]
        mass_error_pct = 10.0
    """, "windy.toml")
    c = load_campaign(_toml(tmp_path, '[grid]\nscenario = ["windy.toml"]\n', "c.toml"))
    (job,) = c.jobs
    assert job.scenario.wind.enabled and job.scenario.wind.mean_speed == 4.0
    assert job.scenario.faults.mass_error_pct == 10.0
    assert (job.wind, job.fault) == ("scenario", "scenario")
    axis = load_campaign(_toml(tmp_path, '[grid]\nscenario = ["windy.toml"]\nwind = ["none"]\n',
                               "c2.toml"))
    assert not axis.jobs[0].scenario.wind.enabled  # an axis says otherwise
    assert axis.jobs[0].scenario.faults.mass_error_pct == 10.0


# 4. negative seeds
def test_4_negative_seeds_are_refused(tmp_path, capsys):
    _refused(capsys, ["run", "circle", "--seed", "-1"], "--seed")
    _refused(capsys, ["run", _toml(tmp_path, "seed = -1\n")], "seed")
    _refused(capsys, ["compare", "hover", "--seed", "-5"], "--seed")
    _refused(capsys, ["sweep", _toml(tmp_path, "seed_start = -1\n", "c.toml"),
                      "--out", str(tmp_path / "o")], "seed_start")


# 5. a bad --out is refused before anything flies
@pytest.mark.parametrize("command", [["run", "hover"], ["reproduce"], ["sweep", "CAMPAIGN"]])
@pytest.mark.parametrize("kind", ["file", "below-a-file", "unwritable"])
def test_5_bad_out_is_refused_first(tmp_path, capsys, monkeypatch, command, kind):
    import quadmpc.simulation.simulate as simulating

    monkeypatch.setattr(simulating, "fly", lambda *a, **k: pytest.fail("flew before --out"))
    afile = tmp_path / "afile"
    afile.write_text("x")
    out = {"file": afile, "below-a-file": afile / "sub",
           "unwritable": Path("/proc/quadmpc-cannot-be-here")}[kind]
    argv = [a.replace("CAMPAIGN", _toml(tmp_path, "seeds = 1\n", "c.toml")) for a in command]
    _refused(capsys, argv + ["--out", str(out)], "--out")


# 6. non-UTF-8 files
@pytest.mark.parametrize("command", ["run", "sweep"])
def test_6_non_utf8_files_are_refused(tmp_path, capsys, command):
    path = tmp_path / "bad.toml"
    path.write_bytes(b'name = "caf\xe9"\n')
    _refused(capsys, [command, str(path), "--out", str(tmp_path / "o")], "UTF-8")
    assert not (tmp_path / "o").exists()


# 7. sizes that cannot fit are refused at once, with the limit
def _refused_before_any_work(monkeypatch, tmp_path, capsys, command):
    """Refusing must come before the work: no flight log is allocated (a flight would start
    there) and the refusal allocates < 5 MB (it takes 0.06 MB; built jobs, logs or grids
    would take more).
    Not a wall-clock bound: a loaded machine makes those flaky; these cannot be. A plainly
    bad document is refused first, so that the modules a refusal imports are imported."""
    import tracemalloc

    from quadmpc.simulation.results import FlightLog

    def no_flight(*args, **kwargs):
        raise AssertionError("a flight started before the document was refused")

    monkeypatch.setattr(FlightLog, "allocate", no_flight)
    _refused(capsys, [command, _toml(tmp_path, "seeds = -1\n" if command == "sweep" else
                                     "duration = -1.0\n", "warm.toml"),
                      "--out", str(tmp_path / "o")], "seeds" if command == "sweep" else
             "duration")
    tracemalloc.start()
    return tracemalloc


def _peak_mb(tracemalloc) -> float:
    peak = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.stop()
    return peak


@pytest.mark.parametrize("text,field", [
    ("duration = 1e12\n", "duration"),
    ("controller = \"se3\"\nduration = 100000.0\n[se3]\nsample_time = 1e-3\n", "duration"),
    ("[se3]\nsample_time = 1e-7\n", "se3.sample_time"),
    ("[faults]\ncontrol_delay = 1e9\n", "faults.control_delay"),
    ("[faults]\ncontrol_delay_steps = 1000000000\n", "faults.control_delay_steps"),
    ("plant_step = 1e-9\n", "plant_step"),
    ("duration = 5000.0\nplant_step = 1e-5\n", "plant_step"),
])
def test_7_oversized_scenarios_are_refused_quickly(tmp_path, capsys, monkeypatch, text, field):
    traced = _refused_before_any_work(monkeypatch, tmp_path, capsys, "run")
    _refused(capsys, ["run", _toml(tmp_path, text), "--out", str(tmp_path / "o")], field)
    assert _peak_mb(traced) < 5.0
    assert not (tmp_path / "o").exists()


def test_7_oversized_campaigns_are_refused_quickly(tmp_path, capsys, monkeypatch):
    traced = _refused_before_any_work(monkeypatch, tmp_path, capsys, "sweep")
    _refused(capsys, ["sweep", _toml(tmp_path, "seeds = 1000000000\n", "c.toml"),
                      "--out", str(tmp_path / "o")], "seeds")
    _refused(capsys, ["sweep", _toml(tmp_path, 'seeds = 150000\n[grid]\n'
                                     'controller = ["lqr", "se3"]\n', "c.toml"),
                      "--out", str(tmp_path / "o")], "200,000")
    assert _peak_mb(traced) < 5.0


# 8. other tracebacks
def test_8_wrong_shapes_and_deep_nesting(tmp_path, capsys):
    _refused(capsys, ["run", _toml(tmp_path, "params = 3\n")], "params")
    _refused(capsys, ["run", _toml(tmp_path, "[grid]\n", "x.toml")], "grid")
    deep = "x = " + "[" * 5000 + "]" * 5000 + "\n"
    _refused(capsys, ["run", _toml(tmp_path, deep)], "nested")
    _refused(capsys, ["sweep", _toml(tmp_path, "grid = 3\n", "c.toml")], "grid")
    _refused(capsys, ["sweep", _toml(tmp_path, "[wind]\ngusty = 3\n", "c.toml")], "wind.gusty")


def test_8_a_bad_scheduler_address_is_refused_at_once(tmp_path, capsys, monkeypatch):
    """Refused as written, before any connection is tried (a connection attempt waits
    for its timeout): Dask's Client must not even be built."""
    import distributed

    def no_client(*args, **kwargs):
        raise AssertionError("tried to connect to a malformed address")

    monkeypatch.setattr(distributed, "Client", no_client)
    _refused(capsys, ["sweep", _toml(tmp_path, "seeds = 1\n", "c.toml"),
                      "--scheduler", "not a url"], "--scheduler")


# 9. nonsense that used to be accepted
@pytest.mark.parametrize("text,field", [
    ("[trajectory]\nradius = -1.0\n", "trajectory.radius"),
    ("[trajectory]\nradius = 1e9\n", "trajectory.radius"),
    ("[trajectory]\nfrequency = 1e6\n", "trajectory.frequency"),
    ("[trajectory]\nfrequency = -0.1\n", "trajectory.frequency"),
    ("steady_from = -1.0\n", "steady_from"),
    ("steady_from = 200.0\n", "steady_from"),
    ("[envelope]\nmax_tilt_deg = -5.0\n", "envelope.max_tilt_deg"),
    ("duration = 0.01\n", "duration"),
    ("[params]\nmass = inf\n", "params.mass"),
    ("[disturbance]\nforce_earth = [nan, 0.0, 0.0]\n", "disturbance.force_earth[0]"),
    ("takeoff_position = [0.0, 0.0, 1e300]\n", "takeoff_position[2]"),
])
def test_9_nonsense_scenarios_are_refused(tmp_path, capsys, text, field):
    _refused(capsys, ["run", _toml(tmp_path, text), "--out", str(tmp_path / "o")], field)


@pytest.mark.parametrize("argv,field", [
    (["reproduce", "--workers", "0"], "--workers"),
    (["compare", "hover", "--workers", "-3"], "--workers"),
    (["compare", "hover", "--controllers", ""], "--controllers"),
    (["compare", "hover", "--controllers", "lqr,lqr"], "--controllers"),
    (["compare", "hover", "hover"], "scenario"),
    (["compare", "hover", "--seeds", "0"], "--seeds"),
    (["run", "hover", "--out", ""], "--out"),
    (["sweep", "CAMPAIGN", "--limit", "-1"], "--limit"),
    (["run", "hover", "--controller", "pid"], "controller"),
])
def test_9_nonsense_options_are_refused(tmp_path, capsys, argv, field):
    argv = [a.replace("CAMPAIGN", _toml(tmp_path, "seeds = 1\n", "c.toml")) for a in argv]
    _refused(capsys, argv, field)


def test_9_duplicated_grid_entries_are_refused(tmp_path, capsys):
    _refused(capsys, ["sweep", _toml(tmp_path, '[grid]\ncontroller = ["lqr", "lqr"]\n', "c.toml"),
                      "--out", str(tmp_path / "o")], "grid.controller")


# 10. a failed flight never reports a perfect RMSE
def test_10_failed_flights_have_no_rmse():
    scenario = builtin("helix-takeoff").with_(duration=5.0, envelope=Envelope(max_tilt_deg=2.0))
    result = simulate(scenario)
    assert result.status == "failed"
    m = result.metrics()
    assert all(math.isnan(v) for v in m["rmse"].values())
    assert all(math.isnan(v) for v in m["rmse_steady"].values())


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


LONG_CAMPAIGN = """
    name = "long"
    seeds = 40
    duration = 600.0
    [grid]
    controller = ["lpv-mpc"]
    scenario = ["slow.toml"]
"""
# DAQP from Python keeps each flight in the sample-by-sample loop (0.1-0.4 s a flight): a
# compiled flight would end the whole campaign before the signal arrives.
SLOW_SCENARIO = """
    base = "circle-disturbed"
    [mpc]
    solver = "daqp"
"""


def _long_campaign(tmp_path, duration: float = 600.0) -> str:
    _toml(tmp_path, SLOW_SCENARIO, "slow.toml")
    return _toml(tmp_path, LONG_CAMPAIGN.replace("600.0", f"{duration}"), "c.toml")


# 11. killing the driver leaves no orphan workers
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
@pytest.mark.slow
def test_11_workers_die_with_the_driver(tmp_path, sig):
    cmd = [sys.executable, "-m", "quadmpc.cli", "sweep", _long_campaign(tmp_path),
           "--out", str(tmp_path / "o"), "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    workers = []
    while time.time() < deadline and len(workers) < 2:
        time.sleep(0.1)
        workers = [k for k in _children(proc.pid) if _alive(k)]
    assert len(workers) >= 2
    proc.send_signal(sig)
    proc.wait(timeout=30)
    deadline = time.time() + 15
    while time.time() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers)


# 12. Ctrl-C stores every flight in progress
@pytest.mark.slow
def test_12_ctrl_c_stores_the_flights_in_progress(tmp_path):
    campaign = _long_campaign(tmp_path, 200.0)
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "quadmpc.cli", "sweep", campaign, "--out", str(out),
           "--workers", "2", "--batch-rows", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    flights = out / "flights"
    deadline = time.time() + 90
    while time.time() < deadline and not list(flights.glob("part-*.parquet")):
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)  # two workers are busy with the next flights now
    err = proc.communicate(timeout=90)[1]
    assert proc.returncode == 130, err
    stored = ResultStore(out).count()
    assert 3 <= stored < 40, err
    assert f"{stored} of 40 flights stored" in err


# the whole class: every built-in scenario still validates and flies
@pytest.mark.parametrize("name", ["circle", "hover"])
def test_valid_scenarios_still_fly(name):
    result = simulate(builtin(name).with_(duration=2.0))
    assert result.status == "ok"
    assert np.isfinite(list(result.rmse().values())).all()


def test_python_constructors_validate_declared_ranges():
    from quadmpc.trajectories import Circle

    with pytest.raises(ConfigError, match="trajectory.radius"):
        Circle(radius=-2.0)
    with pytest.raises(ConfigError, match="seed"):
        builtin("circle").with_(seed=-3)


@pytest.mark.parametrize("module,cls,field,value", [
    ("environment.faults", "FaultSettings", "state_noise", True),
    ("environment.faults", "FaultSettings", "rotor_efficiency", (1.0, 1.0, 1.0)),
    ("estimation.sensors", "SensorSettings", "gyro_bias", 0.02),
    ("environment.paper_disturbance", "DisturbanceSettings", "noise_sigma", [0.1, 0.1, 0.1, 0.1]),
    ("controllers.lpv_mpc.attitude_mpc", "MpcSettings", "q", (10.0, 10.0, 10.0, 10.0)),
    ("model.params", "QuadrotorParams", "parasitic_drag", None),
])
def test_python_constructors_refuse_wrong_shapes(module, cls, field, value):
    # a tuple-valued setting given a scalar, a list or another length from Python gets the
    # same one-line error a TOML file gets, naming the field (not a TypeError from len())
    import importlib

    settings = getattr(importlib.import_module(f"quadmpc.{module}"), cls)
    with pytest.raises(ConfigError, match=rf"\.{field}: need a tuple of \d numbers"):
        settings(**{field: value})
