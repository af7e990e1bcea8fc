"""Campaigns: parsing, local / pool / Dask equality, worker death, resume, failures."""

import dataclasses
import os
import signal
import subprocess
import sys
import textwrap
import time

import pandas as pd
import pytest

from quadmpc.experiments.campaign import campaign_from_table, load_campaign
from quadmpc.cli import main
from quadmpc.model.params import ConfigError
from quadmpc.experiments.sweep import TIMING_COLUMNS, ResultStore, sweep

SMALL = {
    "name": "small", "seeds": 2, "duration": 4.0,
    "grid": {"controller": ["lpv-mpc", "lqr"], "scenario": ["circle", "hover"],
             "wind": ["none", "gusty"], "fault": ["none"]},
    "wind": {"gusty": {"mean_speed": 3.0, "turbulence": "light", "gust_amplitude": 2.0,
                       "gust_start": 1.0}},
}


def _rows(df):
    return df.drop(columns=list(TIMING_COLUMNS)).sort_values("flight_id", ignore_index=True)


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    return _rows(sweep(campaign_from_table(SMALL), out, workers=1, progress=False))


def test_campaign_grid_times_seeds():
    c = campaign_from_table(SMALL)
    assert len(c.jobs) == 2 * 2 * 2 * 1 * 2
    assert len({j.flight_id for j in c.jobs}) == len(c.jobs)
    gusty = next(j for j in c.jobs if j.wind == "gusty")
    assert gusty.scenario.wind.enabled and gusty.scenario.duration == 4.0


@pytest.mark.parametrize("table,field", [
    ({"grid": {"colour": ["red"]}}, "grid.colour"),
    ({"grid": {"wind": ["hurricane"]}}, "grid.wind: 'hurricane'"),
    ({"grid": {"controller": ["pid"]}}, "grid.controller"),
    ({"seeds": 0}, "seeds"),
    ({"wind": {"x": {"turbulence": "lots"}}}, "wind.turbulence"),
    ({"fault": {"f": {"mass_error_pct": "big"}}}, "fault.f.mass_error_pct"),
    ({"flights": 3}, "flights: unknown"),
])
def test_bad_campaigns_name_the_field(table, field):
    with pytest.raises(ConfigError, match=field):
        campaign_from_table(table)


def test_rows_and_summary(local_rows, tmp_path):
    assert len(local_rows) == 16 and local_rows["flight_id"].is_unique
    assert set(local_rows["status"]) == {"ok"}
    calm = local_rows[(local_rows["wind"] == "none") & (local_rows["scenario"] == "hover")]
    assert calm["rmse_3d"].max() < 1e-9
    windy = local_rows[(local_rows["wind"] == "gusty") & (local_rows["scenario"] == "hover")]
    assert windy["rmse_3d"].min() > 1e-3
    seeds = windy.groupby(["controller"])["rmse_3d"].nunique()
    assert seeds.min() == 2  # different seeds, different turbulence


def test_process_pool_gives_the_same_rows(local_rows, tmp_path):
    df = sweep(campaign_from_table(SMALL), tmp_path, workers=2, progress=False)
    pd.testing.assert_frame_equal(_rows(df), local_rows)
    assert (tmp_path / "summary.md").exists() and (tmp_path / "summary.csv").exists()
    assert (tmp_path / "figures" / "rmse_vs_wind.png").exists()
    assert (tmp_path / "figures" / "rmse_by_controller.png").exists()


@pytest.fixture(scope="module")
def cluster():
    import distributed  # a [test] extra
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as c:
        yield c


@pytest.mark.slow
def test_dask_local_cluster_gives_exactly_the_local_rows(local_rows, tmp_path, cluster):
    df = sweep(campaign_from_table(SMALL), tmp_path, scheduler=cluster.scheduler_address,
               progress=False)
    pd.testing.assert_frame_equal(_rows(df), local_rows)


