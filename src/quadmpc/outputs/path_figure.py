"""The 3-D path coloured by speed: where on a user's path the vehicle goes fast."""

from __future__ import annotations

import numpy as np
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from . import canvas


def path_speed(results: dict, title: str = ""):
    """The reference path in 3-D coloured by its speed (m/s, colour bar), the flown paths
    over it as thin lines; ``results`` is ``{label: FlightResult}``."""
    fig = canvas.figure(figsize=(7.0, 5.5))
    ax = fig.add_subplot(projection="3d")
    first = next(iter(results.values())).log
    ref, speed = first.ref_position, np.linalg.norm(first.ref_velocity, axis=1)
    segments = np.stack([ref[:-1], ref[1:]], axis=1) if len(ref) > 1 else np.zeros((0, 2, 3))
    lines = Line3DCollection(segments, cmap="viridis", linewidths=3.0)
    lines.set_array(0.5 * (speed[:-1] + speed[1:]) if len(speed) > 1 else np.zeros(0))
    ax.add_collection3d(lines)
    for label, res in results.items():
        pos = res.log.state[:, 6:9]
        ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], lw=0.8, color="k", alpha=0.6,
                label=f"{label} (flown)")
    points = np.vstack([ref] + [r.log.state[:, 6:9] for r in results.values()])
    if len(points):
        low, high = np.nanmin(points, axis=0), np.nanmax(points, axis=0)
        pad = np.maximum(0.05 * (high - low), 0.1)
        ax.set_xlim(low[0] - pad[0], high[0] + pad[0])
        ax.set_ylim(low[1] - pad[1], high[1] + pad[1])
        ax.set_zlim(low[2] - pad[2], high[2] + pad[2])
    fig.colorbar(lines, ax=ax, shrink=0.7, pad=0.1, label="reference speed (m/s)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8)
    return fig
