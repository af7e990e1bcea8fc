"""Reference trajectories (SPEC section 7) with analytic derivatives and yaw.

A trajectory is anything with ``kinematics(t) -> (position, velocity, acceleration)``
(earth frame, m, m/s, m/s^2; ``t`` a float or an array). Subclass
:class:`Trajectory` and implement that one method to add your own; the base
class supplies the yaw reference (the path heading, unwrapped, or a constant) and the
flat outputs (:meth:`Trajectory.flat_outputs`: jerk and snap too, which the agile
trackers and the feasibility check need). A subclass that also implements
``higher_derivatives(t) -> (jerk, snap)`` gives them exactly; otherwise they are central
differences of its acceleration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .model.flatness import FlatOutputs  # noqa: F401 (public here: what flat_outputs returns)
from .paths.reference import (MAX_EXTENT, MAX_FREQUENCY, MAX_YAW, ReferenceSample,
                              Trajectory)
from .validation import bounded

__all__ = ["MAX_EXTENT", "MAX_FREQUENCY", "MAX_YAW", "TRAJECTORIES", "Circle", "Helix", "Hover",
           "Lemniscate", "ReferenceSample", "Trajectory", "circle_jerk_snap",
           "circle_kinematics"]

def circle_kinematics(radius: float, frequency: float, t, z, z_rate: float):
    """Circle r (cos 2 pi f t, sin 2 pi f t) at height ``z`` (m), climbing at ``z_rate`` (m/s)."""
    w = 2.0 * math.pi * frequency
    if isinstance(t, float):  # one instant (every controller sample): math, not ufuncs
        c, s = math.cos(w * t), math.sin(w * t)
        return (np.array([radius * c, radius * s, z]),
                np.array([-radius * w * s, radius * w * c, z_rate]),
                np.array([-radius * w * w * c, -radius * w * w * s, 0.0]))
    c, s = np.cos(w * t), np.sin(w * t)
    zero = 0.0 * c
    pos = np.array([radius * c, radius * s, z + zero])
    vel = np.array([-radius * w * s, radius * w * c, z_rate + zero])
    acc = np.array([-radius * w * w * c, -radius * w * w * s, zero])
    return pos, vel, acc


def circle_jerk_snap(radius: float, frequency: float, t: float):
    """Jerk (m/s^3) and snap (m/s^4) of :func:`circle_kinematics` (the climb is linear)."""
    w = 2.0 * math.pi * frequency
    c, s = math.cos(w * t), math.sin(w * t)
    return (np.array([radius * w**3 * s, -radius * w**3 * c, 0.0]),
            np.array([radius * w**4 * c, radius * w**4 * s, 0.0]))


@dataclass(frozen=True, eq=False)
class Circle(Trajectory):
    """x = r cos(2 pi f t), y = r sin(2 pi f t), z = h0 (SPEC section 7)."""

    radius: float = bounded(2.0, gt=0.0, le=MAX_EXTENT)
    frequency: float = bounded(0.025, gt=0.0, le=MAX_FREQUENCY)
    altitude: float = bounded(5.0, ge=-MAX_EXTENT, le=MAX_EXTENT)
    yaw: float | str = bounded("heading", ge=-MAX_YAW, le=MAX_YAW)

    def kinematics(self, t):
        return circle_kinematics(self.radius, self.frequency, t, self.altitude, 0.0)

    def higher_derivatives(self, t: float):
        return circle_jerk_snap(self.radius, self.frequency, t)


@dataclass(frozen=True, eq=False)
class Helix(Trajectory):
    """The circle climbing linearly: z = h0 + (h1 - h0) t / T (SPEC section 7)."""

    radius: float = bounded(2.0, gt=0.0, le=MAX_EXTENT)
    frequency: float = bounded(0.025, gt=0.0, le=MAX_FREQUENCY)
    altitude_start: float = bounded(5.0, ge=-MAX_EXTENT, le=MAX_EXTENT)
    altitude_end: float = bounded(25.0, ge=-MAX_EXTENT, le=MAX_EXTENT)
    climb_time: float = bounded(100.0, gt=0.0, le=1e6)
    yaw: float | str = bounded("heading", ge=-MAX_YAW, le=MAX_YAW)

    def kinematics(self, t):
        rate = (self.altitude_end - self.altitude_start) / self.climb_time
        return circle_kinematics(self.radius, self.frequency, t,
                                 self.altitude_start + rate * np.asarray(t, float), rate)

    def higher_derivatives(self, t: float):
        return circle_jerk_snap(self.radius, self.frequency, t)


@dataclass(frozen=True, eq=False)
class Lemniscate(Trajectory):
    """Figure-8 (lemniscate of Gerono): x = a sin(wt), y = a sin(wt) cos(wt), z = h0."""

    amplitude: float = bounded(2.0, gt=0.0, le=MAX_EXTENT)
    frequency: float = bounded(0.025, gt=0.0, le=MAX_FREQUENCY)
    altitude: float = bounded(5.0, ge=-MAX_EXTENT, le=MAX_EXTENT)
    yaw: float | str = bounded("heading", ge=-MAX_YAW, le=MAX_YAW)

    def kinematics(self, t):
        w = 2.0 * math.pi * self.frequency
        a = self.amplitude
        s1, c1 = np.sin(w * t), np.cos(w * t)
        s2, c2 = np.sin(2 * w * t), np.cos(2 * w * t)
        zero = 0.0 * s1
        pos = np.array([a * s1, 0.5 * a * s2, self.altitude + zero])
        vel = np.array([a * w * c1, a * w * c2, zero])
        acc = np.array([-a * w * w * s1, -2.0 * a * w * w * s2, zero])
        return pos, vel, acc

    def higher_derivatives(self, t: float):
        w, a = 2.0 * math.pi * self.frequency, self.amplitude
        s1, c1 = math.sin(w * t), math.cos(w * t)
        s2, c2 = math.sin(2 * w * t), math.cos(2 * w * t)
        return (np.array([-a * w**3 * c1, -4.0 * a * w**3 * c2, 0.0]),
                np.array([a * w**4 * s1, 8.0 * a * w**4 * s2, 0.0]))


@dataclass(frozen=True, eq=False)
class Hover(Trajectory):
    """Hold a point (m) at a constant yaw (rad)."""

    x: float = bounded(0.0, ge=-MAX_EXTENT, le=MAX_EXTENT)
    y: float = bounded(0.0, ge=-MAX_EXTENT, le=MAX_EXTENT)
    altitude: float = bounded(5.0, ge=-MAX_EXTENT, le=MAX_EXTENT)
    yaw: float | str = bounded(0.0, ge=-MAX_YAW, le=MAX_YAW)

    def kinematics(self, t):
        zero = 0.0 * np.asarray(t, float)
        pos = np.array([self.x + zero, self.y + zero, self.altitude + zero])
        return pos, np.array([zero, zero, zero]), np.array([zero, zero, zero])

    def higher_derivatives(self, t: float):
        return np.zeros(3), np.zeros(3)


TRAJECTORIES: dict[str, type[Trajectory]] = {
    "circle": Circle, "helix": Helix, "lemniscate": Lemniscate, "hover": Hover,
}
"""Built-in trajectory kinds by the name a scenario file uses."""

# the user's own paths (quadmpc.paths) register here too
from .paths.waypoints import Waypoints  # noqa: E402
from .paths.recorded import RecordedPath  # noqa: E402

TRAJECTORIES.update(waypoints=Waypoints, file=RecordedPath)
