"""The certified QP bound against sampled QPs (docs/export.md, "Certified worst case").

Certifies the exported QP over the box (``quadmpc certify``'s default unless ``--box``) and
solves ``--samples`` QPs drawn uniformly in the box at the grid's scheduling points with the
compiled kernel (``_qp_kernel.solve_qp``, the solver the export ships), then ``--between``
QPs with the scheduling variables drawn uniformly inside the grid's hull (the package's QP
builder at each draw: sampled, not certified). With ``--certificate`` it also solves the QP
at the centre of each grid point's worst region (the bound attained?). Prints a Markdown
table::

    PYTHONPATH=src python benchmarks/certify.py [--samples 1000000] [--between 100000]
        [--vertices 0] [--centre-only] [--box FILE] [--seed 0] [--certificate CERT.json]
        [--sil CIRCLE_S TAKEOFF_S]

``--sil`` also flies the firmware-in-the-loop circle and take-off of
``examples/crazyflie-export-fast.toml`` (the same QP), rebuilds each step's QP from the app's
inputs and outputs (:mod:`quadmpc.export.certify_flight`) and reports those in the box.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from quadmpc.controllers.lpv_mpc._qp_kernel import solve_qp
from quadmpc.export.certify import certify_point
from quadmpc.export.certify_box import Box, default_box, load_box
from quadmpc.export.certify_problem import QPBuilder, builder
from quadmpc.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]
COMPILE_ABOVE = 200
"""Scheduling draws above which the QP builder is compiled (a minute's compile) rather than
run as plain Python (1.2 s a draw)."""


class CompiledBuilder(QPBuilder):
    """The package's QP builder compiled (numba): the sampling between grid points builds a
    QP at each draw, 1.2 s in plain Python, milliseconds compiled."""

    def qp(self, theta, schedule, attitude=np.zeros(3)):
        from quadmpc.export import certify_problem as qp_module

        plain = qp_module.plain_qp_data
        qp_module.plain_qp_data = _compiled_qp_data
        try:
            return super().qp(theta, schedule, attitude)
        finally:
            qp_module.plain_qp_data = plain


def _compiled_qp_data(lag: bool):
    from quadmpc.controllers.lpv_mpc._actuator_mpc_kernel import lag_qp_data
    from quadmpc.controllers.lpv_mpc._attitude_mpc_kernel import qp_data

    return lag_qp_data if lag else qp_data


def draws(lower, upper, count: int, rng, vertices: bool = False) -> np.ndarray:
    """``count`` thetas uniform in the box, or (``vertices``) uniform over its corners: the
    certified worst regions lie in corners, where a uniform draw in 13-D rarely goes."""
    if not vertices:
        return rng.uniform(lower, upper, (count, len(lower)))
    return np.where(rng.random((count, len(lower))) < 0.5, lower, upper)


def sampled_max(pqp, lower, upper, count: int, rng, vertices: bool = False) -> tuple[int, int]:
    """(largest iteration count, QPs not optimal) over ``count`` draws (:func:`draws`)."""
    worst, failed = 0, 0
    for theta in draws(lower, upper, count, rng, vertices):
        f, lo, up = pqp.data(theta)
        _, status, iterations, _ = solve_qp(pqp.H, f, pqp.A, lo, up, 200)
        worst, failed = max(worst, iterations), failed + (status != 1)
    return worst, failed


def between(qp_builder, box: Box, lower, upper, count: int, rng,
            per_schedule: int = 10, vertices: bool = False) -> tuple[int, int, int]:
    """(largest count, QPs not optimal, schedules) with the scheduling variables drawn
    uniformly inside the grid's hull: the package's QP builder at each of
    ``count / per_schedule`` draws, ``per_schedule`` thetas at each."""
    lo_s = np.array([min(v) for v in box.grid])
    hi_s = np.array([max(v) for v in box.grid])
    schedules = -(-count // per_schedule)
    worst, failed = 0, 0
    for _ in range(schedules):
        pqp = qp_builder.parametric(rng.uniform(lo_s, hi_s))
        w, f = sampled_max(pqp, lower, upper, per_schedule, rng, vertices)
        worst, failed = max(worst, w), failed + f
    return worst, failed, schedules


def sil_flights(qp_builder, box: Box, bound: int, seconds: tuple) -> list[str]:
    """The firmware-in-the-loop flights of ``examples/crazyflie-export-fast.toml`` (circle,
    take-off: ``seconds``), their QPs rebuilt from the app's inputs and outputs: how many lie
    in the box, their largest count against the bound."""
    import tempfile

    from quadmpc.export.certify_flight import fly_recorded, inside, replay, step_parameters
    from quadmpc.export.commands import export

    fast = load_scenario(ROOT / "examples/crazyflie-export-fast.toml")
    lines = []
    with tempfile.TemporaryDirectory() as tmp:
        export(fast, Path(tmp) / "app", target="crazyflie")
        for start, duration in zip(("reference", "takeoff"), seconds):
            scenario = fast.with_(duration=duration, steady_from=None, start=start)
            t0 = time.perf_counter()
            result, controller = fly_recorded(scenario, Path(tmp) / "app")
            qps = step_parameters(controller.records, scenario)
            counts, moments = replay(qp_builder, qps)
            flew = ~qps["fallback"]
            gap = np.abs(moments[flew] - qps["moments"][flew]).max(initial=0.0)
            same = np.minimum(counts, qp_builder.max_iterations) == qps["app_iterations"]
            ok = inside(box, qp_builder.names, qps)
            top = int(counts[ok].max()) if ok.any() else -1
            lines.append(
                f"SIL {start} {duration:g} s ({result.status}): {len(counts):,} QPs, the "
                f"app's count = the rebuilt QP's on {int(same.sum()):,}, its moments within "
                f"{gap:.2g} N m where it did not fall back; {int(ok.sum()):,} "
                f"inside the box ({int((ok & (qps['yaw_rate'] != 0)).sum()):,} of them with "
                f"the yaw reference ramped, up to "
                f"{np.abs(qps['yaw_rate'][ok]).max(initial=0.0):.3g} rad/s), largest count "
                f"there {top} (bound {bound}); largest "
                f"outside {int(counts[~ok].max(initial=0))} "
                f"({time.perf_counter() - t0:.1f} s)")
    return lines


def corners(qp_builder, box: Box, points: list, lower, upper, count: int, rng) -> str:
    """The line on ``count`` QPs at the box's corners at the grid points and as many
    between them."""
    worst, failed = 0, 0
    start = time.perf_counter()
    each = max(1, -(-count // len(points)))
    for schedule in points:
        w, f = sampled_max(qp_builder.parametric(schedule), lower, upper, each, rng, True)
        worst, failed = max(worst, w), failed + f
    off, off_failed, schedules = between(qp_builder, box, lower, upper, count, rng,
                                         vertices=True)
    return (f"corners of the box: max {worst} over {each * len(points):,} QPs at the grid "
            f"points ({failed} not optimal); between grid points (sampled, not certified): "
            f"max {off} over {count:,} QPs at {schedules:,} scheduling points ({off_failed} "
            f"not optimal) ({time.perf_counter() - start:.1f} s)")


def attained(qp_builder, certified: dict, lower, upper) -> str:
    """The line on the certificate's worst regions: at how many grid points the compiled
    solver at the centre of the worst region takes exactly the point's bound, and how many
    free parameters of those centres lie within 10 % of the half-range of a bound (u at
    least 0.9 in magnitude, u the box scaled to [-1, 1]) at the points with the two
    largest bounds."""
    free = upper > lower
    hits, near, top = 0, [], max(r.bound for r in certified.values())
    for schedule, r in certified.items():
        pqp = qp_builder.parametric(np.array(schedule, float))
        f, lo, up = pqp.data(r.worst_theta)
        iterations = solve_qp(pqp.H, f, pqp.A, lo, up, 200)[2]
        hits += iterations == r.bound
        if r.bound >= top - 1:
            u = (r.worst_theta - 0.5 * (lower + upper))[free] / (0.5 * (upper - lower))[free]
            near.append(int((np.abs(u) >= 0.9).sum()))
    return (f"worst regions' centres: the compiled solver takes the point's bound at {hits} "
            f"of {len(certified)} grid points; at the {len(near)} points with a bound of "
            f"{top - 1} or {top}, {min(near)} to {max(near)} of the {int(free.sum())} free "
            f"parameters lie within 10 % of the half-range of a bound")


def _from_certificate(path: str, scenario, box: Box) -> dict:
    """{schedule: the point's result} of a certificate for ``scenario``'s QP and ``box``
    (checked as the export checks it: complete, every region optimal, the fingerprint)."""
    import json
    from types import SimpleNamespace

    from quadmpc.export.certify_export import read_certificate
    from quadmpc.export.data import controller_data
    from quadmpc.validation import ConfigError

    try:
        checked = read_certificate(path, scenario, controller_data(scenario).flop_sizes)
    except ConfigError as error:
        raise SystemExit(str(error)) from None
    if checked["box"] != json.loads(json.dumps(box.as_dict())):
        raise SystemExit(f"{path} certifies another box")
    cert = json.loads(Path(path).read_text(encoding="utf-8"))
    return {tuple(p["schedule"]): SimpleNamespace(bound=p["bound"], leaves=p["regions"],
                                                  seconds=p["seconds"], complete=p["complete"],
                                                  worst_theta=np.array(p["worst_theta"]))
            for p in cert["points"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(ROOT / "examples/crazyflie-export.toml"))
    parser.add_argument("--box", default=None, help="a box file (default: certify's)")
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--between", type=int, default=100_000)
    parser.add_argument("--vertices", type=int, default=0,
                        help="also draw this many QPs at the box's corners at the grid points, "
                             "and as many between them")
    parser.add_argument("--sil", type=float, nargs=2, default=None, metavar=("CIRCLE", "TAKEOFF"),
                        help="also fly the firmware-in-the-loop circle and take-off this long (s)")
    parser.add_argument("--certificate", default=None, help="take the bounds per grid point "
                        "from this 'quadmpc certify --json' output instead of certifying")
    parser.add_argument("--centre-only", action="store_true",
                        help="only the grid point nearest its centre (the smallest run)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    scenario = load_scenario(args.scenario)
    qp_builder = builder(scenario)
    if (args.between + args.vertices) // 10 > COMPILE_ABOVE or args.sil:
        qp_builder = CompiledBuilder(qp_builder.arguments, qp_builder.max_iterations)
    box = load_box(args.box, qp_builder) if args.box else default_box(qp_builder)
    lower, upper = box.vectors(qp_builder.names)
    points = box.points()
    if args.centre_only:
        centre = np.array([np.mean(v) for v in box.grid])
        points = [min(points, key=lambda p: float(np.abs(p - centre).sum()))]
        box = Box(box.bounds, tuple((float(v),) for v in points[0]))
    certified = _from_certificate(args.certificate, scenario, box) if args.certificate else {}
    per_point = max(1, -(-args.samples // len(points)))   # at least --samples in all
    rows, totals = [], {"bound": -1, "sampled": 0, "regions": 0, "cert": 0.0, "solve": 0.0}
    for schedule in points:
        pqp = qp_builder.parametric(schedule)
        r = certified.get(tuple(schedule.tolist())) or certify_point(pqp, lower, upper,
                                                                     args.seed).result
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
    hull, failed, schedules = (between(qp_builder, box, lower, upper, args.between, rng)
                               if args.between else (-1, 0, 0))
    print(f"\nall: certified bound {totals['bound']}, sampled max {totals['sampled']} over "
          f"{per_point * len(points):,} QPs ({totals['solve']:.1f} s to solve them), "
          f"{totals['regions']:,} regions in {totals['cert']:.1f} s; between grid points "
          f"(sampled, not certified): max {hull} over {args.between:,} QPs at {schedules:,} "
          f"scheduling points, {failed} not optimal ({time.perf_counter() - start:.1f} s)")
    if certified:
        print(attained(qp_builder, certified, lower, upper))
    if args.vertices:
        print(corners(qp_builder, box, points, lower, upper, args.vertices, rng))
    if args.sil:
        print("\n".join(sil_flights(qp_builder, box, totals["bound"], tuple(args.sil))))


if __name__ == "__main__":
    main()
