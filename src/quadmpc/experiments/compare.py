"""``quadmpc compare``: every controller on the same scenarios and disturbance draws.

Each (scenario, controller, seed) flight uses the same seed for every
controller, so all of them meet the same random disturbance sequence (see
``docs/decisions.md`` on the SNR rule). Results: ``compare.json`` (every flight),
``compare.csv`` (one row per flight), ``compare.md`` (mean and std over seeds
beside the paper's quoted Table 3) and overlay figures per scenario.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ..outputs import files as report
from ..simulation.metrics import flat_metrics
from .execution import fly_all
from ..outputs.folders import safe_stem
from ..scenarios import Scenario

DEFAULT_CONTROLLERS = ("lpv-mpc", "lpv-mpc-of", "lqr", "lqr-i", "se3")

_CSV_FIELDS = ("scenario", "plant", "estimator", "controller", "seed", "status",
               "rmse_x", "rmse_y", "rmse_z", "rmse_yaw_deg",
               "steady_x", "steady_y", "steady_z", "steady_yaw_deg",
               "max_position_error", "rotor_margin_rpm", "saturation_time_s",
               "step_us_median", "step_us_p99", "qp_fallbacks", "est_position",
               "est_attitude_deg", "est_nees_mean")


def flight_row(scenario: Scenario, controller: str, seed: int, result) -> dict:
    """One flight's comparison metrics, flat (the :data:`_CSV_FIELDS`)."""
    flat = flat_metrics(result.metrics(scenario.steady_start))
    row = {"scenario": scenario.label, "plant": scenario.plant.kind,
           "estimator": scenario.estimator.kind, "controller": controller, "seed": seed}
    return {**row, **{k: flat[k] for k in _CSV_FIELDS if k not in row}}


def run_comparison(scenarios: list[Scenario], controllers=DEFAULT_CONTROLLERS,
                   seeds=(0,), workers: int = 2):
    """Fly every scenario with every controller and seed, over ``workers`` processes.

    Returns
    -------
    rows : list of dict
        One per flight, in grid order.
    results : dict
        (scenario label, controller, seed) -> FlightResult.
    """
    grid = [(s, c, seed) for s in scenarios for c in controllers for seed in seeds]
    flown = fly_all([(s.with_(controller=c), seed) for s, c, seed in grid], workers)
    results = {(s.label, c, seed): result for (s, c, seed), result in zip(grid, flown)}
    rows = [flight_row(s, c, seed, results[(s.label, c, seed)]) for s, c, seed in grid]
    return rows, results


def aggregate(rows: list[dict]) -> list[dict]:
    """Mean and standard deviation over seeds per (scenario, controller)."""
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault((row["scenario"], row["plant"], row["controller"]), []).append(row)
    out = []
    for (scenario, plant, controller), members in groups.items():
        entry = {"scenario": scenario, "plant": plant, "controller": controller,
                 "n": len(members),
                 "failed": sum(m["status"] != "ok" for m in members)}
        for key in ("rmse_x", "rmse_y", "rmse_z", "rmse_yaw_deg", "steady_x", "steady_y",
                    "steady_z", "max_position_error", "saturation_time_s", "step_us_median",
                    "qp_fallbacks"):
            values = np.array([m[key] for m in members], float)
            entry[key] = float(np.mean(values))
            entry[key + "_std"] = float(np.std(values)) if len(values) > 1 else 0.0
        out.append(entry)
    return out


def _cell(entry: dict, key: str) -> str:
    value, std = entry[key], entry[key + "_std"]
    if math.isnan(value):
        return "n/a"
    return f"{value:.4f}" if entry["n"] == 1 else f"{value:.4f} ± {std:.4f}"


