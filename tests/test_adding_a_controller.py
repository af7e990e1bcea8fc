"""Adding a controller is one module and one registry entry: a controller written outside
the package (tests/hover_pd.py) flies, compares and sweeps by name once registered, with
its own sample time rule and, registered before the scenarios are built, its own TOML
section; its entry puts it in the built-in lists it names (the commands' defaults, its line
in ``quadmpc controllers``, its slowest loop for ``margins``) and in no other; and each
built-in entry says what the rest of the package reads off it."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hover_pd import HoverPd, HoverPdSettings
from quadmpc import catalog, cli_agility
from quadmpc.cli import build_parser
from quadmpc.controllers.registry import (CONTROLLERS, LISTS, ControllerEntry,
                                          controller_sample_time, controllers_in,
                                          settings_sections)
from quadmpc.experiments.campaign import campaign_from_table
from quadmpc.experiments.compare import DEFAULT_CONTROLLERS, run_comparison
from quadmpc.experiments.reproduce import REPRODUCE_CONTROLLERS
from quadmpc.experiments.margins import outer_period
from quadmpc.experiments.sweep import sweep
from quadmpc.export.data import EXPORTABLE, _check_exportable
from quadmpc.outputs import flight_config
from quadmpc.precompile import ALL_CONTROLLERS
from quadmpc.scenarios import _SECTIONS, Scenario, builtin, simulate
from quadmpc.simulation.flight import KERNELS
from quadmpc.validation import ConfigError

TESTS = Path(__file__).resolve().parent


@pytest.fixture
def hover_pd():
    CONTROLLERS["hover-pd"] = ControllerEntry(lambda s: HoverPd(s.model_params),
                                              lambda s: HoverPdSettings().sample_time)
    try:
        yield builtin("hover").with_(controller="hover-pd", duration=4.0, start="takeoff",
                                     takeoff_position=(0.5, -0.3, 4.0), steady_from=None)
    finally:
        del CONTROLLERS["hover-pd"]


def test_a_registered_controller_flies_compares_and_sweeps(hover_pd, tmp_path):
    assert controller_sample_time(hover_pd) == 0.02
    result = simulate(hover_pd)
    assert result.status == "ok" and result.controller == "hover-pd"
    error = np.linalg.norm(result.log.state[:, 6:9] - result.log.ref_position, axis=1)
    assert error[-1] < 0.2 * error[0]  # it flew to the reference: the PD, not a stand-in
    assert np.allclose(np.diff(result.log.t), 0.02)
    rows, _ = run_comparison([hover_pd], controllers=("hover-pd",), workers=1)
    assert [(r["controller"], r["status"]) for r in rows] == [("hover-pd", "ok")]
    assert rows[0]["rmse_z"] == pytest.approx(result.rmse()["z"])
    campaign = campaign_from_table({"name": "pd", "seeds": 2, "duration": 1.0,
                                    "grid": {"controller": ["hover-pd"], "scenario": ["hover"]}})
    swept = sweep(campaign, tmp_path / "sweep", workers=1, progress=False)
    assert (swept.flown, swept.stored, swept.failed) == (2, 2, 0)


def test_a_section_registered_before_the_scenarios_are_built_is_a_field_and_a_toml_table(
        tmp_path):
    (tmp_path / "pd.toml").write_text('base = "hover"\ncontroller = "hover-pd"\n'
                                      'duration = 1.0\n[hover_pd]\nsample_time = 0.05\n')
    probe = f"""
import sys
sys.path.insert(0, {str(TESTS)!r})
from quadmpc.controllers.registry import CONTROLLERS, ControllerEntry
CONTROLLERS["hover-pd"] = ControllerEntry(
    lambda s: __import__("hover_pd").HoverPd(s.model_params, s.hover_pd),
    "hover_pd.sample_time", sections=(("hover_pd", "hover_pd:HoverPdSettings"),))
from quadmpc.scenarios import load_scenario, scenario_to_table, simulate
s = load_scenario({str(tmp_path / "pd.toml")!r})
r = simulate(s)
faster = s.with_(hover_pd={{"sample_time": 0.01}})
import dataclasses, pickle
again = pickle.loads(pickle.dumps(faster))  # as a Dask campaign ships it
same = [scenario_to_table(x) == scenario_to_table(faster) for x in (
    again, dataclasses.replace(s, hover_pd=again.hover_pd))]  # a path is equal to itself only
