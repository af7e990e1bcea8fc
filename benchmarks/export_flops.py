"""FLOPs per exported step of the Crazyflie preset (docs/export.md, "FLOPs per step").

Prints the analytic figures of :mod:`quadmpc.export.flops` (fixed part and its pieces, the
QP iterations' bound, the fallback, the worst case at the export's cap, the cap that fits
half of a 500 Hz loop on a 168 MHz Cortex-M4F: an ESTIMATE) and what a ``-DQMPC_COUNT_FLOPS``
build counts on the Crazyflie circle (20 s), its take-off (5 s) and the 500 Hz circle (10 s;
float32, seed 0), and what the cap costs the take-off flown by the package::

    PYTHONPATH=src python benchmarks/export_flops.py [--scale 1.0]
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from quadmpc.export import flops
from quadmpc.export.codegen import write_folder
from quadmpc.export.data import controller_data
from quadmpc.export.sil import fly_exported
from quadmpc.scenarios import load_scenario, simulate

ROOT = Path(__file__).resolve().parents[1]


def counted(scenario, precision="float32"):
    with tempfile.TemporaryDirectory() as tmp:
        write_folder(controller_data(scenario, precision), Path(tmp), precision)
        result, controller = fly_exported(scenario, Path(tmp), count_flops=True)
    rec = controller.record
    return result, np.array(rec.flops), np.array(rec.iterations)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", type=float, default=1.0, help="flight durations times this")
    args = parser.parse_args()
    s = load_scenario(ROOT / "examples" / "crazyflie-export.toml")
    sizes = controller_data(s, "float32").flop_sizes
    cap = sizes["MAX_ITERATIONS"]
    print(f"sizes: N {sizes['N']}, {sizes['NX']} states, {sizes['NU'] * sizes['N']} QP "
          f"variables, {sizes['NR'] * sizes['N']} rows, cap {cap}")
    print("fixed part:", f"{flops.fixed_flops(sizes):,}",
          {k: f"{v:,}" for k, v in flops.fixed_parts(sizes).items()})
    print("iterations (bound, k-th):",
          [flops.iteration_flops(sizes, k) for k in range(min(cap, 12))])
    print(f"fallback: {flops.fallback_flops(sizes):,}")
    print(f"worst case at cap {cap}: {flops.worst_case_flops(sizes):,}; at cap 0: "
          f"{flops.worst_case_flops(sizes, 0):,}")
    budget = flops.budget_flops()
    print(f"500 Hz half budget (ESTIMATE, {flops.CYCLES_PER_FLOP} cycles/op): {budget:,.0f} "
          f"ops; largest cap that fits: {flops.budget_cap(sizes)}")
    fast = load_scenario(ROOT / "examples" / "crazyflie-export-fast.toml")
    takeoff = s.with_(start="takeoff", duration=5.0 * args.scale)
    for label, scenario in (("circle", s.with_(duration=20.0 * args.scale)),
                            ("take-off", takeoff),
                            ("500 Hz circle", fast.with_(duration=10.0 * args.scale))):
        result, ops, its = counted(scenario)
        print(f"counted, {label} {scenario.duration:g} s: status {result.status}, median "
              f"{np.median(ops):,.0f}, max {ops.max():,}, iterations max {its.max()} "
              f"(p99 {np.percentile(its, 99):.0f}), fallbacks {int(result.log.fallback.sum())}"
              f"/{len(ops)}")
    flights = {cap: simulate(takeoff.with_(mpc=replace(takeoff.mpc, qp_max_iterations=cap)))
               for cap in (200, cap, 4)}
    for k, flown in flights.items():
        pos = flown.log.state[:, 6:9]
        want = np.array([takeoff.trajectory.sample(t).position for t in flown.log.t])
        rmse = np.sqrt(np.mean(np.sum((pos - want) ** 2, axis=1)))
        gap = np.abs(pos - flights[200].log.state[:, 6:9]).max()
        print(f"package's take-off at cap {k}: {flown.status}, fallbacks "
              f"{int(flown.log.fallback.sum())}/{len(flown.log.t)}, position RMSE {rmse:.6f} m, "
              f"largest position difference from cap 200 {gap * 100:.2f} cm")


if __name__ == "__main__":
    main()
