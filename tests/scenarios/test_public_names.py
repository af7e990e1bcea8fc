"""Names code was written against stay where they were: the settings classes, ``fly`` and
``make_estimator`` from the scenarios (each the object of the module it lives in, imported
when first asked, from a layer at or below the scenarios'), the report's tables and the
built-in lists (read from the registry); and ``Scenario``, its sections from the registry,
is a frozen dataclass that pickles, copies and replaces field by field."""

import copy
import dataclasses
import importlib
import pickle

import pytest

from test_layering import layer_of

import quadmpc.scenarios as scenarios
from quadmpc.scenarios import _SECTIONS, Scenario, builtin, scenario_to_table

MOVED = {
    "quadmpc.scenarios": {
        "PositionSettings": "quadmpc.controllers.lpv_mpc.position",
        "OffsetFreeSettings": "quadmpc.controllers.lpv_mpc.disturbance_observer",
        "LqrSettings": "quadmpc.controllers.baselines.lqr",
        "Se3Settings": "quadmpc.controllers.baselines.se3",
        "TinyMpcSettings": "quadmpc.controllers.baselines.tinympc_peer",
        "NmpcSettings": "quadmpc.controllers.baselines.nmpc",
        "fly": "quadmpc.simulation.flight", "make_estimator": "quadmpc.estimation",
        "rotor_inputs_on_path": "quadmpc.model.flatness",
        "net_rotor_speed": "quadmpc.model.mixer",
        "rotor_speeds_from_inputs": "quadmpc.model.mixer"},
    "quadmpc.outputs.report_html": {"BUILT_CHEAPLY": "quadmpc.outputs.flight_config",
                                    "CONTROLLER_SECTIONS": "quadmpc.outputs.flight_config"},
    "quadmpc.trajectories": {"FlatOutputs": "quadmpc.model.flatness"},
}
"""Public names (at ae2da45, before the layout's second step) -> the module each lives in."""


@pytest.mark.parametrize("module, name, home", [(m, n, h) for m, names in MOVED.items()
                                                for n, h in names.items()])
def test_a_name_that_moved_imports_from_where_it_was(module, name, home):
    here, there = importlib.import_module(module), importlib.import_module(home)
    assert getattr(here, name) is getattr(there, name) or (
        getattr(here, name) == getattr(there, name) and name.isupper())  # a table: equal
    assert name in dir(here) or module != "quadmpc.scenarios"  # listed where there are many
    assert layer_of(home) <= layer_of(module)  # no upward import, whatever the AST sees


def test_the_scenarios_give_each_sections_settings_class_and_refuse_an_unknown_name():
    classes = {cls.__name__ for cls in _SECTIONS.values()}
    assert set(MOVED["quadmpc.scenarios"]) - set(scenarios._ELSEWHERE) < classes
    with pytest.raises(AttributeError, match="quadmpc.scenarios.*has no attribute 'nope'"):
        scenarios.nope  # noqa: B018
    with pytest.raises(ImportError):
        from quadmpc.scenarios import nope  # noqa: F401


def test_the_built_in_lists_keep_their_names_read_from_the_registry():
    from quadmpc.catalog import DESCRIPTIONS, controllers
    from quadmpc.cli_agility import DEFAULT_CONTROLLERS
    from quadmpc.controllers.registry import controllers_in
    from quadmpc.export.data import EXPORTABLE
    from quadmpc.outputs.flight_config import BUILT_CHEAPLY, CONTROLLER_SECTIONS

    assert DESCRIPTIONS == controllers() and "the paper's cascade" in DESCRIPTIONS["lpv-mpc"]
    assert DEFAULT_CONTROLLERS == controllers_in("agility")
    assert EXPORTABLE == ("lpv-mpc-of", "lpv-mpc")  # the export's default first
    assert BUILT_CHEAPLY == ("lqr", "lqr-i", "se3")
    assert CONTROLLER_SECTIONS["lpv-mpc-of"] == ("position", "mpc", "offset_free")


def test_a_scenario_is_a_frozen_dataclass_that_pickles_copies_and_replaces():
    s = builtin("circle-disturbed").with_(controller="lpv-mpc-of", offset_free={"preview": True},
                                          lqr={"sample_time": 0.01})
    assert Scenario.__dataclass_params__.frozen and Scenario.__module__ == "quadmpc.scenarios"
    assert [f.name for f in dataclasses.fields(Scenario)][:9] == [
        "name", "trajectory", "controller", "duration", "plant_step", "start",
        "takeoff_position", "seed", "steady_from"]
    assert [f.name for f in dataclasses.fields(Scenario)][9:] == list(_SECTIONS)
    assert repr(s).startswith("Scenario(name='circle', trajectory=Circle(")
    for again in (pickle.loads(pickle.dumps(s)), copy.deepcopy(s)):
        assert type(again) is Scenario and scenario_to_table(again) == scenario_to_table(s)
        assert again.offset_free == s.offset_free and again.lqr == s.lqr  # a path: itself only
    changed = dataclasses.replace(s, lqr=builtin("circle").lqr, seed=3)
    assert changed.lqr.sample_time != s.lqr.sample_time and changed.seed == 3
    assert changed.offset_free == s.offset_free
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.lqr = changed.lqr
    assert Scenario(name="x", trajectory=s.trajectory).lqr == builtin("circle").lqr
