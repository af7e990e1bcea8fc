"""The paper's figures (SPEC section 9), each overlaying flights as the paper does.

Every function takes ``{label: FlightResult}`` (or one FlightResult, labelled by its
controller) and returns a matplotlib Figure; :func:`save_paper_figures` writes the full set
for one trajectory as PNG, and ``result.plot()`` draws :data:`USUAL` for one flight.
"""

from __future__ import annotations

import functools
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..model.params import RPM_TO_RAD_S  # noqa: E402
from . import canvas  # noqa: E402
from .path_figure import path_speed  # noqa: E402

_STYLES = ("-", "--", ":", "-.")
_COLORS = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange")


def _style(i: int) -> dict:
    return {"color": _COLORS[i % len(_COLORS)], "linestyle": _STYLES[i % len(_STYLES)], "lw": 1.2}


def _first(results: dict):
    return next(iter(results.values()))


def as_flights(results) -> dict:
    """``{label: FlightResult}`` of a dict of them, or of one (labelled by its controller)."""
    if isinstance(results, dict):
        if not results:
            raise ValueError("no flights to draw: pass a FlightResult or a non-empty dict")
        return results
    if hasattr(results, "log"):
        return {results.controller: results}
    raise TypeError(f"expected a FlightResult or a dict of them, got {type(results).__name__}")


def _one_or_many(draw):
    """Let a figure function take one FlightResult as well as ``{label: FlightResult}``."""
    @functools.wraps(draw)
    def wrapper(results, *args, **kwargs):
        return draw(as_flights(results), *args, **kwargs)
    return wrapper


@_one_or_many
def path_3d(results: dict, title: str = ""):
    """3-D reference and flown paths (paper Fig 3, 9)."""
    fig = canvas.figure(figsize=(6.5, 5.5))
    ax = fig.add_subplot(projection="3d")
    ref = _first(results).log.ref_position
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], color="k", lw=2.0, alpha=0.5, label="reference")
    for i, (label, res) in enumerate(results.items()):
        pos = res.log.state[:, 6:9]
        ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], label=label, **_style(i))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8)
    return fig


def _lay_out(fig, title: str = "") -> None:
    """The figure's title and fixed margins (inches, so any size keeps them): measuring
    every tick label for ``tight_layout`` took a third of each figure's time."""
    if title:
        fig.suptitle(title)
    width, height = fig.get_size_inches()
    fig.subplots_adjust(left=0.9 / width, right=1.0 - 0.25 / width, bottom=0.6 / height,
                        top=1.0 - (0.6 if title else 0.4) / height, hspace=0.15, wspace=0.3)


@_one_or_many
def position_velocity(results: dict, title: str = ""):
    """x, y, z position and velocity against the reference (paper Fig 4-6, 10-12)."""
    fig, axes = canvas.subplots(3, 2, figsize=(11, 8), sharex=True)
    first = _first(results).log
    for row, axis in enumerate("xyz"):
        ref_style = {"color": "k", "lw": 2, "alpha": 0.5, "label": "reference"}
        axes[row, 0].plot(first.t, first.ref_position[:, row], **ref_style)
        axes[row, 1].plot(first.t, first.ref_velocity[:, row], **ref_style)
        for i, (label, res) in enumerate(results.items()):
            axes[row, 0].plot(res.log.t, res.log.state[:, 6 + row], label=label, **_style(i))
            axes[row, 1].plot(res.log.t, res.log.velocity[:, row], label=label, **_style(i))
        axes[row, 0].set_ylabel(f"{axis} (m)")
        axes[row, 1].set_ylabel(f"v{axis} (m/s)")
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    axes[0, 0].legend(fontsize=8)
    _lay_out(fig, title)
    return fig


