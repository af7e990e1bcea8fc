"""A dual active-set QP solver written for numba (Goldfarb & Idnani, Math. Prog. 27, 1983).

Solves ``min 0.5 x'Hx + f'x  s.t.  lower <= A x <= upper`` for a positive definite H.
Each two-sided row is two one-sided constraints ``n'x >= b`` (``a_i x >= lower_i`` and
``-a_i x >= -upper_i``); at most one side of a row can be active. From the unconstrained
minimum, the most violated constraint p is added; with N the active normals,

    r = (N' H^-1 N)^-1 N' H^-1 n_p,   z = H^-1 (n_p - N r)

give the primal step z (it keeps the active constraints) and the change r of their
multipliers. The step is the smaller of the full step ``t2 = -s_p / z'n_p`` (p becomes
active) and the partial step ``t1 = min lambda_j / r_j`` over r_j > 0 (constraint j leaves);
with z = 0 (n_p dependent on N) only the dual step is taken. No step possible: infeasible.
The problems here are tiny (12 variables, at most 12 active), so each step forms and
solves the small systems directly instead of updating factorizations; ``H^-1 a_i`` is
solved once per row and kept. Loops instead of ``@`` and ``np.linalg.solve``: the same
arithmetic, and a fraction of their compile time (issue 13).
"""

from __future__ import annotations

import numpy as np

from ..._numba.jit import jit
from ..._numba.linalg import chol_solve, cholesky, dot, lu_solve

TOLERANCE = 1e-10
"""Constraint violation (in the scaled rows, O(1)) below which a constraint counts as met."""
MAX_ITERATIONS = 200
DEPENDENCE = 1e-10
"""A new constraint whose normal is this close (relatively) to the span of the active ones
is treated as dependent on them."""


@jit(inline=True)
def _most_violated(A, x, lower, upper, active):
    """(row, side) of the most violated inactive constraint (side +1: lower, -1: upper),
    (-1, 0) when every one is met to :data:`TOLERANCE`."""
    worst, p, sp = TOLERANCE, -1, 0.0
    for i in range(A.shape[0]):
        if active[i] != 0:
            continue
        ax = dot(A[i], x)
        if lower[i] - ax > worst:
            worst, p, sp = lower[i] - ax, i, 1.0
        elif ax - upper[i] > worst:
            worst, p, sp = ax - upper[i], i, -1.0
    return p, sp


@jit(inline=True)
def _directions(A, rows, signs, q, hinv_rows, hinv_np, S, rhs, z):
    """r = (N' H^-1 N)^-1 N' H^-1 n_p (returned) and z = H^-1 n_p - H^-1 N r (into ``z``) for
    the ``q`` active constraints; ``S``, ``rhs`` are work arrays."""
    for a in range(q):
        ra = rows[a]
        rhs[a] = signs[a] * dot(A[ra], hinv_np)
        for b in range(q):
            S[a, b] = signs[a] * signs[b] * dot(A[ra], hinv_rows[rows[b]])
    r = lu_solve(S[:q, :q], rhs[:q]) if q > 0 else np.zeros(0)
    for k in range(z.shape[0]):
        acc = hinv_np[k]
        for j in range(q):
            acc -= signs[j] * hinv_rows[rows[j], k] * r[j]
        z[k] = acc
    return r


@jit
def solve_qp(H, f, A, lower, upper, max_iterations=MAX_ITERATIONS):
    """(x, status, iterations, active): status 1 optimal, -1 infeasible, -2 not converged
    within ``max_iterations`` active-set iterations;
    ``active`` (m,) is +1 / -1 where the lower / upper side of a row is active, else 0.

    ``H^-1 a_i`` is solved once per row, when the row is first violated, and kept; the
    small systems of each active-set step are formed from those (loops, no allocation).
    """
    n, m = H.shape[0], A.shape[0]
    L = cholesky(H)
    x = chol_solve(L, f)
    for k in range(n):
        x[k] = -x[k]
    active = np.zeros(m, dtype=np.int64)
    rows = np.empty(n, dtype=np.int64)    # active constraint rows, in order
    signs = np.empty(n)                   # +1: a'x >= lower, -1: -a'x >= -upper
    lam = np.zeros(n)
    hinv_rows, known = np.empty((m, n)), np.zeros(m, dtype=np.bool_)
    n_p, hinv_np, z = np.empty(n), np.empty(n), np.empty(n)
    S, rhs = np.empty((n, n)), np.empty(n)
    q = 0
    for iteration in range(max_iterations):
        p, sp = _most_violated(A, x, lower, upper, active)
        if p < 0:
            return x, 1, iteration, active
        if not known[p]:
            solved = chol_solve(L, A[p])
            for k in range(n):
                hinv_rows[p, k] = solved[k]
            known[p] = True
        for k in range(n):
            n_p[k] = sp * A[p, k]
            hinv_np[k] = sp * hinv_rows[p, k]
        b_p = lower[p] if sp > 0 else -upper[p]
        lam_p = 0.0
        while True:
            r = _directions(A, rows, signs, q, hinv_rows, hinv_np, S, rhs, z)
            t1, k_drop = np.inf, -1
            for j in range(q):
                if r[j] > TOLERANCE and lam[j] / r[j] < t1:
                    t1, k_drop = lam[j] / r[j], j
            # n_p' z relative to n_p' H^-1 n_p: the part of n_p outside span(N); with q = n
            # or n_p dependent on N it is 0 (up to rounding) and only the dual step is taken
            zn = dot(z, n_p)
            step_primal = q < n and zn > DEPENDENCE * dot(hinv_np, n_p)
            t2 = (b_p - dot(n_p, x)) / zn if step_primal else np.inf
            if t1 == np.inf and t2 == np.inf:
                return x, -1, iteration, active
            t = min(t1, t2)
            if step_primal:
                for k in range(n):
                    x[k] += t * z[k]
            for j in range(q):
                lam[j] -= t * r[j]
            lam_p += t
            if step_primal and t == t2:   # p joins the active set
                rows[q], signs[q], lam[q] = p, sp, lam_p
                active[p] = 1 if sp > 0 else -1
                q += 1
                break
            # constraint k_drop leaves; try p again with the smaller set
            active[rows[k_drop]] = 0
            for j in range(k_drop, q - 1):
                rows[j], signs[j], lam[j] = rows[j + 1], signs[j + 1], lam[j + 1]
            q -= 1
    return x, -2, max_iterations, active
