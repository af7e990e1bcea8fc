"""Property-based fuzzing of scenario and campaign documents (issue 8).

Documents are generated from the real settings fields, with values that are
valid, wrong-typed, out of range, non-finite, oversized or nested. Each must
give either one clean ConfigError that names a known field (on the command
line: exit 2, one line, no traceback, nothing written) or a flight that
completes: status "ok" with finite metrics, or a recorded failure with a
reason and no RMSE. Example counts are bounded so CI stays quick.
"""

import dataclasses
import json
import tomllib
import math
import re
from pathlib import Path

import hypothesis
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from quadmpc.experiments.campaign import MAX_FLIGHTS, campaign_from_table, load_campaign
from quadmpc.cli import main
from quadmpc.scenarios import (_SECTIONS, BUILTINS, Scenario, load_scenario, scenario_from_table,
                               scenario_to_table, simulate)
from quadmpc.trajectories import TRAJECTORIES
from quadmpc.validation import ConfigError

TOP = [f.name for f in dataclasses.fields(Scenario) if f.name not in _SECTIONS
       and f.name != "trajectory"] + ["base"]
SECTION_FIELDS = {name: [f.name for f in dataclasses.fields(cls)] for name, cls in
                  _SECTIONS.items()}
SECTION_FIELDS["trajectory"] = sorted({f.name for cls in TRAJECTORIES.values()
                                       for f in dataclasses.fields(cls)} | {"kind"})
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
KNOWN = set(TOP) | set(SECTION_FIELDS) | {f"{s}.{k}" for s, ks in SECTION_FIELDS.items()
                                           for k in ks}

FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([0.0, -1.0, 1e-12, 1e12, 1e300, 0.05, 0.5, 2.0, 30.0]))
SCALARS = st.one_of(FLOATS, st.integers(-10**19, 10**19), st.booleans(),
                    st.text(max_size=12), st.sampled_from(["heading", "zoh", "ramp", "daqp",
                                                           "light", "takeoff", "lqr", "se3"]))
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=12)


DEFAULTS = {None: {f.name: f.default for f in dataclasses.fields(Scenario)
                  if f.name not in ("seed",)}}
DEFAULTS.update({name: {f.name: f.default for f in dataclasses.fields(cls)}
                 for name, cls in _SECTIONS.items() if name != "params"})
BOUNDS = {(None, f.name): f.metadata.get("bounds") for f in dataclasses.fields(Scenario)}
BOUNDS.update({(name, f.name): f.metadata.get("bounds") for name, cls in _SECTIONS.items()
               for f in dataclasses.fields(cls)})


def _plausible(default, factor: float, bounds=None):
    """A valid-looking value near a field's default: numbers scaled (the default kept where
    the scaled number would leave the field's declared range, e.g. a fraction <= 1), the
    rest kept."""
    if isinstance(default, bool) or not isinstance(default, (int, float, tuple)):
        return default
    if isinstance(default, tuple):
        return [x * factor if bounds is None or bounds.contains(x * factor) else x
                for x in default]
    scaled = type(default)(default * factor)
    return scaled if bounds is None or bounds.contains(scaled) else default


@st.composite
def scenario_documents(draw):
    """Half the documents change known fields to plausible values (most of them fly),
    half take any key and any value (most of them are refused)."""
    doc = {"base": draw(st.sampled_from(["hover", "circle", "helix-takeoff"])), "duration": 1.0}
    plausible_only = draw(st.booleans())
    for _ in range(draw(st.integers(1, 3))):
        section = draw(st.sampled_from([None, None] + sorted(SECTION_FIELDS)))
        keys = TOP if section is None else SECTION_FIELDS[section]
        known_keys = [k for k in keys if _has_number_default(section, k)]
        if plausible_only and known_keys:
            key = draw(st.sampled_from(known_keys))
            value = _plausible(DEFAULTS[section][key], draw(st.floats(0.5, 2.0)),
                               BOUNDS.get((section, key)))
        else:
            key = draw(st.one_of(st.sampled_from(keys), st.text(min_size=1, max_size=8)))
            value = draw(VALUES)
        if section is None:
            doc[key] = value
        elif isinstance(doc.get(section), dict):
            doc[section][key] = value
        else:
            doc[section] = {key: value} if plausible_only else draw(
                st.one_of(st.just({key: value}), VALUES))
    return doc


def _has_number_default(section, key) -> bool:
    default = DEFAULTS.get(section, {}).get(key)
    return isinstance(default, (int, float, tuple)) and not isinstance(default, bool)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) \
            else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"


