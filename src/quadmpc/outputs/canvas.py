"""Figures kept between the renders of one process.

matplotlib spends much of one of quadmpc's figures making its axes, ticks and tick labels.
When a process draws many figures of the same few shapes (``reproduce`` draws 22 in two
workers, ``compare`` its overlay figures in one process), each new figure of a shape can
take the last one's figure, axes and ticks, cleared of everything the figure functions
draw: with the PNG level and the fixed titles of :mod:`quadmpc.outputs.plots`,
reproduce's figures take 0.66 of the CPU time fresh ones do (``benchmarks/figures.py``).
Inside :func:`reusing` the figure functions of :mod:`quadmpc.outputs.plots` do so; outside
it (a user calling ``plots.path_3d``) every call makes a new figure. ``tests/outputs/test_plots.py``
checks that a figure drawn on a kept canvas is the fresh one, pixel for pixel.
"""

from __future__ import annotations

from contextlib import contextmanager

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

_KEPT: dict[tuple, object] = {}
"""The figure (or ``(figure, axes)``) kept per call shape, while :func:`reusing`."""
_REUSING = [False]


@contextmanager
def reusing():
    """Within the block, :func:`subplots` and :func:`figure` hand out kept figures."""
    before, _REUSING[0] = _REUSING[0], True
    try:
        yield
    finally:
        _REUSING[0] = before


def _key(kind: str, args: tuple, kwargs: dict) -> tuple:
    return kind, repr(args), repr(sorted(kwargs.items()))


def subplots(*args, **kwargs):
    """``plt.subplots``, or the kept figure and axes of this shape, cleared."""
    if not _REUSING[0]:
        return plt.subplots(*args, **kwargs)
    key = _key("subplots", args, kwargs)
    if key in _KEPT:
        fig, axes = _KEPT[key]
        _clear(fig)
        return fig, axes
    _KEPT[key] = made = plt.subplots(*args, **kwargs)
    return made


def figure(**kwargs):
    """``plt.figure``, or the kept figure of this size with its axes removed (the caller
    adds its own, as a 3-D axes needs)."""
    if not _REUSING[0]:
        return plt.figure(**kwargs)
    key = _key("figure", (), kwargs)
    if key in _KEPT:
        fig = _KEPT[key]
        for ax in list(fig.axes):
            fig.delaxes(ax)
        _clear(fig)
        return fig
    _KEPT[key] = fig = plt.figure(**kwargs)
    return fig


def release(fig) -> None:
    """Done with ``fig``: close it, unless it is kept for the next figure of its shape."""
    kept = {id(v[0] if isinstance(v, tuple) else v) for v in _KEPT.values()}
    if id(fig) not in kept:
        plt.close(fig)


def forget() -> None:
    """Close every kept figure."""
    for kept in _KEPT.values():
        plt.close(kept[0] if isinstance(kept, tuple) else kept)
    _KEPT.clear()


def _clear(fig) -> None:
    """Remove what the figure functions add (data, reference lines, bands, legends,
    titles) and give the axes back their defaults (linear scale, autoscaled limits)."""
    if fig.get_suptitle():
        fig.suptitle("")
    for ax in fig.axes:
        for artist in (*ax.lines, *ax.collections, *ax.patches, *ax.texts):
            artist.remove()
        if ax.legend_ is not None:
            ax.legend_.remove()
        ax.set_title("")
        if ax.name != "3d":
            ax.set_yscale("linear")
        ax.relim()
        ax.autoscale(True)
