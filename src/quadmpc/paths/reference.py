"""The reference's base: :class:`Trajectory` (the yaw reference and the flat outputs every
path gets from its ``kinematics``), its sample, and the bounds on a path's size.

:mod:`quadmpc.trajectories` (the built-in paths) and the user's paths of this folder
subclass it; :mod:`quadmpc.trajectories` re-exports these names.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ..model.flatness import FlatOutputs
from ..validation import ConfigError, validate

MAX_EXTENT = 1e4
"""Largest radius, amplitude or coordinate of a built-in path (m)."""
MAX_FREQUENCY = 1.0
"""Highest lap frequency of a built-in path (Hz): at 1 Hz a 2 m circle already
asks for 79 m/s^2, far past any quadrotor's thrust."""
MAX_YAW = 1e3
"""Largest constant yaw accepted (rad)."""
_HEADING_GRID_STEP = 0.01  # s; only picks the 2*pi branch, the value itself is exact
_MIN_HEADING_SPEED = 1e-6  # m/s; below this the heading is undefined
_DIFFERENCE_STEP = 1e-3  # s; central differences of a path without analytic jerk and snap


@dataclass(frozen=True)
class ReferenceSample:
    """The reference at one instant: position, velocity, acceleration (3,) and yaw (rad)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    yaw: float


class Trajectory(ABC):
    """A reference path. ``yaw`` is ``"heading"`` or a constant angle (rad)."""

    yaw: float | str = "heading"
    _branch_cache: tuple[float, np.ndarray] | None = None

    def __post_init__(self) -> None:
        if isinstance(self.yaw, str) and self.yaw != "heading":
            raise ConfigError(f"trajectory.yaw: {self.yaw!r} is neither \"heading\" nor an angle")
        validate(self, "trajectory")

    @abstractmethod
    def kinematics(self, t):
        """Position, velocity, acceleration at ``t`` (s); each shaped (3,) or (3, len(t))."""

    def __getstate__(self):
        # caches are rebuilt on demand: do not ship them to worker processes
        return {k: v for k, v in self.__dict__.items()
                if k not in ("_branch_cache", "_memo_cache")}

    def __setstate__(self, state):
        self.__dict__.update(state)

    def _memo(self, kind: str, t: float, compute):
        # Controllers ask for the same instants again and again (overlapping MPC
        # horizons, outer and inner loops): keep the last few answers. Keyed on the
        # exact time, so a cached answer is bit for bit the one computed afresh.
        cache = self.__dict__.get("_memo_cache")
        if cache is None:
            cache = {}
            object.__setattr__(self, "_memo_cache", cache)
        key = (kind, t)
        value = cache.get(key)
        if value is None:
            if len(cache) > 64:
                cache.clear()
            value = cache[key] = compute(t)
        return value

    def yaw_at(self, t: float) -> float:
        """Yaw reference (rad) at ``t``: heading atan2(ydot, xdot), turning continuously."""
        return self._memo("yaw", t, self._yaw)

    def _yaw(self, t: float) -> float:
        if self.yaw != "heading":
            return float(self.yaw)
        _, vel, _ = self.kinematics(t)
        if math.hypot(vel[0], vel[1]) < _MIN_HEADING_SPEED:
            return self._unwrapped_heading_grid(t)
        raw = math.atan2(vel[1], vel[0])
        return _on_branch(raw, self._unwrapped_heading_grid(t))

    def yaw_rate_at(self, t: float) -> float:
        """d(yaw)/dt (rad/s): (xdot yddot - ydot xddot) / (xdot^2 + ydot^2) for the heading."""
        if self.yaw != "heading":
            return 0.0
        _, vel, acc = self.kinematics(t)
        speed2 = vel[0] * vel[0] + vel[1] * vel[1]  # as table's, to the last bit
        if speed2 < _MIN_HEADING_SPEED**2:
            return 0.0
        return float((vel[0] * acc[1] - vel[1] * acc[0]) / speed2)

    def higher_derivatives(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Jerk (m/s^3) and snap (m/s^4) at ``t`` (s), earth frame.

        The base class differentiates :meth:`kinematics`' acceleration numerically (central
        differences of 1 ms: about 1e-6 relative on smooth paths); the built-in paths
        override this with the exact derivatives.
        """
        h = _DIFFERENCE_STEP
        acc = [np.asarray(self.kinematics(t + k * h)[2], float) for k in (-2, -1, 0, 1, 2)]
        jerk = (acc[0] - 8.0 * acc[1] + 8.0 * acc[3] - acc[4]) / (12.0 * h)
        snap = (-acc[0] + 16.0 * acc[1] - 30.0 * acc[2] + 16.0 * acc[3] - acc[4]) / (12.0 * h * h)
        return jerk, snap

    def flat_outputs(self, t: float) -> FlatOutputs:
        """Position to snap and yaw to its second derivative at ``t`` (s)
        (:class:`~quadmpc.model.flatness.FlatOutputs`)."""
        return self._memo("flat", float(t), self._flat_outputs)

    def _flat_outputs(self, t: float) -> FlatOutputs:
        pos, vel, acc = (np.asarray(v, float) for v in self.kinematics(t))
        jerk, snap = (np.asarray(v, float) for v in self.higher_derivatives(t))
        yaw, rate, accel = self.yaw_at(t), 0.0, 0.0
        if self.yaw == "heading":
            speed2 = vel[0] * vel[0] + vel[1] * vel[1]
            if speed2 >= _MIN_HEADING_SPEED**2:
                turn = vel[0] * acc[1] - vel[1] * acc[0]
                rate = turn / speed2
                accel = ((vel[0] * jerk[1] - vel[1] * jerk[0]) * speed2
                         - turn * 2.0 * (vel[0] * acc[0] + vel[1] * acc[1])) / speed2**2
        return FlatOutputs(pos, vel, acc, jerk, snap, yaw, float(rate), float(accel))

    def _unwrapped_heading_grid(self, t: float) -> float:
        values = self._heading_branch(t)
        position = min(max(t / _HEADING_GRID_STEP, 0.0), values.size - 1.0)
        i = min(int(position), values.size - 2)
        return float(values[i] + (position - i) * (values[i + 1] - values[i]))

    def _heading_branch(self, t: float) -> np.ndarray:
        """The unwrapped heading (rad) on a grid of ``_HEADING_GRID_STEP`` from 0 past ``t``."""
        horizon = max(t + 1.0, 120.0)
        if self._branch_cache is None or self._branch_cache[0] < horizon:
            grid = np.arange(0.0, 2.0 * horizon, _HEADING_GRID_STEP)
            _, vel, _ = self.kinematics(grid)
            heading = np.arctan2(vel[1], vel[0])
            slow = np.hypot(vel[0], vel[1]) < _MIN_HEADING_SPEED
            if slow.all():
                heading = np.zeros_like(grid)
            elif slow.any():  # hold the last defined heading through a stop
                idx = np.where(~slow, np.arange(grid.size), 0)
                np.maximum.accumulate(idx, out=idx)
                first = np.argmax(~slow)
                idx[:first] = first
                heading = heading[idx]
            # frozen dataclasses still may cache a derived value
            object.__setattr__(self, "_branch_cache", (grid[-1], np.unwrap(heading)))
        return self._branch_cache[1]

    def table(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference at many instants at once, as :meth:`sample` gives it one by one.

        Parameters
        ----------
        times : ndarray (n,)
            Instants (s).

        Returns
        -------
        kinematics : ndarray (n, 9)
            Position (m), velocity (m/s), acceleration (m/s^2), earth frame, per row.
        yaw, yaw_rate : ndarray (n,)
            The yaw reference (rad), on the same branch as :meth:`yaw_at`'s, and its rate
            (rad/s) as :meth:`yaw_rate_at` gives it.
        """
        times = np.asarray(times, float)
        pos, vel, acc = self.kinematics(times)
        kinematics = np.ascontiguousarray(np.vstack([pos, vel, acc]).T)
        if self.yaw != "heading":
            return kinematics, np.full(times.shape, float(self.yaw)), np.zeros(times.shape)
        values = self._heading_branch(float(times.max(initial=0.0)))
        guide = np.interp(times / _HEADING_GRID_STEP, np.arange(values.size), values)
        # the C library's atan2, as _yaw's: numpy's own (SIMD on AVX-512 CPUs) differs in
        # the last bit, and the compiled flight must fly what the per-sample one flies
        raw = np.fromiter(map(math.atan2, vel[1], vel[0]), float, times.size)
        speed2 = vel[0] * vel[0] + vel[1] * vel[1]  # the same tests as _yaw's and yaw_rate_at's
        still = speed2 < _MIN_HEADING_SPEED**2
        rate = np.divide(vel[0] * acc[1] - vel[1] * acc[0], speed2, out=np.zeros(times.shape),
                         where=~still)
        yaw = np.where(np.hypot(vel[0], vel[1]) < _MIN_HEADING_SPEED, guide,
                       _on_branch(raw, guide))
        return kinematics, yaw, rate

    def sample(self, t: float) -> ReferenceSample:
        """The full reference at ``t`` (s); treat its arrays as read-only."""
        return self._memo("sample", float(t), self._sample)

    def _sample(self, t: float) -> ReferenceSample:
        pos, vel, acc = self.kinematics(float(t))
        return ReferenceSample(np.asarray(pos, float), np.asarray(vel, float),
                               np.asarray(acc, float), self.yaw_at(float(t)))


def _on_branch(raw, guide):
    """``raw`` (rad; a float or an array) moved by whole turns to within pi of ``guide``."""
    return raw + 2.0 * math.pi * np.round((guide - raw) / (2.0 * math.pi))
