"""The compiled EKF flight against the compiled truth-feedback flight (issue 23), and its floor.

    PYTHONPATH=src python benchmarks/ekf.py [--processes 5] [--repeats 5] [--controller lqr-i]

Each of ``--processes`` fresh processes flies the 100 s disturbed circle (``--controller``),
after one warm-up flight of each kind, ``--repeats`` rounds of: truth feedback (compiled),
raw feedback (compiled: the sensors without a filter), the EKF without and with its
disturbance channel (compiled), and the EKF flown sample by sample from Python (the
reference twin); and times the covariance propagation alone over the flight's 50,000 IMU
samples, and this machine's FLOP rate on 15 x 15 products in the same compiled style
(scalar loops) and with BLAS. Prints each process's medians, then the median and range over
processes, the FLOPs of one propagation (counted from the kernel's loops) and the floor they
set: FLOPs per IMU sample x IMU samples per flight / FLOP rate.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

if os.environ.get("OPENBLAS_NUM_THREADS") != "1":
    os.execve(sys.executable, [sys.executable, *sys.argv],
              {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"})

import numpy as np  # noqa: E402

from quadmpc._numba.jit import jit  # noqa: E402

N = 15  # the error state
FLIGHTS = ("truth, compiled", "raw, compiled", "EKF without channel, compiled",
           "EKF, compiled", "EKF, sample by sample")


def propagation_flops() -> dict[str, int]:
    """FLOPs of one IMU sample's propagation, counted from ``_ekf_kernel.propagate``'s loops
    (sqrt, sin, cos, division counted as one each)."""
    nominal = (6               # w, f: bias-corrected readings
               + 39            # quat_matrix (R), 9 entries
               + 12 + 28 + 39  # quat_exp (h/2), quat_multiply, quat_matrix (mid-sample R)
               + 16            # a = R_mid f - g z
               + 24            # p, v
               + 12 + 28 + 12)  # quat_exp (h), quat_multiply, normalise
    blocks = 9 * 5 + 9 + 6     # -R [f]x h, -R h, -[w]x h
    e_times = N * (3 + 36 + 18 + 6)  # per column: h dv; M dtheta + N dba; W dtheta - h dbg
    symmetric = N * (N + 1) // 2 * 5  # 0.5 (P + P') + EP + EP' + E (EP)'
    noise = 12 * 2
    return {"nominal state": nominal, "E blocks": blocks, "E P and E (E P)'": 2 * e_times,
            "sum into P": symmetric, "Q h": noise,
            "covariance": blocks + 2 * e_times + symmetric + noise,
            "dense F P F' (for scale)": 2 * 2 * N ** 3}


def child(controller: str, repeats: int) -> dict:
    """One fresh process's medians (s), the propagation's time per IMU sample (s) and the
    FLOP rates (FLOP/s)."""
    import quadmpc.simulation.flight as simulator
    from quadmpc.estimation import EstimatorSettings
    from quadmpc.scenarios import builtin, simulate

    base = builtin("circle-disturbed").with_(controller=controller)
    flights = {FLIGHTS[0]: base, FLIGHTS[1]: base.with_(estimator=EstimatorSettings(kind="raw")),
               FLIGHTS[2]: base.with_(estimator=EstimatorSettings(kind="ekf",
                                                                  disturbances=False)),
               FLIGHTS[3]: base.with_(estimator=EstimatorSettings(kind="ekf")),
               FLIGHTS[4]: base.with_(estimator=EstimatorSettings(kind="ekf"))}
    times = {name: [] for name in flights}
    for round_ in range(repeats + 1):  # the first round warms every path up
        for name, scenario in flights.items():
            simulator.COMPILE_SENSING = name != FLIGHTS[4]
            started = time.perf_counter()
            result = simulate(scenario)
            elapsed = time.perf_counter() - started
            assert result.status == "ok", (name, result.reason)
            if round_:
                times[name].append(elapsed)
    simulator.COMPILE_SENSING = True
    return {"flights": {k: statistics.median(v) for k, v in times.items()},
            "propagate": propagate_time(base), **flop_rates()}


def propagate_time(scenario) -> float:
    """The covariance propagation alone (``propagate`` over all of a 100 s flight's IMU
    samples in one compiled call): seconds per IMU sample, best of five."""
    from quadmpc.estimation import EstimatorSettings
    from quadmpc.estimation._ekf_kernel import propagate
    from quadmpc.estimation.ekf import Ekf
    from quadmpc.estimation.sensors import Sensors

    ekf = Ekf(EstimatorSettings(kind="ekf"))
    sensors = Sensors(scenario.sensors, scenario.params.gravity, 0)
    ekf.reset(scenario.initial_state(), sensors)
    n = int(round(scenario.duration * scenario.sensors.imu_rate))
    imu = np.zeros((n, 6))
    imu[:, 5] = scenario.params.gravity  # hover readings, a little noise
    imu += 1e-3 * np.random.default_rng(0).standard_normal(imu.shape)
    best = float("inf")
    for _ in range(5):
        x, P = ekf.x.copy(), ekf.P.copy()
        started = time.perf_counter()
        propagate(x, P, imu, 0, n, ekf.h, ekf.gravity, ekf.noise, ekf._scratch)
        best = min(best, time.perf_counter() - started)
    return best / n


@jit
def products(a, b, out, times):
    """``times`` products ``a @ b`` into ``out`` as scalar loops (the propagation's style).
    Module-level, so numba's on-disk cache keeps it (``benchmarks/__pycache__``): only the
    first run on a machine compiles it (2 s)."""
    for _ in range(times):
        for i in range(a.shape[0]):
            for j in range(b.shape[1]):
                acc = 0.0
                for k in range(a.shape[1]):
                    acc += a[i, k] * b[k, j]
                out[i, j] = acc
        a[0, 0] = out[0, 0] * 1e-9  # a dependency: the loop is not hoisted
    return out


def flop_rates() -> dict:
    """FLOP/s of 15 x 15 matrix products as scalar compiled loops (the propagation's
    style) and through BLAS (numpy's dgemm, one thread, 500 x 500): best of five."""
    rng = np.random.default_rng(0)
    a, b, out = rng.standard_normal((N, N)), rng.standard_normal((N, N)), np.empty((N, N))
    products(a, b, out, 1)
    times, best = 20000, float("inf")
    for _ in range(5):
        started = time.perf_counter()
        products(a, b, out, times)
        best = min(best, time.perf_counter() - started)
    scalar = 2 * N ** 3 * times / best
    big = rng.standard_normal((500, 500))
    best = float("inf")
    for _ in range(5):
        started = time.perf_counter()
        big @ big
        best = min(best, time.perf_counter() - started)
    return {"scalar": scalar, "blas": 2 * 500 ** 3 / best}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--processes", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--controller", default="lqr-i")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args.controller, args.repeats)))
        return 0
    runs = []
    for _ in range(args.processes):
        done = subprocess.run([sys.executable, __file__, "--child", "--repeats",
                               str(args.repeats), "--controller", args.controller],
                              check=True, capture_output=True, text=True)
        runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
    report(args, runs)
    return 0


