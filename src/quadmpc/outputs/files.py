"""Writing a flight's or a reproduction's files: logs, configuration, summary, Table 3."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from .. import __version__
from .folders import safe_stem
from ..scenarios import Scenario, scenario_to_table

PAPER_TABLE3 = (
    ("LQR (Martins et al., 2019) [quoted from paper]", 0.0865, 0.0714, 0.0556, 0.0095),
    ("LPV-MPC + FL (paper) [quoted from paper]", 0.0648, 0.0629, 0.0224, 0.00016),
)
"""Table 3 of the paper, RMSE x, y, z (m) and yaw (deg), as printed (SPEC section 8)."""


def scenario_key(scenario: Scenario) -> str:
    """File-name stem of a flight: ``circle``, ``circle-disturbed``, ... plus the controller
    (made safe by :func:`quadmpc.outputs.folders.safe_stem`: it never leaves the output folder)."""
    stem = scenario.label
    return safe_stem(stem if scenario.controller == "lpv-mpc" else f"{stem}-{scenario.controller}")


def _clean(value):
    """JSON-safe: NaN -> None, numpy scalars -> Python."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if hasattr(value, "item"):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, data) -> Path:
    """Write ``data`` as indented JSON."""
    path.write_text(json.dumps(_clean(data), indent=2) + "\n")
    return path


def write_flight(out_dir: Path, scenario: Scenario, result, seed: int) -> dict:
    """Write a flight's Parquet log and exact configuration; return its summary entry."""
    flights = out_dir / "flights"
    flights.mkdir(parents=True, exist_ok=True)
    key = scenario_key(scenario)
    result.to_parquet(flights / f"{key}.parquet")
    write_json(flights / f"{key}.config.json", {**scenario_to_table(scenario), "seed": seed})
    return flight_entry(scenario, result)


def flight_entry(scenario: Scenario, result) -> dict:
    """One scenario's summary: identity plus every metric."""
    return {"name": scenario.name, "disturbed": scenario.disturbed,
            "controller": result.controller, "label": scenario.label,
            "steady_from": scenario.steady_start, **result.metrics(scenario.steady_start)}


def write_summary_json(out_dir: Path, entries: list[dict], seed: int) -> Path:
    """``summary.json`` with the package version and seed."""
    return write_json(out_dir / "summary.json",
                      {"package": "quadmpc", "version": __version__, "seed": seed,
                       "scenarios": entries})


def merge_summary(out_dir: Path, entry: dict, seed: int) -> list[dict]:
    """Add one flight's ``entry`` to ``out_dir/summary.json``, keeping the flights earlier
    runs wrote there (one entry per flight file: the same scenario and controller flown
    again replaces its entry); returns every entry. ``seed`` is the newest flight's: each
    entry records its own, the file's top-level ``seed`` is the newest one."""
    path = out_dir / "summary.json"
    try:
        saved = json.loads(path.read_text()) if path.is_file() else {"scenarios": []}
        # an entry written before entries kept their seed flew under the file's seed
        entries = [{"seed": saved.get("seed"), **e} for e in saved["scenarios"]
                   if isinstance(e, dict)]
    except (ValueError, KeyError, TypeError, AttributeError):  # not one of ours: start afresh
        entries = []
    entry = {**entry, "seed": seed}

    def key(e: dict) -> tuple:
        return (e.get("label", e.get("name")), e.get("disturbed"), e.get("controller"))

    entries = [e for e in entries if key(e) != key(entry)] + [entry]
    write_summary_json(out_dir, entries, seed)
    return entries


def _label(entry: dict) -> str:
    return (f"{entry['controller']} on {entry['name']}"
            f"{' (disturbed)' if entry['disturbed'] else ''} [measured]")


def table3_rows(entries: list[dict]) -> list[tuple]:
    """Quoted Table 3 rows, then one measured row per flight (whole and steady RMSE)."""
    rows = [(label, x, y, z, yaw, None, None, None, None) for label, x, y, z, yaw in PAPER_TABLE3]
    for e in entries:
        r, s = e["rmse"], e["rmse_steady"]
        rows.append((_label(e), r["x"], r["y"], r["z"], r["yaw_deg"],
                     s["x"], s["y"], s["z"], s["yaw_deg"]))
    return rows


TABLE3_HEADER = ("technique", "x (m)", "y (m)", "z (m)", "yaw (deg)",
                 "steady x (m)", "steady y (m)", "steady z (m)", "steady yaw (deg)")


def _fmt(v) -> str:
    return "" if v is None else f"{v:.4g}" if abs(v) < 1e-3 and v != 0 else f"{v:.4f}"


def write_table3(out_dir: Path, entries: list[dict]) -> tuple[Path, Path]:
    """``table3.md`` and ``table3.csv``: quoted rows labelled as quoted, ours as measured."""
    rows = table3_rows(entries)
    starts = sorted({e.get("steady_from", 20.0) for e in entries})
    md = ["# Table 3: RMSE, paper (quoted) and quadmpc (measured)", "",
          f"Steady columns: t >= {', '.join(f'{v:g}' for v in starts)} s. The paper does "
          "not say which scenario its rows were measured on; we report all four.", "",
          "| " + " | ".join(TABLE3_HEADER) + " |",
          "|" + "---|" * len(TABLE3_HEADER)]
    md += ["| " + " | ".join([r[0]] + [_fmt(v) for v in r[1:]]) + " |" for r in rows]
    md_path = out_dir / "table3.md"
    md_path.write_text("\n".join(md) + "\n")
    csv_path = out_dir / "table3.csv"
    with csv_path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(TABLE3_HEADER)
        writer.writerows([[r[0]] + ["" if v is None else repr(float(v)) for v in r[1:]]
                          for r in rows])
    return md_path, csv_path


def _number(v, width: int) -> str:
    return f"{'n/a':>{width}}" if v is None or v != v else f"{v:>{width}.4f}"


def console_table(entries: list[dict]) -> str:
    """A fixed-width table for the terminal: RMSE per axis (m, yaw in deg), the QP
    fallbacks (steps whose QP failed, so the safe fallback input flew), the status.
    The first column is as wide as the longest name, so the columns never shift."""
    names = [_label(e).replace(" [measured]", "") for e in entries]
    width = max([len("flight"), *map(len, names)]) + 2
    lines = [f"{'flight':<{width}}{'x (m)':>9}{'y (m)':>9}{'z (m)':>9}{'yaw (deg)':>11}"
             f"{'QP fallbacks':>14}  status"]
    for name, e in zip(names, entries):
        r = e["rmse"]
        lines.append(f"{name:<{width}}{_number(r['x'], 9)}{_number(r['y'], 9)}"
                     f"{_number(r['z'], 9)}{_number(r['yaw_deg'], 11)}{e['qp_fallbacks']:>14}"
                     f"  {e['status']}")
    return "\n".join(lines)
