"""The commands in flight between the controller and the rotors (``faults.control_delay``).

The command computed at t acts on the rotors from t + delay, at the plant's resolution:
the line holds the delay rounded up to whole controller samples, and when the delay is not
whole samples each sample is flown in two parts split at the instant the next command
arrives (:func:`quadmpc.environment.faults.delay_split`), each part on its own RK4 steps of at
most the plant step. :class:`quadmpc.simulation.flight.PlantSide` flies the parts; the compiled
flight (:func:`quadmpc.simulation._flight_kernel.fly_split`) takes the same parts from
:meth:`DelayLine.kernel_split`.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from quadmpc.simulation._flight_kernel import COMMAND_SIZE, command_record
from quadmpc.controllers.interface import ControlCommand
from quadmpc.environment.faults import delay_split, delay_steps
from quadmpc.model.dynamics import substeps
from quadmpc.plants._rigid_body_kernel import fused_arrays


class DelayLine:
    """A flight's delay line.

    Attributes
    ----------
    split_at : float or None
        When the next command arrives within each sample (s from its start); None when
        the delay is whole samples (one command flies each sample).
    steps : tuple of int or None
        RK4 steps (n1, n2) of the two parts of a split sample.
    """

    def __init__(self, delay: float, sample_time: float, plant_step: float,
                 hover: ControlCommand):
        self.sample_time = sample_time
        self.queue = deque([hover] * delay_steps(delay, sample_time))
        self.split_at = delay_split(delay, sample_time)
        self.steps = None if self.split_at is None else (
            substeps(self.split_at, plant_step), substeps(sample_time - self.split_at,
                                                          plant_step))
        self.work = None if self.steps is None else (*fused_arrays(self.steps[0])[:2],
                                                     *fused_arrays(self.steps[1])[:2])

    def push(self, command: ControlCommand) -> tuple[ControlCommand, ControlCommand | None]:
        """``command`` in; out: the command flying from this sample's start, and the one
        arriving at :attr:`split_at` (None when the sample is not split)."""
        if not self.queue:
            return command, None
        self.queue.append(command)
        return self.queue.popleft(), (None if self.split_at is None else self.queue[0])

    def records(self) -> np.ndarray:
        """The commands in the line as command records (d, 16), the oldest first."""
        return np.array([command_record(c) for c in self.queue]).reshape(-1, COMMAND_SIZE)

    def kernel_split(self) -> tuple:
        """``(switch instant, rest of the sample, n1, n2, wind1, path1, wind2, path2)`` of
        the compiled flight; zeros and empty work arrays (the same types) when not split."""
        if self.split_at is None:
            return (0.0, 0.0, 0, 0, *fused_arrays(0)[:2], *fused_arrays(0)[:2])
        return (self.split_at, self.sample_time - self.split_at, *self.steps, *self.work)


def sensed_segments(split_at: float, sample_time: float, imu_dt: float) -> list[tuple]:
    """The pieces a split sample is flown in with sensors in the loop: ``(start, end,
    second, at_imu)`` (s from the sample's start; whether the command arriving at
    ``split_at`` flies; whether ``end`` is an IMU instant), cut at every IMU instant and at
    the switch, so that each IMU sample reads the state at its own instant and the switch
    falls exactly ``split_at`` into the sample (a switch within 1e-9 of the sample of an IMU
    instant falls on it)."""
    n_imu = round(sample_time / imu_dt)
    marks = [(j * imu_dt if j < n_imu else sample_time, True) for j in range(1, n_imu + 1)]
    if all(abs(split_at - m) > 1e-9 * sample_time for m, _ in marks):
        marks = sorted([*marks, (split_at, False)])
    segments, start = [], 0.0
    for end, at_imu in marks:
        segments.append((start, end, start >= split_at - 1e-9 * sample_time, at_imu))
        start = end
    return segments
