"""``quadmpc certify``: a certified bound on the exported QP's iterations over an operating
box, and the step's operations and Cortex-M4 cycles from it (docs/export.md, "Certified
worst case").

At each scheduling point of the box's grid the QP is a parametric QP in theta
(:mod:`quadmpc.export.certify_problem`) and :class:`quadmpc.export.certify_core.Certifier`
partitions the box into the regions of the solver's decisions. The bound is the largest
iteration count over every region of every grid point; it covers the box's theta at the grid's
scheduling points (between them it is sampled, not certified).
"""

from __future__ import annotations

import hashlib
import json
import time

import numpy as np

from quadmpc.export.certify_box import default_box, load_box
from quadmpc.export.certify_core import Certifier
from quadmpc.export.certify_problem import builder
from quadmpc.export.data import controller_data
from quadmpc.export.flops import (CYCLES_PER_FLOP, budget_flops, step_bound,
                                  worst_case_flops)

CLOCK_HZ, RATE_HZ, SHARE = 168e6, 500.0, 0.5
"""The budget the issue sets: a 500 Hz loop on a 168 MHz Cortex-M4F, half its cycles left."""
WITNESSES = 2000
"""Sample points per grid point that spare the certifier an LP for a region holding one."""
MAX_REGIONS = 100_000
"""The certifier stops (no certificate) past this many regions at one grid point."""


def fingerprint(qp_builder, box) -> str:
    """A hash of everything the certified QP depends on (the package's arrays the builder
    reads, the box and its grid): an export checks a certificate is for its QP."""
    digest = hashlib.sha256()
    for a in qp_builder.arguments:
        digest.update(np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes())
    digest.update(json.dumps(box.as_dict(), sort_keys=True).encode())
    return digest.hexdigest()[:16]


def witnesses(lower: np.ndarray, upper: np.ndarray, count: int, seed: int) -> np.ndarray:
    """``count`` uniform points of the box (theta, (count, d)) from ``seed``."""
    return np.random.default_rng(seed).uniform(lower, upper, (count, len(lower)))


def certify_point(pqp, lower, upper, seed: int = 0, max_regions: int = MAX_REGIONS,
                  keep_regions: bool = False, max_iterations: int = 200):
    """Certify the parametric QP ``pqp`` over [lower, upper]; the certifier (its
    ``result``, and ``free``: the parameters not fixed by the box)."""
    free = upper > lower
    half = np.where(free, 0.5 * (upper - lower), 1.0)
    theta = witnesses(lower, upper, WITNESSES, seed)
    points = ((theta - 0.5 * (lower + upper)) / half)[:, free]
    cert = Certifier(pqp, lower, upper, max_iterations=max_iterations,
                     max_regions=max_regions, keep_regions=keep_regions, points=points)
    cert.run()
    return cert


def budget_figures(sizes: dict, bound: int) -> dict:
    """Operations and cycles from a certified bound: in the box every QP stops optimal after
    at most ``bound`` iterations, so a step there costs ``step_bound(bound, optimal)``; the
    cap that lets it (``bound + 1``: the solver's last pass is the scan that stops it) costs
    ``worst_case_flops(cap)`` on any input (with the fallback)."""
    budget = budget_flops(CLOCK_HZ, RATE_HZ, SHARE)
    in_box = step_bound(sizes, bound, True)
    cap = bound + 1
    at_cap = worst_case_flops(sizes, cap)
    return {"in_box_flops": in_box, "in_box_cycles": in_box * CYCLES_PER_FLOP,
            "cap": cap, "cap_flops": at_cap, "cap_cycles": at_cap * CYCLES_PER_FLOP,
            "budget_flops": budget, "budget_cycles": budget * CYCLES_PER_FLOP,
            "fits": at_cap <= budget, "cycles_per_flop": CYCLES_PER_FLOP}


def _certify_at(job: tuple) -> dict:
    """One grid point's certification (a worker's task: picklable in and out)."""
    qp_builder, schedule, lower, upper, seed, max_regions = job
    cert = certify_point(qp_builder.parametric(schedule), lower, upper, seed, max_regions)
    r = cert.result
    worst = 0.5 * (lower + upper)
    if r.worst is not None:   # the centre of a worst region, in theta's units
        worst[cert.free] += 0.5 * (upper - lower)[cert.free] * r.worst
    return {"schedule": schedule.tolist(), "bound": r.bound, "regions": r.leaves,
            "worst_theta": worst.tolist(), "lps": r.lps, "seconds": r.seconds,
            "complete": r.complete, "lp_failure": r.lp_failure, "drops": r.drops,
            "statuses": {str(k): v for k, v in r.statuses.items()}}


