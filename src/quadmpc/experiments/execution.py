"""Running independent jobs (flights, figure writing) here or in a local process pool."""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import contextmanager

from ..scenarios import Scenario, simulate


class _Serial:
    """The executor interface, in this process."""

    @staticmethod
    def map(func, items):
        return map(func, items)

    @staticmethod
    def submit(func, *args) -> Future:
        """``func(*args)`` now; its result (or exception) in a completed future."""
        future = Future()
        try:
            future.set_result(func(*args))
        except Exception as exc:  # as a pool would: raised by result()
            future.set_exception(exc)
        return future


SERIAL = _Serial()

FORK = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else None)
"""The start method of :func:`workers_pool`'s pools and :func:`background_map`'s child: on
Linux a forked process starts with what its parent has imported and drawn (``reproduce``'s
warm canvases; Python 3.14 no longer makes ``fork`` Linux's default); elsewhere the
platform's default (macOS's ``spawn``: forking is unsafe there), which starts afresh."""


PARENT_POLL_S = 1.0
"""How often (s) a pool worker checks that the process that started it is alive."""


def worker_init() -> None:
    """Initializer of every pool worker: Ctrl-C is the driver's, and the worker dies with it.

    A daemon thread polls the parent's pid every :data:`PARENT_POLL_S` and ends
    the worker once the parent is gone (a ``kill -9`` of the driver leaves no
    orphans computing for nobody).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = multiprocessing.parent_process()
    parent_pid = parent.pid if parent is not None else os.getppid()

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="quadmpc-parent-watch", daemon=True).start()


@contextmanager
def workers_pool(workers: int):
    """An executor with ``map``: a process pool for ``workers`` > 1, else this process."""
    if workers <= 1:
        yield SERIAL
        return
    with ProcessPoolExecutor(max_workers=workers, initializer=worker_init,
                             mp_context=FORK) as pool:
        yield pool


def _serve(connection, function, jobs) -> None:
    """The child of :func:`background_map`: each result sent as soon as it is ready,
    pickled in this thread (a result that cannot be is this job's error, not a gap)."""
    worker_init()
    for job in jobs:
        try:
            connection.send((True, function(job), ""))
        except Exception as exc:  # the parent raises it; nothing after it is computed
            text = traceback.format_exc()
            try:
                connection.send((False, exc, text))
            except Exception:  # the exception itself cannot be pickled
                connection.send((False, RuntimeError(repr(exc)), text))
            break
    connection.close()


class ChildTraceback(Exception):
    """The traceback, as text, of an exception raised in :func:`background_map`'s child."""


@contextmanager
def background_map(function, jobs: list, background: bool = True):
    """``map(function, jobs)`` in one child process started now, while this one goes on.

    Yields an iterator of the results in order, each as soon as the child has it (an
    exception in the child is raised here, its traceback as the cause; a child that dies
    is a ``RuntimeError``). With ``background`` false, the iterator computes each result
    here when it is asked for. The child is forked (on Linux, :data:`FORK`) before this
    process imports more, so it carries only what is imported by now (``reproduce``'s
    flights never load matplotlib), and it ends with the block.
    """
    if not background:
        yield map(function, jobs)
        return
    receiver, sender = FORK.Pipe(duplex=False)
    child = FORK.Process(target=_serve, args=(sender, function, jobs), daemon=True)
    child.start()
    sender.close()  # only the child writes: its death is the end of the pipe, mid-message too

    def results():
        for _ in jobs:
            try:
                done, value, text = receiver.recv()
            except (EOFError, OSError):  # OSError: the end came mid-message
                child.join(PARENT_POLL_S)
                raise RuntimeError(f"the process running {function.__name__} ended (exit "
                                   f"code {child.exitcode}) before its last result") from None
            if not done:
                raise value from ChildTraceback(text)
            yield value

    try:
        yield results()
    finally:
        if child.is_alive():
            child.terminate()
        child.join()
        receiver.close()


_WARM: set = set()


def warm_up(scenario: Scenario) -> None:
    """Fly one second of ``scenario``'s controller, plant and estimator once per process,
    so that compiling (or loading the compile cache) is never timed as a controller step."""
    key = (scenario.controller, scenario.plant.kind, scenario.plant.motor_dynamics,
           scenario.plant.rotor_aero, scenario.estimator.kind)
    if key in _WARM:
        return
    _WARM.add(key)
    simulate(scenario.with_(duration=min(scenario.duration, 1.0), steady_from=None))


def fly_job(job: tuple[Scenario, int]):
    """Fly one ``(scenario, seed)`` (after :func:`warm_up`)."""
    scenario, seed = job
    warm_up(scenario)
    return simulate(scenario, seed=seed)


PROGRESS = [True]
"""Whether long commands show a progress bar (the CLI's ``--quiet`` clears it); tqdm also
stays silent when standard error is not a terminal."""


def progress(items, total: int, unit: str, desc: str):
    """``items`` through a tqdm progress bar on standard error (see :data:`PROGRESS`)."""
    from tqdm import tqdm

    return tqdm(items, total=total, unit=unit, desc=desc, leave=False,
                disable=None if PROGRESS[0] else True)


def fly_all(jobs: list[tuple[Scenario, int]], workers: int = 1) -> list:
    """Fly every ``(scenario, seed)``; results in input order, identical for any ``workers``."""
    with workers_pool(min(workers, max(len(jobs), 1))) as pool:
        return list(progress(pool.map(fly_job, jobs), len(jobs), "flight", "flying"))
