"""``quadmpc sweep``: run a campaign locally or on a Dask cluster, resumably.

The driver (this process) is the only writer of ``DIR/flights`` (a
:class:`~quadmpc.experiments.store.ResultStore`): workers fly chunks of jobs and
send the rows back; the driver queues them and flushes a batch file when
``batch_rows`` rows wait or the oldest is ``batch_age_s`` old. A rerun skips the
flights already stored, so an interrupted sweep loses at most the unflushed batch
and a flight is never stored twice (also when a cluster or a restarted pool flies
it twice); a stored flight of the same id flown with other settings is removed
and flown again, and the sweep says so. A sweep that completes its campaign
compacts the store into a few large files. Ctrl-C lets the flights already
running finish and stores them (on a local pool or in-process; on a Dask cluster
they are cancelled), then exits with status 130.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import contextmanager
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

from .campaign import (SUMMARY_COLUMNS, Campaign, Tally, fly_campaign_chunk, fly_campaign_job,
                       summary_figures, summary_markdown)
from .execution import worker_init
from .store import ResultStore, StoreSettings, release_read_memory
from ..validation import ConfigError

TIMING_COLUMNS = ("wall_time_s", "step_us_median")
"""Row columns that measure this machine, not the flight; they differ between runs."""
CHUNKS_PER_WORKER = 32
"""A campaign is cut into about this many tasks per worker (the last ones balance the load)."""
MAX_CHUNK = 64
"""Flights per task at most (a killed worker loses its task; the pool flies it again)."""
IN_FLIGHT = 2
"""Tasks submitted ahead per local worker (the driver holds no more futures than that)."""


def chunk_size(n_jobs: int, workers: int) -> int:
    """Flights per task for ``n_jobs`` flights on ``workers`` processes."""
    return max(1, min(MAX_CHUNK, n_jobs // (max(workers, 1) * CHUNKS_PER_WORKER)))


def _chunks(jobs: list, size: int):
    for i in range(0, len(jobs), size):
        yield jobs[i:i + size]


def _serial(jobs, stop):
    for job in jobs:
        if stop[0]:
            return
        yield [(job, fly_campaign_job(job))]


def _process_pool(jobs, workers: int, stop, max_restarts: int = 3):
    """Lists of ``(job, row)`` from a local process pool, an empty one at least every
    0.25 s (the driver's chance to flush on age); a pool broken by a dying worker is
    replaced and the flights not delivered are flown again.

    Once ``stop[0]`` is set, tasks not yet started are cancelled and the ones running
    are still delivered.
    """
    pending = {job.flight_id: job for job in jobs}
    for _ in range(max_restarts + 1):
        if not pending or stop[0]:
            return
        release_read_memory()  # before the fork: the workers inherit the driver's pages
        pool = ProcessPoolExecutor(max_workers=workers, initializer=worker_init)
        tasks = _chunks(list(pending.values()), chunk_size(len(pending), workers))
        futures: dict = {}
        try:
            while True:
                while not stop[0] and len(futures) < workers * IN_FLIGHT:
                    chunk = next(tasks, None)
                    if chunk is None:
                        break
                    futures[pool.submit(fly_campaign_chunk, chunk)] = chunk
                if stop[0]:
                    for future in [f for f in futures if f.cancel()]:
                        del futures[future]
                if not futures:
                    break
                finished, _ = wait(futures, timeout=0.25, return_when=FIRST_COMPLETED)
                delivered = []
                for future in finished:
                    chunk = futures.pop(future)
                    delivered.extend(zip(chunk, future.result()))
                yield delivered
                for job, _row in delivered:
                    del pending[job.flight_id]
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
    """Lists of ``(job, row)`` from a Dask distributed cluster at ``scheduler``."""
    import hashlib

    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ConfigError("--scheduler: needs Dask: pip install 'quadmpc[cluster]'") from None
    try:
        client = Client(scheduler, set_as_default=False, timeout=10)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError(f"--scheduler: cannot reach {scheduler}: {exc}") from None
    try:
        threads = sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values())
        futures = {}
        for chunk in _chunks(list(jobs), chunk_size(len(jobs), threads or 1)):
            name = hashlib.sha1("\n".join(j.file_stem for j in chunk).encode()).hexdigest()
            futures[client.submit(fly_campaign_chunk, chunk, key=f"quadmpc-{name[:24]}",
                                  retries=2)] = chunk
        lost = 0
        for future in as_completed(futures, loop=client.loop):
            if stop[0]:
                client.cancel([f for f in futures if not f.done()])
                return
            try:
                rows = future.result()
            except Exception as exc:  # the cluster gave up on it (KilledWorker, ...)
                lost += len(futures[future])
                print(f"quadmpc: {len(futures[future])} flights from "
                      f"{futures[future][0].flight_id} lost: {exc!r}", file=sys.stderr)
                continue
            yield list(zip(futures[future], rows))
        if lost:
            print(f"quadmpc: {lost} flights not completed; rerun to resume", file=sys.stderr)
    finally:
        client.close()


def campaign_filter(campaign: Campaign):
    """A pyarrow filter keeping the rows of ``campaign`` (a folder may hold others too)."""
    import pyarrow.dataset as ds

    return (ds.field("flight_id").isin(sorted({j.flight_id for j in campaign.jobs}))
            & ds.field("config_hash").isin(sorted({j.config_hash for j in campaign.jobs})))


@dataclass(frozen=True)
class SweepResult:
    """What a sweep left: the store, its summary and its counts."""

    campaign: Campaign
    store: ResultStore
    summary: object
    """The :func:`~quadmpc.experiments.campaign.summarize` table (a DataFrame)."""
    stored: int
    """Flights of the campaign in the store (this run's and earlier ones)."""
    failed: int
    flown: int
    """Flights flown by this run."""

    def rows(self, columns=None):
        """The campaign's stored rows as one DataFrame sorted by flight id."""
        return self.store.read(filter=campaign_filter(self.campaign), columns=columns)


def _todo(store: ResultStore, jobs) -> tuple[list, int]:
    """The jobs not stored yet, and how many are; the store's key columns only are read."""
    import pyarrow as pa
    import pyarrow.compute as pc

    keys = store.keys()
    stored = pc.binary_join_element_wise(keys["flight_id"], keys["config_hash"], "|")
    wanted = pa.array([f"{j.flight_id}|{j.config_hash}" for j in jobs], pa.string())
    done = pc.is_in(wanted, value_set=stored).to_numpy(zero_copy_only=False)
    return [j for j, d in zip(jobs, done) if not d], int(done.sum())


def sweep(campaign: Campaign, out: Path, workers: int | None = None,
          scheduler: str | None = None, limit: int | None = None, progress: bool = True,
          on_row=None, store: StoreSettings = StoreSettings(),
          compact: bool | None = None) -> SweepResult:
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
        Called with each new row once it is queued for the store.
    store : StoreSettings
        When rows are flushed to the store, how large compacted files grow.
    compact : bool, optional
        Compact the store at the end: None (default) once the campaign is complete,
        True always, False never.
    """
    with ResultStore(out, store) as results:
        stale = results.remove_stale(campaign.jobs)
        if stale:
            print(f"quadmpc: {stale} stored flights were flown with other settings; "
                  f"flying them again", file=sys.stderr)
        todo, already = _todo(results, campaign.jobs)
        if limit is not None:
            todo = todo[:limit]
        with _stop_on_interrupt() as interrupted:
            flown = _fly(todo, results, already, workers, scheduler, interrupted, progress, on_row)
        complete = already + flown == len(campaign.jobs)
        if compact or (compact is None and complete and not interrupted[0]):
            results.compact()
    tally = Tally()
    for batch in results.dataset().to_batches(columns=list(SUMMARY_COLUMNS),
                                              filter=campaign_filter(campaign)):
        tally.add(batch)
    summary = write_campaign_summary(campaign, tally, Path(out),
                                     failed_flights(results, campaign))
    stored = sum(tally.flights.values())
    if interrupted[0]:
        print(f"quadmpc: interrupted; {stored} of {len(campaign.jobs)} flights stored, "
              f"rerun to resume", file=sys.stderr)
        raise KeyboardInterrupt
    return SweepResult(campaign, results, summary, stored, sum(tally.failures.values()), flown)


def _fly(todo, results: ResultStore, already: int, workers, scheduler, stop, progress,
         on_row) -> int:
    """Fly ``todo`` and queue its rows in ``results``; returns how many were stored."""
    from tqdm import tqdm

    workers = (os.cpu_count() or 1) if workers is None else workers
    if scheduler:
        deliveries = _dask(todo, scheduler, stop)
    elif workers > 1 and len(todo) > 1:
        deliveries = _process_pool(todo, min(workers, len(todo)), stop)
    else:
        deliveries = _serial(todo, stop)
    flown = failures = 0
    with tqdm(total=already + len(todo), initial=already, unit="flight", disable=not progress,
              file=sys.stderr, mininterval=0.5) as bar:
        for delivered in deliveries:
            before = flown
            for _job, row in delivered:
                if not results.add(row):  # a cluster may deliver a re-run twice
                    continue
                flown += 1
                failures += row["status"] != "ok"
                if on_row is not None:
                    on_row(row)
            results.flush_if_due()
            if flown > before:
                bar.set_postfix(failed=failures, refresh=False)
                bar.update(flown - before)
    return flown


FAILURE_COLUMNS = ("flight_id", "scenario", "controller", "wind", "fault", "seed", "status",
                   "reason", "failed_at")
"""What ``failures.csv`` and summary.md say of each flight that did not fly."""
LISTED_FAILURES = 50
"""Most failed flights summary.md lists one by one (failures.csv holds every one)."""


def failed_flights(store: ResultStore, campaign: Campaign):
    """The campaign's stored flights whose status is not "ok" (whatever it is), with
    their reason and time (:data:`FAILURE_COLUMNS`), as a DataFrame."""
    import pyarrow.dataset as ds

    return store.read(filter=campaign_filter(campaign) & (ds.field("status") != "ok"),
                      columns=list(FAILURE_COLUMNS))


def failures_markdown(failures) -> str:
    """The flights that did not fly, one line each (at most :data:`LISTED_FAILURES`)."""
    if failures is None or not len(failures):
        return ""
    lines = ["", "## Flights that did not fly", ""]
    for r in failures.head(LISTED_FAILURES).itertuples(index=False):
        when = "" if r.failed_at != r.failed_at else f" at t = {r.failed_at:.2f} s"
        lines.append(f"- {r.scenario} / {r.controller} / wind {r.wind} / fault {r.fault} / "
                     f"seed {r.seed}: {r.status}{when}: {r.reason or 'no reason given'}")
    if len(failures) > LISTED_FAILURES:
        lines.append(f"- ... and {len(failures) - LISTED_FAILURES} more (failures.csv)")
    return "\n".join(lines) + "\n"


def write_campaign_summary(campaign: Campaign, tally: Tally, out: Path, failures=None):
    """summary.md, summary.csv, failures.csv (every flight that did not fly, with its
    reason and time) and the campaign figures; returns the summary table."""
    summary = tally.summary(campaign.grid)
    if summary.empty:
        return summary
    from ..outputs.report_html import write_report

    summary.to_csv(out / "summary.csv", index=False)
    if failures is not None:
        failures.to_csv(out / "failures.csv", index=False)
    (out / "summary.md").write_text(summary_markdown(summary, campaign.name)
                                    + failures_markdown(failures))
    summary_figures(tally.ok_rmse(), campaign.grid, out / "figures")
    write_report(out)
    return summary
