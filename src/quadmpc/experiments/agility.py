"""The agility envelope of each tracker: the scenario's path flown faster and faster.

Each tracker flies the scenario's path at every lap frequency of a grid (slowest first), started
on the path in motion (``start = "on-path"``: what flatness gives at t = 0), until a flight
fails, is lost, or its largest per-axis position RMSE after the settling time exceeds the
threshold. Its envelope is the fastest cell flown within the threshold: the reference's peak
speed (m/s) and peak acceleration (g) there. ``quadmpc agility`` writes ``agility.json``,
``agility.md`` and ``figures/agility.png`` (RMSE against peak acceleration, one line per
tracker), which ``report.html`` shows.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields, replace
from pathlib import Path


from ..scenarios import Scenario, check_flight_size, simulate
from ..simulation.metrics import flight_metrics
from ..validation import ConfigError, bounded, validate

AXES = ("x", "y", "z")


@dataclass(frozen=True)
class AgilitySettings:
    """What ``quadmpc agility`` flies.

    Attributes
    ----------
    frequencies : tuple of float
        Lap frequencies (Hz) of the grid, flown in increasing order. The default brackets the
        issue's 0.1 / 0.2 / 0.3 Hz cells with the half-steps between them.
    threshold : float
        Largest per-axis position RMSE (m) after ``settle`` that counts as tracking.
    duration : float
        Length of each flight (s).
    settle : float
        Start (s) of the RMSE window.
    every_cell : bool
        Fly every frequency of the grid, also past the first cell outside the threshold (for
        a full table; the envelope is the same).
    """

    frequencies: tuple[float, ...] = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4)
    threshold: float = bounded(0.05, gt=0.0, le=100.0)
    duration: float = bounded(30.0, gt=0.0, le=3600.0)
    settle: float = bounded(5.0, ge=0.0, le=3600.0)
    every_cell: bool = False

    def __post_init__(self) -> None:
        validate(self, "agility")
        grid = tuple(float(f) for f in self.frequencies)
        if not grid or any(not math.isfinite(f) or f <= 0.0 for f in grid):
            raise ConfigError("--frequencies: name one or more positive lap frequencies (Hz)")
        if len(set(grid)) < len(grid):
            raise ConfigError("--frequencies: a frequency is named more than once")
        if self.settle >= self.duration:
            raise ConfigError(f"agility: the settling time {self.settle:g} s leaves nothing of a "
                              f"{self.duration:g} s flight")
        object.__setattr__(self, "frequencies", tuple(sorted(grid)))


def cell_scenario(scenario: Scenario, frequency: float, settings: AgilitySettings) -> Scenario:
    """``scenario`` with its path at ``frequency`` (Hz), started on it, for one cell."""
    trajectory = scenario.trajectory
    if "frequency" not in {f.name for f in fields(trajectory)}:
        raise ConfigError(f"scenario: its path ({type(trajectory).__name__.lower()}) has no lap "
                          f"frequency to speed up; agility flies circle, helix or lemniscate")
    try:
        trajectory = replace(trajectory, frequency=frequency)
    except ConfigError as exc:
        raise ConfigError(f"--frequencies: {exc}") from None
    return scenario.with_(trajectory=trajectory, start="on-path", duration=settings.duration,
                          steady_from=settings.settle)


def check(scenario: Scenario, controllers, settings: AgilitySettings) -> None:
    """Refuse, before anything flies or is written, a grid some cell of could not fly."""
    for controller in controllers:
        for f in settings.frequencies:
            check_flight_size(cell_scenario(scenario, f, settings).with_(controller=controller))


def path_demand(scenario: Scenario) -> tuple[float, float]:
    """Peak speed (m/s) and peak acceleration (g) of ``scenario``'s reference over its flight,
    as ``quadmpc check`` finds them (:func:`quadmpc.experiments.feasibility.check`)."""
    from .feasibility import check as check_path

    return demand_of(check_path(scenario))


def demand_of(found) -> tuple[float, float]:
    """Peak speed (m/s) and peak acceleration (g) of a path's feasibility check."""
    return found.demand("peak_speed").peak, found.demand("peak_acceleration_g").peak


def path_checks(scenario: Scenario, settings: AgilitySettings) -> dict:
    """The feasibility check of every cell's path, by frequency (Hz): once per cell, for
    its demands and its warning, whichever tracker flies it (the path does not depend on
    the tracker)."""
    from .feasibility import check as check_path

    return {f: check_path(cell_scenario(scenario, f, settings)) for f in settings.frequencies}


