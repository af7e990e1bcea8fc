"""Minimum-snap paths through waypoints (Mellinger & Kumar, ICRA 2011; SPEC section 13).

Among all piecewise polynomials through the waypoints at their arrival times, continuous
to snap at every knot and with the given velocity (zero acceleration and jerk) at the ends,
the one that minimises ``integral ||p''''(t)||^2 dt`` is a piecewise polynomial of degree
7 that is continuous to its 6th derivative at the interior knots: the Euler-Lagrange
equation of the integral is ``p^(8) = 0`` on every piece, and the natural conditions at a
knot whose position alone is pinned make the 5th and 6th derivatives continuous too. That
characterisation is one square, banded linear system (8 unknowns and 8 conditions per
piece), solved here once for x, y and z together in each piece's normalised time
(``tau = (t - t_i) / T_i``, so every coefficient is in metres); no optimiser is involved.
``tests/paths/test_waypoints.py`` checks the optimality against a brute-force QP over degree-7
pieces that are only continuous to snap.

Yaw through per-waypoint values is the minimum-acceleration interpolant: the clamped cubic
spline (at rest at the ends).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.sparse import csc_array
from scipy.sparse.linalg import splu

from .piecewise import PiecewisePolynomial

DEGREE = 7
"""Polynomial degree of every piece: the exact minimum-snap degree (see the docstring)."""
_CONTINUOUS = DEGREE - 1  # derivatives continuous at an interior knot
_END_ORDERS = 3  # velocity given, acceleration and jerk zero at each end


def _row_factors(order: int) -> np.ndarray:
    """d^order/dtau^order of tau^k at tau = 1, k = 0..DEGREE (k!/(k-order)!)."""
    return np.array([math.perm(k, order) if k >= order else 0 for k in range(DEGREE + 1)],
                    float)


def _system(durations: np.ndarray):
    """The (8M x 8M) matrix of the conditions, in sparse triplets, and the order of its rows."""
    m, width = durations.size, DEGREE + 1
    rows, cols, vals = [], [], []
    row = 0

    def put(r, piece, factors):
        for k, v in enumerate(factors):
            if v != 0.0:
                rows.append(r)
                cols.append(piece * width + k)
                vals.append(v)

    layout = []  # (kind, knot, order) per row, to fill the right-hand side
    for order in range(_END_ORDERS + 1):  # the start: tau = 0 of piece 0
        put(row, 0, [math.factorial(order) if k == order else 0.0 for k in range(width)])
        layout.append(("start", 0, order))
        row += 1
    for knot in range(1, m):  # interior knots: both pieces pass, derivatives 1..6 agree
        put(row, knot - 1, _row_factors(0))
        layout.append(("point", knot, 0))
        put(row + 1, knot, [1.0] + [0.0] * DEGREE)
        layout.append(("point", knot, 0))
        row += 2
        before, after = durations[knot - 1], durations[knot]
        scale = min(before, after)  # both sides' factors <= 1: conditioning
        for order in range(1, _CONTINUOUS + 1):
            put(row, knot - 1, _row_factors(order) * (scale / before) ** order)
            put(row, knot, [-math.factorial(order) * (scale / after) ** order if k == order
                            else 0.0 for k in range(width)])
            layout.append(("zero", knot, order))
            row += 1
    for order in range(_END_ORDERS + 1):  # the end: tau = 1 of the last piece
        put(row, m - 1, _row_factors(order))
        layout.append(("end", m, order))
        row += 1
    matrix = csc_array((vals, (rows, cols)), shape=(row, row))
    return matrix, layout


def minimum_snap(times, points, start_velocity=(0.0, 0.0, 0.0),
                 end_velocity=(0.0, 0.0, 0.0)) -> PiecewisePolynomial:
    """The minimum-snap piecewise polynomial through ``points`` at ``times``.

    Parameters
    ----------
    times : array (M + 1,)
        Arrival times (s), strictly increasing.
    points : array (M + 1, dim)
        Waypoints (m).
    start_velocity, end_velocity : array (dim,)
        Velocity (m/s) at the first and last waypoint; acceleration and jerk are zero there.

    Returns
    -------
    PiecewisePolynomial
        Degree 7, continuous to the 6th derivative at the interior knots.
    """
    times = np.asarray(times, float)
    points = np.asarray(points, float)
    durations = np.diff(times)
    matrix, layout = _system(durations)
    rhs = np.zeros((len(layout), points.shape[1]))
    ends = {"start": (np.asarray(start_velocity, float), durations[0]),
            "end": (np.asarray(end_velocity, float), durations[-1])}
    for r, (kind, knot, order) in enumerate(layout):
        if order == 0 and kind != "zero":
            rhs[r] = points[knot]
        elif order == 1 and kind in ends:
            velocity, duration = ends[kind]
            rhs[r] = velocity * duration  # d/dtau = T d/dt
    lu = splu(matrix)
    a = lu.solve(rhs)
    for _ in range(2):  # iterative refinement: legs of very different durations lose digits
        a += lu.solve(rhs - matrix @ a)
    a = a.reshape(durations.size, DEGREE + 1, points.shape[1])
    # tau = s / T: the coefficient of s**k is a_k / T**k
    scale = durations[:, None] ** -np.arange(DEGREE + 1)[None, :]
    return PiecewisePolynomial(times, a * scale[:, :, None])


def yaw_spline(times, yaws) -> PiecewisePolynomial:
    """The minimum-acceleration yaw (rad) through ``yaws`` at ``times``: the clamped cubic
    spline, at rest at both ends."""
    spline = CubicSpline(np.asarray(times, float), np.asarray(yaws, float), bc_type="clamped")
    return PiecewisePolynomial.from_ppoly(spline.x, spline.c, orders=2)


def arrival_times(points, speed: float) -> np.ndarray:
    """Arrival times (s) from 0 with each leg's duration its straight length over ``speed``
    (m/s): the path's average speed over the legs' chords is ``speed``."""
    legs = np.linalg.norm(np.diff(np.asarray(points, float), axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(legs / speed)])
