"""The campaign store: batching bounds, exactly-once, compaction (also under SIGKILL)."""

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from quadmpc.experiments import store as store_module
from quadmpc.experiments.store import (BATCH_PREFIX, COMPACT_PREFIX, ResultStore, StoreSettings,
                                       row_schema)
from quadmpc.model.params import ConfigError


def make_row(i: int, config_hash: str = "c0") -> dict:
    """A campaign row with made-up but distinct values (the store does not look inside)."""
    row = {name: float(i) + 0.25 for name in row_schema().names}
    row.update(flight_id=f"f{i:06d}", config_hash=config_hash, scenario="s", controller="c",
               wind="none", fault="none", seed=i, status="ok", reason="", qp_fallbacks=i % 3)
    return row


def fill(out: Path, n: int, batch_rows: int) -> None:
    with ResultStore(out, StoreSettings(batch_rows=batch_rows)) as store:
        for i in range(n):
            store.add(make_row(i))
            store.flush_if_due()


def test_rows_are_flushed_at_the_count_bound(tmp_path):
    store = ResultStore(tmp_path, StoreSettings(batch_rows=3, batch_age_s=1e6)).open()
    flushed = []
    for i in range(7):
        store.add(make_row(i))
        flushed.append(store.flush_if_due())
    assert flushed == [False, False, True, False, False, True, False]
    assert sorted(pq.read_metadata(p).num_rows for p in store.files()) == [3, 3]
    store.close()  # the waiting row is flushed on close
    assert sorted(pq.read_metadata(p).num_rows for p in store.files()) == [1, 3, 3]
    assert all(p.name.startswith(BATCH_PREFIX) for p in store.files())
    assert store.count() == 7


def test_rows_are_flushed_at_the_age_bound(tmp_path, monkeypatch):
    now = [100.0]
    monkeypatch.setattr(store_module.time, "monotonic", lambda: now[0])
    store = ResultStore(tmp_path, StoreSettings(batch_rows=1000, batch_age_s=5.0)).open()
    store.add(make_row(0))
    now[0] += 4.0
    store.add(make_row(1))
    assert not store.flush_if_due() and not store.files()
    now[0] += 1.0  # the oldest row is 5 s old
    assert store.flush_if_due() and store.count() == 2
    now[0] += 4.9
    store.add(make_row(2))  # the age counts from the oldest row waiting, not the last flush
    now[0] += 4.9
    assert not store.flush_if_due()
    store.close()


def test_an_id_is_queued_once_and_a_second_writer_is_refused(tmp_path):
    with ResultStore(tmp_path) as store:
        assert store.add(make_row(1)) and not store.add(make_row(1))
        with pytest.raises(ConfigError, match="another quadmpc sweep"):
            ResultStore(tmp_path).open()
    assert store.count() == 1
    ResultStore(tmp_path).open().close()  # the lock went with the writer


@pytest.mark.parametrize("settings", [{"batch_rows": 0}, {"batch_age_s": 0.0},
                                      {"batch_age_s": float("nan")}, {"file_rows": 1}])
def test_bad_store_settings_are_config_errors(settings):
    with pytest.raises(ConfigError, match=next(iter(settings))):
        StoreSettings(**settings)


def test_compaction_merges_keeps_every_row_once_and_is_idempotent(tmp_path):
    fill(tmp_path, 47, batch_rows=3)
    store = ResultStore(tmp_path, StoreSettings(file_rows=20))
    before = store.read()
    assert len(store.files()) == 16
    with store:
        assert store.compact() == 16
        names = [p.name for p in store.files()]
        sizes = [pq.read_metadata(p).num_rows for p in store.files()]
        assert max(sizes) <= 20 and sum(n < 10 for n in sizes) <= 1 and len(names) == 3
        assert store.compact() == 0  # a second compaction changes nothing
        assert [p.name for p in store.files()] == names
    pd.testing.assert_frame_equal(store.read(), before)
    assert sorted(p.name for p in store.dir.iterdir()) == sorted([".lock", *names])


