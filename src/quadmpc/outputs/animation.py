"""``quadmpc animate``: a flight in 3-D, frame by frame (MP4 or GIF).

Each panel draws the vehicle at its logged position and attitude (arms drawn
``arm_scale`` times their length so the vehicle shows at the scale of the path),
the rotors coloured by their commanded speed between the rotor limits, the
reference path and the flown trail, and a text line with the time, the tracking
error and, when logged, the wind and the estimated disturbance force (drawn as
arrows too). Several flights go side by side, one panel each. MP4 goes through
the ffmpeg that ``imageio-ffmpeg`` ships; without it, or for a ``.gif`` name,
Pillow writes a GIF.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..model.mixer import rotor_geometry
from ..model.params import RPM_TO_RAD_S, QuadrotorParams
from ..model.dynamics import rotation_matrix
from ..validation import ConfigError

BODY_COLOR = "#ff00ff"  # a colour nothing else uses: the tests find the body by it


@dataclass(frozen=True)
class AnimationSettings:
    """Frame timing and view.

    Attributes
    ----------
    fps : float
        Frames per second of the video.
    speed : float
        Flight seconds per video second.
    start, end : float or None
        Flight time window (s); None: the whole flight.
    arm_scale : float
        Drawn arm length / real arm length.
    elevation, azimuth : float
        View angles (deg).
    dpi : int
        Resolution of the 6.4 x 4.8 in (per panel) frames.
    """

    fps: float = 20.0
    speed: float = 1.0
    start: float = 0.0
    end: float | None = None
    arm_scale: float = 3.0
    elevation: float = 25.0
    azimuth: float = -60.0
    dpi: int = 80

    def __post_init__(self) -> None:
        for name, low, high in (("fps", 0.1, 240.0), ("speed", 1e-3, 1e3),
                                ("arm_scale", 0.1, 100.0)):
            value = getattr(self, name)
            if not (math.isfinite(value) and low <= value <= high):
                raise ConfigError(f"--{name.replace('_', '-')}: must be in {low:g}..{high:g}, "
                                  f"got {value!r}")
        if not (math.isfinite(self.start) and self.start >= 0):
            raise ConfigError(f"--start: must be >= 0, got {self.start!r}")
        if self.end is not None and not (math.isfinite(self.end) and self.end > self.start):
            raise ConfigError(f"--end: must be after --start ({self.start:g} s), got {self.end!r}")


def frame_indices(t: np.ndarray, settings: AnimationSettings) -> np.ndarray:
    """The log row drawn in each frame: the last sample at or before each frame's time."""
    end = t[-1] if settings.end is None else min(settings.end, t[-1])
    if settings.start > end:
        raise ConfigError(f"--start: {settings.start:g} s is after the flight's end ({end:g} s)")
    times = np.arange(settings.start, end + 1e-9, settings.speed / settings.fps)
    return np.clip(np.searchsorted(t, times + 1e-9, side="right") - 1, 0, len(t) - 1)


def _writer(path: Path, fps: float):
    from matplotlib import animation

    if path.suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg
        except ImportError:
            raise ConfigError(f"--out: {path.name}: MP4 needs imageio-ffmpeg "
                              f"(pip install imageio-ffmpeg), or name a .gif") from None
        import matplotlib

        matplotlib.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
        return animation.FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
    if path.suffix.lower() == ".gif":
        return animation.PillowWriter(fps=fps)
    raise ConfigError(f"--out: {path.name}: name a .mp4 or .gif file")


def default_video_name() -> str:
    """``animation.mp4`` when ffmpeg is available (imageio-ffmpeg), else ``animation.gif``."""
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return "animation.gif"
    return "animation.mp4"


