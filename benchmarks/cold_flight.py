"""A cold flight's compile time and a warm 100 s flight, for source trees alternated.

    python benchmarks/cold_flight.py TREE [TREE ...] [--rounds 2] [--controller lpv-mpc]

Each round runs, for every ``TREE`` (a ``src`` folder holding ``quadmpc``) in turn, one fresh
process with an empty numba cache (``NUMBA_CACHE_DIR`` in a new temporary folder): the wall
time of its first flight (the paper's disturbed circle, 1 s, seed 0: numba compiling every
kernel of the compiled flight, then flying), then five 100 s flights of the same scenario
(wall time each) and the median of the last one's ``step_us`` column. Prints a Markdown table
of the medians over the rounds (range in brackets): compare trees measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

CHILD = '''
import json, time, numpy as np
from quadmpc.scenarios import builtin, simulate
s = builtin("circle-disturbed").with_(controller=CONTROLLER)
t0 = time.perf_counter()
first = simulate(s.with_(duration=1.0), seed=0)
cold = time.perf_counter() - t0
walls = []
for _ in range(5):
    t0 = time.perf_counter()
    r = simulate(s.with_(duration=100.0), seed=0)
    walls.append(time.perf_counter() - t0)
print("RESULT " + json.dumps({"status": [first.status, r.status], "cold": cold,
                              "warm": float(np.median(walls)),
                              "step": float(np.median(r.log.step_us))}))
'''


def one(tree: str, controller: str) -> dict:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, PYTHONPATH=tree, NUMBA_CACHE_DIR=cache, OPENBLAS_NUM_THREADS="1")
        out = subprocess.run([sys.executable, "-c", CHILD.replace("CONTROLLER", repr(controller))],
                             env=env, capture_output=True, text=True, check=True).stdout
    return json.loads(out.split("RESULT ", 1)[1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trees", nargs="+")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--controller", default="lpv-mpc")
    args = parser.parse_args(argv)
    runs = {tree: [] for tree in args.trees}
    for _ in range(args.rounds):
        for tree in args.trees:
            result = one(tree, args.controller)
            assert result["status"] == ["ok", "ok"], result
            runs[tree].append(result)
            print(tree, result, flush=True)

    def cell(tree, key, scale=1.0, digits=2):
        values = [r[key] * scale for r in runs[tree]]
        return (f"{statistics.median(values):.{digits}f} "
                f"({min(values):.{digits}f}-{max(values):.{digits}f})")

    print(f"\n{args.controller}, {args.rounds} rounds\n\n| tree | cold first flight (s) | "
          "warm 100 s flight (ms) | step median (us) |\n|---|---|---|---|")
    for tree in args.trees:
        print(f"| {tree} | {cell(tree, 'cold')} | {cell(tree, 'warm', 1e3)} | "
              f"{cell(tree, 'step')} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
