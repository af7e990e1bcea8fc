"""Issue 19's cost figures: the actuator-aware inner loop at lpv-mpc-of's defaults.

    python benchmarks/actuators.py [--flights 5] [--qps 1000000]   (--qps 0: flights only)
                                   [--seconds 100]   (the suite's smoke run: 10)
    python benchmarks/actuators.py --qps 0 --processes 5 --flights 3

1. **Flight time, same process, alternating**: the paper's flight (``lpv-mpc``, disturbed
   circle, 100 s, 0.1 s inner loop: 1,000 QPs), ``lpv-mpc-of`` at its defaults (50 Hz,
   0.2 s horizon, motor lag in the model: 5,000 QPs; one compiled call), the same on the
   Hummingbird with its motors' dynamics on (one compiled call since issue 23; and the path it
   took before, sample by sample with the plant side's blocks from Python, for scale) and at
   500 Hz (``inner_period = 0.002``: 50,000 QPs). Medians over ``--flights`` and the ratios
   to the paper's; with ``--processes N``, each of N fresh
   processes does that and the medians (and ranges) over the processes are printed.
2. **The MPC step**: flights of ``lpv-mpc-of`` at its defaults flown sample by sample
   (each inner sample one compiled call), over seeds, both presets, circle and helix (the
   Hummingbird's disturbed too), until ``--qps`` QPs: the timed call's median, p99, p99.9
   and max (us), and the QP's active-set iterations (median, p99.9, max) and fallbacks.

Prints Markdown. Run with ``OPENBLAS_NUM_THREADS=1`` on a quiet machine (SPEC section 10).
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np

import quadmpc.simulation.flight as simulator
from quadmpc.model.params import preset
from quadmpc.plants import PlantSettings
from quadmpc.controllers.registry import make_controller
from quadmpc.scenarios import builtin, simulate
from quadmpc.cli_arguments import positive_float  # noqa: E402


def real_vehicle(name: str, vehicle: str, seed: int = 0):
    """``name`` flown by lpv-mpc-of at its defaults on ``vehicle`` with its motors' lag."""
    return replace(builtin(name), params=preset(vehicle), controller="lpv-mpc-of",
                   plant=PlantSettings(motor_dynamics=True), seed=seed)


def at_500_hz(scenario):
    """``scenario`` with lpv-mpc-of's inner loop at 500 Hz (the horizon kept in seconds)."""
    return scenario.with_(offset_free=replace(scenario.offset_free, inner_period=0.002))


FLIGHTS = {
    "paper: lpv-mpc, 0.1 s (10 QPs a second)": (builtin("circle-disturbed"), True),
    "lpv-mpc-of defaults (50 QPs a second)": (builtin("circle-disturbed").with_(
        controller="lpv-mpc-of"), True),
    "lpv-mpc-of defaults, Hummingbird motors on (50 QPs a second, one compiled call)":
        (real_vehicle("circle-disturbed", "hummingbird"), True),
    "the same, sample by sample, plant blocks from Python (unfused plant side)":
        (real_vehicle("circle-disturbed", "hummingbird"), False),
    "lpv-mpc-of at 500 Hz, Hummingbird motors on (500 QPs a second, one compiled call)":
        (at_500_hz(real_vehicle("circle-disturbed", "hummingbird")), True),
}
"""The flights timed, ``(scenario, as one compiled call)``, the paper's first (the ratios
are to it); not compiled: the path of a flight with motors whose plant side is not fused (sample by
sample, the plant side's blocks called one by one)."""


def _fly(scenario, compiled: bool) -> float:
    simulator.COMPILE_FLIGHTS = simulator.FUSE_PLANT_SIDE = compiled
    try:
        start = time.perf_counter()
        result = simulate(scenario)
        wall = time.perf_counter() - start
    finally:
        simulator.COMPILE_FLIGHTS = simulator.FUSE_PLANT_SIDE = True
    assert result.status == "ok", result.reason
    return wall


def flight_times(flights: int, seconds: float = 100.0) -> dict[str, list[float]]:
    """Wall times (s) of each of :data:`FLIGHTS`, ``seconds`` long, alternating in this
    process."""
    timed = {name: (scenario.with_(duration=seconds), compiled)
             for name, (scenario, compiled) in FLIGHTS.items()}
    for scenario, compiled in timed.values():
        _fly(scenario, compiled)  # compile / warm
    out = {name: [] for name in FLIGHTS}
    for _ in range(flights):
        for name, (scenario, compiled) in timed.items():
            out[name].append(_fly(scenario, compiled))
    return out


