"""Monte Carlo campaigns: a grid of conditions times N seeds, and their summaries.

A campaign file is TOML::

    name = "gusty"
    seeds = 10                      # seeds seed_start .. seed_start + seeds - 1
    duration = 30.0                 # optional: overrides every scenario's duration
    [grid]
    controller = ["lpv-mpc", "lqr", "se3"]
    scenario = ["circle", "helix"]  # built-in names or TOML files (relative to this file)
    wind = ["none", "light", "gusty"]
    fault = ["none", "heavy"]
    [wind.gusty]                    # WindSettings keys; "enabled = true" is implied
    mean_speed = 4.0
    gust_amplitude = 3.0
    [fault.heavy]                   # FaultSettings keys
    mass_error_pct = 20.0

Built-in wind levels: ``none``, ``light``, ``moderate``, ``severe`` (Dryden
turbulence of that level on a mean wind of 2, 5 and 8 m/s); built-in fault:
``none``. A grid without a ``wind`` (or ``fault``) axis flies each scenario with
its own ``[wind]`` (``[faults]``) table, labelled ``scenario``. Every flight is
one :class:`FlightJob`; its row of results is a pure function of the job, so it
does not matter where it runs, and its id carries a hash of its full
configuration, so a resumed sweep notices settings that changed.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import config
from ..environment.faults import FaultSettings
from ..simulation.metrics import flat_metrics
from ..model.params import ConfigError
from ..validation import one_of, repeated
from ..controllers.registry import CONTROLLERS
from ..scenarios import Scenario, builtin, load_scenario, scenario_to_table
from ..environment.wind import WindSettings
from .store import ROW_METRICS

WIND_LEVELS = {
    "none": WindSettings(),
    "light": WindSettings(enabled=True, mean_speed=2.0, turbulence="light"),
    "moderate": WindSettings(enabled=True, mean_speed=5.0, turbulence="moderate"),
    "severe": WindSettings(enabled=True, mean_speed=8.0, turbulence="severe"),
}
FAULTS = {"none": FaultSettings()}
AXES = ("scenario", "controller", "wind", "fault")
FROM_SCENARIO = "scenario"
"""Wind/fault label of flights whose grid has no such axis: the scenario's own table."""
MAX_FLIGHTS = 200_000
"""Most flights in one campaign (each job is held in memory before the sweep starts)."""


@functools.lru_cache(maxsize=1024)
def config_hash(scenario: Scenario) -> str:
    """A short hash of ``scenario``'s full configuration (every setting that shapes a flight)."""
    text = json.dumps(scenario_to_table(scenario), sort_keys=True, default=repr)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


@dataclass(frozen=True, slots=True)
class FlightJob:
    """One flight of a campaign: its condition labels, seed and full scenario.

    Slotted, with its id and hash computed once: a campaign holds up to 200,000 of them.
    """

    scenario_label: str
    controller: str
    wind: str
    fault: str
    seed: int
    scenario: Scenario
    config_hash: str = ""
    """Hash of the flight's full configuration (:func:`config_hash`); computed when not
    given (a campaign computes it once per condition: hashing a Scenario takes ~0.1 ms)."""

    flight_id: str = field(init=False, repr=False, compare=False)
    """Stable identifier of the flight (labels and seed)."""

    def __post_init__(self):
        if not self.config_hash:
            object.__setattr__(self, "config_hash", config_hash(self.scenario))
        object.__setattr__(self, "flight_id", f"{self.scenario_label}|{self.controller}|"
                                              f"{self.wind}|{self.fault}|{self.seed}")

    @property
    def id_stem(self) -> str:
        """File-system safe name derived from :attr:`flight_id` alone."""
        return hashlib.sha1(self.flight_id.encode()).hexdigest()[:20]

    @property
    def key(self) -> tuple[str, str]:
        """``(flight_id, config_hash)``: how the store knows the flight."""
        return self.flight_id, self.config_hash

    @property
    def file_stem(self) -> str:
        """``<id stem>-<config hash>``: the same labels with other settings is another file."""
        return f"{self.id_stem}-{self.config_hash}"


@dataclass(frozen=True)
class Campaign:
    """A parsed campaign: its name and every flight."""

    name: str
    jobs: tuple[FlightJob, ...]
    grid: dict


def _list(table: dict, key: str, default: list) -> list:
    value = table.get(key, default)
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"grid.{key}: expected a non-empty list of names, "
                          f"got {config._short(value)}")
    twice = repeated(value)
    if twice:
        raise ConfigError(f"grid.{key}: {', '.join(map(repr, twice))} listed more than once")
    return value


def _named(section, defaults: dict, cls, label: str, extra: dict) -> dict:
    named = dict(defaults)
    for name, table in config.as_dict(section, label).items():
        own = config.as_dict(table, f"{label}.{name}")
        named[name] = config.build(cls, {**extra, **own}, f"{label}.{name}")
    return named