print(s.hover_pd.sample_time, r.status, len(r.log.t), faster.hover_pd.sample_time, *same)
try:
    s.with_(hover_pd={{"sample_tme": 0.01}})
except Exception as e:
    print(type(e).__name__, e)
"""
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    assert out[0] == "0.05 ok 20 0.01 True True"
    assert out[1] == "ConfigError hover_pd.sample_tme: unknown setting; did you mean sample_time?"


def test_a_section_registered_too_late_is_one_clear_line(hover_pd):
    CONTROLLERS["hover-pd"] = dataclasses.replace(
        CONTROLLERS.entry("hover-pd"), sections=(("hover_pd", HoverPdSettings),))
    with pytest.raises(ConfigError, match="hover_pd.*before quadmpc.scenarios"):
        hover_pd.with_(duration=1.0)


def test_an_entry_puts_its_controller_in_the_lists_it_names_and_in_no_other(hover_pd):
    assert outer_period(hover_pd) == 0.02  # single-rate: its sample time
    assert catalog.controllers()["hover-pd"] == "a user's controller"  # a lambda: no docstring
    assert "hover-pd" not in catalog.DESCRIPTIONS
    mine = frozenset({"compare", "agility"})
    CONTROLLERS["hover-pd"] = dataclasses.replace(
        CONTROLLERS.entry("hover-pd"), lists=mine, description="a PD that holds a point",
        outer_period=lambda s: 5 * HoverPdSettings().sample_time)
    for name in LISTS:
        assert ("hover-pd" in controllers_in(name)) == (name in mine), name
    assert catalog.controllers()["hover-pd"] == catalog.DESCRIPTIONS["hover-pd"] == (
        "a PD that holds a point")
    assert outer_period(hover_pd) == pytest.approx(0.1)
    defaults = {c: build_parser().parse_args([c, "hover"]).controllers.split(",")
                for c in ("compare", "agility")}  # the parser is built after it registered
    assert defaults["compare"] == [*DEFAULT_CONTROLLERS, "hover-pd"]
    assert defaults["agility"] == list(cli_agility.DEFAULT_CONTROLLERS) == [
        "lpv-mpc-of", "lqr-i", "se3", "nmpc", "hover-pd"]
    assert "hover-pd" not in flight_config.BUILT_CHEAPLY
    assert "hover-pd" not in EXPORTABLE
    with pytest.raises(ConfigError, match="^--controller: only lpv-mpc-of and lpv-mpc can be "
                                          "exported, got hover-pd$"):
        _check_exportable(hover_pd)


def test_the_built_in_lists_sections_and_kernels_come_from_the_entries():
    assert DEFAULT_CONTROLLERS == REPRODUCE_CONTROLLERS == ALL_CONTROLLERS == controllers_in(
        "compare") == ("lpv-mpc", "lpv-mpc-of", "lqr", "lqr-i", "se3")
    assert set(LISTS) == {"compare", "reproduce", "agility", "precompile", "export",
                          "built-cheaply"}
    assert controllers_in("agility") == ("lpv-mpc-of", "lqr-i", "se3", "nmpc")
    assert controllers_in("export") == ("lpv-mpc", "lpv-mpc-of")
    assert controllers_in("built-cheaply") == ("lqr", "lqr-i", "se3")
    assert set(catalog.DESCRIPTIONS) == set(CONTROLLERS)  # every built-in has its line
    fields = {f.name for f in dataclasses.fields(Scenario)}
    for section, cls in settings_sections().items():
        assert section in fields and _SECTIONS[section] is cls
        assert isinstance(getattr(builtin("circle"), section), cls)
    s = builtin("circle")
    for name in ALL_CONTROLLERS:  # the kernel an entry names is the one its controller asks
        entry = CONTROLLERS.entry(name)
        flown = CONTROLLERS[name](s.with_(controller=name))
        assert entry.flight_kernel in KERNELS
        assert flown.flight_kernel_arguments()[0] == entry.flight_kernel
        assert flown.sample_time == controller_sample_time(s.with_(controller=name))
    with pytest.raises(ValueError, match="lists"):
        ControllerEntry(HoverPd, lists=frozenset({"comapre"}))
