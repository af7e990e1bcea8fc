"""The size limits of one flight and the check of a scenario against them.

A scenario is refused before anything flies when its log, its integration or its random
series would not fit in memory and time (:func:`check_flight_size`, called by
``Scenario.__post_init__``). Public from :mod:`quadmpc.scenarios` too.
"""

from __future__ import annotations

from .environment.faults import delay_steps
from .model.params import ConfigError

MAX_SAMPLES = 1_000_000
"""Most controller samples in one flight: the log holds ~0.5 KB a sample (0.5 GB here)."""
MAX_PLANT_STEPS = 50_000_000
"""Most RK4 steps in one flight (about a minute of compiled integration)."""
MAX_SERIES = 10_000_000
"""Most samples of a precomputed random series (wind, disturbance draws), 240 MB."""
MAX_DURATION = 1e6
"""Longest flight (s) before the sample limits above are even considered."""


def check_flight_size(s) -> None:
    """Refuse a flight whose arrays or integration would not fit (the ``MAX_*`` limits
    above), a controller's settings its entry refuses, sensors slower than the controller
    and a control delay longer than the flight: each a one-line :class:`ConfigError`.

    Parameters
    ----------
    s : quadmpc.scenarios.Scenario
        The scenario, read by its fields only (this module sits below the scenarios').
    """
    from .controllers.registry import check_controller_settings, controller_sample_time

    check_controller_settings(s)
    ts = controller_sample_time(s)
    samples = s.duration / ts
    if samples < 1 - 1e-9:
        raise ConfigError(f"duration: {s.duration:g} s is shorter than one sample of "
                          f"{s.controller} ({ts:g} s)")
    sizes = (
        ("duration", samples, MAX_SAMPLES, f"controller samples of {ts:g} s"),
        ("plant_step", s.duration / s.plant_step, MAX_PLANT_STEPS, "RK4 steps"),
        ("wind.sample_time", s.duration / s.wind.sample_time if s.wind.enabled else 0,
         MAX_SERIES, "wind samples"),
        ("disturbance.period", s.duration / s.disturbance.period if s.disturbance.enabled
         else 0, MAX_SERIES, "disturbance draws"),
    )
    for field_name, n, limit, what in sizes:
        if n > limit:
            raise ConfigError(f"{field_name}: a {s.duration:g} s flight would need {n:.3g} "
                              f"{what}; the limit is {limit:,} (memory and time); fly a shorter "
                              f"duration or a coarser step")
    if s.estimator.kind != "truth":
        s.sensors.check_sample_time(ts, s.duration)
    delay = delay_steps(s.faults.control_delay, ts)
    if delay * ts > s.duration:
        raise ConfigError(f"faults.control_delay: {s.faults.control_delay:g} s is longer than "
                          f"the flight ({s.duration:g} s)")
