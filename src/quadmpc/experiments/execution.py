"""Running independent jobs (flights, figure writing) here or in a local process pool."""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import contextmanager
from queue import Empty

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
    with ProcessPoolExecutor(max_workers=workers, initializer=worker_init) as pool:
        yield pool


def _serve(queue, function, jobs) -> None:
    """The child of :func:`background_map`: each result queued as soon as it is ready (the
    queue's thread writes it to the pipe while the next one is computed)."""
    worker_init()
    for job in jobs:
        try:
            queue.put((True, function(job)))
        except Exception as exc:  # the parent raises it; nothing after it is computed
            queue.put((False, exc))
            break
    queue.close()
    queue.join_thread()  # everything written before the process ends


@contextmanager
def background_map(function, jobs: list, background: bool = True):
    """``map(function, jobs)`` in one child process started now, while this one goes on.

    Yields an iterator of the results in order, each as soon as the child has it (an
    exception in the child is raised here). With ``background`` false, the iterator
    computes each result here when it is asked for. The child is forked before this process
    imports more, so it carries only what is imported by now (``reproduce``'s flights never
    load matplotlib), and it ends with the block.
    """
    if not background:
        yield map(function, jobs)
        return
    queue = multiprocessing.Queue()
    child = multiprocessing.Process(target=_serve, args=(queue, function, jobs), daemon=True)
    child.start()

    def results():
        for _ in jobs:
            while True:
                try:
                    done, value = queue.get(timeout=PARENT_POLL_S)
                    break
                except Empty:
                    if not child.is_alive():
                        raise RuntimeError(f"the process running {function.__name__} ended "
                                           f"(exit code {child.exitcode}) before its last "
                                           "result") from None
            if not done:
                raise value
            yield value

    try:
        yield results()
    finally:
        if child.is_alive():
            child.terminate()
        child.join()
        queue.close()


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


def run_task(job: tuple):
    """``function(argument)`` of a ``(function, argument)`` job: one map over a pool can
    then mix kinds of work (figures, log files), keeping every worker busy to the end."""
    function, argument = job
    return function(argument)


PROGRESS = [True]
"""Whether long commands show a progress bar (the CLI's ``--quiet`` clears it); tqdm also
stays silent when standard error is not a terminal."""


def fly_all(jobs: list[tuple[Scenario, int]], workers: int = 1, pool=None) -> list:
    """Fly every ``(scenario, seed)``; results in input order, identical for any ``workers``."""
    from tqdm import tqdm

    def collect(executor):
        return list(tqdm(executor.map(fly_job, jobs), total=len(jobs), unit="flight",
                         desc="flying", leave=False, disable=None if PROGRESS[0] else True))

    if pool is not None:
        return collect(pool)
    with workers_pool(min(workers, max(len(jobs), 1))) as new_pool:
        return collect(new_pool)
