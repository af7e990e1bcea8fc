"""The Python API a user can guess: what exists, listed; settings merged and checked by
``with_``; hints for misspelled and misplaced keys; figures of one flight."""

import subprocess
import sys

import pytest

import quadmpc
from quadmpc import ConfigError, builtin


def test_dir_lists_the_public_names_and_import_stays_cheap():
    names = dir(quadmpc)
    assert {"simulate", "builtin", "Scenario", "scenarios", "controllers", "plots",
            "ConfigError", "FlightResult"} <= set(names)
    assert not [n for n in names if n.startswith("_") and n != "__version__"]
    loaded = subprocess.run([sys.executable, "-c", "import sys, quadmpc; dir(quadmpc); "
                             "print('numpy' in sys.modules)"], capture_output=True, text=True,
                            check=True).stdout.strip()
    assert loaded == "False"  # listing names imports nothing heavy


def test_the_listings_have_one_line_for_everything_that_exists():
    from quadmpc.controllers.registry import CONTROLLERS
    from quadmpc.scenarios import BUILTINS

    listed = quadmpc.controllers()
    assert list(listed) == list(CONTROLLERS)
    assert all(line and "\n" not in line for line in listed.values())
    assert list(quadmpc.scenarios()) == list(BUILTINS)
    assert "one of the paper's four" in quadmpc.scenarios()["circle-disturbed"]
    assert quadmpc.scenarios.builtin is builtin  # still the module it was


def test_a_users_own_controller_is_listed_with_its_docstring():
    from quadmpc.controllers.registry import CONTROLLERS

    def mine(scenario):
        """My PID on the position error."""
        return CONTROLLERS["lqr"](scenario)

    CONTROLLERS["my-pid"] = mine
    try:
        assert quadmpc.controllers()["my-pid"] == "My PID on the position error."
    finally:
        del CONTROLLERS["my-pid"]


def test_with_merges_nested_settings_into_the_current_ones():
    base = builtin("circle")
    s = base.with_(params={"mass": 0.8}, trajectory={"frequency": 0.1},
                   plant={"motor_dynamics": True})
    assert s.params.mass == 0.8 and s.params.ixx == base.params.ixx  # the rest is kept
    assert s.trajectory.frequency == 0.1 and s.trajectory.radius == base.trajectory.radius
    assert s.plant.motor_dynamics and s.trajectory.sample(1.0).position.shape == (3,)
    lemniscate = base.with_(trajectory={"kind": "lemniscate"})
    assert type(lemniscate.trajectory).__name__ == "Lemniscate"


@pytest.mark.parametrize("changes, message", [
    ({"params": {"mass": -1.0}}, "params.mass: must be > 0"),
    ({"params": {"mas": 0.8}}, "params.mas: unknown setting; did you mean mass?"),
    ({"duraton": 10.0}, "duraton: unknown setting; did you mean duration?"),
    ({"params": {"motor_dynamics": True}}, "belongs in [plant] (plant.motor_dynamics)"),
    ({"params": 0.8}, "params: expected a dict of settings or a QuadrotorParams"),
    ({"trajectory": {"frequncy": 0.1}}, "trajectory.frequncy: unknown setting; did you mean"),
    ({"duration": "long"}, "duration: expected a number, got 'long'"),
    ({"controller": "lqx"}, "did you mean lqr?"),
])
def test_with_refuses_a_bad_key_or_value_in_one_line(changes, message):
    with pytest.raises(ConfigError, match=None) as caught:
        builtin("circle").with_(**changes)
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_a_scenario_file_gets_the_same_hints(tmp_path):
    from quadmpc.scenarios import load_scenario

    for text, message in (("duraton = 3.0\n", "duraton: unknown setting; did you mean "
                                              "duration?"),
                          ("[params]\nmotor_dynamics = true\n", "belongs in [plant]"),
                          ("colour = 1\n", "colour: unknown setting; known: ")):
        path = tmp_path / "s.toml"
        path.write_text(text)
        with pytest.raises(ConfigError) as caught:
            load_scenario(path)
        assert message in str(caught.value)


@pytest.fixture(scope="module")
def hover():
    from quadmpc import simulate

    result = simulate(builtin("hover").with_(duration=1.0, controller="lqr"))
    assert result.status == "ok"
    return result


def test_result_plot_draws_the_usual_figures_and_plots_take_one_result(hover):
    from quadmpc import plots

    figures = hover.plot()
    assert list(figures) == list(plots.USUAL)
    legend = figures["path3d"].axes[0].get_legend()
    assert [t.get_text() for t in legend.get_texts()] == ["reference", "lqr"]
    one, many = plots.path_3d(hover), plots.path_3d({"lqr": hover, "again": hover})
    assert len(one.axes[0].lines) == 2 and len(many.axes[0].lines) == 3
    with pytest.raises(ConfigError, match="figure: 'bode'"):
        hover.plot(["bode"])
    with pytest.raises(TypeError, match="FlightResult"):
        plots.attitude([hover])
    for fig in [*figures.values(), one, many]:
        plots.plt.close(fig)


def test_a_misspelled_or_misplaced_scenario_name_gets_a_hint(tmp_path, monkeypatch):
    import quadmpc

    with pytest.raises(quadmpc.ConfigError, match=r"did you mean circle\?"):
        quadmpc.builtin("circel")
    monkeypatch.chdir(tmp_path)  # no file named hover here
    with pytest.raises(quadmpc.ConfigError, match=r"quadmpc\.builtin\('hover'\)"):
        quadmpc.load_scenario("hover")
