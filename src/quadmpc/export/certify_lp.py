"""The certifier's LPs: the largest ball in a region and a region's bounding box, solved by
HiGHS called directly (scipy's own binding, presolve off).

``scipy.optimize.linprog`` spends four fifths of a small LP's time outside the solver (its
checks, a sparse matrix, the option table), and the certifier solves one LP a region or more;
the direct call is five times faster on these LPs (14 columns, tens of rows). The binding is
scipy's private module: without it the LPs go through ``linprog`` (same solver, same answers).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

try:    # scipy's private binding of HiGHS (scipy >= 1.15)
    from scipy.optimize._highspy import _core as _highs
except ImportError:      # pragma: no cover - older scipy: linprog below
    _highs = None

_SOLVER = None


class LPFailure(RuntimeError):
    """An LP stopped neither optimal nor infeasible (a numerical failure): the region it was
    for is neither kept nor dropped, so the certification is not complete."""


def _solver():
    global _SOLVER
    if _SOLVER is None:
        _SOLVER = _highs._Highs()
        _SOLVER.setOptionValue("output_flag", False)
        # a fresh LP every call: presolve costs more than it saves at this size
        _SOLVER.setOptionValue("presolve", "off")
    return _SOLVER


def solve_lp(c: np.ndarray, A: np.ndarray, b: np.ndarray, lower: np.ndarray,
             upper: np.ndarray) -> np.ndarray | None:
    """``argmin c'x  s.t.  A x <= b, lower <= x <= upper`` (dense A), None if infeasible.

    Raises
    ------
    LPFailure
        Any other status than optimal or infeasible (a region is never dropped on it).
    """
    if _highs is None:    # pragma: no cover
        res = linprog(c, A_ub=A, b_ub=b, bounds=list(zip(lower, upper)), method="highs")
        if res.status in (0, 2):
            return res.x if res.status == 0 else None
        raise LPFailure(f"linprog status {res.status}: {res.message}")
    m, n = A.shape
    lp = _highs.HighsLp()
    lp.num_col_, lp.num_row_ = n, m
    lp.col_cost_, lp.col_lower_, lp.col_upper_ = c, lower, upper
    lp.row_lower_, lp.row_upper_ = np.full(m, -_highs.kHighsInf), b
    lp.a_matrix_.format_ = _highs.MatrixFormat.kRowwise
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = n, m
    lp.a_matrix_.start_ = np.arange(0, m * n + 1, n, dtype=np.int32)
    lp.a_matrix_.index_ = np.tile(np.arange(n, dtype=np.int32), m)
    lp.a_matrix_.value_ = np.ascontiguousarray(A, dtype=float).ravel()
    highs = _solver()
    highs.passModel(lp)
    highs.run()
    return _solution(highs)


def _solution(highs) -> np.ndarray | None:
    status = highs.getModelStatus()
    if status == _highs.HighsModelStatus.kOptimal:
        return np.array(highs.getSolution().col_value)
    # the variables are bounded (the radius above by 1), so unbounded-or-infeasible is
    # infeasible
    if status in (_highs.HighsModelStatus.kInfeasible,
                  _highs.HighsModelStatus.kUnboundedOrInfeasible):
        return None
    raise LPFailure(f"HiGHS stopped with {status!s}")


def chebyshev(G: np.ndarray, h: np.ndarray) -> tuple[float, np.ndarray | None]:
    """(radius, centre) of the largest ball in {G u <= h} within [-1, 1]^d (radius -1 and
    None when the region is empty)."""
    d = G.shape[1]
    norms = np.linalg.norm(G, axis=1)
    c = np.zeros(d + 1)
    c[-1] = -1.0
    # the ball in the box: |u_i| + radius <= 1, as the variables' bounds need the radius
    box = np.vstack([np.eye(d), -np.eye(d)])
    A = np.vstack([np.column_stack([G, norms]), np.column_stack([box, np.ones(2 * d)])])
    b = np.concatenate([h, np.ones(2 * d)])
    x = solve_lp(c, A, b, np.concatenate([-np.ones(d), [-np.inf]]),
                 np.concatenate([np.ones(d), [1.0]]))
    if x is None:
        return -1.0, None
    return float(x[-1]), x[:-1]


def bounding_box(G: np.ndarray, h: np.ndarray, box: tuple) -> tuple:
    """The smallest box around {G u <= h} within ``box`` (2 d LPs)."""
    d = G.shape[1]
    lo, hi = box[0].copy(), box[1].copy()
    for i in range(d):
        for sign in (1.0, -1.0):
            c = np.zeros(d)
            c[i] = sign
            x = solve_lp(c, G, h, box[0], box[1])
            if x is not None:
                if sign > 0:
                    lo[i] = max(lo[i], x[i])
                else:
                    hi[i] = min(hi[i], x[i])
    return lo, hi