@_one_or_many
def attitude(results: dict, title: str = ""):
    """Roll, pitch, yaw against their references, one column per flight (Fig 7, 13)."""
    fig, axes = canvas.subplots(3, len(results), figsize=(5.5 * len(results), 7.5),
                             sharex=True, squeeze=False)
    for col, (label, res) in enumerate(results.items()):
        log = res.log
        for row, name in enumerate(("roll", "pitch", "yaw")):
            ax = axes[row, col]
            ax.plot(log.t, np.degrees(log.attitude_ref[:, row]), "k", lw=2, alpha=0.5,
                    label="reference")
            ax.plot(log.t, np.degrees(log.state[:, 9 + row]), label=label, **_style(col))
            ax.set_ylabel(f"{name} (deg)")
            ax.legend(fontsize=8)
        axes[-1, col].set_xlabel("t (s)")
    _lay_out(fig, title)
    return fig


@_one_or_many
def inputs(results: dict, title: str = ""):
    """The four inputs U1..U4 (paper Fig 8, 14)."""
    fig, axes = canvas.subplots(4, 1, figsize=(9, 9), sharex=True)
    units = ("U1 (N)", "U2 (N m)", "U3 (N m)", "U4 (N m)")
    for i, (label, res) in enumerate(results.items()):
        for row in range(4):
            axes[row].plot(res.log.t, res.log.inputs[:, row], label=label, **_style(i))
    for row, unit in enumerate(units):
        axes[row].set_ylabel(unit)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t (s)")
    _lay_out(fig, title)
    return fig


@_one_or_many
def rotor_speeds(results: dict, title: str = ""):
    """Commanded rotor speeds with the rotor limits drawn (paper section 5.4.1)."""
    fig, axes = canvas.subplots(4, 1, figsize=(9, 9), sharex=True)
    params = _first(results).params
    for i, (label, res) in enumerate(results.items()):
        for row in range(4):
            axes[row].plot(res.log.t, res.log.rotor_speeds[:, row] / RPM_TO_RAD_S,
                           label=label, **_style(i))
    for row in range(4):
        for limit in (params.rotor_min_rpm, params.rotor_max_rpm):
            axes[row].axhline(limit, color="k", lw=1, ls="--")
        axes[row].set_ylabel(f"rotor {row + 1} (rpm)")
    axes[0].legend(fontsize=8, title="dashed: limits")
    axes[-1].set_xlabel("t (s)")
    _lay_out(fig, title)
    return fig


@_one_or_many
def tracking_error(results: dict, title: str = ""):
    """Position error norm against time, one line per flight."""
    fig, ax = canvas.subplots(figsize=(9, 4))
    for i, (label, res) in enumerate(results.items()):
        err = np.linalg.norm(res.log.state[:, 6:9] - res.log.ref_position, axis=1)
        ax.plot(res.log.t, np.maximum(err, 1e-9), label=label, **_style(i))  # log axis
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|position error| (m)")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title(title)
    _lay_out(fig)
    return fig


@_one_or_many
def disturbance_estimate(results: dict, title: str = ""):
    """Estimated disturbance force (earth, N) and moment (body, N m) against what acts,
    for the flights whose controller estimates one.

    What acts is drawn for the first flight that makes an estimate (or the first flight):
    the paper's disturbance (its constant earth-frame force, its moment with the noise)
    and, when the air pushes, the wind's force and moment on the body (the logged
    ``wind_force``, ``wind_moment``) and their sum, what the estimate should follow. Other
    flights feel nearly the same drag on the same path; their own is in their logs.
    """
    fig, axes = canvas.subplots(3, 2, figsize=(11, 7), sharex=True)
    acting = next((r.log for r in results.values()
                   if not np.isnan(r.log.disturbance_estimate).all()), _first(results).log)
    force, moment = np.nan_to_num(acting.wind_force), np.nan_to_num(acting.wind_moment)
    pushes, turns = bool(np.any(force != 0.0)), bool(np.any(moment != 0.0))
    for row, axis in enumerate("xyz"):
        _draw_acting(axes[row, 0], acting.t, acting.force_earth[:, row], force[:, row], pushes,
                     ("applied (constant part)", "paper's disturbance (constant part)",
                      "wind's force (drag on the body)"), "force")
        _draw_acting(axes[row, 1], acting.t, acting.wrench_body[:, 3 + row], moment[:, row],
                     turns, ("applied (with noise)", "paper's disturbance (with noise)",
                             "wind's moment (rotor aerodynamics)"), "moment")
        for i, (label, res) in enumerate(results.items()):
            est = res.log.disturbance_estimate
            if np.isnan(est).all():
                continue
            axes[row, 0].plot(res.log.t, est[:, row], label=f"{label} estimate", **_style(i))
            axes[row, 1].plot(res.log.t, est[:, 3 + row], label=f"{label} estimate",
                              **_style(i))
        axes[row, 0].set_ylabel(f"F{axis} earth (N)")
        axes[row, 1].set_ylabel(f"M{axis} body (N m)")
    axes[0, 0].legend(fontsize=8)
    axes[0, 1].legend(fontsize=8)
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s)")
    _lay_out(fig, title)
    return fig


