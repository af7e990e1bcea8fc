"""``quadmpc compare``: every controller on the same scenarios and disturbance draws.

Each (scenario, controller, seed) flight uses the same seed for every
controller, so all of them meet the same random disturbance sequence (see
``docs/decisions.md`` on the SNR rule). Results: ``compare.json`` (every flight),
``compare.csv`` (one row per flight), ``compare.md`` (mean and std over the seeds that
flew, the count beside them, the paper's quoted Table 3 beside the paper's scenarios, and
every flight that did not fly with its reason) and overlay figures per scenario.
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
from ..controllers.registry import controllers_in
from ..scenarios import Scenario

DEFAULT_CONTROLLERS = controllers_in("compare")
"""The controllers a comparison flies by default: the registry's ``compare`` list."""

_CSV_FIELDS = ("scenario", "plant", "estimator", "controller", "seed", "status", "reason",
               "failed_at", "steady_from",
               "rmse_x", "rmse_y", "rmse_z", "rmse_yaw_deg",
               "steady_x", "steady_y", "steady_z", "steady_yaw_deg",
               "max_position_error", "rotor_margin_rpm", "saturation_time_s",
               "step_us_median", "step_us_p99", "qp_fallbacks", "est_position",
               "est_attitude_deg", "est_nees_mean")
_MEANS = ("rmse_x", "rmse_y", "rmse_z", "rmse_yaw_deg", "steady_x", "steady_y", "steady_z",
          "max_position_error", "saturation_time_s", "step_us_median", "qp_fallbacks")
"""The columns :func:`aggregate` averages over the flights that flew."""


def is_paper_scenario(scenario: Scenario) -> bool:
    """Whether ``scenario`` is one of the paper's four as built in (any controller): the only
    ones the paper's quoted Table 3 rows may stand beside."""
    from ..scenarios import BUILTINS, PAPER_SCENARIOS

    own = BUILTINS.get(scenario.label) if scenario.label in PAPER_SCENARIOS else None
    return own is not None and scenario.with_(controller=own.controller) == own


def seeds_of(seeds, label: str) -> tuple[int, ...]:
    """The seeds scenario ``label`` flies: ``seeds`` is one sequence for every scenario or
    a dict ``{label: sequence}``."""
    return tuple(seeds[label] if isinstance(seeds, dict) else seeds)


def flight_row(scenario: Scenario, controller: str, seed: int, result) -> dict:
    """One flight's comparison metrics, flat (the :data:`_CSV_FIELDS`)."""
    flat = flat_metrics(result.metrics(scenario.steady_start))
    row = {"scenario": scenario.label, "plant": scenario.plant.kind,
           "estimator": scenario.estimator.kind, "controller": controller, "seed": seed,
           "steady_from": scenario.steady_start}
    return {**row, **{k: flat[k] for k in _CSV_FIELDS if k not in row}}


def run_comparison(scenarios: list[Scenario], controllers=None,
                   seeds=(0,), workers: int = 2):
    """Fly every scenario with every controller and seed, over ``workers`` processes.

    ``controllers`` None: the registry's ``compare`` list, read now (so an entry registered
    after the import counts).

    ``seeds`` is one sequence for every scenario, or ``{scenario label: sequence}``.

    Returns
    -------
    rows : list of dict
        One per flight, in grid order.
    results : dict
        (scenario label, controller, seed) -> FlightResult.
    """
    controllers = controllers_in("compare") if controllers is None else controllers
    grid = [(s, c, seed) for s in scenarios for c in controllers
            for seed in seeds_of(seeds, s.label)]
    flown = fly_all([(s.with_(controller=c), seed) for s, c, seed in grid], workers)
    results = {(s.label, c, seed): result for (s, c, seed), result in zip(grid, flown)}
    rows = [flight_row(s, c, seed, results[(s.label, c, seed)]) for s, c, seed in grid]
    return rows, results


