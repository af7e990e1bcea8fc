"""Dense QP back-ends for the attitude MPC, called from Python.

Each solves ``min 0.5 x'Hx + f'x  s.t.  lower <= A x <= upper`` and returns
``(x, ok)``; ``ok`` is False when the solver reports anything but an optimum,
so the caller can fall back instead of raising. The default, ``"compiled"``, is not
here: quadmpc's own solver (:mod:`quadmpc.controllers.lpv_mpc._qp_kernel`) runs inside the one
compiled MPC step. DAQP, the fastest exact solver called from Python, is the reference
(``docs/solvers.md``).
"""

from __future__ import annotations

import numpy as np

SOLVERS = ("compiled", "daqp", "quadprog")

ACTIVE, LOWER = 1, 2
"""DAQP's constraint-state bits (its ``constants.h``): active, and at the lower bound (an
active constraint without LOWER is at its upper bound)."""


def active_set(multipliers: np.ndarray) -> np.ndarray:
    """DAQP's ``sense`` flags (int32) from the multipliers of a solution: DAQP's are negative
    at a lower bound and positive at an upper one, zero when inactive."""
    lam = np.asarray(multipliers)
    return np.where(lam < 0.0, ACTIVE | LOWER, np.where(lam > 0.0, ACTIVE, 0)).astype(np.int32)


def shifted(sense: np.ndarray, block: int) -> np.ndarray:
    """The active set moved on by one step of a plan of ``block`` constraints per step, as
    the plan is (its last step repeated)."""
    if block <= 0 or block >= sense.shape[0]:
        return sense
    return np.concatenate([sense[block:], sense[-block:]])


class DaqpSolver:
    """DAQP dual active-set solver, warm-started from the previous active set (each active
    constraint at the bound it was at; moved on by ``shift`` constraints when the problem is
    a plan that moves on by one step of ``shift`` constraints between solves)."""

    name = "daqp"

    def __init__(self, n_constraints: int, warm_start: bool = True, shift: int = 0):
        import daqp  # imported here so that an optional solver costs nothing unused

        self._solve = daqp.solve
        self._warm_start, self._shift = warm_start, shift
        self._sense = np.zeros(n_constraints, dtype=np.int32)
        self.iterations = 0
        """DAQP's iterations on the last solve."""

    def __call__(self, H, f, A, lower, upper):
        sense = self._sense.copy() if self._warm_start else None
        x, _, exitflag, info = self._solve(H, f, A, upper, lower, sense)
        ok = exitflag == 1
        self.iterations = int(info["iterations"])
        if ok and self._warm_start:
            self._sense = shifted(active_set(info["lam"]), self._shift)
        elif not ok:
            self._sense[:] = 0
        return np.asarray(x), ok


class QuadprogSolver:
    """Goldfarb-Idnani dual active-set solver (quadprog); no warm start."""

    name = "quadprog"

    def __init__(self, n_constraints: int, warm_start: bool = True):
        import quadprog

        self._solve = quadprog.solve_qp

    def __call__(self, H, f, A, lower, upper):
        C = np.vstack([A, -A]).T
        b = np.concatenate([lower, -upper])
        try:
            x = self._solve(H, -f, C, b, 0)[0]
        except ValueError:  # quadprog raises on infeasible or non-convex problems
            return np.zeros_like(f), False
        return x, bool(np.all(np.isfinite(x)))


def make_solver(name: str, n_constraints: int, warm_start: bool = True):
    """The back-end called ``name`` from Python (``"compiled"`` has none: it is solved inside
    the compiled MPC step, :func:`quadmpc.controllers.lpv_mpc._attitude_mpc_kernel.mpc_step`, and
    gives None)."""
    if name == "compiled":
        return None
    if name == "daqp":
        return DaqpSolver(n_constraints, warm_start)
    if name == "quadprog":
        return QuadprogSolver(n_constraints, warm_start)
    raise ValueError(f"unknown QP solver {name!r}; choose from {', '.join(SOLVERS)}")


def plain_qp_data(lag: bool):
    """The attitude MPC's QP builder as plain Python, its kernels too (``lag_qp_data`` with
    the motor lag, else ``qp_data``): for an analysis that calls it a few times and should
    not compile it (``quadmpc certify``)."""
    from ..._numba.jit import plain
    from ._actuator_mpc_kernel import lag_qp_data
    from ._attitude_mpc_kernel import qp_data

    return plain(lag_qp_data if lag else qp_data)
