"""``[trajectory] kind = "waypoints"``: a minimum-snap path through the user's waypoints.

::

    [trajectory]
    kind = "waypoints"
    waypoints = [[0, 0, 1], [4, 0, 1.5], [4, 4, 2], [0, 4, 1]]
    speed = 3.0                  # m/s over the legs' chords; or times = [0, 2, 4, 6] (s)
    end_velocity = [0, 0, 0]     # m/s; at rest by default (start_velocity likewise)
    yaw = "heading"              # or an angle (rad), or "waypoints": a 4th column [x, y, z, yaw]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .reference import MAX_EXTENT, MAX_YAW
from ..validation import ConfigError, bounded
from .curve import CurvePath
from .minimum_snap import arrival_times, minimum_snap, yaw_spline

MAX_WAYPOINTS = 1000
"""Most waypoints of one path (the solve is banded: 1000 take milliseconds)."""
MAX_SPEED = 100.0
"""Highest average or end speed accepted (m/s)."""
POSITION_TOLERANCE = 1e-9
"""Largest miss (m) of a waypoint accepted (see ``_check_accuracy``)."""
CONTINUITY_TOLERANCE = 1e-7
"""Largest relative jump of position to snap at a knot accepted."""
MAX_TIME = 1e6
"""Latest arrival time accepted (s), as the longest flight."""


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value):
        raise ConfigError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _rows(waypoints, columns: int) -> tuple:
    if not isinstance(waypoints, (list, tuple)) or len(waypoints) < 2:
        raise ConfigError("trajectory.waypoints: give at least two waypoints [[x, y, z], ...], "
                          f"got {len(waypoints) if isinstance(waypoints, (list, tuple)) else 0}")
    if len(waypoints) > MAX_WAYPOINTS:
        raise ConfigError(f"trajectory.waypoints: {len(waypoints)} waypoints; the limit is "
                          f"{MAX_WAYPOINTS}")
    rows = []
    for i, row in enumerate(waypoints):
        where = f"trajectory.waypoints[{i}]"
        if not isinstance(row, (list, tuple)) or len(row) != columns:
            shape = "[x, y, z, yaw] (yaw = \"waypoints\")" if columns == 4 else "[x, y, z]"
            raise ConfigError(f"{where}: expected {shape}, got {row!r}")
        values = tuple(_number(v, where) for v in row)
        if max(abs(v) for v in values[:3]) > MAX_EXTENT:
            raise ConfigError(f"{where}: coordinates must be within +-{MAX_EXTENT:g} m")
        if columns == 4 and abs(values[3]) > MAX_YAW:
            raise ConfigError(f"{where}: yaw must be within +-{MAX_YAW:g} rad")
        rows.append(values)
    return tuple(rows)


def _times(times, count: int) -> tuple:
    if not isinstance(times, (list, tuple)) or len(times) != count:
        raise ConfigError(f"trajectory.times: give one arrival time per waypoint ({count}), "
                          f"got {times!r}")
    values = tuple(_number(v, f"trajectory.times[{i}]") for i, v in enumerate(times))
    if values[0] < 0.0 or values[-1] > MAX_TIME:
        raise ConfigError(f"trajectory.times: must lie in 0..{MAX_TIME:g} s")
    for i in range(1, count):
        if not values[i] > values[i - 1]:
            raise ConfigError(f"trajectory.times[{i}]: {values[i]:g} s is not after the "
                              f"previous arrival ({values[i - 1]:g} s); times must increase")
    return values


def _check_accuracy(curve, points: np.ndarray) -> None:
    """Refuse a path that rounding cannot compute to ``POSITION_TOLERANCE`` at the waypoints
    and ``CONTINUITY_TOLERANCE`` (relative) in position to snap at the knots: arrival times
    far too uneven for the legs' lengths need snaps of 1e8 m/s^4 and more, and a degree-7
    polynomial of them loses its digits to cancellation."""
    miss = np.abs(curve.evaluate(curve.knots) - points).max(initial=0.0)
    last = np.abs(curve.evaluate(curve.end) - points[-1]).max()
    worst = max(miss, last) if np.isfinite(curve._tables[0]).all() else math.inf
    for order in range(5 if curve.knots.size > 2 else 0):
        jumps = curve.knot_jumps(order)
        scale = max(np.abs(curve._tables[order][:, 0]).max(), 1.0)
        if not np.abs(jumps).max() <= CONTINUITY_TOLERANCE * scale:
            worst = math.inf
    if not worst <= POSITION_TOLERANCE:
        raise ConfigError("trajectory.times: the arrival times are too uneven for the legs' "
                          "lengths: the path through the waypoints cannot be computed "
                          "accurately (it would need snaps beyond 1e8 m/s^4); space them "
                          "more evenly")


@dataclass(frozen=True, eq=False)
class Waypoints(CurvePath):
    """A minimum-snap path through waypoints (:mod:`quadmpc.paths.minimum_snap`).

    Attributes
    ----------
    waypoints : tuple of (x, y, z) or (x, y, z, yaw)
        Earth frame (m); yaw (rad) per waypoint with ``yaw = "waypoints"``.
    times : tuple of float or None
        Arrival time (s) at each waypoint, strictly increasing, the first >= 0 (before it
        the path moves at ``start_velocity``: it holds the first waypoint when at rest).
    speed : float or None
        Instead of ``times``: the average speed (m/s) over the legs' chords, from t = 0.
    start_velocity, end_velocity : (3,) float
        Velocity (m/s) at the first and last waypoint (acceleration and jerk zero there);
        past the last waypoint the path carries on at ``end_velocity``.
    yaw : float or str
        ``"heading"``, an angle (rad) or ``"waypoints"`` (the 4th column through a clamped
        cubic spline: minimum yaw acceleration, at rest at the ends; taken as given, so give
        3.5 rather than -2.78 to keep turning the same way).
    """

    GIVEN_YAW = "waypoints"

    waypoints: tuple[tuple[float, ...], ...] = ()
    times: tuple[float, ...] | None = None
    speed: float | None = bounded(None, gt=0.0, le=MAX_SPEED)
    start_velocity: tuple[float, float, float] = bounded((0.0, 0.0, 0.0), ge=-MAX_SPEED,
                                                         le=MAX_SPEED)
    end_velocity: tuple[float, float, float] = bounded((0.0, 0.0, 0.0), ge=-MAX_SPEED,
                                                       le=MAX_SPEED)
    yaw: float | str = bounded("heading", ge=-MAX_YAW, le=MAX_YAW)

    def _build(self) -> None:
        rows = _rows(self.waypoints, 4 if self.yaw == self.GIVEN_YAW else 3)
        points = np.array([r[:3] for r in rows])
        if (self.times is None) == (self.speed is None):
            raise ConfigError("trajectory: give either times (s, one per waypoint) or speed "
                              "(m/s), not both" if self.times is not None else
                              "trajectory: give times (s, one per waypoint) or speed (m/s)")
        if self.times is not None:
            times = np.array(_times(self.times, len(rows)))
        else:
            legs = np.linalg.norm(np.diff(points, axis=0), axis=1)
            if not legs.min() > 0.0:
                i = int(np.argmin(legs))
                raise ConfigError(f"trajectory.waypoints[{i + 1}]: the same point as the one "
                                  f"before; with speed, a leg needs a length (give times to "
                                  f"wait at a point)")
            times = arrival_times(points, self.speed)
        curve = minimum_snap(times, points, self.start_velocity, self.end_velocity)
        _check_accuracy(curve, points)
        self._set(waypoints=rows, times=None if self.times is None else tuple(times),
                  _curve=curve,
                  _yaw_curve=yaw_spline(times, [r[3] for r in rows])
                  if self.yaw == self.GIVEN_YAW else None)
