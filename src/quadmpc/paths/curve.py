"""The reference-trajectory interface for a path held as piecewise polynomials.

:class:`CurvePath` is what the waypoint and recorded paths share: position to snap from one
:class:`~quadmpc.paths.piecewise.PiecewisePolynomial`, and the yaw either as the base class
gives it (``"heading"`` or a constant) or from a second, one-dimensional curve (``"waypoints"``
or ``"file"``: the yaw the user gave, with its rate and acceleration).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..model.flatness import FlatOutputs
from .reference import Trajectory
from ..validation import ConfigError, validate
from .piecewise import PiecewisePolynomial


class CurvePath(Trajectory):
    """A :class:`~quadmpc.trajectories.Trajectory` from piecewise polynomials.

    Subclasses build ``_curve`` (3-D position) and, when the yaw is given per point,
    ``_yaw_curve`` (1-D) in ``_build``, called from ``__post_init__``.
    """

    GIVEN_YAW = "given"
    """The ``yaw`` value that takes the yaw from the data (a subclass names it)."""

    _curve: PiecewisePolynomial
    _yaw_curve: PiecewisePolynomial | None = None

    def __post_init__(self) -> None:
        if isinstance(self.yaw, str) and self.yaw not in ("heading", self.GIVEN_YAW):
            raise ConfigError(f"trajectory.yaw: {self.yaw!r} is neither \"heading\", "
                              f"\"{self.GIVEN_YAW}\" nor an angle")
        validate(self, "trajectory")
        self._build()

    def _build(self) -> None:
        raise NotImplementedError

    def _set(self, **values) -> None:
        for name, value in values.items():  # frozen dataclasses may still cache derived data
            object.__setattr__(self, name, value)

    @property
    def end_time(self) -> float:
        """Time (s) the path reaches its last point."""
        return self._curve.end

    def kinematics(self, t):
        if isinstance(t, float):
            return tuple(self._curve.derivative(t, r) for r in range(3))
        t = np.asarray(t, float)
        flat = np.atleast_1d(t).ravel()
        out = tuple(self._curve.derivative(flat, r).T for r in range(3))
        return out if t.ndim else tuple(v[:, 0] for v in out)

    def higher_derivatives(self, t):
        """Jerk (m/s^3) and snap (m/s^4) at ``t`` (s), exact."""
        if isinstance(t, float):
            return self._curve.derivative(t, 3), self._curve.derivative(t, 4)
        t = np.atleast_1d(np.asarray(t, float))
        return self._curve.derivative(t, 3).T, self._curve.derivative(t, 4).T

    def _given_yaw(self, t, order: int):
        return self._yaw_curve.derivative(t, order)

    def _yaw(self, t: float) -> float:
        if self.yaw != self.GIVEN_YAW:
            return super()._yaw(t)
        return float(self._given_yaw(float(t), 0)[0])

    def yaw_rate_at(self, t: float) -> float:
        if self.yaw != self.GIVEN_YAW:
            return super().yaw_rate_at(t)
        return float(self._given_yaw(float(t), 1)[0])

    def _flat_outputs(self, t: float) -> FlatOutputs:
        flat = super()._flat_outputs(t)
        if self.yaw != self.GIVEN_YAW:
            return flat
        return dataclasses.replace(flat, yaw_rate=float(self._given_yaw(t, 1)[0]),
                                   yaw_acceleration=float(self._given_yaw(t, 2)[0]))

    def table(self, times: np.ndarray):
        if self.yaw != self.GIVEN_YAW:
            return super().table(times)
        times = np.asarray(times, float)
        pos, vel, acc = self.kinematics(times)
        kinematics = np.ascontiguousarray(np.vstack([pos, vel, acc]).T)
        return (kinematics, self._given_yaw(times, 0)[:, 0].copy(),
                self._given_yaw(times, 1)[:, 0].copy())