def fly_cell(scenario: Scenario, controller: str, frequency: float,
             settings: AgilitySettings, found=None) -> dict:
    """One cell: the flight's status, its RMSE per axis after the settling time (m; None
    when it did not fly), and the reference's peak speed and acceleration (from ``found``,
    the path's feasibility check, when the caller has it)."""
    cell = cell_scenario(scenario, frequency, settings).with_(controller=controller)
    result = simulate(cell)
    metrics = flight_metrics(result, settings.settle)
    speed, acceleration = path_demand(cell) if found is None else demand_of(found)
    rmse = {a: (None if math.isnan(metrics["rmse_steady"][a]) else metrics["rmse_steady"][a])
            for a in AXES}
    return {"frequency": frequency, "peak_speed": speed, "peak_acceleration_g": acceleration,
            "status": result.status, "reason": result.reason, "rmse": rmse}


def within(cell: dict, threshold: float) -> bool:
    """Whether ``cell`` flew and tracked within ``threshold`` (m) on every axis."""
    return cell["status"] == "ok" and max(cell["rmse"].values()) <= threshold


def envelope(scenario: Scenario, controller: str, settings: AgilitySettings,
             on_cell=None, checks: dict | None = None) -> dict:
    """Fly ``controller``'s cells, slowest first, up to the first one outside the threshold:
    ``max_speed`` and ``max_acceleration_g`` of the last cell within it (None if none was),
    and every cell flown; ``checks``: :func:`path_checks` when the caller has them."""
    cells, best, inside = [], None, True
    checks = path_checks(scenario, settings) if checks is None else checks
    for f in settings.frequencies:
        cell = fly_cell(scenario, controller, f, settings, checks[f])
        cells.append(cell)
        if on_cell is not None:
            on_cell(controller, cell)
        inside = inside and within(cell, settings.threshold)
        if inside:
            best = cell
        elif not settings.every_cell:
            break
    return {"max_speed": None if best is None else best["peak_speed"],
            "max_acceleration_g": None if best is None else best["peak_acceleration_g"],
            "cells": cells}


def agility(scenario: Scenario, controllers, settings: AgilitySettings, progress=None,
            name: str | None = None, checks: dict | None = None) -> dict:
    """The agility envelope of every tracker of ``controllers`` on ``scenario``'s path, named
    ``name`` (its label by default); ``progress`` is called after each cell with the
    controller and the cell; ``checks``: :func:`path_checks` when the caller has them
    (each path is checked once, whatever the number of trackers)."""
    checks = path_checks(scenario, settings) if checks is None else checks
    per_controller = {c: envelope(scenario, c, settings, progress, checks) for c in controllers}
    return {"scenario": name or scenario.label, "mass": scenario.params.mass,
            "threshold": settings.threshold, "duration": settings.duration,
            "settle": settings.settle, "frequencies": list(settings.frequencies),
            "controllers": per_controller}


def agility_markdown(report: dict) -> str:
    """The envelope and the cells as a Markdown table (RMSE in m, the largest axis)."""
    lines = [f"Agility on {report['scenario']}: largest per-axis RMSE after "
             f"{report['settle']:g} s of {report['duration']:g} s flights started on the path; "
             f"threshold {report['threshold']:g} m.", "",
             "| controller | f (Hz) | peak speed (m/s) | peak acc. (g) | status | RMSE (m) |",
             "|---|---|---|---|---|---|"]
    for name, entry in report["controllers"].items():
        for cell in entry["cells"]:
            rmse = max(cell["rmse"].values()) if cell["status"] == "ok" else None
            lines.append(f"| {name} | {cell['frequency']:g} | {cell['peak_speed']:.2f} | "
                         f"{cell['peak_acceleration_g']:.3f} | {cell['status']} | "
                         f"{'—' if rmse is None else f'{rmse:.3f}'} |")
    lines += ["", "| controller | max speed (m/s) | max acceleration (g) |", "|---|---|---|"]
    for name, entry in report["controllers"].items():
        speed, acc = entry["max_speed"], entry["max_acceleration_g"]
        lines.append(f"| {name} | {'—' if speed is None else f'{speed:.2f}'} | "
                     f"{'—' if acc is None else f'{acc:.3f}'} |")
    return "\n".join(lines) + "\n"


def write_agility(out: Path, report: dict) -> list[Path]:
    """``agility.json``, ``agility.md`` and ``figures/agility.png`` in ``out``."""
    from ..outputs.agility_figure import agility_figure
    from ..outputs.plots import save_figure

    (out / "figures").mkdir(exist_ok=True)
    paths = [out / "agility.json", out / "agility.md", out / "figures" / "agility.png"]
    paths[0].write_text(json.dumps(report, indent=2) + "\n")
    paths[1].write_text(agility_markdown(report))
    save_figure(agility_figure(report), paths[2])
    return paths
