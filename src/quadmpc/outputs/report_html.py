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


def _table(header: list[str], rows: list[list], cls: str = "") -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{_cell(v)}</td>" for v in r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _cell(v) -> str:
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.4f}" if abs(v) < 100 else f"{v:.0f}"
    return html.escape(str(v))


def _comparison_verdict(summary: list[dict]) -> tuple[str, str]:
    """(verdict table, full table) from compare.json's summary."""
    by_scenario: dict[str, list[dict]] = {}
    for e in summary:
        by_scenario.setdefault(e["scenario"], []).append(e)
    verdict = []
    for scenario, entries in by_scenario.items():
        flown = [e for e in entries if e["failed"] < e["n"]]
        rmse = {e["controller"]: math.sqrt(sum(e[f"rmse_{a}"] ** 2 for a in "xyz"))
                for e in flown}
        best = min(rmse, key=rmse.get) if rmse else "none"
        failures = ", ".join(f"{e['controller']} {e['failed']}/{e['n']}" for e in entries
                             if e["failed"]) or "none"
        saturated = ", ".join(f"{e['controller']} {e['saturation_time_s']:.1f} s"
                              for e in entries if e["saturation_time_s"] > 0) or "none"
        fallbacks = ", ".join(f"{e['controller']} {e['qp_fallbacks']:.1f}" for e in entries
                              if e.get("qp_fallbacks", 0) > 0) or "none"
        steps = ", ".join(f"{e['controller']} {e['step_us_median']:.0f}" for e in entries)
        verdict.append([scenario, best, rmse.get(best, math.nan), failures, saturated, fallbacks,
                        steps])
    header = ["scenario", "best tracker (3-D RMSE)", "its RMSE (m)", "failed flights",
              "time beyond rotor limits", "QP fallbacks (mean per flight)", "median step (µs)"]
    full = [[e["scenario"], e["controller"], e["rmse_x"], e["rmse_y"], e["rmse_z"],
             e["rmse_yaw_deg"], e["steady_x"], e["steady_y"], e["steady_z"],
             f"{e['failed']}/{e['n']}"] for e in summary]
    return (_table(header, verdict, "verdict"),
            _table(["scenario", "controller", "x (m)", "y (m)", "z (m)", "yaw (deg)",
                    "steady x", "steady y", "steady z", "failed"], full))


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
    """A table per controller of ``out/margins/*.json`` (:func:`quadmpc.margins.margins_job`),
    or None when the folder has none."""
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
        parts.append(f'<figure><img alt="{html.escape(png.stem)}" class="figure" '
                     f'src="data:image/png;base64,{data}"><figcaption>{html.escape(png.stem)}'
                     f'</figcaption></figure>')
    return "\n".join(parts) or "<p>No figures in this folder.</p>"


def _configuration(out: Path) -> str:
    configs = sorted((out / "flights").glob("*.config.json")) if (out / "flights").is_dir() \
        else []
    if not configs:
        return "<p>No flight configuration in this folder.</p>"
    first = json.loads(configs[0].read_text())
    names = ", ".join(c.name.removesuffix(".config.json") for c in configs)
    return (f"<p>{len(configs)} flights ({html.escape(names)}); the first one's exact "
            f"configuration:</p><pre>{html.escape(json.dumps(first, indent=2))}</pre>")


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
        rows = [[f"{e['controller']} on {e['name']}{' (disturbed)' if e['disturbed'] else ''}",
                 e["status"], *(e["rmse"][a] if e["rmse"][a] is not None else math.nan
                                for a in ("x", "y", "z", "yaw_deg")),
                 e["qp_fallbacks"], e["saturation_time_s"]] for e in entries]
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
    if (out / "table3.md").is_file():
        sections.append(("Table 3: the paper (quoted) and quadmpc (measured)",
                         f"<pre>{html.escape((out / 'table3.md').read_text())}</pre>"))
    sections += [("Interactive 3-D path",
                  _interactive_paths(out) if interactive is None else interactive),
                 ("Figures", _figures(out)),
                 ("Configuration and version",
                  _configuration(out) + f"<p>quadmpc {html.escape(__version__)}</p>")]
    body = "\n".join(f"<section><h2>{html.escape(title)}</h2>{content}</section>"
                     for title, content in sections)
    page = (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
            f"<title>quadmpc report: {html.escape(out.name)}</title><style>{STYLE}</style>"
            f"</head><body><h1>quadmpc report: {html.escape(out.name)}</h1>{body}</body></html>")
    path = out / "report.html"
    path.write_text(page, encoding="utf-8")
    return path
