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
solves the small systems directly instead of updating factorizations.
"""

from __future__ import annotations

import numpy as np

from ._jit import jit

TOLERANCE = 1e-10
"""Constraint violation (in the scaled rows, O(1)) below which a constraint counts as met."""
MAX_ITERATIONS = 200
DEPENDENCE = 1e-10
"""A new constraint whose normal is this close (relatively) to the span of the active ones
is treated as dependent on them."""


@jit
def _chol_solve(L, b):
    """H^-1 b with H = L L' (L lower triangular)."""
    n = L.shape[0]
    y = np.empty(n)
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * y[k]
        y[i] = acc / L[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * x[k]
        x[i] = acc / L[i, i]
    return x


@jit
def cholesky(H):
    """The lower Cholesky factor of the positive definite ``H`` (numba's LAPACK call costs
    more than these few hundred flops at 12 x 12); raises on a non-positive pivot."""
    n = H.shape[0]
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            acc = H[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                if not acc > 0.0:
                    raise np.linalg.LinAlgError("QP Hessian is not positive definite")
                L[i, i] = np.sqrt(acc)
            else:
                L[i, j] = acc / L[j, j]
    return L


@jit
def solve_qp(H, f, A, lower, upper):
    """(x, status, iterations, active): status 1 optimal, -1 infeasible, -2 not converged;
    ``active`` (m,) is +1 / -1 where the lower / upper side of a row is active, else 0."""
    n, m = H.shape[0], A.shape[0]
    L = cholesky(H)
    x = -_chol_solve(L, f)
    active = np.zeros(m, dtype=np.int64)
    rows = np.empty(n, dtype=np.int64)    # active constraint rows, in order
    signs = np.empty(n)                   # +1: a'x >= lower, -1: -a'x >= -upper
    lam = np.zeros(n)
    q = 0
    for iteration in range(MAX_ITERATIONS):
        # the most violated constraint
        worst, p, sp = TOLERANCE, -1, 0.0
        for i in range(m):
            if active[i] != 0:
                continue
            ax = 0.0
            for k in range(n):
                ax += A[i, k] * x[k]
            if lower[i] - ax > worst:
                worst, p, sp = lower[i] - ax, i, 1.0
            elif ax - upper[i] > worst:
                worst, p, sp = ax - upper[i], i, -1.0
        if p < 0:
            return x, 1, iteration, active
        n_p = sp * A[p]
        b_p = lower[p] if sp > 0 else -upper[p]
        lam_p = 0.0
        while True:
            # r and z for the current active set
            hinv_np = _chol_solve(L, n_p)
            hinv_N = np.empty((n, q))
            for j in range(q):
                hinv_N[:, j] = _chol_solve(L, signs[j] * A[rows[j]])
            r = np.zeros(q)
            if q > 0:
                S = np.empty((q, q))
                rhs = np.empty(q)
                for a in range(q):
                    na = signs[a] * A[rows[a]]
                    rhs[a] = na @ hinv_np
                    for b in range(q):
                        acc = 0.0
                        for k in range(n):
                            acc += na[k] * hinv_N[k, b]
                        S[a, b] = acc
                r = np.linalg.solve(S, rhs)
            z = hinv_np - hinv_N @ r
            t1, k_drop = np.inf, -1
            for j in range(q):
                if r[j] > TOLERANCE and lam[j] / r[j] < t1:
                    t1, k_drop = lam[j] / r[j], j
            # n_p' z relative to n_p' H^-1 n_p: the part of n_p outside span(N); with q = n
            # or n_p dependent on N it is 0 (up to rounding) and only the dual step is taken
            zn = z @ n_p
            step_primal = q < n and zn > DEPENDENCE * (hinv_np @ n_p)
            t2 = (b_p - n_p @ x) / zn if step_primal else np.inf
            if t1 == np.inf and t2 == np.inf:
                return x, -1, iteration, active
            t = min(t1, t2)
            if step_primal:
                x = x + t * z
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
    return x, -2, MAX_ITERATIONS, active
