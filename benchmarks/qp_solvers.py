"""Measure QP back-ends on the attitude MPC's exact QP (12 variables, 16 two-sided rows).

QPs are captured from real flights: the disturbed paper circle (constraints
inactive) and a take-off with narrow rotor limits (constraints binding). Each
solver solves every captured QP; we report the median / p99 solve time in
microseconds (wall time of the Python call) and the worst deviation of the
first move from DAQP's answer (N m) and worst constraint violation (as a fraction of Omega_max^2).

Run with single-threaded BLAS:  OPENBLAS_NUM_THREADS=1 python benchmarks/qp_solvers.py
[--qps 400] [--repeats 5]   (the suite's smoke run: --qps 40 --repeats 1)
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from quadmpc.controllers.lpv_mpc.attitude_mpc import AttitudeMpc
from quadmpc.model.params import QuadrotorParams
from quadmpc.scenarios import builtin, simulate
from quadmpc.cli_arguments import whole_number  # noqa: E402


def capture(scenario, n_max=400):
    """Run ``scenario`` (with a QP back-end called from Python) recording its first ``n_max``
    QPs; it flies no longer than those take (one QP per MPC period)."""
    from dataclasses import replace

    duration = min(scenario.duration, n_max * scenario.mpc.period)
    scenario = scenario.with_(mpc=replace(scenario.mpc, solver="daqp"), duration=duration)
    problems = []
    original = AttitudeMpc.step

    def recording_step(self, *args, **kwargs):
        inner = self.solver

        def spy(H, f, A, lo, hi):
            if len(problems) < n_max:
                problems.append((H.copy(), f.copy(), A.copy(), lo.copy(), hi.copy()))
            return inner(H, f, A, lo, hi)

        self.solver = spy
        try:
            return original(self, *args, **kwargs)
        finally:
            self.solver = inner

    AttitudeMpc.step = recording_step
    try:
        simulate(scenario, seed=1)
    finally:
        AttitudeMpc.step = original
    return problems


def solver_daqp():
    import daqp

    def solve(H, f, A, lo, hi):
        x, _, flag, _ = daqp.solve(H, f, A, hi, lo)
        return np.asarray(x), flag == 1
    return solve


def solver_quadprog():
    import quadprog

    def solve(H, f, A, lo, hi):
        x = quadprog.solve_qp(H, -f, np.vstack([A, -A]).T, np.concatenate([lo, -hi]), 0)[0]
        return x, True
    return solve


def solver_osqp():
    import osqp
    from scipy import sparse

    def solve(H, f, A, lo, hi):
        m = osqp.OSQP()
        m.setup(sparse.csc_matrix(np.triu(H)), f, sparse.csc_matrix(A), lo, hi, verbose=False)
        r = m.solve()
        return r.x, r.info.status_val == 1
    return solve


def _dense_upper_csc(H):
    """H's upper triangle as CSC with every entry stored, so updates keep the pattern."""
    from scipy import sparse

    n = H.shape[0]
    cols, rows = np.meshgrid(np.arange(n), np.arange(n))
    keep = rows <= cols
    order = np.lexsort((rows[keep], cols[keep]))  # CSC order: by column, then row
    r, c = rows[keep][order], cols[keep][order]
    indptr = np.concatenate([[0], np.cumsum(np.bincount(c, minlength=n))])
    return sparse.csc_matrix((H[r, c], r, indptr), shape=(n, n)), (r, c)


def solver_osqp_warm():
    """OSQP set up once and updated in place (its intended fast path)."""
    import osqp
    from scipy import sparse

    state = {}

    def solve(H, f, A, lo, hi):
        if "m" not in state:
            Hs, state["idx"] = _dense_upper_csc(H)
            m = osqp.OSQP()
            m.setup(Hs, f, sparse.csc_matrix(A), lo, hi, verbose=False)
            state["m"] = m
        else:
            r, c = state["idx"]
            state["m"].update(Px=H[r, c], q=f, l=lo, u=hi)
        res = state["m"].solve()
        return res.x, res.info.status_val == 1
    return solve


def solver_proxsuite():
    import proxsuite

    def solve(H, f, A, lo, hi):
        qp = proxsuite.proxqp.dense.QP(H.shape[0], 0, A.shape[0])
        qp.init(H, f, None, None, A, lo, hi)
        qp.solve()
        return qp.results.x, True
    return solve


def solver_quadmpc_daqp():
    """What quadmpc flies: DAQP warm-started from the previous active set."""
    from quadmpc.controllers.lpv_mpc.qp import DaqpSolver

    return DaqpSolver(16, warm_start=True)


CANDIDATES = {"daqp": solver_daqp, "daqp, warm active set (quadmpc)": solver_quadmpc_daqp,
              "quadprog": solver_quadprog, "osqp": solver_osqp,
              "osqp (warm, updated)": solver_osqp_warm, "proxsuite": solver_proxsuite}


def measure(problems, make, repeats=5):
    times, first_moves, violations = [], [], []
    for _ in range(repeats):
        solve = make()
        run = []
        for H, f, A, lo, hi in problems:
            t = time.perf_counter()
            x, ok = solve(H, f, A, lo, hi)
            run.append((time.perf_counter() - t) * 1e6)
        times.append(run)
    solve = make()
    for H, f, A, lo, hi in problems:
        x, _ = solve(H, f, A, lo, hi)
        first_moves.append(np.asarray(x)[:3])
        ax = A @ x
        violations.append(max(0.0, float(np.max(lo - ax)), float(np.max(ax - hi))))
    per_qp = np.median(np.array(times), axis=0)  # median over repeats, per QP
    return per_qp, np.array(first_moves), max(violations)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--qps", type=whole_number(1), default=400,
                        help="QPs captured per problem set")
    parser.add_argument("--repeats", type=whole_number(1), default=5,
                        help="timed passes per solver")
    args = parser.parse_args()
    clean = builtin("circle-disturbed")
    narrow = builtin("helix-takeoff").with_(
        params=QuadrotorParams(rotor_min_rpm=4000.0, rotor_max_rpm=5600.0), duration=40.0)
    sets = {"paper circle, disturbed": capture(clean, args.qps),
            "take-off, narrow limits": capture(narrow, args.qps)}
    print("| problem set | solver | median (us) | p99 (us) | max abs(first move - DAQP) (N m) "
          "| max violation (fraction of Omega_max^2) |")
    print("|---|---|---|---|---|---|")
    for set_name, problems in sets.items():
        reference = None
        for name, make in CANDIDATES.items():
            try:
                per_qp, moves, violation = measure(problems, make, args.repeats)
            except ImportError as exc:
                print(f"| {set_name} | {name} | not installed ({exc}) | | | |")
                continue
            if reference is None:
                reference = moves
            dev = float(np.max(np.abs(moves - reference)))
            print(f"| {set_name} ({len(problems)} QPs) | {name} | {statistics.median(per_qp):.1f} "
                  f"| {np.percentile(per_qp, 99):.1f} | {dev:.2e} | {violation:.2e} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
