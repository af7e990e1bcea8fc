"""``quadmpc sweep``: run a campaign locally or on a Dask cluster, resumably.

Every finished flight is written at once as one row to its own Parquet file
``DIR/flights/part-<id>-<config hash>.parquet`` (written to a hidden temporary
file and renamed, so a file is either complete or absent). A rerun skips the
flights whose file exists, so an interrupted sweep loses no finished flight and
a flight is never stored twice; a stored flight of the same id flown with other
settings is removed and flown again, and the sweep says so. The driver alone
writes files, so a flight that a cluster re-runs after losing a worker is still
stored once. Ctrl-C lets the flights already running finish and stores them
(on a local pool or in-process; on a Dask cluster they are cancelled), then
exits with status 130.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import contextmanager
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from .campaign import (Campaign, FlightJob, fly_campaign_job, summarize, summary_figures,
                       summary_markdown)
from .execution import worker_init
from ..validation import ConfigError

TIMING_COLUMNS = ("wall_time_s", "step_us_median")
"""Row columns that measure this machine, not the flight; they differ between runs."""


class ResultStore:
    """The Parquet dataset of a sweep: one file per finished flight."""

    def __init__(self, out: Path):
        self.dir = Path(out) / "flights"
        self.dir.mkdir(parents=True, exist_ok=True)
        for stale in self.dir.glob(".*.tmp"):  # left by a driver killed mid-write
            stale.unlink(missing_ok=True)

    def done(self) -> set[str]:
        """File stems of the flights already stored."""
        return {p.stem[len("part-"):] for p in self.dir.glob("part-*.parquet")}

    def remove_stale(self, jobs) -> int:
        """Delete stored flights that have a job's id but not its configuration.

        Returns how many were removed (they are flown again).
        """
        wanted = {job.id_stem: job.file_stem for job in jobs}
        removed = 0
        for stem in self.done():
            id_stem = stem.split("-", 1)[0]
            if id_stem in wanted and stem != wanted[id_stem]:
                (self.dir / f"part-{stem}.parquet").unlink(missing_ok=True)
                removed += 1
        return removed

    def write(self, job: FlightJob, row: dict) -> None:
        """Store ``row`` atomically (pyarrow directly: a quarter of pandas' cost per file)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        tmp = self.dir / f".{job.file_stem}.{os.getpid()}.tmp"
        try:
            pq.write_table(pa.Table.from_pylist([row]), tmp)
            os.replace(tmp, self.dir / f"part-{job.file_stem}.parquet")
        except BaseException:  # interrupted mid-write: leave no half file behind
            tmp.unlink(missing_ok=True)
            raise

    def read(self):
        """Every stored row as one DataFrame, sorted by flight id."""
        import pandas as pd

        if not any(self.dir.glob("part-*.parquet")):
            return pd.DataFrame()
        # the dataset reader skips the hidden temporary files of writes in progress
        df = pd.read_parquet(self.dir)
        return df.sort_values("flight_id", ignore_index=True)


def _serial(jobs, stop):
    for job in jobs:
        if stop[0]:
            return
        yield job, fly_campaign_job(job)


def _process_pool(jobs, workers: int, stop, max_restarts: int = 3):
    """Rows from a local process pool; a pool broken by a dying worker is replaced.

    Once ``stop[0]`` is set, flights not yet started are cancelled and the ones
    running are still delivered.
    """
    pending = {job.file_stem: job for job in jobs}
    for _ in range(max_restarts + 1):
        if not pending or stop[0]:
            return
        pool = ProcessPoolExecutor(max_workers=workers, initializer=worker_init)
        try:
            futures = {pool.submit(fly_campaign_job, job): job for job in pending.values()}
            while futures:
                if stop[0]:
                    for future in [f for f in futures if f.cancel()]:
                        del futures[future]
                finished, _ = wait(futures, timeout=0.25, return_when=FIRST_COMPLETED)
                for future in finished:
                    job = futures.pop(future)
                    yield job, future.result()
                    del pending[job.file_stem]
        except BrokenProcessPool:
            print(f"quadmpc: a worker process died; restarting the pool for "
                  f"{len(pending)} flights", file=sys.stderr)
        finally:  # also when the driver stops early: drop the flights not started
            pool.shutdown(wait=True, cancel_futures=True)
    if pending:
        print(f"quadmpc: {len(pending)} flights not completed; rerun to resume", file=sys.stderr)


@contextmanager
def _stop_on_interrupt():
    """Turn Ctrl-C into a request to stop after the flights in progress (twice: now).

    Yields a one-element list that becomes ``[True]`` on SIGINT. Only the main
    thread can own signal handlers; elsewhere Ctrl-C keeps its default meaning.
    """
    requested = [False]
    if threading.current_thread() is not threading.main_thread():
        yield requested
        return

    def handler(signum, frame):
        if requested[0]:  # a second Ctrl-C: stop now, without waiting for the flights
            raise KeyboardInterrupt
        requested[0] = True

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield requested
    finally:
        signal.signal(signal.SIGINT, previous)


def _dask(jobs, scheduler: str, stop):
    """Rows from a Dask distributed cluster at ``scheduler`` (or a LocalCluster object)."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ConfigError("--scheduler: needs Dask: pip install 'quadmpc[cluster]'") from None
    try:
        client = Client(scheduler, set_as_default=False, timeout=10)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError(f"--scheduler: cannot reach {scheduler}: {exc}") from None
    try:
        futures = {client.submit(fly_campaign_job, job, key=f"quadmpc-{job.file_stem}",
                                 retries=2): job for job in jobs}
        lost = 0
        for future in as_completed(futures, loop=client.loop):
            if stop[0]:
                client.cancel([f for f in futures if not f.done()])
                return
            try:
                row = future.result()
            except Exception as exc:  # the cluster gave up on it (KilledWorker, ...)
                lost += 1
                print(f"quadmpc: flight {futures[future].flight_id} lost: {exc!r}", file=sys.stderr)
                continue
            yield futures[future], row
        if lost:
            print(f"quadmpc: {lost} flights not completed; rerun to resume", file=sys.stderr)
    finally:
        client.close()


def sweep(campaign: Campaign, out: Path, workers: int | None = None,
          scheduler: str | None = None, limit: int | None = None, progress: bool = True,
          on_row=None):
    """Run every flight of ``campaign`` not yet stored under ``out``; write the summary.

    Parameters
    ----------
    workers : int, optional
        Local processes (default: all cores); 1 runs in this process.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``); overrides ``workers``.
    limit : int, optional
        Fly at most this many new flights now (the rest on a later run).
    on_row : callable, optional
        Called with each new row after it is stored.

    Returns
    -------
    pandas.DataFrame
        Every stored row of this campaign (this run's and earlier ones).
    """
    store = ResultStore(out)
    stale = store.remove_stale(campaign.jobs)
    if stale:
        print(f"quadmpc: {stale} stored flights were flown with other settings; "
              f"flying them again", file=sys.stderr)
    done = store.done()
    todo = [j for j in campaign.jobs if j.file_stem not in done]
    if limit is not None:
        todo = todo[:limit]
    workers = (os.cpu_count() or 1) if workers is None else workers
    from tqdm import tqdm

    failures = 0
    already = len(done & {j.file_stem for j in campaign.jobs})
    with _stop_on_interrupt() as interrupted, tqdm(
            total=already + len(todo), initial=already, unit="flight", disable=not progress,
            file=sys.stderr, mininterval=0.5) as bar:
        stored = set(done)
        if scheduler:
            rows = _dask(todo, scheduler, interrupted)
        elif workers > 1 and len(todo) > 1:
            rows = _process_pool(todo, min(workers, len(todo)), interrupted)
        else:
            rows = _serial(todo, interrupted)
        for job, row in rows:
            if job.file_stem not in stored:  # a cluster may deliver a re-run twice
                store.write(job, row)
                stored.add(job.file_stem)
                failures += row["status"] != "ok"
                bar.set_postfix(failed=failures, refresh=False)
                bar.update()
                if on_row is not None:
                    on_row(row)
    df = store.read()
    if not df.empty:  # the folder may also hold rows of another campaign
        df = df[df["flight_id"].isin({j.flight_id for j in campaign.jobs})
                & df["config_hash"].isin({j.config_hash for j in campaign.jobs})]
        df = df.reset_index(drop=True)
    write_campaign_summary(campaign, df, Path(out))
    if interrupted[0]:
        print(f"quadmpc: interrupted; {len(df)} of {len(campaign.jobs)} flights stored, "
              f"rerun to resume", file=sys.stderr)
        raise KeyboardInterrupt
    return df


def write_campaign_summary(campaign: Campaign, df, out: Path) -> None:
    """summary.md, summary.csv and the campaign figures."""
    if df.empty:
        return
    from ..outputs.report_html import write_report

    summary = summarize(df)
    summary.to_csv(out / "summary.csv", index=False)
    (out / "summary.md").write_text(summary_markdown(summary, campaign.name))
    summary_figures(df, campaign.grid, out / "figures")
    write_report(out)