def _failure(row: dict) -> dict:
    failed_at = row.get("failed_at")
    return {"seed": row["seed"], "status": row["status"], "reason": row.get("reason") or "",
            "failed_at": None if failed_at is None or math.isnan(failed_at) else failed_at}


def aggregate(rows: list[dict]) -> list[dict]:
    """Per (scenario, controller): how many flights, how many flew (status ``"ok"``), every
    other flight with its status, reason and time, and the mean and standard deviation of
    each metric over the flights that flew (NaN when none did).

    Any status but ``"ok"`` counts as a failure, whatever its name.
    """
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault((row["scenario"], row["plant"], row["controller"]), []).append(row)
    out = []
    for (scenario, plant, controller), members in groups.items():
        flew = [m for m in members if m["status"] == "ok"]
        entry = {"scenario": scenario, "plant": plant, "controller": controller,
                 "n": len(members), "flown": len(flew), "failed": len(members) - len(flew),
                 "failures": [_failure(m) for m in members if m["status"] != "ok"],
                 "steady_from": members[0].get("steady_from")}
        for key in _MEANS:
            values = np.array([m[key] for m in flew], float)
            entry[key] = float(np.mean(values)) if values.size else math.nan
            entry[key + "_std"] = float(np.std(values)) if values.size else math.nan
        out.append(entry)
    return out


def _cell(entry: dict, key: str, fmt: str = ".4f") -> str:
    value, std = entry[key], entry[key + "_std"]
    if value is None or math.isnan(value):
        return "n/a"
    return f"{value:{fmt}}" if entry["flown"] == 1 else f"{value:{fmt}} ± {std:{fmt}}"


def steady_note(summary: list[dict]) -> str:
    """The steady window as each scenario computed it, in words."""
    starts = {e["scenario"]: e.get("steady_from") for e in summary}
    known = {v for v in starts.values() if v is not None}
    if len(known) == 1:
        return f"'steady' is t >= {known.pop():g} s"
    return "'steady' is t >= " + ", ".join(f"{v:g} s on {k}" for k, v in starts.items()
                                           if v is not None)


def failure_lines(summary: list[dict]) -> list[str]:
    """One Markdown bullet per flight that did not fly: where, which seed, why and when."""
    lines = []
    for e in summary:
        for f in e["failures"]:
            when = "" if f["failed_at"] is None else f" at t = {f['failed_at']:.2f} s"
            lines.append(f"- {e['scenario']} / {e['controller']} / seed {f['seed']}: "
                         f"{f['status']}{when}: {f['reason'] or 'no reason given'}")
    return lines


