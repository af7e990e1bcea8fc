"""The field's MPCs against the package's controllers: cost per step and per flight (issue 20).

    PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/peers.py [--duration 100]
                                                     [--no-compile-model]

One process, controllers in turn on the disturbed circle (seed 0), each after a 2 s warm-up
flight (numba compile, casadi's C build); then the NMPC's other solvers (RTI with qpOASES,
Ipopt) on 20 s (at most ``--duration``). Prints per controller: wall and CPU time of the
flight, the solve time and the whole step per sample (median / p99, us) and the RMSE per
axis. The figures of
docs/performance.md ("The field's MPCs as peers") come from this script. Needs the peers
extra (casadi, tinympc). ``--no-compile-model``: the NMPC's model evaluated by casadi's
virtual machine instead of compiled to C (``[nmpc] compile_model = false``; the suite's smoke
run, which the C build, 5-15 s, would otherwise dominate: tests/controllers/ build it).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from quadmpc.controllers.baselines.nmpc import NmpcSettings
from quadmpc.scenarios import builtin, simulate

CONTROLLERS = ("lpv-mpc", "lpv-mpc-of", "tinympc", "nmpc", "lqr-i", "se3")


def measure(label: str, scenario) -> str:
    """One flight of ``scenario`` timed: a Markdown table row."""
    started, cpu = time.perf_counter(), time.process_time()
    result = simulate(scenario)
    wall, cpu = time.perf_counter() - started, time.process_time() - cpu
    log = result.log
    rmse = np.sqrt(np.mean((log.state[:, 6:9] - log.ref_position) ** 2, 0))
    return (f"| {label} | {scenario.duration:g} | {wall:.2f} / {cpu:.2f} | "
            f"{np.median(log.solve_us):.0f} / {np.percentile(log.solve_us, 99):.0f} | "
            f"{np.median(log.step_us):.0f} / {np.percentile(log.step_us, 99):.0f} | "
            + " / ".join(f"{v:.4f}" for v in rmse) + f" | {result.status} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=100.0,
                        help="the flights' length (s); the other NMPC solvers fly at most 20")
    parser.add_argument("--compile-model", action=argparse.BooleanOptionalAction, default=True,
                        help="compile the NMPC's model to C (default; off: casadi's VM)")
    args = parser.parse_args()
    others = min(20.0, args.duration)
    base = builtin("circle-disturbed").with_(
        nmpc=NmpcSettings(compile_model=args.compile_model))
    for name in CONTROLLERS:
        simulate(base.with_(controller=name, duration=2.0))
    rows = [measure(name, base.with_(controller=name, duration=args.duration))
            for name in CONTROLLERS]
    compiled = args.compile_model
    for label, settings in (("nmpc, RTI + qpOASES", NmpcSettings(qp_solver="qpoases",
                                                                 compile_model=compiled)),
                            ("nmpc, Ipopt", NmpcSettings(solver="ipopt",
                                                         compile_model=compiled))):
        rows.append(measure(label, base.with_(controller="nmpc", duration=others, nmpc=settings)))
    sys.stdout.flush()  # qpOASES prints a banner from C while it flies: not inside the table
    print("| controller | flight (s) | wall / CPU (s) | solve median / p99 (us) "
          "| step median / p99 (us) | RMSE x / y / z (m) | status |")
    print("|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    print(f"\nload average: {os.getloadavg()}")


if __name__ == "__main__":
    main()