def to_toml(doc: dict) -> str:
    """A TOML text for ``doc`` (inline tables throughout, quoted keys)."""
    return "".join(f"{json.dumps(k)} = {_toml_value(v)}\n" for k, v in doc.items())


def _paths(doc: dict, prefix: str = "") -> set[str]:
    out = set()
    for key, value in doc.items():
        out.add(str(ConfigError(prefix + str(key))))  # as a message shows it: escaped
        if isinstance(value, dict):
            out |= _paths(value, f"{prefix}{key}.")
    return out


def _names_a_field(message: str, doc: dict) -> bool:
    """The message starts with a known field's path, or the path of a key the document has
    (a whole path: a section's name alone, such as ``base.``, names no field under it)."""
    path = re.sub(r"\[\d+\]", "", message.split(": ", 1)[0])
    return path in KNOWN or path in _paths(doc)


def _check_flight(scenario) -> None:
    if scenario.duration > 20.0:  # validated as written; flown short to keep the test quick
        scenario = scenario.with_(duration=2.0, steady_from=None)
    result = simulate(scenario)
    m = result.metrics(scenario.steady_start)
    if result.status == "ok":
        assert all(math.isfinite(v) for v in m["rmse"].values()), m["rmse"]
    else:
        assert result.reason and all(math.isnan(v) for v in m["rmse"].values())