def campaign_from_table(table: dict, base_dir: Path = Path(".")) -> Campaign:
    """A :class:`Campaign` from a parsed TOML table (see the module docstring)."""
    table = dict(table)
    known = {"name", "seeds", "seed_start", "duration", "grid", "wind", "fault"}
    for key in table:
        if key not in known:
            raise ConfigError(f"{key}: unknown campaign setting; known: {', '.join(sorted(known))}")
    name = config.convert(table.get("name", "campaign"), str, "name")
    seeds = config.convert(table.get("seeds", 1), int, "seeds")
    seed_start = config.convert(table.get("seed_start", 0), int, "seed_start")
    if not 1 <= seeds <= MAX_FLIGHTS:
        raise ConfigError(f"seeds: must be in 1..{MAX_FLIGHTS:,}, got {seeds}")
    if not 0 <= seed_start <= 2**63 - 1 - seeds:
        raise ConfigError(f"seed_start: seeds must lie in 0..2**63-1, got {seed_start}")
    grid = config.as_dict(table.get("grid", {}), "grid")
    for key in grid:
        if key not in AXES:
            raise ConfigError(f"grid.{key}: unknown axis; axes: {', '.join(AXES)}")
    winds = _named(table.get("wind", {}), WIND_LEVELS, WindSettings, "wind", {"enabled": True})
    faults = _named(table.get("fault", {}), FAULTS, FaultSettings, "fault", {})
    axes = {"scenario": _list(grid, "scenario", ["circle"]),
            "controller": _list(grid, "controller", ["lpv-mpc"]),
            "wind": _list(grid, "wind", [FROM_SCENARIO]),
            "fault": _list(grid, "fault", [FROM_SCENARIO])}
    n_flights = math.prod(len(v) for v in axes.values()) * seeds
    if n_flights > MAX_FLIGHTS:
        raise ConfigError(f"seeds: the grid times {seeds} seeds is {n_flights:,} flights; "
                          f"the limit is {MAX_FLIGHTS:,} per campaign (split it)")
    for c in axes["controller"]:
        one_of(c, CONTROLLERS, "grid.controller")
    for axis, named in (("wind", winds), ("fault", faults)):
        for label in axes[axis]:
            if axis not in grid:
                continue
            if label not in named:
                raise ConfigError(f"grid.{axis}: {label!r} is neither built in nor defined "
                                  f"in a [{axis}.{label}] table")
    scenarios = {}
    for label in axes["scenario"]:
        path = base_dir / label
        scenarios[label] = load_scenario(path) if label.endswith(".toml") else builtin(label)
    if "duration" in table:
        duration = config.convert(table["duration"], float, "duration")
        scenarios = {k: s.with_(duration=duration) for k, s in scenarios.items()}
    jobs = []
    for sc, ctrl, wind, fault in itertools.product(*(axes[a] for a in AXES)):
        flight = scenarios[sc].with_(controller=ctrl)
        if "wind" in grid:
            flight = flight.with_(wind=winds[wind])
        if "fault" in grid:
            flight = flight.with_(faults=faults[fault])
        digest = config_hash(flight)
        for seed in range(seed_start, seed_start + seeds):
            jobs.append(FlightJob(sc, ctrl, wind, fault, seed, flight, digest))
    return Campaign(name, tuple(jobs), axes)


def load_campaign(path: str | Path) -> Campaign:
    """Read a campaign TOML file; problems are :class:`ConfigError` naming the field."""
    return campaign_from_table(config.read_toml(path), Path(path).parent)



def fly_campaign_job(job: FlightJob) -> dict:
    """Fly ``job`` and return its result row (conditions, seed, metrics, status, wall time)."""
    from .execution import warm_up
    from ..scenarios import simulate

    warm_up(job.scenario)
    started = time.perf_counter()
    result = simulate(job.scenario, seed=job.seed)
    flat = flat_metrics(result.metrics(job.scenario.steady_start))
    return {"flight_id": job.flight_id, "config_hash": job.config_hash,
            "scenario": job.scenario_label,
            "controller": job.controller, "wind": job.wind, "fault": job.fault, "seed": job.seed,
            **{k: flat[k] for k in ROW_METRICS}, "wall_time_s": time.perf_counter() - started}


def fly_campaign_chunk(jobs) -> list[dict]:
    """The rows of several jobs flown one after the other (one task of a pool or cluster:
    a few dozen short flights per task keep the per-task overhead small)."""
    return [fly_campaign_job(job) for job in jobs]


def summarize(df):
    """Per condition and controller: flights, failure rate, mean / p95 / max 3-D RMSE.

    The reference twin of :class:`Tally` (every row in one DataFrame; tests compare them).
    """
    import pandas as pd

    rows = []
    for key, group in df.groupby(list(AXES), sort=False):
        ok = group[group["status"] == "ok"]["rmse_3d"].to_numpy()
        rows.append({**dict(zip(AXES, key)), "flights": len(group),
                     "failure_rate": float(np.mean(group["status"] != "ok")),
                     **_rmse_stats(ok)})
    return pd.DataFrame(rows)