def _draw_acting(ax, t, paper, wind, windy: bool, labels: tuple, kind: str) -> None:
    """What acts on one axis: the paper's disturbance ``paper``, and when ``windy`` the
    wind's part ``wind`` and the sum of both (the line to compare the estimate with);
    ``labels``: the paper's part alone, beside the wind's, the wind's; ``kind``: force or
    moment (the lines' gids)."""
    if not windy:
        thick = {"lw": 2, "alpha": 0.5} if kind == "force" else {"lw": 1, "alpha": 0.4}
        ax.plot(t, paper, color="k", label=labels[0], **thick)
        return
    ax.plot(t, paper + wind, color="k", lw=2, alpha=0.5, gid=f"applied total {kind}",
            label=f"applied: paper's disturbance + wind's {kind}")
    ax.plot(t, paper, color="0.45", lw=1, linestyle=(0, (1, 1)), label=labels[1],
            gid=f"paper {kind}")
    ax.plot(t, wind, color="tab:cyan", lw=1, label=labels[2], gid=f"wind {kind}")


@_one_or_many
def estimation(results: dict, title: str = ""):
    """Estimate minus truth for position (mm) and attitude (deg), with the filter's
    +-2 sigma where it reports one, for the flights flown on an estimate."""
    fig, axes = canvas.subplots(3, 2, figsize=(11, 7), sharex=True)
    for i, (label, res) in enumerate(results.items()):
        log = res.log
        if np.isnan(log.estimate).all():
            continue
        err_p = (log.estimate[:, 6:9] - log.state[:, 6:9]) * 1e3
        err_a = np.degrees((log.estimate[:, 9:12] - log.state[:, 9:12] + np.pi)
                           % (2 * np.pi) - np.pi)
        for row in range(3):
            for col, err, scale in ((0, err_p, 1e3), (1, err_a, np.degrees(1.0))):
                ax = axes[row, col]
                ax.plot(log.t, err[:, row], label=label, **_style(i))
                sigma = log.estimate_sigma[:, row + 3 * col] * scale
                if not np.isnan(sigma).all():
                    ax.fill_between(log.t, -2 * sigma, 2 * sigma, alpha=0.15,
                                    color=_style(i)["color"])
    for row, axis in enumerate("xyz"):
        axes[row, 0].set_ylabel(f"{axis} error (mm)")
        axes[row, 1].set_ylabel(f"{'roll pitch yaw'.split()[row]} error (deg)")
    axes[0, 0].legend(fontsize=8, title="shaded: ±2σ")
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s)")
    _lay_out(fig, title)
    return fig


PAPER_FIGURES = {"path3d": path_3d, "position": position_velocity, "attitude": attitude,
                 "inputs": inputs, "rotors": rotor_speeds}
FIGURES = {**PAPER_FIGURES, "error": tracking_error, "disturbance": disturbance_estimate,
           "estimation": estimation, "speed3d": path_speed}


USUAL = ("path3d", "position", "attitude", "inputs", "rotors", "error")
"""The figures ``result.plot()`` draws by default."""