def test_a_compaction_killed_after_its_rename_doubles_nothing(tmp_path, monkeypatch):
    fill(tmp_path, 30, batch_rows=4)
    before = ResultStore(tmp_path).read()

    def killed(paths):  # the rename happened, the sources were not deleted yet
        if any(p.name.startswith(BATCH_PREFIX) for p in paths):
            raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(ResultStore, "_unlink", staticmethod(killed))
        store = ResultStore(tmp_path).open()
        with pytest.raises(KeyboardInterrupt):
            store.compact()
        store._lock.close()
    on_disk = sorted(store.dir.glob("part-*.parquet"))
    assert len(on_disk) == 9  # the merged file and all eight of its sources
    pd.testing.assert_frame_equal(ResultStore(tmp_path).read(), before)  # still once each
    ResultStore(tmp_path).open().close()  # the next writer deletes the replaced ones
    assert [p.name[:7] for p in sorted(store.dir.glob("part-*.parquet"))] == [COMPACT_PREFIX]
    pd.testing.assert_frame_equal(ResultStore(tmp_path).read(), before)


def test_stale_rows_are_removed_from_inside_a_batch(tmp_path):
    from types import SimpleNamespace

    fill(tmp_path, 10, batch_rows=10)
    jobs = [SimpleNamespace(flight_id=f"f{i:06d}", config_hash="c1" if i < 3 else "c0")
            for i in range(5)]
    with ResultStore(tmp_path) as store:
        assert store.remove_stale(jobs) == 3
        assert store.remove_stale(jobs) == 0
    assert list(store.read()["flight_id"]) == [f"f{i:06d}" for i in range(3, 10)]


_COMPACT = textwrap.dedent("""
    import sys
    import pyarrow.compute, pyarrow.dataset, pyarrow.parquet  # imported before the clock starts
    from quadmpc.experiments.store import ResultStore, StoreSettings
    with ResultStore(sys.argv[1], StoreSettings(file_rows=int(sys.argv[2]))) as store:
        print("open", flush=True)
        store.compact()
""")


def _start_compaction(out: Path, env: dict) -> subprocess.Popen:
    """A compaction in its own process, returned once the store is open."""
    proc = subprocess.Popen([sys.executable, "-c", _COMPACT, str(out), "200"],
                            stdout=subprocess.PIPE, text=True, env=env)
    assert proc.stdout.readline().strip() == "open"
    return proc


@pytest.mark.slow
def test_compaction_survives_sigkill_at_any_moment(tmp_path):
    """Kill a real compaction at growing delays until one finishes: no row lost or doubled."""
    n = 1200
    store_dir, rehearsal = tmp_path / "store", tmp_path / "rehearsal"
    fill(store_dir, n, batch_rows=10)  # 120 batch files, merged 20 at a time
    reference = ResultStore(store_dir).read()
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2] / "src")}
    # The kill delays are fractions of an uninterrupted compaction timed on this machine
    # (a copy of the store), so the loop interrupts it on a fast machine as on a slow one.
    shutil.copytree(store_dir, rehearsal)
    proc, start = _start_compaction(rehearsal, env), time.monotonic()
    proc.wait(timeout=60)
    kills, delay = 0, 0.05 * (time.monotonic() - start)
    while any(p.name.startswith(BATCH_PREFIX) for p in ResultStore(store_dir).files()):
        proc = _start_compaction(store_dir, env)
        time.sleep(delay)
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            kills += 1
        proc.wait(timeout=60)
        stored = ResultStore(store_dir).read()
        assert len(stored) == n and stored["flight_id"].is_unique
        delay *= 1.5
    assert kills >= 2  # the loop did interrupt compactions, more than once
    pd.testing.assert_frame_equal(ResultStore(store_dir).read(), reference)
    sizes = [pq.read_metadata(p).num_rows for p in ResultStore(store_dir).files()]
    assert max(sizes) <= 200 and sum(sizes) == n


def test_a_compacted_file_names_what_it_replaced(tmp_path):
    fill(tmp_path, 6, batch_rows=2)
    sources = sorted(p.name for p in ResultStore(tmp_path).files())
    with ResultStore(tmp_path) as store:
        store.compact()
    (merged,) = store.files()
    meta = pq.read_schema(merged).metadata
    assert sorted(json.loads(meta[b"quadmpc.replaces"])) == sources