@pytest.mark.slow
def test_killing_a_worker_mid_sweep_loses_and_doubles_nothing(tmp_path, cluster):
    from distributed import Client

    table = {**SMALL, "seeds": 6, "duration": 8.0}
    table["grid"] = {**SMALL["grid"], "controller": ["lpv-mpc", "se3"]}
    campaign = campaign_from_table(table)
    killed = []

    def kill_one_worker(row):
        if killed:
            return
        with Client(cluster.scheduler_address, set_as_default=False) as client:
            pids = client.run(os.getpid)
        pid = sorted(pids.values())[0]
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    df = sweep(campaign, tmp_path, scheduler=cluster.scheduler_address, progress=False,
               on_row=kill_one_worker)
    assert killed
    assert len(df) == len(campaign.jobs) and df["flight_id"].is_unique
    assert set(df["flight_id"]) == {j.flight_id for j in campaign.jobs}


@pytest.mark.slow
def test_resume_after_a_limit_completes_without_duplicates(local_rows, tmp_path):
    campaign = campaign_from_table(SMALL)
    first = sweep(campaign, tmp_path, workers=1, limit=5, progress=False)
    assert len(first) == 5
    before = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "flights").iterdir()}
    ran = []
    full = sweep(campaign, tmp_path, workers=2, progress=False, on_row=ran.append)
    assert len(ran) == 11  # only the missing flights were flown
    for name, mtime in before.items():  # finished flights were not rewritten
        assert (tmp_path / "flights" / name).stat().st_mtime_ns == mtime
    pd.testing.assert_frame_equal(_rows(full), local_rows)


@pytest.mark.parametrize("workers", ["1", "2"])
@pytest.mark.slow
def test_an_interrupted_sweep_resumes(tmp_path, workers):
    campaign_file = tmp_path / "c.toml"
    campaign_file.write_text(textwrap.dedent("""
        name = "long"
        seeds = 200
        duration = 20.0
        [grid]
        controller = ["lpv-mpc"]
        scenario = ["slow.toml"]
    """))
    # DAQP from Python keeps the flights in the sample-by-sample loop, so that the signal
    # arrives while the campaign runs (compiled, all 200 take about a second)
    (tmp_path / "slow.toml").write_text('base = "circle-disturbed"\n[mpc]\nsolver = "daqp"\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "quadmpc.cli", "sweep", str(campaign_file), "--out", str(out),
           "--workers", workers]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    flights = out / "flights"
    deadline = time.time() + 60
    while time.time() < deadline and len(list(flights.glob("part-*.parquet"))) < 3:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "rerun to resume" in err
    before = ResultStore(out).done()
    assert 3 <= len(before) < 200
    assert not list(flights.glob(".*.tmp"))
    assert main(["sweep", str(campaign_file), "--out", str(out), "--workers", "2"]) == 0
    df = ResultStore(out).read()
    assert len(df) == 200 and df["flight_id"].is_unique
    # the values, not only the count: flights stored before the interrupt and flown after
    # it equal the same flights of an uninterrupted sweep (every column but the timings)
    campaign = load_campaign(campaign_file)
    old = [j for j in campaign.jobs if j.file_stem in before][:3]
    new = [j for j in campaign.jobs if j.file_stem not in before][-3:]
    reference = sweep(dataclasses.replace(campaign, jobs=tuple(old + new)),
                      tmp_path / "uninterrupted", workers=1, progress=False)
    resumed = df[df["flight_id"].isin(reference["flight_id"])]
    assert len(resumed) == 6
    pd.testing.assert_frame_equal(_rows(resumed), _rows(reference))


def test_a_diverging_flight_is_recorded_and_the_campaign_goes_on(tmp_path):
    table = {"name": "broken", "seeds": 1, "duration": 6.0,
             "grid": {"controller": ["lpv-mpc"], "scenario": ["hover"],
                      "fault": ["none", "rotor-out"]},
             "fault": {"rotor-out": {"rotor_efficiency": [0.05, 1.0, 1.0, 1.0]}}}
    df = sweep(campaign_from_table(table), tmp_path, workers=1, progress=False)
    by_fault = df.set_index("fault")
    assert by_fault.loc["none", "status"] == "ok"
    assert by_fault.loc["rotor-out", "status"] == "failed"
    assert "tilt" in by_fault.loc["rotor-out", "reason"]
    assert 0 < by_fault.loc["rotor-out", "failed_at"] < 6.0
    summary = pd.read_csv(tmp_path / "summary.csv").set_index("fault")
    assert summary.loc["rotor-out", "failure_rate"] == 1.0


