"""The Crazyflie's real-vehicle sweep for ``lpv-mpc-of`` alone, split into its start and
steady windows, with ``[offset_free]`` overrides (docs/controllers.md, "The Crazyflie's
paper-speed campaigns, bisected").

    python benchmarks/agile_sweep.py [--campaign FILE] [--seeds 10] [--split 5]
                                     [--duration S] [--cells N] [--workers 2]
                                     [KEY=VALUE ...]

Flies the ``lpv-mpc-of`` flights of the campaign (default
``examples/real-vehicle-crazyflie.toml``: 4 fault cells x 10 seeds, the flights ``quadmpc
sweep`` flies) with the overrides (numbers or true/false, tuples as ``a:b:c``, as
``agile_grid.py``'s) and prints a Markdown table: over all flights the median of the 3-D
position RMSE of the whole flight (the sweep's figure), of its first ``--split`` s and of the
rest, and per fault cell the means. ``--duration`` shortens every flight (s) and ``--cells``
flies only the first N fault cells (the smallest run). A bad override exits 2 with one line.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from quadmpc.experiments.campaign import load_campaign
from quadmpc.experiments.execution import fly_all
from quadmpc.simulation.metrics import tracking_rmse

sys.path.insert(0, str(Path(__file__).resolve().parent))
from agile_grid import offset_free_overrides  # noqa: E402
from quadmpc.cli_arguments import positive_float, whole_number  # noqa: E402

CAMPAIGN = Path(__file__).resolve().parents[1] / "examples" / "real-vehicle-crazyflie.toml"


def windows(log, split: float) -> tuple[float, float, float]:
    """3-D position RMSE (m) of the whole flight, of t < ``split`` and of t >= ``split``
    (:func:`tracking_rmse` over each window)."""
    def rmse3(start, end=math.inf):
        axes = tracking_rmse(log, start, end)
        return math.sqrt(axes["x"] ** 2 + axes["y"] ** 2 + axes["z"] ** 2)

    return rmse3(0.0), rmse3(0.0, split), rmse3(split)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", default=str(CAMPAIGN))
    ap.add_argument("--seeds", type=whole_number(1), default=10)
    ap.add_argument("--split", type=float, default=5.0)
    ap.add_argument("--duration", type=positive_float, default=None)
    ap.add_argument("--cells", type=whole_number(1), default=None)
    ap.add_argument("--workers", type=whole_number(1), default=2)
    ap.add_argument("overrides", nargs="*", metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    overrides = offset_free_overrides(args.overrides)
    jobs = [j for j in load_campaign(args.campaign).jobs
            if j.controller == "lpv-mpc-of" and j.seed < args.seeds]
    faults = list(dict.fromkeys(j.fault for j in jobs))[:args.cells]
    jobs = [j for j in jobs if j.fault in faults]
    flights = [(j.scenario.with_(offset_free=replace(j.scenario.offset_free, **overrides),
                                 duration=(j.scenario.duration if args.duration is None
                                           else args.duration)), j.seed)
               for j in jobs]
    cells: dict[str, list] = {}
    for job, result in zip(jobs, fly_all(flights, args.workers)):
        cells.setdefault(job.fault, []).append(
            windows(result.log, args.split) if result.status == "ok" else (math.nan,) * 3)
    every = np.array([row for rows in cells.values() for row in rows])
    failed = int(np.sum(np.isnan(every[:, 0])))
    print(f"`lpv-mpc-of`, overrides: {overrides or 'none'}; 3-D position RMSE (m), whole "
          f"flight, t < {args.split:g} s, t >= {args.split:g} s\n")
    print("| flights | failed | statistic | whole | start | steady |")
    print("|---|---|---|---|---|---|")
    median = np.nanmedian(every, axis=0)
    print(f"| all {len(jobs)} | {failed} | median | " + " | ".join(f"{v:.4f}" for v in median)
          + " |")
    for fault, rows in cells.items():
        rows = np.array(rows)
        mean = np.nanmean(rows, axis=0)
        print(f"| {fault} ({len(rows)}) | {int(np.sum(np.isnan(rows[:, 0])))} | mean | "
              + " | ".join(f"{v:.4f}" for v in mean) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
