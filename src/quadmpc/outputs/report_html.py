"""``report.html``: one self-contained page per output folder, the verdict first.

Written by ``reproduce``, ``compare`` and ``sweep`` (and ``quadmpc report OUT/``)
from what the folder holds: ``compare.json`` (a comparison), ``summary.csv`` (a
campaign), ``summary.json`` and ``table3.md`` (a reproduction), ``figures/*.png``
and ``flights/*.parquet``. Order: the verdict (which controller tracks best where,
failures, rotor-limit activity, QP fallbacks, step time), the tables (the paper's
Table 3 beside ours), an interactive 3-D path (plotly, its script embedded), every
figure (embedded PNG), then the exact configuration and the package version. No
file or network access is needed to open it.
"""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

from .. import __version__
from .._callable import lazy_names
from .flight_config import configuration_html, flown_sections, own_sections  # noqa: F401 (its
# public names stay importable from here)


lazy_names(__name__, {"BUILT_CHEAPLY": "quadmpc.outputs.flight_config",  # public names,
                      "CONTROLLER_SECTIONS": "quadmpc.outputs.flight_config"})  # now there


def _table(header: list[str], rows: list[list], cls: str = "") -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{_cell(v)}</td>" for v in r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _cell(v) -> str:
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.4f}" if abs(v) < 100 else f"{v:.0f}"
    return html.escape(str(v))


def _num(v) -> float:
    """A number from JSON (``None`` is what NaN became there)."""
    return math.nan if v is None else float(v)


def _rmse_3d(e: dict) -> float:
    return math.sqrt(sum(_num(e[f"rmse_{a}"]) ** 2 for a in "xyz"))


def _flown(e: dict) -> int:
    return e.get("flown", e["n"] - e["failed"])


def failure_text(e: dict) -> str:
    """``controller k/n: seed S failed at t = T s (reason); ...`` of one summary entry, any
    status but "ok" counting as a failure."""
    parts = []
    for f in e.get("failures", []):
        when = "" if f.get("failed_at") is None else f" at t = {f['failed_at']:.2f} s"
        parts.append(f"seed {f['seed']} {f['status']}{when} ({f.get('reason') or 'no reason'})")
    detail = f": {'; '.join(parts)}" if parts else ""
    return f"{e['controller']} {e['failed']}/{e['n']}{detail}"


def ranking(entries: list[dict]) -> tuple[str, str]:
    """(best, runner-up) sentences of one scenario's summary entries: 3-D RMSE (mean over
    the flights that flew, their count beside it) and the margin between the two.

    The controllers that flew every seed rank first (a mean over fewer seeds is over other
    flights, often the easier ones), each group by its mean; a runner-up that flew fewer
    seeds than the best gets no margin.
    """
    rmse = sorted(((_rmse_3d(e), e) for e in entries if _flown(e) > 0
                   and math.isfinite(_rmse_3d(e))),
                  key=lambda pair: (_flown(pair[1]) < pair[1]["n"], pair[0]))
    if not rmse:
        return "none flew", "none"
    (best, e1), rest = rmse[0], rmse[1:]
    first = f"{e1['controller']}: {best:.4f} m ({_flown(e1)}/{e1['n']} flew)"
    if not rest:
        return first, "no other controller flew" if len(entries) > 1 else "no other controller"
    second, e2 = rest[0]
    flew = f"{e2['controller']}: {second:.4f} m ({_flown(e2)}/{e2['n']} flew)"
    if _flown(e2) < e2["n"] and _flown(e1) == e1["n"]:
        return first, f"{flew}, over fewer seeds: no margin"
    more = f", {100 * (second - best) / best:.0f} % more" if best > 0 else ""
    return first, f"{flew}, +{second - best:.4f} m{more}"


def _status(e: dict) -> str:
    """A flight's status, with its time and reason when it did not fly."""
    if e["status"] == "ok":
        return "ok"
    when = "" if e.get("failed_at") is None else f" at t = {e['failed_at']:.2f} s"
    return f"{e['status']}{when}: {e.get('reason') or 'no reason given'}"