def draw(results, names=USUAL, title: str = "") -> dict:
    """The figures ``names`` (of :data:`FIGURES`) of one flight or ``{label: FlightResult}``.

    Returns
    -------
    dict
        ``{name: matplotlib Figure}``; show them with ``plt.show()`` or save each with
        :func:`save_figure`.
    """
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        from ..validation import ConfigError

        raise ConfigError(f"figure: {unknown[0]!r} is not one of {', '.join(FIGURES)}")
    flights = as_flights(results)
    return {name: FIGURES[name](flights, title=title) for name in names}


PNG_COMPRESS_LEVEL = 1
"""zlib level of the PNGs: level 1 saves about 25 ms of a figure's 0.2-0.3 s against the
default 6, for 7 % more bytes over reproduce's 22 figures (benchmarks/figures.py)."""
FIXED_TITLES = {"axes.titley": 1.0}
"""Axes titles at a fixed height: matplotlib's automatic title placement measures every
tick label of the axes (a tenth of the drawing time under cProfile); these figures put no
tick labels above their axes, so the fixed place is the same place."""


def save_figure(fig, path: Path) -> Path:
    """Write ``fig`` as PNG and close it."""
    fig.savefig(path, dpi=110, pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    canvas.release(fig)
    return path


def render(job: tuple) -> Path:
    """Draw and save one figure: ``(name in FIGURES, {label: result}, title, path)``.

    A plain function of picklable arguments, so figures can be drawn in worker processes;
    each draws on the canvas of the process's last figure of the same shape
    (:mod:`quadmpc.outputs.canvas`).
    """
    name, results, title, path = job
    with plt.rc_context(FIXED_TITLES), canvas.reusing():  # rc read when axes are made
        fig = FIGURES[name](results, title=title)
    return save_figure(fig, Path(path))


def render_batch(jobs: list[tuple]) -> list[Path]:
    """:func:`render` of several figures in turn (a pool job): figures of one kind drawn
    in one process share one canvas, where spread over processes each would make its own."""
    return [render(job) for job in jobs]


def warm_up(shapes: dict[str, int], draw: tuple[str, ...] = ("error",)) -> None:
    """Make the kept canvas of each figure of ``shapes`` ({name in FIGURES: number of
    flights}) on flat two-sample flights, drawing those in ``draw``, writing none.

    This process then holds those canvases (:mod:`quadmpc.outputs.canvas`), and the fonts
    and mathtext parser that drawing the (log-scaled) error figure loads; so does every
    worker process forked from it afterwards: ``reproduce`` warms up while another process
    flies. (Drawing every figure here would save its workers less than it costs.)
    """
    flat = _flat_flight()
    with plt.rc_context(FIXED_TITLES), canvas.reusing():
        for name, count in shapes.items():
            fig = FIGURES[name]({f"flight {i}": flat for i in range(count)}, title="warm-up")
            if name in draw:
                fig.canvas.draw()
            canvas.release(fig)


def _flat_flight():
    """A flight result of two samples, one second apart, every logged value zero."""
    from dataclasses import fields

    from ..model.params import QuadrotorParams
    from ..simulation.results import FlightLog, FlightResult

    log = FlightLog.allocate(2)
    for field in fields(log):
        getattr(log, field.name)[...] = 0
    log.t[:] = (0.0, 1.0)
    return FlightResult(log, QuadrotorParams(), "ok", "", float("nan"), "warm-up", np.zeros(0))


def paper_figure_jobs(results: dict, out_dir: Path, prefix: str) -> list[tuple]:
    """The :func:`render` jobs for every figure of :data:`PAPER_FIGURES`."""
    return [(name, results, prefix, out_dir / f"{prefix}_{name}.png") for name in PAPER_FIGURES]


def save_paper_figures(results: dict, out_dir: Path, prefix: str) -> list[Path]:
    """Write every figure of :data:`PAPER_FIGURES` as ``{prefix}_{figure}.png``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    return [render(job) for job in paper_figure_jobs(results, out_dir, prefix)]
