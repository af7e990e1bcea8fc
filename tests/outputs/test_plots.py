"""Figures drawn on a kept canvas (quadmpc.outputs.canvas) are the fresh figures, pixel for
pixel, whatever figure of the same shape was drawn on it before."""

import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image

from quadmpc.estimation import EstimatorSettings
from quadmpc.outputs import canvas, plots
from quadmpc.scenarios import builtin, simulate


@pytest.fixture(scope="module")
def flight_sets():
    """Two different sets of flights (the second shorter, disturbed, other controllers),
    of two flights each: the attitude figure's shape is one column per flight."""
    def fly(name, controller, duration, **changes):
        return simulate(builtin(name).with_(controller=controller, duration=duration,
                                            steady_from=None, **changes), seed=1)

    ekf = EstimatorSettings(kind="ekf")
    first = {"lpv-mpc-of": fly("circle", "lpv-mpc-of", 6.0, estimator=ekf),
             "lqr": fly("circle", "lqr", 6.0, estimator=ekf)}
    second = {"lpv-mpc-of": fly("helix-disturbed", "lpv-mpc-of", 4.0),
              "lqr-i": fly("helix-disturbed", "lqr-i", 4.0, estimator=ekf)}
    return first, second


def _pixels(path):
    return np.asarray(Image.open(path))


@pytest.fixture(scope="module")
def fresh_figures(flight_sets, tmp_path_factory):
    """Each figure of the second set drawn on a fresh canvas, as pixels: what a kept or a
    warm canvas must draw. Drawn once for the tests below (no test here changes
    matplotlib's settings, and nothing else in the suite does)."""
    _, second = flight_sets
    folder = tmp_path_factory.mktemp("fresh")
    fresh = {}
    for name in plots.FIGURES:
        canvas.forget()
        plots.render((name, second, "", folder / f"{name}.png"))  # a fresh canvas
        fresh[name] = _pixels(folder / f"{name}.png")
    canvas.forget()
    return fresh


@pytest.mark.slow
def test_a_kept_canvas_draws_the_fresh_figure(flight_sets, fresh_figures, tmp_path):
    first, second = flight_sets
    canvas.forget()
    for name in plots.FIGURES:
        # the error figure titles its axes, the others the figure: title, then none
        earlier = (name, first, "first set", tmp_path / f"{name}_a.png")
        later = (name, second, "", tmp_path / f"{name}_b.png")
        plots.render(earlier)
        plots.render(later)  # on the kept canvas of the same shape
        assert len(canvas._KEPT) == 1  # both drew on one canvas
        assert np.array_equal(_pixels(later[3]), fresh_figures[name]), name
        canvas.forget()


def test_figures_outside_render_are_new_and_closed_by_save(flight_sets, tmp_path):
    first, _ = flight_sets
    canvas.forget()
    a, b = plots.tracking_error(first), plots.tracking_error(first)
    assert a is not b
    open_before = len(plt.get_fignums())
    plots.save_figure(a, tmp_path / "a.png")
    plots.save_figure(b, tmp_path / "b.png")
    assert len(plt.get_fignums()) == open_before - 2
    assert not canvas._KEPT


@pytest.mark.slow
@pytest.mark.parametrize("drawn", ["error", "every"])
def test_figures_drawn_after_the_warm_up_are_the_fresh_figures(flight_sets, fresh_figures,
                                                               tmp_path, drawn):
    """reproduce's workers draw, one after another, on canvases the warm-up built on flat
    flights (drawing the error figure there, as reproduce does, or every figure)."""
    _, second = flight_sets
    canvas.forget()
    plots.warm_up({name: len(second) for name in plots.FIGURES},
                  draw=tuple(plots.FIGURES) if drawn == "every" else ("error",))
    shapes = len(canvas._KEPT)  # figures of one layout share a canvas
    assert shapes > 1
    warm = {}
    for name in plots.FIGURES:
        plots.render((name, second, "", tmp_path / f"{name}.png"))
        warm[name] = _pixels(tmp_path / f"{name}.png")
    assert len(canvas._KEPT) == shapes  # each drawn on a warm canvas, none added
    canvas.forget()
    for name in plots.FIGURES:
        assert np.array_equal(warm[name], fresh_figures[name]), name
