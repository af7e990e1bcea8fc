"""Issue 13's figures as medians over fresh processes (the host is noisy process to process).

    python benchmarks/fresh.py [--processes 5] [--flights 5] [--plain 3]

Each process (single-threaded BLAS, the compile cache warm) flies one 100 s disturbed circle
to warm up, then, alternating in the same process:

- **default**: today's path, the whole flight one compiled call (``_flight_kernel``);
- **sample**: the flight sample by sample from Python, each inner sample of the cascade one
  compiled call (the MPC step with its QP inside it) and the plant side one compiled call
  (``simulator.COMPILE_FLIGHTS = False``);
- **blocks**: the path before issue 13's fusions (the cascade's blocks from Python, the QP
  by DAQP from Python, every plant-side block called from Python), timed in the same
  process so the ratios are fair;

and reports the MPC step alone (``AttitudeMpc.step``, one compiled call, replayed over every
step of a flight), the controller's timed call (``solve_us``: on the default path the whole
inner sample), each path's median flight time and the process's peak memory. One more
process flies the plain-Python path (``QUADMPC_JIT=0``, ``--plain`` flights; 0 leaves it
out) for scale. Prints Markdown:
per-process rows, then the medians.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys

_CHILD = """
import json, resource, statistics, sys, time
from dataclasses import replace
import numpy as np
import quadmpc.simulation.flight as simulator
from quadmpc.scenarios import builtin, simulate
flights = int(sys.argv[1])
default = builtin("circle-disturbed")
blocks = default.with_(mpc=replace(default.mpc, solver="daqp"))
compiled = simulator.FUSE_PLANT_SIDE, simulator.COMPILE_FLIGHTS
PATHS = (("default", default, True, True), ("sample", default, True, False),
         ("blocks", blocks, False, False))
def fly(scenario, fused, whole):
    simulator.FUSE_PLANT_SIDE = fused and compiled[0]
    simulator.COMPILE_FLIGHTS = whole and compiled[1]
    t0 = time.perf_counter()
    result = simulate(scenario)
    return time.perf_counter() - t0, result.log.solve_us
for _, s, fused, whole in PATHS:
    fly(s, fused, whole)
out = {name + key: [] for name, *_ in PATHS for key in ("", "_us")}
for _ in range(flights):
    for name, s, fused, whole in PATHS:
        wall, us = fly(s, fused, whole)
        out[name].append(wall)
        out[name + "_us"].append(us)
# the MPC step alone, one compiled call, replayed over every step of a flight
from quadmpc.controllers.lpv_mpc.attitude_mpc import AttitudeMpc
sys.path.insert(0, sys.argv[2])
from capture import capture_steps
steps = capture_steps()
mpc = AttitudeMpc(default.params, default.mpc)
alone = []
for _ in range(flights):
    for x, omega, u1, refs, u_prev in steps:
        mpc.u_prev = u_prev
        alone.append(mpc.step(x, omega, u1, refs).solve_us)
result = {"mpc_alone": {"median_us": float(np.median(alone)),
                        "p99_us": float(np.percentile(alone, 99))}}
for name, *_ in PATHS:
    us = np.concatenate(out[name + "_us"])
    result[name] = {"flight_s": statistics.median(out[name]),
                    "step_median_us": float(np.median(us)),
                    "step_p99_us": float(np.percentile(us, 99))}
result["peak_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps(result))
"""

_PLAIN = """
import json, statistics, sys, time
from quadmpc.scenarios import builtin, simulate
walls = []
for _ in range(int(sys.argv[1])):
    t0 = time.perf_counter()
    simulate(builtin("circle-disturbed"))
    walls.append(time.perf_counter() - t0)
print(json.dumps({"flight_s": statistics.median(walls)}))
"""


def child(code: str, flights: int, **env) -> dict:
    environ = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", **env}
    out = subprocess.run([sys.executable, "-c", code, str(flights),
                          os.path.dirname(os.path.abspath(__file__))], check=True,
                         capture_output=True, text=True, env=environ).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--processes", type=int, default=5)
    parser.add_argument("--flights", type=int, default=5)
    parser.add_argument("--plain", type=int, default=3,
                        help="plain-Python flights (QUADMPC_JIT=0, ~1 min each); 0: none")
    args = parser.parse_args()
    runs = [child(_CHILD, args.flights) for _ in range(args.processes)]
    print(f"## Issue 13 figures, {args.processes} fresh processes x {args.flights} flights "
          "of each path (100 s disturbed circle, lpv-mpc)\n")
    print("| process | MPC step alone, one compiled call: median / p99 (us) | controller's "
          "timed call (solve_us): default | same, sample | same, blocks (AttitudeMpc.step "
          "with DAQP) | flight (s): default | sample | blocks | sample / default | "
          "blocks / default | peak memory (MiB) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for i, r in enumerate(runs, 1):
        d, s, b, a = r["default"], r["sample"], r["blocks"], r["mpc_alone"]
        print(f"| {i} | {a['median_us']:.1f} / {a['p99_us']:.1f} | "
              + " | ".join(f"{p['step_median_us']:.1f} / {p['step_p99_us']:.1f}"
                           for p in (d, s, b))
              + f" | {d['flight_s']:.4f} | {s['flight_s']:.4f} | {b['flight_s']:.4f} | "
              f"{s['flight_s'] / d['flight_s']:.2f}x | {b['flight_s'] / d['flight_s']:.2f}x | "
              f"{r['peak_mib']:.0f} |")

    def med(path, key):
        return statistics.median(r[path][key] for r in runs)

    def ratio(path):
        return statistics.median(r[path]["flight_s"] / r["default"]["flight_s"] for r in runs)

    plain = child(_PLAIN, args.plain, QUADMPC_JIT="0")["flight_s"] if args.plain else math.nan
    print(f"\nmedians over the processes: MPC step alone {med('mpc_alone', 'median_us'):.1f} us "
          f"(p99 {med('mpc_alone', 'p99_us'):.1f}); the controller's timed call "
          + "; ".join(f"{p} {med(p, 'step_median_us'):.1f} us (p99 {med(p, 'step_p99_us'):.1f})"
                      for p in ("default", "sample", "blocks"))
          + f"; 100 s flight {med('default', 'flight_s'):.4f} s, sample by sample "
          f"{med('sample', 'flight_s'):.4f} s ({ratio('sample'):.2f}x), blocks "
          f"{med('blocks', 'flight_s'):.4f} s ({ratio('blocks'):.2f}x); "
          f"plain Python (QUADMPC_JIT=0, one process, median of {args.plain}): {plain:.2f} s "
          f"({plain / med('default', 'flight_s'):.0f}x the default); peak memory "
          f"{statistics.median(r['peak_mib'] for r in runs):.0f} MiB\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
