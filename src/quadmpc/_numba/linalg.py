"""Small dense linear algebra for the compiled kernels (12 x 12 at most).

Loops instead of numba's ``@`` and ``np.linalg``: at these sizes they run faster, and they
compile in a fraction of the time (the BLAS/LAPACK bindings take seconds each). Used by
the QP solver (:mod:`quadmpc.controllers.lpv_mpc._qp_kernel`), the MPC step's fallback and the EKF's
pose update.
"""

from __future__ import annotations

import numpy as np

from .jit import jit


@jit
def chol_solve(L, b):
    """H^-1 b with H = L L' (L lower triangular)."""
    n = L.shape[0]
    y = np.empty(n)
    lower_solve(L, b, y)
    x = np.empty(n)
    upper_solve(L.T, y, x)
    return x


@jit(inline=True)
def lower_solve(L, b, y):
    """y = L^-1 b for a lower triangular L (forward substitution); ``y`` may be ``b``."""
    for i in range(L.shape[0]):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * y[k]
        y[i] = acc / L[i, i]


@jit(inline=True)
def upper_solve(U, y, x):
    """x = U^-1 y for an upper triangular U (back substitution)."""
    n = U.shape[0]
    for i in range(n - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, n):
            acc -= U[i, k] * x[k]
        x[i] = acc / U[i, i]


@jit(inline=True)
def dot(a, b):
    """a'b of two vectors (numba's ``@`` compiles a BLAS binding: seconds of compile time)."""
    acc = 0.0
    for k in range(a.shape[0]):
        acc += a[k] * b[k]
    return acc


@jit
def lu_solve(S, b):
    """S^-1 b by Gaussian elimination with partial pivoting (what LAPACK's dgesv does; a
    loop here compiles in a fraction of numba's ``np.linalg.solve``); raises when singular."""
    n = S.shape[0]
    M, x = S.copy(), b.copy()
    for c in range(n):
        pivot = c
        for i in range(c + 1, n):
            if abs(M[i, c]) > abs(M[pivot, c]):
                pivot = i
        if M[pivot, c] == 0.0:
            raise np.linalg.LinAlgError("singular matrix")
        if pivot != c:
            for k in range(n):
                M[c, k], M[pivot, k] = M[pivot, k], M[c, k]
            x[c], x[pivot] = x[pivot], x[c]
        for i in range(c + 1, n):
            factor = M[i, c] / M[c, c]
            for k in range(c, n):
                M[i, k] -= factor * M[c, k]
            x[i] -= factor * x[c]
    upper_solve(M, x, x)  # in place: x[i] is read before it is written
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