def test_example_campaign_parses():
    from pathlib import Path

    c = load_campaign(Path(__file__).resolve().parents[1] / "examples" / "gusty.toml")
    assert len(c.jobs) == 3 * 2 * 4 * 2 * 5


@pytest.mark.slow
def test_unreachable_scheduler_is_a_config_error(tmp_path, capsys):
    f = tmp_path / "c.toml"
    f.write_text('seeds = 1\nduration = 1.0\n')
    import distributed  # noqa: F401  (a [test] extra: fails, not skips, without it)
    assert main(["sweep", str(f), "--out", str(tmp_path / "o"),
                 "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "--scheduler" in capsys.readouterr().err


def test_bad_campaign_file_exits_2(tmp_path, capsys):
    f = tmp_path / "c.toml"
    f.write_text('[grid]\nwind = ["hurricane"]\n')
    assert main(["sweep", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "grid.wind" in err and "Traceback" not in err


@pytest.mark.slow
def test_local_pool_survives_a_killed_worker(tmp_path):
    table = {**SMALL, "seeds": 4, "duration": 8.0}
    campaign = campaign_from_table(table)
    killed = []

    def kill_a_worker(row):
        if killed:
            return
        import multiprocessing

        children = multiprocessing.active_children()
        if children:
            os.kill(children[0].pid, signal.SIGKILL)
            killed.append(children[0].pid)

    df = sweep(campaign, tmp_path, workers=2, progress=False, on_row=kill_a_worker)
    assert killed
    assert len(df) == len(campaign.jobs) and df["flight_id"].is_unique


def test_one_worker_flies_in_this_process(tmp_path, monkeypatch):
    import quadmpc.experiments.sweep as sweep_module

    def no_pool(*args, **kwargs):
        raise AssertionError("a process pool was started for workers=1")

    monkeypatch.setattr(sweep_module, "_process_pool", no_pool)
    df = sweep(campaign_from_table({**SMALL, "seeds": 1}), tmp_path, workers=1, progress=False)
    assert len(df) == 8


def test_rows_of_another_campaign_in_the_folder_are_left_out(tmp_path):
    other = {**SMALL, "name": "other", "seeds": 1, "grid": {"scenario": ["lemniscate"]}}
    sweep(campaign_from_table(other), tmp_path, workers=1, progress=False)
    df = sweep(campaign_from_table({**SMALL, "seeds": 1}), tmp_path, workers=1, progress=False)
    assert len(ResultStore(tmp_path).read()) == 9  # the folder holds both campaigns
    assert len(df) == 8 and "lemniscate" not in set(df["scenario"])
    summary = pd.read_csv(tmp_path / "summary.csv")
    assert "lemniscate" not in set(summary["scenario"])


def test_an_interrupted_write_leaves_nothing_behind(tmp_path, monkeypatch):
    import pyarrow.parquet as pq

    campaign = campaign_from_table({**SMALL, "seeds": 1})
    store = ResultStore(tmp_path)
    (store.dir / ".stale.123.tmp").write_text("half a file")

    def interrupted(table, where):
        open(where, "wb").write(b"PAR1")
        raise KeyboardInterrupt

    monkeypatch.setattr(pq, "write_table", interrupted)
    with pytest.raises(KeyboardInterrupt):
        store.write(campaign.jobs[0], {"flight_id": "x"})
    assert not list(store.dir.glob(f".{campaign.jobs[0].file_stem}*"))  # its temp file went
    assert not list(store.dir.glob("part-*"))
    ResultStore(tmp_path)  # a new sweep clears what a killed driver left
    assert not list(store.dir.glob(".*.tmp"))
