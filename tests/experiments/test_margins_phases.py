"""A multirate controller's loop is periodic: its margins are the worst over the phases of
the outer period at which the loop is broken, not the phase-0 pulse's (which was up to 12 %
optimistic for lpv-mpc's roll loop)."""

import pytest

from quadmpc.experiments.margins import ALL, LOOPS, identify, margins, margins_of, phases
from quadmpc.scenarios import builtin

pytestmark = pytest.mark.slow  # 40 short flights


def test_the_multirate_margins_are_the_worst_phase():
    scenario = builtin("circle")  # lpv-mpc: four 0.1 s samples per 0.4 s outer one
    assert phases(scenario) == 4
    result, ident = margins(scenario)
    per_phase = [margins_of(identify(scenario, phase=p)) for p in range(4)]
    for name in (*LOOPS, ALL):
        assert result[name].disk_margin == min(m[name].disk_margin for m in per_phase)
        assert result[name].delay_margin_s == min(m[name].delay_margin_s for m in per_phase)
    # the phases differ: phase 0 alone overstated the roll loop's margins
    assert result["roll"].disk_margin < 0.95 * per_phase[0]["roll"].disk_margin
    assert result["roll"].delay_margin_s < 0.95 * per_phase[0]["roll"].delay_margin_s
    assert ident.phases == 4 and 0 <= ident.phase < 4


def test_a_single_rate_controller_has_one_phase():
    assert phases(builtin("circle").with_(controller="lqr")) == 1
