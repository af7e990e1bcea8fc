"""One SQP real-time iteration of the multiple-shooting NMPC (Diehl et al. 2005's RTI).

At the shifted previous solution (x_bar, u_bar) the shooting gaps are linearized,
``dx_{k+1} = A_k dx_k + B_k du_k + a_k`` with ``a_k = F(x_bar_k, u_bar_k) - x_bar_{k+1}``
and ``dx_0 = x_measured - x_bar_0``; the states are condensed out
(``dx_k = c_k + G_k du``), and the least-squares cost, whose Gauss-Newton Hessian is
exact, leaves a dense QP in the 4 N input steps with the rotor limits as bounds:

    min 1/2 du' H du + h' du,  H = sum_k G_k' Q_k G_k + R,
                               h = sum_k G_k' Q_k (x_bar_k - x_ref_k + c_k) + R (u_bar - u_ref)

solved by qpOASES (through casadi). The full step updates inputs and states.
"""

from __future__ import annotations

import atexit
import contextlib
import gc
import os
import tempfile
from functools import lru_cache

import numpy as np


def condense(A: np.ndarray, B: np.ndarray, gaps: np.ndarray,
             dx0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(c (N + 1, nx), G (N + 1, nx, nu N)) of ``dx_k = c_k + G_k du``.

    Parameters
    ----------
    A, B : ndarray (N, nx, nx), (N, nx, nu)
        Sensitivities of each shooting interval.
    gaps : ndarray (N, nx)
        a_k = F(x_bar_k, u_bar_k) - x_bar_{k+1}.
    dx0 : ndarray (nx,)
        x_measured - x_bar_0.
    """
    n, nx, nu = B.shape
    c, G = np.zeros((n + 1, nx)), np.zeros((n + 1, nx, nu * n))
    c[0] = dx0
    for k in range(n):
        c[k + 1] = A[k] @ c[k] + gaps[k]
        G[k + 1] = A[k] @ G[k]
        G[k + 1, :, nu * k:nu * (k + 1)] += B[k]
    return c, G


def condensed_qp(c: np.ndarray, G: np.ndarray, state_error: np.ndarray, q: np.ndarray,
                 input_error: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, h) of the condensed QP; ``state_error`` (N + 1, nx) = x_bar - x_ref, ``q``
    (N + 1, nx) the state weights per knot (knot 0 is fixed: its weight does not count),
    ``input_error`` (nu N,) = u_bar - u_ref, ``r`` (nu N,) the input weights."""
    Gs = G[1:].reshape(-1, G.shape[2])
    qs = q[1:].ravel()
    H = Gs.T @ (qs[:, None] * Gs) + np.diag(r)
    h = Gs.T @ (qs * (state_error[1:] + c[1:]).ravel()) + r * input_error
    return 0.5 * (H + H.T), h


_HOLDING_BUILDS: list = []
"""``lru_cache``-d functions whose results hold casadi's libraries in the build folder
(:func:`holds_builds`), cleared before the folder is removed."""


def holds_builds(cached):
    """Register ``cached`` (an ``lru_cache``-d function whose results hold compiled casadi
    functions) to be cleared at exit before the build folder is removed; returns it, so it
    reads as a decorator."""
    _HOLDING_BUILDS.append(cached)
    return cached


@lru_cache(maxsize=1)
def _build_folder() -> str:
    """A private temporary folder for casadi's C source and libraries, removed at exit
    (casadi otherwise writes them into the working directory and leaves them there)."""
    folder = tempfile.mkdtemp(prefix="quadmpc-nmpc-")
    atexit.register(_remove_build_folder, folder)
    return folder + os.sep


def _remove_build_folder(folder: str) -> None:
    """Drop the cached builds first, so casadi removes its own libraries (it warns about
    files removed under it), then what it leaves: the C source and the folder."""
    for cached in _HOLDING_BUILDS:
        cached.cache_clear()
    gc.collect()
    for name in os.listdir(folder):
        if name.endswith(".c"):
            os.remove(os.path.join(folder, name))
    with contextlib.suppress(OSError):
        os.rmdir(folder)


def linearized_intervals(shooting, intervals: int, compile_c: bool):
    """casadi ``(X, U) -> (F, dF/dx, dF/du)`` of ``shooting`` over all ``intervals`` at once;
    ``compile_c``: compiled to C by the system's C compiler (casadi's jit, seconds to
    build, ~15x faster to evaluate than casadi's virtual machine; docs/performance.md)."""
    import casadi as ca

    x, u = ca.SX.sym("x", shooting.size1_in(0)), ca.SX.sym("u", shooting.size1_in(1))
    xn = shooting(x, u)
    options = {"jit": True, "compiler": "shell", "jit_name": "quadmpc_nmpc", "jit_options": {
        "flags": ["-O2"], "verbose": False, "directory": _build_folder()}} if compile_c else {}
    return ca.Function("linearized", [x, u], [xn, ca.jacobian(xn, x), ca.jacobian(xn, u)],
                       options).map(intervals)


class RealTimeIteration:
    """The sensitivities and QP solver of one NMPC, kept across samples.

    ``qp_solver``: ``"daqp"`` (the package's QP solver, warm-started from the last
    active set moved on by one step, as the plan is) or ``"qpoases"`` (through casadi's ``conic``).
    """

    def __init__(self, linearized, nx: int, nu: int, intervals: int, qp_solver: str):
        self.linearized, self.nx, self.nu, self.n = linearized, nx, nu, intervals
        self.qp_solver = qp_solver
        if qp_solver == "qpoases":
            import casadi as ca

            self._qp = ca.conic("rti", "qpoases",
                                {"h": ca.Sparsity.dense(nu * intervals, nu * intervals),
                                 "a": ca.Sparsity(0, nu * intervals)},
                                {"printLevel": "none", "error_on_fail": False})
        else:
            from ..lpv_mpc.qp import DaqpSolver

            self._qp = DaqpSolver(nu * intervals, shift=nu)  # the plan moves on by a step
            self._no_rows = np.zeros((0, nu * intervals))

    def reset(self) -> None:
        """Forget DAQP's last active set (a new flight starts cold)."""
        if self.qp_solver == "daqp":
            from ..lpv_mpc.qp import DaqpSolver

            self._qp = DaqpSolver(self.nu * self.n, shift=self.nu)

    def solve_qp(self, H: np.ndarray, h: np.ndarray, low: np.ndarray,
                 high: np.ndarray) -> tuple[np.ndarray, bool]:
        """argmin 1/2 x' H x + h' x over low <= x <= high, and whether it was found."""
        if self.qp_solver == "qpoases":
            out = self._qp(h=H, g=h, lbx=low, ubx=high)
            return np.asarray(out["x"]).ravel(), bool(self._qp.stats()["success"])
        return self._qp(np.ascontiguousarray(H), h, self._no_rows, low, high)

    def iterate(self, X: np.ndarray, Uv: np.ndarray, state: np.ndarray, xref: np.ndarray,
                uref: np.ndarray, q: np.ndarray, r: np.ndarray, low: float, high: float):
        """One RTI from (X (N + 1, nx), Uv (N, nu)): (X, Uv) after the full step and whether
        the QP was solved."""
        n, nx, nu = self.n, self.nx, self.nu
        xn, ja, jb = self.linearized(X[:-1].T, Uv.T)
        A = np.asarray(ja).reshape(nx, n, nx).transpose(1, 0, 2)
        B = np.asarray(jb).reshape(nx, n, nu).transpose(1, 0, 2)
        gaps = np.asarray(xn).T - X[1:]
        c, G = condense(A, B, gaps, state - X[0])
        H, h = condensed_qp(c, G, X - xref, q, (Uv - uref).ravel(), r)
        flat = Uv.ravel()
        du, ok = self.solve_qp(H, h, low - flat, high - flat)
        return X + c + G @ du, (flat + du).reshape(n, nu), ok