def comparison_markdown(summary: list[dict], seeds) -> str:
    """Our measured Table 3 for every controller, beside the paper's quoted rows."""
    lines = ["# Controller comparison (measured) and the paper's Table 3 (quoted)", "",
             f"Seeds: {list(seeds)}; values are the mean (± std over seeds when more than one). "
             "RMSE over the whole flight; 'steady' is t >= 20 s. Step time is the median wall "
             "time of one controller call (us).", "",
             "| scenario | plant | controller | x (m) | y (m) | z (m) | yaw (deg) | steady x "
             "| steady y | steady z | max err (m) | sat. (s) | step (us) | failed |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for label, x, y, z, yaw in report.PAPER_TABLE3:
        lines.append(f"| (not stated) | (paper's) | {label} | {x} | {y} | {z} | {yaw} "
                     f"| | | | | | | |")
    for e in summary:
        cells = [_cell(e, k) for k in ("rmse_x", "rmse_y", "rmse_z", "rmse_yaw_deg",
                                       "steady_x", "steady_y", "steady_z",
                                       "max_position_error", "saturation_time_s")]
        lines.append(f"| {e['scenario']} | {e['plant']} | {e['controller']} [measured] | "
                     + " | ".join(cells)
                     + f" | {e['step_us_median']:.0f} | {e['failed']}/{e['n']} |")
    return "\n".join(lines) + "\n"


def write_comparison(out: Path, rows: list[dict], results: dict, seeds,
                     scenarios=()) -> list[Path]:
    """Write compare.json / .csv / .md, per-scenario overlay figures, the first seed's
    flight logs (``flights/``, for ``quadmpc animate --compare`` and the report) and, with
    ``scenarios``, every controller's stability margins on the first one (``margins/``)
    into ``out``, in this process; returns the tables' and figures' paths."""
    from ..outputs import plots  # matplotlib: not for a caller that only writes tables

    scenarios_by_label = {s.label: s for s in scenarios}
    paths = write_tables(out, rows, seeds)
    first_seed = list(seeds)[0]
    (out / "figures").mkdir(parents=True, exist_ok=True)
    for scenario in dict.fromkeys(r["scenario"] for r in rows):
        flights = {c: res for (s, c, seed), res in results.items()
                   if s == scenario and seed == first_seed}
        paths += plots.render_batch(figure_jobs(flights, scenario, out / "figures"))
    if scenarios:  # the report's margins table: every controller on the first
        from .margins import margins_job  # scipy.optimize: only when margins are asked

        for controller in dict.fromkeys(r["controller"] for r in rows):
            margins_job((out, scenarios[0].with_(controller=controller)))
    for (label, controller, seed), result in results.items():  # logs for animate / report
        if seed == first_seed and label in scenarios_by_label:
            report.write_flight(out, scenarios_by_label[label].with_(controller=controller),
                                result, seed)
    return paths


def write_tables(out: Path, rows: list[dict], seeds) -> list[Path]:
    """Write compare.json, compare.csv and compare.md of ``rows`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    summary = aggregate(rows)
    paths = [report.write_json(out / "compare.json", {"seeds": list(seeds), "flights": rows,
                                                      "summary": summary})]
    with (out / "compare.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=_CSV_FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    paths.append(out / "compare.csv")
    (out / "compare.md").write_text(comparison_markdown(summary, seeds))
    return paths + [out / "compare.md"]


def figure_jobs(flights: dict, scenario: str, fig_dir: Path) -> list[tuple]:
    """The :func:`~quadmpc.outputs.plots.render` jobs of one scenario's overlay figures,
    ``{controller: FlightResult}`` flown on it, as ``fig_dir/compare_{scenario}_{name}.png``
    (``fig_dir`` must exist)."""
    names = ["path3d", "error"]
    if any(not np.isnan(r.log.disturbance_estimate).all() for r in flights.values()):
        names.append("disturbance")  # estimates against what was applied
    if any(not np.isnan(r.log.estimate).all() for r in flights.values()):
        names.append("estimation")  # the state estimate against the truth
    return [(name, flights, scenario, fig_dir / f"compare_{safe_stem(scenario)}_{name}.png")
            for name in names]
