"""The certified QP bound against sampled QPs (docs/export.md, "Certified worst case").

Certifies the exported QP over the box (``quadmpc certify``'s default unless ``--box``) and
solves ``--samples`` QPs drawn uniformly in the box at the grid's scheduling points with the
compiled kernel (``_qp_kernel.solve_qp``, the solver the export ships), then ``--between``
QPs with the scheduling variables drawn uniformly inside the grid's hull (the package's QP
builder at each draw: sampled, not certified). Prints a Markdown table::

    PYTHONPATH=src python benchmarks/certify.py [--samples 1000000] [--between 2000]
        [--centre-only] [--box FILE] [--seed 0]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from quadmpc.controllers.lpv_mpc._qp_kernel import solve_qp
from quadmpc.export.certify import certify_point
from quadmpc.export.certify_box import Box, default_box, load_box
from quadmpc.export.certify_problem import builder
from quadmpc.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def sampled_max(pqp, lower, upper, count: int, rng) -> tuple[int, int]:
    """(largest iteration count, QPs not optimal) over ``count`` uniform draws."""
    worst, failed = 0, 0
    for theta in rng.uniform(lower, upper, (count, len(lower))):
        f, lo, up = pqp.data(theta)
        _, status, iterations, _ = solve_qp(pqp.H, f, pqp.A, lo, up, 200)
        worst, failed = max(worst, iterations), failed + (status != 1)
    return worst, failed


def between(qp_builder, box: Box, lower, upper, count: int, rng) -> int:
    """The largest count with the scheduling variables drawn inside the grid's hull."""
    lo_s = np.array([min(v) for v in box.grid])
    hi_s = np.array([max(v) for v in box.grid])
    worst = 0
    for _ in range(count):
        H, f, lo, up = qp_builder.qp(rng.uniform(lower, upper), rng.uniform(lo_s, hi_s))
        worst = max(worst, solve_qp(H, f, qp_builder.rows, lo, up, 200)[2])
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(ROOT / "examples/crazyflie-export.toml"))
    parser.add_argument("--box", default=None, help="a box file (default: certify's)")
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--between", type=int, default=2000)
    parser.add_argument("--centre-only", action="store_true",
                        help="only the grid point nearest its centre (the smallest run)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    qp_builder = builder(load_scenario(args.scenario))
    box = load_box(args.box, qp_builder) if args.box else default_box(qp_builder)
    lower, upper = box.vectors(qp_builder.names)
    points = box.points()
    if args.centre_only:
        centre = np.array([np.mean(v) for v in box.grid])
        points = [min(points, key=lambda p: float(np.abs(p - centre).sum()))]
        box = Box(box.bounds, tuple((float(v),) for v in points[0]))
    per_point = max(1, -(-args.samples // len(points)))   # at least --samples in all
    rows, totals = [], {"bound": -1, "sampled": 0, "regions": 0, "cert": 0.0, "solve": 0.0}
    for schedule in points:
        pqp = qp_builder.parametric(schedule)
        r = certify_point(pqp, lower, upper, args.seed).result
        start = time.perf_counter()
        worst, failed = sampled_max(pqp, lower, upper, per_point, rng)
        solve = time.perf_counter() - start
        rows.append((schedule, r, worst, failed))
        totals["bound"] = max(totals["bound"], r.bound if r.complete else 10**9)
        totals["sampled"] = max(totals["sampled"], worst)
        totals["regions"] += r.leaves
        totals["cert"] += r.seconds
        totals["solve"] += solve
    print(f"{Path(args.scenario).name}: {len(points)} grid points, {per_point:,} QPs sampled "
          f"at each (seed {args.seed})\n")
    print("| rates (rad/s), net rotor speed | certified bound | regions | certification (s) "
          "| sampled max | QPs not optimal |")
    print("|---|---|---|---|---|---|")
    for schedule, r, worst, failed in rows:
        bound = r.bound if r.complete else "not complete"
        print(f"| {', '.join(f'{v:g}' for v in schedule)} | {bound} | {r.leaves:,} | "
              f"{r.seconds:.1f} | {worst} | {failed} |")
    start = time.perf_counter()
    hull = between(qp_builder, box, lower, upper, args.between, rng) if args.between else -1
    print(f"\nall: certified bound {totals['bound']}, sampled max {totals['sampled']} over "
          f"{per_point * len(points):,} QPs ({totals['solve']:.1f} s to solve them), "
          f"{totals['regions']:,} regions in {totals['cert']:.1f} s; between grid points "
          f"(sampled, not certified): max {hull} over {args.between:,} QPs "
          f"({time.perf_counter() - start:.1f} s)")


if __name__ == "__main__":
    main()