def comparison_markdown(summary: list[dict], seeds, paper: bool = True) -> str:
    """Our measured Table 3 for every controller (means over the flights that flew, their
    count beside them), the paper's quoted rows when ``paper`` (only beside the paper's
    scenarios), then every flight that did not fly with its reason."""
    title = "# Controller comparison (measured)" + (
        " and the paper's Table 3 (quoted)" if paper else "")
    seed_text = (list(seeds) if not isinstance(seeds, dict)
                 else "; ".join(f"{k}: {list(v)}" for k, v in seeds.items()))
    lines = [title, "",
             f"Seeds: {seed_text}; values are the mean over the flights that flew ('flew': "
             "how many of all), ± std when more than one flew. RMSE over the whole flight; "
             f"{steady_note(summary)}. Step time is the median wall time of one controller "
             "call (us).", "",
             "| scenario | plant | controller | x (m) | y (m) | z (m) | yaw (deg) | steady x "
             "| steady y | steady z | max err (m) | sat. (s) | step (us) | flew |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    if paper:
        for label, x, y, z, yaw in report.PAPER_TABLE3:
            lines.append(f"| (not stated) | (paper's) | {label} | {x} | {y} | {z} | {yaw} "
                         f"| | | | | | | |")
    for e in summary:
        cells = [_cell(e, k) for k in ("rmse_x", "rmse_y", "rmse_z", "rmse_yaw_deg",
                                       "steady_x", "steady_y", "steady_z",
                                       "max_position_error", "saturation_time_s")]
        lines.append(f"| {e['scenario']} | {e['plant']} | {e['controller']} [measured] | "
                     + " | ".join(cells) + f" | {_cell(e, 'step_us_median', '.0f')}"
                     + f" | {e['flown']}/{e['n']} |")
    failures = failure_lines(summary)
    if failures:
        lines += ["", "## Flights that did not fly", "", *failures]
    return "\n".join(lines) + "\n"


def write_comparison(out: Path, rows: list[dict], results: dict, seeds,
                     scenarios=(), margins: bool = True) -> list[Path]:
    """Write compare.json / .csv / .md, per-scenario overlay figures, the first seed's
    flight logs (``flights/``, for ``quadmpc animate --compare`` and the report) and, with
    ``scenarios``, every controller's stability margins on the first one (``margins/``)
    into ``out``, in this process; returns the tables' and figures' paths.

    The figures and flight logs are of one seed per scenario, :func:`overlay_seed`.
    ``seeds`` is as :func:`run_comparison` took it; ``margins=False`` leaves the margins
    out (they fly pulse experiments of their own). The paper's quoted Table 3 rows are
    written only when every scenario is one of the paper's (:func:`is_paper_scenario`).
    """
    from ..outputs import plots  # matplotlib: not for a caller that only writes tables

    scenarios_by_label = {s.label: s for s in scenarios}
    paper = bool(scenarios) and all(is_paper_scenario(s) for s in scenarios)
    paths = write_tables(out, rows, seeds, paper=paper)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    shown = {label: overlay_seed(results, label, seeds_of(seeds, label))
             for label in dict.fromkeys(r["scenario"] for r in rows)}
    for scenario, first_seed in shown.items():
        flights = {c: res for (s, c, seed), res in results.items()
                   if s == scenario and seed == first_seed}
        paths += plots.render_batch(figure_jobs(flights, scenario, out / "figures"))
    if scenarios and margins:  # the report's margins table: every controller on the first
        from .margins import margins_job  # scipy.optimize: only when margins are asked

        for controller in dict.fromkeys(r["controller"] for r in rows):
            margins_job((out, scenarios[0].with_(controller=controller)))
    for (label, controller, seed), result in results.items():  # logs for animate / report
        if label in scenarios_by_label and seed == shown.get(label):
            report.write_flight(out, scenarios_by_label[label].with_(controller=controller),
                                result, seed)
    return paths


def overlay_seed(results: dict, scenario: str, seeds) -> int:
    """The seed whose flights a scenario's overlay figures and logs show: the first one
    every controller flew (status "ok"), else the first seed."""
    by_seed: dict[int, list[bool]] = {}
    for (label, _, seed), result in results.items():
        if label == scenario:
            by_seed.setdefault(seed, []).append(result.status == "ok")
    return next((s for s in seeds if by_seed.get(s) and all(by_seed[s])), seeds[0])


def _seeds_json(seeds):
    if isinstance(seeds, dict):
        lists = {k: list(v) for k, v in seeds.items()}
        same = {tuple(v) for v in lists.values()}
        return list(same.pop()) if len(same) == 1 else lists
    return list(seeds)


def write_tables(out: Path, rows: list[dict], seeds, paper: bool = True) -> list[Path]:
    """Write compare.json, compare.csv and compare.md of ``rows`` into ``out`` (the paper's
    quoted rows in compare.md when ``paper``)."""
    out.mkdir(parents=True, exist_ok=True)
    summary = aggregate(rows)
    seeds = _seeds_json(seeds)
    paths = [report.write_json(out / "compare.json", {"seeds": seeds, "flights": rows,
                                                      "summary": summary, "paper": paper})]
    with (out / "compare.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=_CSV_FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    paths.append(out / "compare.csv")
    (out / "compare.md").write_text(comparison_markdown(summary, seeds, paper))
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
