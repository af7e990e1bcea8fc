"""Piecewise polynomials in local time, evaluated the same way for one instant or many.

The minimum-snap waypoint paths and the smoothing splines of recorded paths both end up
here: knots ``t_0 < ... < t_M`` and, per piece, coefficients of powers of the local time
``s = t - t_i``. Every derivative is a polynomial of its own (its coefficients computed
once), so position to snap are exact to rounding. A float and an array of instants are
evaluated by the same sequence of IEEE operations (Horner's rule, no fused multiply-add),
so a compiled flight, which reads the whole reference as one table, flies bit for bit the
reference a per-sample flight reads instant by instant.

Beyond the ends the path carries on at its end velocity (it holds its end point when it
ends at rest): position and velocity stay continuous, the higher derivatives are zero.
"""

from __future__ import annotations

import bisect
import math

import numpy as np


class PiecewisePolynomial:
    """A piecewise polynomial curve in ``dim`` dimensions.

    Parameters
    ----------
    knots : ndarray (M + 1,)
        Strictly increasing break times (s).
    coefficients : ndarray (M, n + 1, dim)
        Per piece, the coefficient of ``s**k`` (k = 0..n), ``s = t - knots[i]`` (s).
    orders : int
        Highest derivative kept (4: snap).
    """

    def __init__(self, knots, coefficients, orders: int = 4):
        self.knots = np.ascontiguousarray(knots, float)
        c = np.ascontiguousarray(coefficients, float)
        if c.ndim != 3 or c.shape[0] != self.knots.size - 1:
            raise ValueError("coefficients must be (pieces, degree + 1, dim)")
        self.degree, self.dim = c.shape[1] - 1, c.shape[2]
        self._tables = [_derivative(c, r) for r in range(orders + 1)]
        self._knot_list = self.knots.tolist()
        t0, t1 = self._knot_list[0], self._knot_list[-1]
        self._end_velocity = (self.evaluate(t0, 1), self.evaluate(t1, 1))

    @property
    def start(self) -> float:
        """First knot (s)."""
        return self._knot_list[0]

    @property
    def end(self) -> float:
        """Last knot (s)."""
        return self._knot_list[-1]

    def evaluate(self, t, order: int = 0) -> np.ndarray:
        """The ``order``-th derivative at ``t`` inside the knots (a float: (dim,); an array
        (n,): (n, dim)); the ends are used for instants outside them."""
        table = self._tables[order]
        if isinstance(t, float):
            i = min(max(bisect.bisect_right(self._knot_list, t) - 1, 0), table.shape[0] - 1)
            s = min(max(t, self.start), self.end) - self._knot_list[i]
            out = table[i, -1].copy()
            for k in range(table.shape[1] - 2, -1, -1):
                out = out * s + table[i, k]
            return out
        t = np.asarray(t, float)
        i = np.clip(np.searchsorted(self.knots, t, side="right") - 1, 0, table.shape[0] - 1)
        s = (np.minimum(np.maximum(t, self.start), self.end) - self.knots[i])[:, None]
        out = table[i, -1].copy()
        for k in range(table.shape[1] - 2, -1, -1):
            out = out * s + table[i, k]
        return out

    def derivative(self, t, order: int) -> np.ndarray:
        """The ``order``-th derivative at ``t``, continued beyond the ends (see the module
        docstring); shaped as :meth:`evaluate`'s."""
        if isinstance(t, float):
            if t < self.start or t > self.end:
                return self._beyond(t, order)
            return self.evaluate(t, order)
        t = np.asarray(t, float)
        inside = self.evaluate(t, order)
        early, late = t < self.start, t > self.end
        if order >= 2:
            inside[early | late] = 0.0
        elif order == 1:
            inside[early], inside[late] = self._end_velocity[0], self._end_velocity[1]
        else:
            inside[early] += (t[early] - self.start)[:, None] * self._end_velocity[0]
            inside[late] += (t[late] - self.end)[:, None] * self._end_velocity[1]
        return inside

    def _beyond(self, t: float, order: int) -> np.ndarray:
        end, velocity = ((self.start, self._end_velocity[0]) if t < self.start
                         else (self.end, self._end_velocity[1]))
        if order >= 2:
            return np.zeros(self.dim)
        if order == 1:
            return velocity.copy()
        # as the array branch: the end value, then plus (t - end) v
        return self.evaluate(t, 0) + (t - end) * velocity

    def knot_jumps(self, order: int) -> np.ndarray:
        """The ``order``-th derivative's jump at each interior knot (its left piece evaluated
        at its end minus its right piece at its start), shaped (M - 1, dim)."""
        table = self._tables[order]
        s = np.diff(self.knots)[:-1, None]
        left = table[:-1, -1].copy()
        for k in range(table.shape[1] - 2, -1, -1):
            left = left * s + table[:-1, k]
        return left - table[1:, 0]

    @classmethod
    def from_ppoly(cls, breaks, c, orders: int = 4) -> "PiecewisePolynomial":
        """From scipy's ``PPoly`` layout: ``c`` (n + 1, M[, dim]), highest power first."""
        c = np.asarray(c, float)
        if c.ndim == 2:
            c = c[:, :, None]
        return cls(breaks, np.transpose(c[::-1], (1, 0, 2)), orders)


def _derivative(c: np.ndarray, order: int) -> np.ndarray:
    """Coefficients (M, n + 1 - order, dim) of the ``order``-th derivative."""
    n = c.shape[1] - 1
    if order > n:
        return np.zeros((c.shape[0], 1, c.shape[2]))
    k = np.arange(order, n + 1)
    factor = np.array([math.perm(int(j), order) for j in k], float)
    return c[:, order:, :] * factor[None, :, None]