FUZZ = settings(max_examples=300, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@FUZZ
@given(doc=scenario_documents())
@pytest.mark.slow
def test_scenario_documents_are_refused_cleanly_or_fly(doc):
    try:
        scenario = scenario_from_table(doc)
    except ConfigError as exc:
        message = str(exc)
        assert "\n" not in message and _names_a_field(message, doc), message
        hypothesis.event("refused")
        return
    hypothesis.event("flown")
    _check_flight(scenario)


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(doc=scenario_documents())
def test_refused_documents_exit_2_on_the_command_line(doc, tmp_path_factory, capsys):
    try:
        scenario_from_table(doc)
    except ConfigError:
        pass
    else:
        return  # valid documents are flown by the test above
    folder = tmp_path_factory.mktemp("fuzz")
    path = folder / "s.toml"
    path.write_text(to_toml(doc))
    out = folder / "out"
    assert main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("quadmpc: error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists()


CAMPAIGN_KEYS = ["name", "seeds", "seed_start", "duration", "grid", "wind", "fault"]
AXIS_VALUES = {"controller": ["lpv-mpc", "lqr", "lqr-i", "se3", "pid"],
               "scenario": ["circle", "hover", "nowhere", "x.toml"],
               "wind": ["none", "light", "gusty", "hurricane"], "fault": ["none", "heavy"]}


@st.composite
def campaign_documents(draw):
    doc = {"seeds": 1, "duration": 1.0,
           "grid": {axis: [draw(st.sampled_from(names))] for axis, names in AXIS_VALUES.items()
                    if draw(st.booleans())},
           "wind": {"gusty": {"mean_speed": 3.0}}, "fault": {"heavy": {"mass_error_pct": 20.0}}}
    for _ in range(draw(st.integers(1, 3))):
        key = draw(st.sampled_from(CAMPAIGN_KEYS + ["colour"]))
        if key == "grid" and draw(st.booleans()):
            axis = draw(st.sampled_from(sorted(AXIS_VALUES) + ["speed"]))
            doc["grid"][axis] = draw(st.one_of(
                st.lists(st.sampled_from(AXIS_VALUES.get(axis, ["a"])), max_size=3), VALUES))
        elif key in ("wind", "fault") and draw(st.booleans()):
            field = draw(st.sampled_from(["mean_speed", "turbulence", "mass_error_pct",
                                          "rotor_efficiency", "control_delay", "nope"]))
            doc[key] = {"gusty" if key == "wind" else "heavy": {field: draw(VALUES)}}
        else:
            doc[key] = draw(VALUES)
    return doc


@settings(max_examples=80, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(doc=campaign_documents())
def test_campaign_documents_are_refused_cleanly_or_fly(doc):
    try:
        campaign = campaign_from_table(doc)
    except ConfigError as exc:
        assert "\n" not in str(exc) and ": " in str(exc)
        return
    assert 1 <= len(campaign.jobs) <= MAX_FLIGHTS
    assert len({job.file_stem for job in campaign.jobs}) == len(campaign.jobs)
    _check_flight(campaign.jobs[0].scenario)


def _numeric_fields(base) -> list:
    """(section or None, field, default) of every number or tuple-of-numbers field of ``base``
    that a document can set, except the rates and periods that must divide one another
    (drawn together by :func:`valid_documents`)."""
    out = []
    for section in [None, *_SECTIONS]:
        holder = base if section is None else getattr(base, section)
        for f in dataclasses.fields(holder):
            value = getattr(holder, f.name)
            if (section is None and (f.name in _SECTIONS or f.name == "trajectory")) \
                    or (section, f.name) in _DIVIDING:
                continue
            numbers = value if isinstance(value, tuple) else (value,)
            if numbers and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                               for v in numbers):
                out.append((section, f.name, value))
    return out


_DIVIDING = {("position", "period"), ("mpc", "period"), ("sensors", "imu_rate"),
             ("sensors", "pose_rate")}


@st.composite
def valid_documents(draw):
    """A document a user could write: a built-in base, one to five of its numeric fields
    scaled by 0.8 .. 1.25 (ints rounded), and sometimes the periods and rates that must
    divide one another, drawn so that they do. Returns (document, expected values)."""
    name = draw(st.sampled_from(sorted(BUILTINS)))
    base = BUILTINS[name]
    doc, expected = {"base": name}, {}
    fields = _numeric_fields(base)
    for i in sorted(set(draw(st.lists(st.integers(0, len(fields) - 1), min_size=1,
                                      max_size=5)))):
        section, key, default = fields[i]
        factor = draw(st.floats(0.8, 1.25))
        if isinstance(default, tuple):
            value = [v * factor for v in default]
        elif isinstance(default, int):
            value = max(1, int(round(default * factor)))
        else:
            value = default * factor
        bounds = BOUNDS.get((section, key))
        if bounds is not None and not all(map(bounds.contains, value if isinstance(value, list)
                                                   else [value])):
            continue  # a fraction <= 1 scaled past 1 is no document a user could write
        (doc if section is None else doc.setdefault(section, {}))[key] = value
        expected[(section, key)] = value
    if draw(st.booleans()):
        inner = draw(st.sampled_from([0.05, 0.1]))  # >= plant_step (<= 0.025 s here)
        doc.setdefault("mpc", {})["period"] = inner
        doc.setdefault("position", {})["period"] = inner * draw(st.integers(1, 6))
        expected[("mpc", "period")] = inner
    if draw(st.booleans()):
        pose = draw(st.sampled_from([20.0, 25.0, 50.0, 100.0]))
        doc.setdefault("sensors", {}).update(pose_rate=pose,
                                             imu_rate=pose * draw(st.integers(1, 10)))
        expected[("sensors", "pose_rate")] = pose
    return doc, expected


@settings(max_examples=400, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(case=valid_documents())
def test_plausible_documents_are_accepted_with_their_values(case):
    """The other half of the oracle: a validator that refused every document (or dropped
    the values it was given) would pass the fuzzing above, not this."""
    doc, expected = case
    scenario = scenario_from_table(doc)
    for (section, key), value in expected.items():
        holder = scenario if section is None else getattr(scenario, section)
        got = getattr(holder, key)
        assert got == (tuple(value) if isinstance(value, list) else value), (section, key)


@pytest.mark.parametrize("name", sorted(BUILTINS))
def test_every_builtin_scenario_round_trips_through_its_table(name):
    """Written out (scenario_to_table, through JSON) and read back, every built-in is itself;
    so is ``base = name`` alone."""
    scenario = BUILTINS[name]
    table = _written(scenario)
    assert _written(scenario_from_table(table)) == table  # trajectories compare by identity
    assert _written(scenario_from_table({"base": name})) == table


def _written(scenario) -> dict:
    """``scenario``'s exact configuration as a file holds it (through JSON)."""
    return json.loads(json.dumps(scenario_to_table(scenario)))


@pytest.mark.parametrize("example", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.name)
def test_every_example_loads_and_its_scenarios_round_trip(example):
    """A campaign (it has a [grid]) with every scenario it flies, or a scenario file."""
    if "grid" not in tomllib.loads(example.read_text()):
        table = _written(load_scenario(example))
        assert _written(scenario_from_table(table)) == table
        return
    campaign = load_campaign(example)
    assert len(campaign.jobs) > 1
    for job in campaign.jobs[:: max(1, len(campaign.jobs) // 20)]:
        table = _written(job.scenario)
        assert _written(scenario_from_table(table)) == table
