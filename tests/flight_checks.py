"""Checks shared by the tests that fly one scenario through two loops."""

import dataclasses

import numpy as np

TIMINGS = ("solve_us", "step_us")
"""Log columns that measure the host, not the flight."""


def assert_same_flight(compiled, by_sample, rtol: float = 1e-9):
    """Every logged column within ``rtol`` of the column's largest value (at least 1), the
    same stop, reason and sample."""
    assert (compiled.status, compiled.reason, compiled.failed_at) == \
        (by_sample.status, by_sample.reason, by_sample.failed_at)
    for field in dataclasses.fields(compiled.log):
        a, b = getattr(compiled.log, field.name), getattr(by_sample.log, field.name)
        assert a.shape == b.shape, field.name
        if field.name in TIMINGS:
            continue
        a, b = a.astype(float), b.astype(float)
        scale = max(1.0, np.nanmax(np.abs(b), initial=0.0))
        same = (np.abs(a - b) <= rtol * scale) | (np.isnan(a) & np.isnan(b))
        assert same.all(), field.name