class _Panel:
    """One flight's artists in one 3-D axes."""

    def __init__(self, ax, label: str, log, params: QuadrotorParams, arm_scale: float):
        from matplotlib import cm

        self.ax, self.log, self.params = ax, log, params
        self.arms = rotor_geometry(params) * arm_scale
        pos, ref = log.state[:, 6:9], log.ref_position
        both = np.vstack([pos, ref])
        lo, hi = both.min(axis=0), both.max(axis=0)
        centre, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1.0) + 0.5
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.set_title(label, fontsize=10)
        from matplotlib.ticker import MaxNLocator

        ax.grid(False)  # with fewer ticks: a third of the drawing time per frame
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(MaxNLocator(4))
        ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], color="0.6", lw=1.0, ls="--")
        (self.trail,) = ax.plot([], [], [], color="tab:blue", lw=1.2)
        self.body = [ax.plot([], [], [], color=BODY_COLOR, lw=3, antialiased=False)[0]
                     for _ in range(2)]
        self.rotors = ax.scatter([0] * 4, [0] * 4, [0] * 4, s=40, c=[0.5] * 4, cmap=cm.viridis,
                                 vmin=0.0, vmax=1.0, depthshade=False)
        self.text = ax.text2D(0.02, 0.95, "", transform=ax.transAxes, fontsize=8)
        # arrows as plain lines (updating a quiver means rebuilding it every frame)
        self.wind_arrow = ax.plot([], [], [], color="tab:cyan", lw=2)[0]
        self.force_arrow = ax.plot([], [], [], color="tab:red", lw=2)[0]
        self.scale = half / 4

    def draw(self, k: int) -> None:
        log, p = self.log, self.params
        s = log.state[k]
        R = rotation_matrix(s[9], s[10], s[11])
        hubs = s[6:9] + self.arms @ R.T
        for line, (a, b) in zip(self.body, ((0, 2), (1, 3))):
            line.set_data_3d([hubs[a, 0], hubs[b, 0]], [hubs[a, 1], hubs[b, 1]],
                             [hubs[a, 2], hubs[b, 2]])
        rpm = log.rotor_speeds[k] / RPM_TO_RAD_S
        level = np.clip((rpm - p.rotor_min_rpm) / (p.rotor_max_rpm - p.rotor_min_rpm), 0, 1)
        self.rotors._offsets3d = (hubs[:, 0], hubs[:, 1], hubs[:, 2])
        self.rotors.set_array(level)
        self.trail.set_data_3d(log.state[:k + 1, 6], log.state[:k + 1, 7], log.state[:k + 1, 8])
        error = float(np.linalg.norm(s[6:9] - log.ref_position[k]))
        words = [f"t = {log.t[k]:5.1f} s", f"error {error * 100:5.1f} cm"]
        wind = log.wind[k]
        if np.any(wind != 0) and np.all(np.isfinite(wind)):
            words.append(f"wind {np.linalg.norm(wind):.1f} m/s")
        self._arrow(self.wind_arrow, s[6:9], wind)
        force = log.disturbance_estimate[k, :3]
        if np.all(np.isfinite(force)):
            words.append(f"est. force {np.linalg.norm(force):.2f} N")
        self._arrow(self.force_arrow, s[6:9], force)
        self.text.set_text("   ".join(words))

    def _arrow(self, line, origin, vector) -> None:
        """A line from ``origin`` along ``vector`` (scaled to the view), or none."""
        norm = float(np.linalg.norm(vector)) if np.all(np.isfinite(vector)) else 0.0
        if norm == 0.0:
            line.set_data_3d([], [], [])
            return
        tip = origin + vector / norm * self.scale
        line.set_data_3d([origin[0], tip[0]], [origin[1], tip[1]], [origin[2], tip[2]])


def animate(flights: dict, path: Path, settings: AnimationSettings = AnimationSettings(),
            progress: bool = True) -> tuple[Path, int]:
    """Render ``{label: (log, params)}`` side by side into ``path`` (.mp4 or .gif).

    Returns the path and the number of frames written.
    """
    import matplotlib.pyplot as plt
    from tqdm import tqdm

    from . import plots  # noqa: F401  (selects the Agg backend)

    first_log = next(iter(flights.values()))[0]
    indices = frame_indices(first_log.t, settings)
    writer = _writer(path, settings.fps)
    n = len(flights)
    fig = plt.figure(figsize=(6.4 * n, 4.8), dpi=settings.dpi)
    panels = []
    for i, (label, (log, params)) in enumerate(flights.items()):
        ax = fig.add_subplot(1, n, i + 1, projection="3d")
        ax.view_init(elev=settings.elevation, azim=settings.azimuth)
        panels.append(_Panel(ax, label, log, params, settings.arm_scale))
    fig.tight_layout()
    with writer.saving(fig, str(path), dpi=settings.dpi):
        for k in tqdm(indices, unit="frame", disable=None if progress else True,
                      desc="rendering", leave=False):
            for panel in panels:
                panel.draw(min(int(k), len(panel.log.t) - 1))
            writer.grab_frame()
    plt.close(fig)
    return path, len(indices)


def log_from_dataframe(df):
    """The arrays :class:`_Panel` draws, from a flight's Parquet log (docs/outputs.md)."""
    from types import SimpleNamespace

    from ..model.state import STATE_NAMES

    def cols(names):
        return np.column_stack([df[n].to_numpy(float) for n in names])

    nan6 = np.full((len(df), 6), np.nan)
    return SimpleNamespace(
        t=df["t"].to_numpy(float), state=cols(STATE_NAMES),
        ref_position=cols(["x_ref", "y_ref", "z_ref"]),
        rotor_speeds=cols([f"rotor{i}_rpm" for i in range(1, 5)]) * RPM_TO_RAD_S,
        wind=cols(["wind_x", "wind_y", "wind_z"]),
        disturbance_estimate=cols([f"dhat_{n}" for n in ("fx_earth", "fy_earth", "fz_earth",
                                                         "mx_body", "my_body", "mz_body")])
        if "dhat_fx_earth" in df else nan6)


def load_logged_flight(parquet: Path):
    """(log, params, label) of a flight written by run / reproduce / compare."""
    import json

    import pandas as pd

    from ..scenarios import scenario_from_table

    config_path = parquet.with_suffix("").with_suffix(".config.json")
    if not parquet.is_file():
        raise ConfigError(f"{parquet}: no such flight log")
    try:
        df = pd.read_parquet(parquet)
    except Exception as exc:  # pyarrow raises several types for a file that is not Parquet
        raise ConfigError(f"{parquet}: not a flight log: {exc}") from None
    params = QuadrotorParams()
    label = parquet.stem
    if config_path.is_file():
        table = json.loads(config_path.read_text())
        table.pop("seed", None)
        scenario = scenario_from_table(table)
        params, label = scenario.params, f"{scenario.label} / {scenario.controller}"
    return log_from_dataframe(df), params, label
