"""The process plumbing of quadmpc.experiments.execution: results in order, as they come,
and a failure in another process raised here."""

import os
import time

import pytest

from quadmpc.experiments.execution import SERIAL, background_map


def _square(x):
    return x * x


def _fail_on_three(x):
    if x == 3:
        raise ValueError(f"no {x}")
    return x


def _die_on_two(x):
    if x == 2:
        os._exit(7)
    return x


def _wait_for(path):
    """The second job waits until the parent has read the first result and says so."""
    if path.name.endswith("second"):
        deadline = time.monotonic() + 20.0
        while not path.with_name("first-read").exists():
            if time.monotonic() > deadline:
                return "timed out"
            time.sleep(0.01)
    return path.name


@pytest.mark.parametrize("background", [True, False])
def test_background_map_gives_every_result_in_order(background):
    with background_map(_square, list(range(7)), background=background) as results:
        assert list(results) == [x * x for x in range(7)]


def test_a_result_arrives_before_the_child_has_finished(tmp_path):
    jobs = [tmp_path / "first", tmp_path / "second"]
    with background_map(_wait_for, jobs) as results:
        results = iter(results)
        assert next(results) == "first"
        (tmp_path / "first-read").touch()
        assert next(results) == "second"  # not "timed out": the first came while it waited


@pytest.mark.parametrize("background", [True, False])
def test_an_exception_in_the_child_is_raised_here(background):
    seen = []
    with pytest.raises(ValueError, match="no 3") as raised:
        with background_map(_fail_on_three, [1, 2, 3, 4], background=background) as results:
            seen.extend(results)
    assert seen == [1, 2]
    if background:  # where it was raised, over there
        assert "_fail_on_three" in str(raised.value.__cause__)


def test_a_child_that_dies_is_an_error_not_a_hang():
    seen = []
    with pytest.raises(RuntimeError, match="exit code 7"):
        with background_map(_die_on_two, [1, 2, 3]) as results:
            seen.extend(results)
    assert seen == [1]


def _big(x):
    return bytes(8 << 20)  # far more than a pipe holds: the child blocks mid-message


def test_a_child_killed_mid_message_is_an_error_not_a_hang():
    import multiprocessing
    import signal

    started_before = {c.name for c in multiprocessing.active_children()}
    with pytest.raises(RuntimeError, match="exit code -9"):
        with background_map(_big, [0, 1]) as results:
            time.sleep(0.5)  # nothing read yet: the child is writing its first result
            (child,) = [c for c in multiprocessing.active_children()
                        if c.name not in started_before]  # the child background_map started
            os.kill(child.pid, signal.SIGKILL)
            list(results)


def _unpicklable_on_one(x):
    import threading

    return threading.Lock() if x == 1 else x


def test_a_result_that_cannot_be_sent_is_that_jobs_error():
    seen = []
    with pytest.raises(TypeError, match="pickle") as raised:
        with background_map(_unpicklable_on_one, [0, 1, 2]) as results:
            seen.extend(results)
    assert seen == [0]  # not [0, 2]: no result takes another's place
    assert "_unpicklable_on_one" not in str(raised.value)
    assert "connection.send" in str(raised.value.__cause__)  # the child's traceback


def test_serial_submit_is_a_completed_future():
    assert SERIAL.submit(_square, 4).result() == 16
    failed = SERIAL.submit(_fail_on_three, 3)
    assert isinstance(failed.exception(), ValueError)