def report(args, runs: list[dict]) -> None:
    def spread(values, fmt="{:.4f}"):
        return (f"{fmt.format(statistics.median(values))} "
                f"({fmt.format(min(values))}-{fmt.format(max(values))})")

    truth = [r["flights"][FLIGHTS[0]] for r in runs]
    print(f"## Compiled EKF flight ({args.controller}, 100 s disturbed circle; median (range) "
          f"over {len(runs)} fresh processes, each the median of {args.repeats})\n")
    print("| flight | time (s) | / truth compiled |\n|---|---|---|")
    for name in FLIGHTS:
        v = [r["flights"][name] for r in runs]
        ratio = [a / b for a, b in zip(v, truth)]
        print(f"| {name} | {spread(v)} | {spread(ratio, '{:.2f}')}x |")
    flops, imu = propagation_flops(), 50_000
    print("\nCovariance propagation, FLOPs per IMU sample (counted): " +
          ", ".join(f"{k} {v}" for k, v in flops.items()))
    per_sample = [r["propagate"] for r in runs]
    scalar, blas = [r["scalar"] for r in runs], [r["blas"] for r in runs]
    achieved = [(flops["covariance"] + flops["nominal state"]) / t for t in per_sample]
    print(f"\npropagate alone: {spread([t * 1e6 for t in per_sample], '{:.3f}')} us per IMU "
          f"sample, {spread([a / 1e9 for a in achieved], '{:.2f}')} GFLOP/s achieved")
    print(f"FLOP rate, 15x15 products as scalar compiled loops: "
          f"{spread([s / 1e9 for s in scalar], '{:.2f}')} GFLOP/s; BLAS dgemm 500x500: "
          f"{spread([b / 1e9 for b in blas], '{:.2f}')} GFLOP/s")
    work = flops["covariance"] * imu
    floor_scalar = [work / s for s in scalar]
    floor_blas = [work / b for b in blas]
    measured = [t * imu for t in per_sample]
    print(f"floor of the covariance propagation over {imu} IMU samples: "
          f"{spread(floor_scalar)} s at the scalar rate, {spread(floor_blas)} s at the BLAS "
          f"peak; as measured {spread(measured)} s = "
          f"{spread([m / t for m, t in zip(measured, truth)], '{:.2f}')}x the truth flight\n")


if __name__ == "__main__":
    raise SystemExit(main())