def _comparison_verdict(summary: list[dict]) -> tuple[str, str]:
    """(verdict table, full table) from compare.json's summary: flights that flew and
    failed of every entry, means over those that flew."""
    by_scenario: dict[str, list[dict]] = {}
    for e in summary:
        by_scenario.setdefault(e["scenario"], []).append(e)
    verdict = []
    for scenario, entries in by_scenario.items():
        best, runner_up = ranking(entries)
        failures = "; ".join(failure_text(e) for e in entries if e["failed"]) or "none"
        saturated = ", ".join(f"{e['controller']} {_num(e['saturation_time_s']):.1f} s"
                              for e in entries if _num(e["saturation_time_s"]) > 0) or "none"
        fallbacks = ", ".join(f"{e['controller']} {_num(e['qp_fallbacks']):.1f}"
                              for e in entries if _num(e.get("qp_fallbacks")) > 0) or "none"
        steps = ", ".join(f"{e['controller']} {_num(e['step_us_median']):.0f}"
                          for e in entries if math.isfinite(_num(e["step_us_median"])))
        verdict.append([scenario, best, runner_up, failures, saturated, fallbacks,
                        steps or "n/a"])
    header = ["scenario", "best tracker (mean 3-D RMSE; those that flew every seed first)",
              "runner-up and its margin",
              "failed flights (seed, time, reason)", "time beyond rotor limits",
              "QP fallbacks (mean per flight)", "median step (µs)"]
    full = [[e["scenario"], e["controller"], *(_num(e[k]) for k in (
                "rmse_x", "rmse_y", "rmse_z", "rmse_yaw_deg", "steady_x", "steady_y",
                "steady_z")), f"{_flown(e)}/{e['n']}"] for e in summary]
    return (_table(header, verdict, "verdict"),
            _table(["scenario", "controller", "x (m)", "y (m)", "z (m)", "yaw (deg)",
                    "steady x", "steady y", "steady z", "flew"], full))


def _campaign_verdict(path: Path) -> tuple[str, str]:
    import pandas as pd

    df = pd.read_csv(path)
    rows = []
    for keys, group in df.groupby(["scenario", "wind", "fault"], sort=False):
        ok = group.dropna(subset=["rmse_3d_mean"])
        best = ok.loc[ok["rmse_3d_mean"].idxmin()] if len(ok) else None
        rows.append([*keys, best["controller"] if best is not None else "none",
                     float(best["rmse_3d_mean"]) if best is not None else math.nan,
                     ", ".join(f"{r.controller} {r.failure_rate:.0%}"
                               for r in group.itertuples() if r.failure_rate > 0) or "none"])
    verdict = _table(["scenario", "wind", "fault", "best tracker (mean 3-D RMSE)", "its RMSE (m)",
                      "failure rate"], rows, "verdict")
    failures = path.parent / "failures.csv"
    if failures.is_file() and failures.stat().st_size:
        failed = pd.read_csv(failures, keep_default_na=False)
        if len(failed):
            verdict += "<h3>Flights that did not fly</h3>" + _table(
                ["scenario", "controller", "wind", "fault", "seed", "status", "reason",
                 "failed at (s)"], failed[["scenario", "controller", "wind", "fault", "seed",
                                           "status", "reason", "failed_at"]].head(
                    200).values.tolist())
    return verdict, _table(list(df.columns), df.values.tolist())


INTERACTIVE_LOGS = 8
"""How many flight logs the interactive 3-D path draws (the first by file name)."""


def interactive_logs(names) -> list[str]:
    """The flight logs, of these file names, that the interactive 3-D path draws: the first
    :data:`INTERACTIVE_LOGS` by name (a campaign store's ``part-`` files are not logs)."""
    return sorted(n for n in names if not n.startswith("part-"))[:INTERACTIVE_LOGS]


def _interactive_paths(out: Path) -> str:
    """A plotly 3-D figure of reference and flown paths of the folder's flight logs."""
    import pandas as pd

    found = (out / "flights").glob("*.parquet") if (out / "flights").is_dir() else ()
    logs = [out / "flights" / name for name in interactive_logs(p.name for p in found)]
    if not logs:
        return "<p>No flight logs in this folder.</p>"
    first = pd.read_parquet(logs[0], columns=["x_ref", "y_ref", "z_ref"])
    flown = {p.stem: pd.read_parquet(p, columns=["x", "y", "z"]).to_numpy().T for p in logs}
    return interactive_paths(first.to_numpy().T, flown)


