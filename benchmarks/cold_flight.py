"""A cold flight's compile time and a warm 100 s flight, for source trees alternated.

    python benchmarks/cold_flight.py [TREE ...] [--rounds 2] [--controller lpv-mpc]
                                     [--seconds 100] [--flights 5] [--keep-cache]

Each round runs, for every ``TREE`` (a ``src`` folder holding ``quadmpc``; by default the one
Python imports) in turn, one fresh process with an empty numba cache (``NUMBA_CACHE_DIR`` in a
new temporary folder; ``--keep-cache``: the package's own, for a smoke run): the wall time of
its first flight (the paper's disturbed circle, 1 s, seed 0: numba compiling every kernel of
the compiled flight, then flying), then five 100 s flights of the same scenario (wall time
each) and the median of the last one's ``step_us`` column. Prints a Markdown table of the
medians over the rounds (range in brackets): compare trees measured in the same run.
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
for _ in range(FLIGHTS):
    t0 = time.perf_counter()
    r = simulate(s.with_(duration=SECONDS), seed=0)
    walls.append(time.perf_counter() - t0)
print("RESULT " + json.dumps({"status": [first.status, r.status], "cold": cold,
                              "warm": float(np.median(walls)),
                              "step": float(np.median(r.log.step_us))}))
'''


def one(tree: str, args) -> dict:
    code = CHILD.replace("CONTROLLER", repr(args.controller)).replace(
        "FLIGHTS", str(args.flights)).replace("SECONDS", repr(args.seconds))
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, PYTHONPATH=tree, OPENBLAS_NUM_THREADS="1")
        if not args.keep_cache:
            env["NUMBA_CACHE_DIR"] = cache
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, check=True).stdout
    return json.loads(out.split("RESULT ", 1)[1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trees", nargs="*")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--controller", default="lpv-mpc")
    parser.add_argument("--seconds", type=float, default=100.0)
    parser.add_argument("--flights", type=int, default=5)
    parser.add_argument("--keep-cache", action="store_true")
    args = parser.parse_args(argv)
    if not args.trees:
        import quadmpc

        args.trees = [os.path.dirname(os.path.dirname(quadmpc.__file__))]
    runs = {tree: [] for tree in args.trees}
    for _ in range(args.rounds):
        for tree in args.trees:
            result = one(tree, args)
            assert result["status"] == ["ok", "ok"], result
            runs[tree].append(result)
            print(tree, result, flush=True)

    def cell(tree, key, scale=1.0, digits=2):
        values = [r[key] * scale for r in runs[tree]]
        return (f"{statistics.median(values):.{digits}f} "
                f"({min(values):.{digits}f}-{max(values):.{digits}f})")

    print(f"\n{args.controller}, {args.rounds} rounds\n\n| tree | cold first flight (s) | "
          f"warm {args.seconds:g} s flight (ms) | step median (us) |\n|---|---|---|---|")
    for tree in args.trees:
        print(f"| {tree} | {cell(tree, 'cold')} | {cell(tree, 'warm', 1e3)} | "
              f"{cell(tree, 'step')} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
