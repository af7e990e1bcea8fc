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

from quadmpc.experiments.campaign import (AXES, SUMMARY_COLUMNS, Tally, campaign_from_table,
                                          load_campaign, summarize)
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
def local_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    return out, sweep(campaign_from_table(SMALL), out, workers=1, progress=False).rows()


@pytest.fixture(scope="module")
def local_rows(local_run):
    return _rows(local_run[1])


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
    df = sweep(campaign_from_table(SMALL), tmp_path, workers=2, progress=False).rows()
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
               progress=False).rows()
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
               on_row=kill_one_worker).rows()
    assert killed
    assert len(df) == len(campaign.jobs) and df["flight_id"].is_unique
    assert set(df["flight_id"]) == {j.flight_id for j in campaign.jobs}


@pytest.mark.slow
def test_resume_after_a_limit_completes_without_duplicates(local_rows, tmp_path):
    campaign = campaign_from_table(SMALL)
    first = sweep(campaign, tmp_path, workers=1, limit=5, progress=False)
    assert first.stored == 5 and first.flown == 5
    before = first.rows()
    ran = []
    full = sweep(campaign, tmp_path, workers=2, progress=False, on_row=ran.append).rows()
    assert len(ran) == 11  # only the missing flights were flown
    # the first five were not flown again: even their timing columns are the stored ones
    kept = full[full["flight_id"].isin(before["flight_id"])].reset_index(drop=True)
    pd.testing.assert_frame_equal(kept, before)
    pd.testing.assert_frame_equal(_rows(full), local_rows)


@pytest.mark.parametrize("workers", ["1", "2"])
@pytest.mark.slow
def test_an_interrupted_sweep_resumes(tmp_path, workers):
    campaign_file = tmp_path / "c.toml"
    campaign_file.write_text(textwrap.dedent("""
        name = "long"
        seeds = 60
        duration = 20.0
        [grid]
        controller = ["lpv-mpc"]
        scenario = ["slow.toml"]
    """))
    # DAQP from Python keeps the flights in the sample-by-sample loop, so that the signal
    # arrives while the campaign runs (about 70 ms a flight: 3 stored in 0.2 s, the 60 in 2-4
    # s; compiled, 200 took about a second); the resumed run flies the rest
    (tmp_path / "slow.toml").write_text('base = "circle-disturbed"\n[mpc]\nsolver = "daqp"\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "quadmpc.cli", "sweep", str(campaign_file), "--out", str(out),
           "--workers", workers, "--batch-rows", "1"]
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
    assert 3 <= len(before) < 60
    assert not list(flights.glob(".*.tmp"))
    assert main(["sweep", str(campaign_file), "--out", str(out), "--workers", "2"]) == 0
    df = ResultStore(out).read()
    assert len(df) == 60 and df["flight_id"].is_unique
    assert len(ResultStore(out).files()) == 1  # the complete campaign was compacted
    # the values, not only the count: flights stored before the interrupt and flown after
    # it equal the same flights of an uninterrupted sweep (every column but the timings)
    campaign = load_campaign(campaign_file)
    old = [j for j in campaign.jobs if j.key in before][:3]
    new = [j for j in campaign.jobs if j.key not in before][-3:]
    reference = sweep(dataclasses.replace(campaign, jobs=tuple(old + new)),
                      tmp_path / "uninterrupted", workers=1, progress=False).rows()
    resumed = df[df["flight_id"].isin(reference["flight_id"])]
    assert len(resumed) == 6
    pd.testing.assert_frame_equal(_rows(resumed), _rows(reference))


def test_a_diverging_flight_is_recorded_and_the_campaign_goes_on(tmp_path):
    table = {"name": "broken", "seeds": 1, "duration": 6.0,
             "grid": {"controller": ["lpv-mpc"], "scenario": ["hover"],
                      "fault": ["none", "rotor-out"]},
             "fault": {"rotor-out": {"rotor_efficiency": [0.05, 1.0, 1.0, 1.0]}}}
    df = sweep(campaign_from_table(table), tmp_path, workers=1, progress=False).rows()
    by_fault = df.set_index("fault")
    assert by_fault.loc["none", "status"] == "ok"
    assert by_fault.loc["rotor-out", "status"] == "failed"
    assert "tilt" in by_fault.loc["rotor-out", "reason"]
    assert 0 < by_fault.loc["rotor-out", "failed_at"] < 6.0
    summary = pd.read_csv(tmp_path / "summary.csv").set_index("fault")
    assert summary.loc["rotor-out", "failure_rate"] == 1.0


def test_example_campaign_parses():
    from pathlib import Path

    c = load_campaign(Path(__file__).resolve().parents[2] / "examples" / "gusty.toml")
    assert len(c.jobs) == 3 * 2 * 4 * 2 * 5


@pytest.mark.slow
def test_unreachable_scheduler_is_a_config_error(tmp_path, capsys, monkeypatch):
    f = tmp_path / "c.toml"
    f.write_text('seeds = 1\nduration = 1.0\n')
    import distributed  # (a [test] extra: fails, not skips, without it)

    client = distributed.Client  # the sweep waits 10 s for the scheduler; 1 s tells the same

    def impatient(*args, **kwargs):
        return client(*args, **{**kwargs, "timeout": 1})

    monkeypatch.setattr(distributed, "Client", impatient)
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

    df = sweep(campaign, tmp_path, workers=2, progress=False, on_row=kill_a_worker).rows()
    assert killed
    assert len(df) == len(campaign.jobs) and df["flight_id"].is_unique


