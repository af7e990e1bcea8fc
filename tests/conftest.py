import os

import numpy as np
import pytest

from quadmpc.model.params import QuadrotorParams

IN_CI = bool(os.environ.get("CI"))
"""CI (``.ci/run``, with ``CI`` set) runs every test: a skip there is a failure."""


@pytest.fixture
def params() -> QuadrotorParams:
    return QuadrotorParams()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Under CI every skip (a ``skipif`` that held, ``pytest.skip``, ``importorskip``) fails
    the test, with the reason: CI must never be green without having run a test."""
    outcome = yield
    report = outcome.get_result()
    if IN_CI and report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr
        report.outcome = "failed"
        report.longrepr = f"skipped under CI ({reason}); CI must run every test"
