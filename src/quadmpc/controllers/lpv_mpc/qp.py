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


class DaqpSolver:
    """DAQP dual active-set solver, warm-started from the previous active set."""

    name = "daqp"

    def __init__(self, n_constraints: int, warm_start: bool = True):
        import daqp  # imported here so that an optional solver costs nothing unused

        self._solve = daqp.solve
        self._warm_start = warm_start
        self._sense = np.zeros(n_constraints, dtype=np.int32)

    def __call__(self, H, f, A, lower, upper):
        sense = self._sense.copy() if self._warm_start else None
        x, _, exitflag, info = self._solve(H, f, A, upper, lower, sense)
        ok = exitflag == 1
        if ok and self._warm_start:
            # constraints with non-zero multipliers were active: start from them next time
            self._sense = (np.abs(info["lam"]) > 0).astype(np.int32)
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