def test_one_worker_flies_in_this_process(tmp_path, monkeypatch):
    import quadmpc.experiments.sweep as sweep_module

    def no_pool(*args, **kwargs):
        raise AssertionError("a process pool was started for workers=1")

    monkeypatch.setattr(sweep_module, "_process_pool", no_pool)
    result = sweep(campaign_from_table({**SMALL, "seeds": 1}), tmp_path, workers=1,
                   progress=False)
    assert result.stored == 8


def test_rows_of_another_campaign_in_the_folder_are_left_out(tmp_path):
    other = {**SMALL, "name": "other", "seeds": 1, "grid": {"scenario": ["lemniscate"]}}
    sweep(campaign_from_table(other), tmp_path, workers=1, progress=False)
    df = sweep(campaign_from_table({**SMALL, "seeds": 1}), tmp_path, workers=1,
               progress=False).rows()
    assert len(ResultStore(tmp_path).read()) == 9  # the folder holds both campaigns
    assert len(df) == 8 and "lemniscate" not in set(df["scenario"])
    summary = pd.read_csv(tmp_path / "summary.csv")
    assert "lemniscate" not in set(summary["scenario"])


def _by_condition(summary):
    return summary.sort_values(list(AXES), ignore_index=True)


def test_the_streamed_summary_equals_the_one_dataframe_summary(local_run):
    import pyarrow as pa

    out, rows = local_run
    reference = _by_condition(summarize(rows))
    written = pd.read_csv(out / "summary.csv", keep_default_na=False, na_values=[""])
    pd.testing.assert_frame_equal(_by_condition(written), reference, check_dtype=False)
    # fed in batches of three rows, every condition split over several batches
    tally = Tally()
    table = pa.Table.from_pandas(rows[list(SUMMARY_COLUMNS)], preserve_index=False)
    for batch in table.to_batches(max_chunksize=3):
        tally.add(batch)
    assert max(tally.flights.values()) == 2 and len(tally.flights) == 8
    pd.testing.assert_frame_equal(_by_condition(tally.summary(campaign_from_table(SMALL).grid)),
                                  reference)


def test_a_store_of_one_file_per_flight_is_resumed_and_compacted(local_run, tmp_path):
    """A folder written before batching (one Parquet file per flight) is read as it is."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    full = local_run[1]
    campaign = campaign_from_table(SMALL)
    jobs = {j.flight_id: j for j in campaign.jobs}
    flights = tmp_path / "flights"
    flights.mkdir()
    for i in range(6):  # the old writer: pq.write_table(pa.Table.from_pylist([row]))
        row = full.iloc[[i]]
        pq.write_table(pa.Table.from_pandas(row, preserve_index=False),
                       flights / f"part-{jobs[row['flight_id'].iloc[0]].file_stem}.parquet")
    result = sweep(campaign, tmp_path, workers=1, progress=False)
    assert result.flown == 10 and result.stored == 16
    pd.testing.assert_frame_equal(result.rows().iloc[:0], full.iloc[:0])  # same columns, types
    pd.testing.assert_frame_equal(_rows(result.rows()), _rows(full))
    assert [p.name[:7] for p in result.store.files()] == ["part-c-"]  # merged into one


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in open(f"/proc/{pid}/task/{pid}/children").read().split()]
    except OSError:
        return []


def _wait_for(predicate, seconds: float = 120.0) -> None:
    deadline = time.time() + seconds
    while not predicate():
        assert time.time() < deadline, "timed out"
        time.sleep(0.02)


@pytest.mark.slow
def test_sigkill_of_a_worker_and_of_the_whole_run_then_resume_is_exactly_once(tmp_path):
    """Real kills: a pool worker mid-campaign, then the driver; the resumed store equals an
    uninterrupted run, row for row (every column but the timings)."""
    campaign_file = tmp_path / "c.toml"
    campaign_file.write_text('name = "k"\nseeds = 60\nduration = 15.0\n'
                             '[grid]\ncontroller = ["lpv-mpc"]\nscenario = ["slow.toml"]\n')
    # DAQP from Python: ~50 ms a flight, so the kills land while the campaign runs
    (tmp_path / "slow.toml").write_text('base = "circle-disturbed"\n[mpc]\nsolver = "daqp"\n')
    out = tmp_path / "out"
    store = ResultStore(out)
    proc = subprocess.Popen([sys.executable, "-m", "quadmpc.cli", "sweep", str(campaign_file),
                             "--out", str(out), "--workers", "2", "--batch-rows", "3",
                             "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    _wait_for(lambda: store.files() and len(_children(proc.pid)) == 2)
    os.kill(_children(proc.pid)[0], signal.SIGKILL)  # a worker, mid-chunk
    stored_then = store.count()
    _wait_for(lambda: store.count() >= stored_then + 6)  # the restarted pool flies on
    workers = _children(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)  # the driver: its unflushed rows are lost
    err = proc.communicate(timeout=60)[1]
    assert "a worker process died; restarting the pool" in err
    _wait_for(lambda: not any(os.path.exists(f"/proc/{w}") for w in workers), 30)
    killed = store.read()
    assert 0 < len(killed) < 60 and killed["flight_id"].is_unique
    assert main(["sweep", str(campaign_file), "--out", str(out), "--workers", "2",
                 "--quiet"]) == 0
    resumed = store.read()
    assert len(resumed) == 60 and resumed["flight_id"].is_unique
    assert len(store.files()) == 1
    reference = sweep(load_campaign(campaign_file), tmp_path / "uninterrupted", workers=1,
                      progress=False).rows()
    pd.testing.assert_frame_equal(_rows(resumed), _rows(reference))
    # the rows stored before the kills were kept, not flown again (same timings too)
    before = resumed[resumed["flight_id"].isin(killed["flight_id"])].reset_index(drop=True)
    pd.testing.assert_frame_equal(before, killed)
