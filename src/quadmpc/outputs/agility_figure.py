"""The agility figure: each tracker's RMSE against the path's peak acceleration
(:mod:`quadmpc.experiments.agility`)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

from . import canvas  # noqa: E402
from .plots import _style  # noqa: E402


def agility_figure(report: dict):
    """One line per tracker through its flown cells (largest per-axis RMSE, m, log scale,
    against peak acceleration, g); a cross marks a cell that failed or was lost; the dashed
    line is the threshold."""
    fig, ax = canvas.subplots(figsize=(8, 4.5))
    for i, (name, entry) in enumerate(report["controllers"].items()):
        flown = [c for c in entry["cells"] if c["status"] == "ok"]
        style = _style(i)
        ax.plot([c["peak_acceleration_g"] for c in flown],
                [max(max(c["rmse"].values()), 1e-6) for c in flown], marker="o", ms=4,
                label=name, **style)
        for c in entry["cells"]:
            if c["status"] != "ok":
                ax.plot([c["peak_acceleration_g"]], [ax.get_ylim()[1] if flown else 1.0],
                        marker="x", ms=9, color=style["color"], linestyle="none")
    ax.axhline(report["threshold"], color="grey", linestyle="--", lw=1.0,
               label=f"threshold {report['threshold']:g} m")
    ax.set_yscale("log")
    ax.set_xlabel("peak acceleration of the path (g)")
    ax.set_ylabel("largest per-axis RMSE (m)")
    ax.set_title(f"agility: {report['scenario']} (x: failed or lost)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
