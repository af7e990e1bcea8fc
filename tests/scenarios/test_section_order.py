"""A scenario's sections keep one order (params, position, mpc, ...) however the registry
lists its controllers' sections: the search for a misplaced or misspelled key's home goes
through them in that order, so the hints, and the tables a scenario writes, read as they
did before the sections came from the registry."""

import dataclasses

import pytest

from quadmpc.scenarios import (_SECTIONS, Scenario, builtin, scenario_from_table,
                               scenario_to_table)
from quadmpc.validation import ConfigError

ORDER = ("params", "position", "mpc", "disturbance", "envelope", "lqr", "se3", "wind",
         "faults", "offset_free", "plant", "sensors", "estimator", "tinympc", "nmpc")


def test_the_sections_the_fields_and_a_written_table_share_one_order():
    fields = [f.name for f in dataclasses.fields(Scenario) if f.name in _SECTIONS]
    table = [k for k in scenario_to_table(builtin("circle")) if k in _SECTIONS]
    assert tuple(_SECTIONS) == tuple(fields) == tuple(table)
    assert tuple(_SECTIONS)[:len(ORDER)] == ORDER  # a controller added since: after them


@pytest.mark.parametrize("table, message", [
    # a key several sections have: the first of them in ORDER
    ({"sample_time": 0.01}, "sample_time belongs in [lqr] (lqr.sample_time)"),
    ({"period": 0.1}, "period belongs in [position] (position.period)"),
    ({"faults": {"max_tilt_deg": 30.0}}, "belongs in [position] (position.max_tilt_deg)"),
    ({"envelope": {"motor_model": "first-order"}}, "belongs in [lqr] (lqr.motor_model)"),
    # a misspelling of another section's key: that key, not a farther one found first
    ({"faults": {"state_time_constantx": 0.1}},
     "did you mean [offset_free] state_time_constant?"),
    ({"wind": {"attitude_sx": 1.0}}, "did you mean [offset_free] attitude_s?"),
])
def test_a_misplaced_key_is_pointed_to_the_same_section_as_before(table, message):
    with pytest.raises(ConfigError) as caught:
        scenario_from_table({"base": "hover", **table})
    assert message in str(caught.value) and "\n" not in str(caught.value)