def interactive_paths(reference, flown: dict) -> str:
    """The interactive 3-D section: the ``reference`` path (3, n) and each ``flown`` one
    ({name: (3, n)}, m), drawn by plotly with its script embedded."""
    import plotly.graph_objects as go
    import plotly.io as pio

    fig = go.Figure()
    fig.add_trace(go.Scatter3d(x=reference[0], y=reference[1], z=reference[2], mode="lines",
                               name="reference", line={"color": "gray", "dash": "dash"}))
    for name, (x, y, z) in flown.items():
        step = max(1, len(x) // 1500)
        fig.add_trace(go.Scatter3d(x=x[::step], y=y[::step], z=z[::step], mode="lines",
                                   name=name))
    fig.update_layout(height=560, margin={"l": 0, "r": 0, "t": 30, "b": 0},
                      scene={"xaxis_title": "x (m)", "yaxis_title": "y (m)",
                             "zaxis_title": "z (m)"}, title="flown paths (drag to rotate)")
    return pio.to_html(fig, include_plotlyjs=True, full_html=False, div_id="path3d")


MARGIN_KEYS = ("disk_margin", "gain_margin_db", "phase_margin_deg", "delay_margin_s")


def _margins(out: Path) -> str | None:
    """A table per controller of ``out/margins/*.json``
    (:func:`quadmpc.experiments.margins.margins_job`), or None when the folder has none."""
    files = sorted((out / "margins").glob("*.json")) if (out / "margins").is_dir() else []
    if not files:
        return None
    parts = ["<p>Loop broken at the plant input, identified at the hover trim of the "
             "scenario's start (pulse experiments on the nonlinear flight; "
             "<code>quadmpc margins SCENARIO --controller NAME</code>, docs/controllers.md). "
             "Delay margin in ms; n/a: the loop gain never reaches 1.</p>"]
    for path in files:
        entry = json.loads(path.read_text())
        title = f"{entry['controller']} on {entry['scenario']}"
        if "error" in entry:
            parts.append(f"<h3>{html.escape(title)}</h3><p>{html.escape(entry['error'])}</p>")
            continue
        scale = {"delay_margin_s": 1e3}  # s -> ms
        rows = [[loop, *(math.nan if values[k] is None else values[k] * scale.get(k, 1.0)
                         for k in MARGIN_KEYS)] for loop, values in entry["margins"].items()]
        undecayed = (f"; its response had not decayed ({entry['tail']:.0%} of its peak at "
                     f"the end): nearly unstable, margins only an estimate"
                     if entry["tail"] > 1e-2 else "")
        parts.append(f"<h3>{html.escape(title)} (sampled at {entry['sample_time']:g} s, "
                     f"{entry['seconds']:.1f} s to measure{undecayed})</h3>" + _table(
                         ["loop", "disk margin", "gain margin (dB)", "phase margin (deg)",
                          "delay margin (ms)"], rows))
    return "\n".join(parts)


FIGURE_WORDS = {
    "path3d": "3-D path against the reference", "position": "position and velocity "
    "against the reference", "attitude": "attitude against its command", "inputs":
    "control inputs (thrust and moments)", "rotors": "rotor speeds and their limits",
    "error": "tracking error", "disturbance": "estimated disturbance against what acts "
    "(the paper's disturbance and the wind's force)", "estimation":
    "state estimate minus the truth", "rmse_by_controller":
    "3-D RMSE of every controller over all conditions", "rmse_vs_wind":
    "3-D RMSE against the wind level", "speed3d": "3-D path coloured by the reference's speed"}
"""Each figure's name (the end of its file name) in words, for its caption."""


def caption(stem: str) -> str:
    """A figure's caption from its file stem: ``compare_helix-disturbed_error`` ->
    "Tracking error of every controller on helix-disturbed"."""
    if stem in FIGURE_WORDS:
        return FIGURE_WORDS[stem][0].upper() + FIGURE_WORDS[stem][1:]
    head, _, name = stem.rpartition("_")
    words = FIGURE_WORDS.get(name)
    if words is None or not head:
        return stem
    words = words[0].upper() + words[1:]
    if head.startswith("compare_"):
        return f"{words} of every controller on {head.removeprefix('compare_')}"
    return f"{words} on {head}"


def _feasibility(checks: list[dict]) -> str:
    """Tables of ``quadmpc check --json`` results (``summary.json``, ``feasibility.json``)."""
    parts = []
    for check in checks:
        rows = [[name, d["peak"], d["at_s"], "" if d["limit"] is None else d["limit"],
                 "" if d["use"] is None else f"{d['use']:.0%}", d["unit"]]
                for name, d in check["demands"].items()]
        why = f": {'; '.join(check['reasons'])}" if check["reasons"] else ""
        parts.append(f"<h3>{html.escape(check['scenario'])}: {html.escape(check['verdict'])}"
                     f"{html.escape(why)}</h3>" + _table(
                         ["demand", "worst", "at (s)", "limit", "use", "unit"], rows)
                     + f"<p>Rule: {html.escape(check['rule'])}</p>")
    return "\n".join(parts)


def _figures(out: Path) -> str:
    parts = []
    for png in sorted((out / "figures").glob("*.png")) if (out / "figures").is_dir() else []:
        data = base64.b64encode(png.read_bytes()).decode()
        words = html.escape(caption(png.stem))
        parts.append(f'<figure><img alt="{words}" class="figure" '
                     f'src="data:image/png;base64,{data}"><figcaption>{words} '
                     f'<small>({html.escape(png.name)})</small></figcaption></figure>')
    return "\n".join(parts) or "<p>No figures in this folder.</p>"


def _table3(out: Path) -> str:
    """table3.csv as an HTML table (quoted rows and measured ones), with table3.md's note."""
    import csv

    with (out / "table3.csv").open(newline="") as fh:
        rows = list(csv.reader(fh))
    note = next((line for line in (out / "table3.md").read_text().splitlines()
                 if line.startswith("Steady")), "") if (out / "table3.md").is_file() else ""
    body = [[r[0], *(float(v) if v else "" for v in r[1:])] for r in rows[1:]]
    return f"<p>{html.escape(note)}</p>" + _table(rows[0], body, "table3")


STYLE = """body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em}
table{border-collapse:collapse;margin:1em 0;font-size:14px}td,th{border:1px solid #ccc;
padding:3px 8px;text-align:right}th{background:#f3f3f3}td:first-child,th:first-child{
text-align:left}.verdict td{background:#f6fff6}img.figure{max-width:100%}
pre{background:#f6f6f6;padding:1em;overflow:auto;font-size:12px}"""


def write_report(out: Path, interactive: str | None = None) -> Path:
    """Write ``out/report.html`` from what ``out`` holds; returns its path.

    ``interactive`` is the 3-D section when the caller drew it already (from the flights it
    holds: :func:`interactive_paths`); by default it is drawn from the folder's logs.
    """
    out = Path(out)
    sections = []
    if (out / "compare.json").is_file():
        data = json.loads((out / "compare.json").read_text())
        verdict, full = _comparison_verdict(data["summary"])
        sections += [("Verdict", verdict + f"<p>Seeds: {data['seeds']}.</p>"),
                     ("Every controller, every scenario", full)]
    elif (out / "summary.csv").is_file():
        verdict, full = _campaign_verdict(out / "summary.csv")
        sections += [("Verdict", verdict), ("Campaign summary", full)]
    elif (out / "summary.json").is_file():
        entries = json.loads((out / "summary.json").read_text())["scenarios"]
        rows = [[f"{e['controller']} on {e.get('label', e['name'])}", _status(e),
                 *(_num(e["rmse"][a]) for a in ("x", "y", "z", "yaw_deg")),
                 e["qp_fallbacks"], _num(e["saturation_time_s"])] for e in entries]
        sections.append(("Verdict", _table(["flight", "status", "x (m)", "y (m)", "z (m)",
                                            "yaw (deg)", "QP fallbacks", "beyond limits (s)"],
                                           rows, "verdict")))
        checked = [e["feasibility"] for e in entries if e.get("feasibility")]
        if checked:
            sections.append(("What the path asks of the vehicle", _feasibility(checked)))
    if (out / "feasibility.json").is_file():  # compare and sweep: every scenario's path
        checks = json.loads((out / "feasibility.json").read_text())["paths"]
        sections.append(("What the paths ask of the vehicle", _feasibility(checks)))
    margins = _margins(out)
    if margins is not None:
        sections.append(("Stability margins", margins))
    if (out / "table3.csv").is_file():
        sections.append(("Table 3: the paper (quoted) and quadmpc (measured)", _table3(out)))
    sections += [("Interactive 3-D path",
                  _interactive_paths(out) if interactive is None else interactive),
                 ("Figures", _figures(out)),
                 ("Configuration and version",
                  configuration_html(out) + f"<p>quadmpc {html.escape(__version__)}</p>")]
    body = "\n".join(f"<section><h2>{html.escape(title)}</h2>{content}</section>"
                     for title, content in sections)
    page = (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
            f"<title>quadmpc report: {html.escape(out.name)}</title><style>{STYLE}</style>"
            f"</head><body><h1>quadmpc report: {html.escape(out.name)}</h1>{body}</body></html>")
    path = out / "report.html"
    path.write_text(page, encoding="utf-8")
    return path
