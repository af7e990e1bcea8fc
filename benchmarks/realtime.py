"""A real-time statement for the attitude QP (issue 13): iterations and solve times over
>= 10^6 QPs of a randomized campaign, so a reader can judge a 100 Hz or 1 kHz budget.

    python benchmarks/realtime.py [--flights 1000] [--workers 2] [--seed 0]

Each flight draws a path (circle, helix, lemniscate), the paper disturbance or not, a cascade
(lpv-mpc or lpv-mpc-of), narrowed rotor limits (so that the rotor constraints bind in some
flights) and a wind (mean 0-5 m/s, light or moderate Dryden). The flights fly DAQP (the
reference); every QP's DAQP iteration count, DAQP's own setup + solve time (C, no Python) and
the wall time of the Python call around it are recorded, and the same QP is solved again by
quadmpc's compiled solver (the default, inside the one-call MPC step): its iterations and the
wall time of its call from Python (dispatch included, so an upper bound on its compiled
time). Each flight is then flown again on the default path (the whole flight one compiled
call), whose log times the whole inner sample inside compiled code. Prints Markdown.
Single-threaded BLAS, like the CLI.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

if os.environ.get("OPENBLAS_NUM_THREADS") != "1":
    os.execve(sys.executable, [sys.executable, *sys.argv],
              {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"})

import numpy as np  # noqa: E402


def _flight(job):
    """Fly one randomized flight; return (iterations, solve_us, call_us, active, ok) arrays."""
    from dataclasses import replace

    import daqp

    from quadmpc.model.params import QuadrotorParams
    from quadmpc.controllers.lpv_mpc._qp_kernel import solve_qp
    from quadmpc.scenarios import builtin, simulate
    from quadmpc.environment.wind import WindSettings

    index, seed = job
    rng = np.random.default_rng([seed, index])
    rows = np.ascontiguousarray(np.zeros((32, 12)))
    solve_qp(np.eye(12), np.zeros(12), rows, -np.ones(32), np.ones(32))  # load it, untimed
    records = []
    real = daqp.solve

    def recording(H, f, A, bu, bl, sense):
        t0 = time.perf_counter()
        out = real(H, f, A, bu, bl, sense)
        call = (time.perf_counter() - t0) * 1e6
        x, _, flag, info = out
        t0 = time.perf_counter()
        _, status, iterations, _ = solve_qp(H, f, A, bl, bu)
        ours = (time.perf_counter() - t0) * 1e6
        records.append((info["iterations"], (info["setup_time"] + info["solve_time"]) * 1e6, call,
                        int(np.count_nonzero(info["lam"])), flag == 1, iterations, ours,
                        status == 1))
        return out

    daqp.solve = recording
    try:
        name = ["circle", "helix", "lemniscate"][rng.integers(3)]
        disturbed = bool(rng.integers(2))
        scenario = builtin(name + ("-disturbed" if disturbed else ""))
        # hover is 4,740 rpm: limits within a few hundred rpm of it bind often
        params = QuadrotorParams(rotor_min_rpm=float(rng.uniform(1100, 4500)),
                                 rotor_max_rpm=float(rng.uniform(5000, 8600)))
        wind = WindSettings(enabled=True, mean_speed=float(rng.uniform(0, 5)),
                            mean_heading_deg=float(rng.uniform(-180, 180)),
                            turbulence=["light", "moderate"][rng.integers(2)])
        controller = ["lpv-mpc", "lpv-mpc-of"][rng.integers(2)]
        flight = scenario.with_(controller=controller, params=params, wind=wind)
        flight_seed = int(rng.integers(2**31))
        simulate(flight.with_(mpc=replace(scenario.mpc, solver="daqp")), seed=flight_seed)
    finally:
        daqp.solve = real
    # the same flight on the default path: one compiled call, the inner sample timed inside it
    compiled = simulate(flight, seed=flight_seed).log.solve_us
    return np.array(records, dtype=float), compiled


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flights", type=int, default=1000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    from concurrent.futures import ProcessPoolExecutor

    started = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        parts = list(pool.map(_flight, [(i, args.seed) for i in range(args.flights)],
                              chunksize=8))
    data = np.vstack([p for p, _ in parts if p.size])
    in_flight = np.concatenate([c for _, c in parts])
    iterations, solve, call, active, ok, ours_iterations, ours_call, ours_ok = data.T
    n = len(data)
    print(f"## The attitude QP in real time: {n:,} QPs from {args.flights} randomized 100 s "
          f"flights (seed {args.seed}, {time.perf_counter() - started:.0f} s)\n")
    print("| | median | p99 | p99.9 | max |\n|---|---|---|---|---|")
    for label, v in (("DAQP iterations", iterations), ("DAQP setup + solve, C (µs)", solve),
                     ("the call from Python (µs)", call), ("active constraints", active),
                     ("compiled solver iterations", ours_iterations),
                     ("compiled solver, the call from Python (µs)", ours_call)):
        q = np.percentile(v, [50, 99, 99.9])
        print(f"| {label} | {q[0]:.1f} | {q[1]:.1f} | {q[2]:.1f} | {v.max():.1f} |")
    q = np.percentile(in_flight, [50, 99, 99.9])
    print(f"| the whole inner sample (position law, MPC step, compiled QP) timed inside the "
          f"compiled flight, {in_flight.size:,} samples (µs) | {q[0]:.1f} | {q[1]:.1f} | "
          f"{q[2]:.1f} | {in_flight.max():.1f} |")
    print(f"\nQPs with at least one active rotor constraint: {np.mean(active > 0):.2%}; "
          f"failed (fallback): DAQP {np.sum(ok == 0):.0f}, compiled {np.sum(ours_ok == 0):.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
