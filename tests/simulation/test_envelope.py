"""A flight that stays too far from its reference for too long ends ``lost``: at the sample
the declared time runs out, the same in the compiled and the sample-by-sample loop, counted as
a failure by the summaries; the take-off's catch-up and the paper's flights stay ``ok``."""

import numpy as np
import pytest

import quadmpc.simulation.flight as simulator
from quadmpc.config import ConfigError
from quadmpc.experiments.compare import aggregate, flight_row
from quadmpc.scenarios import builtin, scenario_from_table, simulate
from quadmpc.simulation.flight import Envelope
from quadmpc.simulation.metrics import flight_metrics
from quadmpc.trajectories import Lemniscate

TAKEOFF = builtin("helix-takeoff").with_(controller="se3", duration=3.0)
BOUND = 1.0


def both_loops(scenario, monkeypatch):
    compiled = simulate(scenario)
    monkeypatch.setattr(simulator, "COMPILE_FLIGHTS", False)
    by_sample = simulate(scenario)
    monkeypatch.setattr(simulator, "COMPILE_FLIGHTS", True)
    return compiled, by_sample


@pytest.fixture(scope="module")
def catch_up():
    """The take-off's samples in a row (from t = 0) farther than BOUND from the reference."""
    flight = simulate(TAKEOFF)
    assert flight.status == "ok"
    error = np.linalg.norm(flight.log.state[:, 6:9] - flight.log.ref_position, axis=1)
    beyond = error > BOUND
    run = int(np.argmin(beyond))
    assert run > 10 and not beyond[run:].any()  # one run from the start, then it tracks
    return run, flight.log.t[1]


def test_lost_when_the_error_outlasts_the_declared_time_in_both_loops(catch_up, monkeypatch):
    """Allowed exactly the catch-up's run the flight is ok; one sample less, it is lost at the
    run's last sample, with the same log and reason in both loops."""
    run, ts = catch_up
    allowed = TAKEOFF.with_(envelope=Envelope(max_tracking_error=BOUND,
                                              max_tracking_time=run * ts))
    assert [r.status for r in both_loops(allowed, monkeypatch)] == ["ok", "ok"]
    short = TAKEOFF.with_(envelope=Envelope(max_tracking_error=BOUND,
                                            max_tracking_time=(run - 1) * ts))
    compiled, by_sample = both_loops(short, monkeypatch)
    for result in (compiled, by_sample):
        assert result.status == "lost" and result.reason.startswith("lost")
        assert result.failed_at == pytest.approx((run - 1) * ts)
        assert len(result.log.t) == run - 1
    assert compiled.reason == by_sample.reason
    assert np.allclose(compiled.log.state, by_sample.log.state, rtol=1e-9, atol=1e-12)


def test_the_default_lets_the_take_off_catch_up_and_loses_an_unflyable_path():
    """The default bound outlasts the take-off's 5.4 m catch-up; a figure-8 of 6.2 g that no
    rotor can fly is lost (it flew on, ``ok``, with metres of RMSE before), and a lost flight
    counts as a failure in the comparison's summary."""
    assert Envelope().max_tracking_error > BOUND
    assert simulate(TAKEOFF).status == "ok"
    # tilted at most 35 deg the cascade stays upright and falls behind (at its default
    # 70 deg, from the thrust margin, it tilts past the 80 deg envelope instead: failed)
    unflyable = builtin("lemniscate").with_(
        controller="lpv-mpc-of", duration=12.0, offset_free={"max_tilt_deg": 35.0},
        trajectory=Lemniscate(amplitude=2.0, frequency=0.6, yaw=0.0))
    lost = simulate(unflyable)
    assert lost.status == "lost", lost.reason
    assert lost.failed_at <= Envelope().max_tracking_time + 6.0
    metrics = flight_metrics(lost, unflyable.steady_start)
    assert metrics["status"] == "lost" and np.isnan(metrics["rmse"]["x"])
    assert aggregate([flight_row(unflyable, "lpv-mpc-of", 0, lost)])[0]["failed"] == 1


@pytest.mark.parametrize("table, field", [
    ({"max_tracking_error": -1.0}, "envelope.max_tracking_error"),
    ({"max_tracking_time": -0.1}, "envelope.max_tracking_time"),
    ({"max_tracking_error": "far"}, "envelope.max_tracking_error"),
])
def test_bad_tracking_bounds_are_refused_in_one_line(table, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        scenario_from_table({"base": "circle", "envelope": table})