def _rmse_stats(ok: np.ndarray) -> dict:
    return {"rmse_3d_mean": float(np.mean(ok)) if ok.size else math.nan,
            "rmse_3d_p95": float(np.percentile(ok, 95)) if ok.size else math.nan,
            "rmse_3d_max": float(np.max(ok)) if ok.size else math.nan}


SUMMARY_COLUMNS = (*AXES, "status", "rmse_3d")
"""The columns a summary reads from the store."""


class Tally:
    """The summary of a campaign built batch by batch (no more than one batch of rows
    in pandas at a time): per condition, flights, failures and the successful flights'
    3-D RMSE (8 bytes a flight)."""

    def __init__(self):
        self.flights: dict[tuple, int] = {}
        self.failures: dict[tuple, int] = {}
        self._ok: dict[tuple, list] = {}

    def add(self, batch) -> None:
        """Count one pyarrow record batch (or table) holding :data:`SUMMARY_COLUMNS`."""
        df = batch.to_pandas()
        for key, group in df.groupby(list(AXES), sort=False):
            failed = group["status"] != "ok"
            self.flights[key] = self.flights.get(key, 0) + len(group)
            self.failures[key] = self.failures.get(key, 0) + int(failed.sum())
            self._ok.setdefault(key, []).append(group["rmse_3d"].to_numpy()[~failed.to_numpy()])

    def ok_rmse(self) -> dict[tuple, np.ndarray]:
        """Per condition, the 3-D RMSE (m) of its successful flights."""
        return {k: np.concatenate(v) for k, v in self._ok.items()}

    def summary(self, grid: dict):
        """The :func:`summarize` table, conditions in the campaign grid's order."""
        import pandas as pd

        def order(key):
            return tuple(grid[a].index(k) if k in grid[a] else len(grid[a])
                         for a, k in zip(AXES, key))

        ok = self.ok_rmse()
        rows = [{**dict(zip(AXES, key)), "flights": self.flights[key],
                 "failure_rate": self.failures[key] / self.flights[key], **_rmse_stats(ok[key])}
                for key in sorted(self.flights, key=order)]
        return pd.DataFrame(rows)


def summary_markdown(summary, name: str) -> str:
    """The summary as a Markdown table."""
    lines = [f"# Campaign {name}: RMSE (3-D position, m) over successful flights", "",
             "| scenario | controller | wind | fault | flights | failure rate | mean | p95 | max |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in summary.itertuples(index=False):
        lines.append(f"| {r.scenario} | {r.controller} | {r.wind} | {r.fault} | {r.flights} | "
                     f"{r.failure_rate:.1%} | {r.rmse_3d_mean:.4f} | {r.rmse_3d_p95:.4f} | "
                     f"{r.rmse_3d_max:.4f} |")
    return "\n".join(lines) + "\n"


def summary_figures(ok_rmse: dict[tuple, np.ndarray], grid: dict, out_dir: Path) -> list[Path]:
    """RMSE distributions per controller, and RMSE against the wind level.

    ``ok_rmse`` is :meth:`Tally.ok_rmse`: per condition, the successful flights' 3-D RMSE.
    """
    from ..outputs import plots

    out_dir.mkdir(parents=True, exist_ok=True)

    def pooled(**labels) -> np.ndarray:
        picked = [v for k, v in ok_rmse.items()
                  if all(dict(zip(AXES, k))[a] == label for a, label in labels.items())]
        return np.concatenate(picked) if picked else np.empty(0)

    controllers = grid["controller"]
    fig, ax = plots.plt.subplots(figsize=(8, 4.5))
    data = [pooled(controller=c) for c in controllers]
    ax.boxplot([d if d.size else [np.nan] for d in data], tick_labels=controllers, whis=(5, 95))
    ax.set_ylabel("3-D position RMSE (m)")
    ax.set_title("RMSE over all conditions (whiskers: p5-p95)")
    paths = [plots.save_figure(fig, out_dir / "rmse_by_controller.png")]
    fig, ax = plots.plt.subplots(figsize=(8, 4.5))
    levels = grid["wind"]
    for i, c in enumerate(controllers):
        cells = [pooled(controller=c, wind=w) for w in levels]
        means = [float(np.mean(v)) if v.size else math.nan for v in cells]
        p95 = [float(np.percentile(v, 95)) if v.size else math.nan for v in cells]
        ax.plot(levels, means, marker="o", label=f"{c} mean", **plots._style(i))
        ax.plot(levels, p95, marker="x", alpha=0.6, label=f"{c} p95",
                color=plots._style(i)["color"])
    ax.set_xlabel("wind")
    ax.set_ylabel("3-D position RMSE (m)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    paths.append(plots.save_figure(fig, out_dir / "rmse_vs_wind.png"))
    return paths