def _run_points(jobs: list, processes: int) -> list:
    """The grid points' certifications, in order; over ``processes`` worker processes (the
    points are independent) when more than one."""
    if processes <= 1 or len(jobs) <= 1:
        return [_certify_at(job) for job in jobs]
    import multiprocessing

    # fork where there is one (no re-import in the workers); spawn elsewhere (Windows), the
    # jobs and _certify_at being picklable and importable
    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    with multiprocessing.get_context(method).Pool(min(processes, len(jobs))) as pool:
        return pool.map(_certify_at, jobs, chunksize=1)


def certify(scenario, box_file: str | None = None, seed: int = 0,
            max_regions: int = MAX_REGIONS, processes: int = 1) -> dict:
    """Certify ``scenario``'s exported QP over its box (``box_file`` or the default).

    Parameters
    ----------
    processes : int
        Worker processes over the grid points (1: none).

    Returns
    -------
    dict
        bound (iterations; -1 if not complete), per-point results, regions, LPs, seconds
        (the points' own, summed) and wall-clock seconds, the box, its fingerprint and
        :func:`budget_figures`.
    """
    start = time.perf_counter()
    qp_builder = builder(scenario)
    box = load_box(box_file, qp_builder) if box_file else default_box(qp_builder)
    lower, upper = box.vectors(qp_builder.names)
    points = _run_points([(qp_builder, schedule, lower, upper, seed, max_regions)
                          for schedule in box.points()], processes)
    complete = all(p["complete"] for p in points)
    bound = max(p["bound"] for p in points) if complete else -1
    sizes = controller_data(scenario).flop_sizes
    out = {"scenario": scenario.label, "bound": bound, "complete": complete,
           "regions": sum(p["regions"] for p in points), "lps": sum(p["lps"] for p in points),
           "seconds": sum(p["seconds"] for p in points), "grid_points": len(points),
           "wall_seconds": time.perf_counter() - start, "processes": processes,
           "parameters": qp_builder.names, "box": box.as_dict(),
           "fingerprint": fingerprint(qp_builder, box), "points": points,
           "scenario_cap": qp_builder.max_iterations}
    if complete:
        out.update(budget_figures(sizes, bound))
    return out


def report_lines(out: dict) -> list[str]:
    """What ``quadmpc certify`` prints."""
    n = out["grid_points"]
    regions = out["regions"]
    head = (f"{out['scenario']}: {regions:,} region{'s' if regions != 1 else ''} at {n} "
            f"scheduling point{'s' if n > 1 else ''}, {out['lps']:,} LPs, "
            f"{out['seconds']:.1f} s ({out.get('wall_seconds', out['seconds']):.1f} s wall "
            f"clock)")
    if not out["complete"]:
        failed = sum(bool(p.get("lp_failure")) for p in out["points"])
        limit = sum(not p["complete"] for p in out["points"]) - failed
        return [head, f"not certified: the partition passed its region limit at {limit} "
                f"grid point(s), an LP failed numerically at {failed}"]
    fit = "fits" if out["fits"] else "does not fit"
    return [head,
            f"certified: at most {out['bound']} QP iterations over the box at every grid "
            f"point (every region stops optimal: {'yes' if all_optimal(out) else 'no'})",
            f"in the box a step takes at most {out['in_box_flops']:,} operations, "
            f"{out['in_box_cycles']:,.0f} cycles (estimate, {out['cycles_per_flop']:g} "
            f"cycles/operation)",
            f"QP cap {out['cap']} (the bound and the stopping scan): at most "
            f"{out['cap_flops']:,} operations on any input; {fit} half of a 500 Hz loop at "
            f"168 MHz ({out['budget_flops']:,.0f} operations, {out['budget_cycles']:,.0f} "
            f"cycles)"]


def all_optimal(out: dict) -> bool:
    """Whether every region of every grid point of ``out`` (a certificate) stops optimal."""
    return all(set(p["statuses"]) <= {"1"} for p in out["points"])