def fresh_processes(processes: int, flights: int, seconds: float) -> None:
    """:func:`flight_times` in ``processes`` fresh processes: per flight, the median over
    the processes of each one's median wall time and ratio to the paper's (and their
    ranges), as Markdown."""
    runs = []
    for _ in range(processes):
        out = subprocess.run([sys.executable, __file__, "--json", "--flights", str(flights),
                              "--seconds", str(seconds)],
                             check=True, capture_output=True, text=True).stdout
        runs.append(json.loads(out.splitlines()[-1]))
    paper = next(iter(FLIGHTS))
    print(f"| flight (disturbed circle, {seconds:g} s) | median wall time ({processes} processes x "
          f"{flights} alternating) | / paper's (range) |\n|---|---|---|")
    for name in FLIGHTS:
        walls = [statistics.median(run[name]) for run in runs]
        ratios = [w / statistics.median(run[paper]) for w, run in zip(walls, runs)]
        print(f"| {name} | {statistics.median(walls) * 1e3:.1f} ms "
              f"({min(walls) * 1e3:.1f}-{max(walls) * 1e3:.1f}) | "
              f"{statistics.median(ratios):.1f}x ({min(ratios):.1f}-{max(ratios):.1f}) |")


def step_statistics(qps: int) -> dict[str, float]:
    """Per-step time (us) and QP iterations over at least ``qps`` compiled MPC steps."""
    cases = [("hummingbird", n) for n in ("circle", "helix", "circle-disturbed",
                                          "helix-disturbed")]
    cases += [("crazyflie", n) for n in ("circle", "helix")]
    simulator.COMPILE_FLIGHTS = False
    times, iterations, fallbacks = [], [], 0
    for seed in itertools.count():
        for vehicle, name in cases:
            scenario = real_vehicle(name, vehicle, seed)
            controller = make_controller(scenario)
            inner = controller.step
            counts = []

            def counted(*args, _inner=inner, _counts=counts, _mpc=controller.mpc):
                command = _inner(*args)
                _counts.append(_mpc.last_iterations)
                return command

            controller.step = counted
            result = simulate(scenario, controller=controller)
            times.extend(result.log.solve_us.tolist())
            iterations.extend(counts)
            fallbacks += int(result.log.fallback.sum())
            if len(iterations) >= qps:
                simulator.COMPILE_FLIGHTS = True
                return _summary(np.array(times), np.array(iterations), fallbacks)
    raise AssertionError("unreachable")


def _summary(times: np.ndarray, iterations: np.ndarray, fallbacks: int) -> dict[str, float]:
    return {"qps": len(iterations), "median_us": float(np.median(times)),
            "p99_us": float(np.percentile(times, 99)),
            "p999_us": float(np.percentile(times, 99.9)), "max_us": float(times.max()),
            "iterations_median": float(np.median(iterations)),
            "iterations_p999": float(np.percentile(iterations, 99.9)),
            "iterations_max": int(iterations.max()), "fallbacks": fallbacks}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--flights", type=int, default=5)
    parser.add_argument("--seconds", type=positive_float, default=100.0,
                        help="length of the timed flights (s; the QP counts above are 100 s's)")
    parser.add_argument("--qps", type=int, default=1_000_000)
    parser.add_argument("--processes", type=int, default=1,
                        help="flight times as medians over this many fresh processes")
    parser.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.json:  # one fresh process of fresh_processes
        print(json.dumps(flight_times(args.flights, args.seconds)))
        return
    if args.processes > 1:
        fresh_processes(args.processes, args.flights, args.seconds)
        if args.qps > 0:
            print_step_statistics(args.qps)
        return
    times = flight_times(args.flights, args.seconds)
    paper = statistics.median(next(iter(times.values())))
    print(f"| flight (disturbed circle, {args.seconds:g} s) | median wall time ({args.flights} "
          "alternating) "
          "| / paper's |\n|---|---|---|")
    for name, walls in times.items():
        median = statistics.median(walls)
        print(f"| {name} | {median * 1e3:.1f} ms | {median / paper:.1f}x |")
    if args.qps > 0:
        print_step_statistics(args.qps)


def print_step_statistics(qps: int) -> None:
    """:func:`step_statistics` as a Markdown row."""
    s = step_statistics(qps)
    print("| QPs | step median | p99 | p99.9 | max | iterations median / p99.9 / max "
          "| fallbacks |\n|---|---|---|---|---|---|---|")
    print(f"| {s['qps']:,} | {s['median_us']:.1f} us | {s['p99_us']:.1f} us | "
          f"{s['p999_us']:.1f} us | {s['max_us']:.0f} us | {s['iterations_median']:.0f} / "
          f"{s['iterations_p999']:.0f} / {s['iterations_max']} | {s['fallbacks']} |")


if __name__ == "__main__":
    main()
