"""Outputs that say what they mean: the export's own loop rate, a QP that needed no
iteration, which margins are thin and by which rule, report captions in words."""

import math

from quadmpc.experiments.margins import (THIN_DELAY_SAMPLES, THIN_GAIN_DB, THIN_PHASE_DEG,
                                         LoopMargins, margins_reading)
from quadmpc.export.readme import budget_sentence
from quadmpc.export.sil import qp_sentence
from quadmpc.outputs.report_html import caption, own_sections


def test_the_budget_speaks_of_the_scenarios_own_rate():
    assert "the scenario's 50 Hz loop" in budget_sentence(4, 50.0)
    assert "500 Hz" not in budget_sentence(4, 50.0) + budget_sentence(-1, 50.0)
    assert "any QP cap" in budget_sentence(-1, 50.0)


def test_a_qp_without_iterations_reads_as_no_active_constraint():
    assert "no active constraint" in qp_sentence(0) and "at most" not in qp_sentence(0)
    assert qp_sentence(3) == "at most 3 iterations a step"


def test_margins_say_which_loop_is_thin_and_by_which_rule():
    ts = 0.02
    fine = LoopMargins(0.8, THIN_GAIN_DB + 1, THIN_PHASE_DEG + 1, THIN_DELAY_SAMPLES * ts * 2)
    thin = LoopMargins(0.3, THIN_GAIN_DB - 1, THIN_PHASE_DEG + 1, math.inf)
    late = LoopMargins(0.8, THIN_GAIN_DB + 1, THIN_PHASE_DEG + 1, THIN_DELAY_SAMPLES * ts / 2)
    assert margins_reading({"roll": fine}, ts).startswith("No loop has thin margins")
    reading = margins_reading({"roll": fine, "pitch": thin, "yaw": late}, ts)
    assert "pitch (gain 5.0 dB < 6 dB)" in reading and "roll" not in reading.split("(rule")[0]
    assert "yaw (delay 20.0 ms < 2 samples (40 ms))" in reading and "rule: thin below" in reading


def test_captions_are_words_not_file_stems():
    assert caption("compare_helix-disturbed_error") == \
        "Tracking error of every controller on helix-disturbed"
    assert caption("circle_path3d").startswith("3-D path against the reference on circle")
    assert caption("rmse_vs_wind") == "3-D RMSE against the wind level"
    assert caption("something_else") == "something_else"


def test_a_flights_configuration_keeps_only_its_own_controllers_sections():
    config = {"controller": "lpv-mpc-of", "mpc": {}, "position": {}, "offset_free": {},
              "lqr": {}, "se3": {}, "nmpc": {}, "tinympc": {}, "params": {}, "wind": {}}
    assert set(own_sections(config)) == {"controller", "mpc", "position", "offset_free",
                                         "params", "wind"}
    assert set(own_sections({**config, "controller": "lqr-i"})) == {
        "controller", "lqr", "params", "wind"}
    assert own_sections({**config, "controller": "mine"}) == {**config, "controller": "mine"}


def test_the_papers_rows_stand_only_beside_the_papers_scenarios():
    from quadmpc.experiments.compare import aggregate, comparison_markdown, is_paper_scenario
    from quadmpc.scenarios import builtin

    paper = builtin("circle-disturbed")
    assert is_paper_scenario(paper) and is_paper_scenario(paper.with_(controller="lqr"))
    assert not is_paper_scenario(paper.with_(duration=5.0))
    assert not is_paper_scenario(builtin("hover"))
    row = {"scenario": "hover", "plant": "quadmpc", "controller": "lqr", "seed": 0,
           "status": "ok", "steady_from": 20.0, **dict.fromkeys((
               "rmse_x", "rmse_y", "rmse_z", "rmse_yaw_deg", "steady_x", "steady_y",
               "steady_z", "max_position_error", "saturation_time_s", "step_us_median",
               "qp_fallbacks"), 0.5)}
    summary = aggregate([row])
    assert "quoted" in comparison_markdown(summary, [0], paper=True)
    assert "quoted" not in comparison_markdown(summary, [0], paper=False)


def test_a_small_envelope_names_the_error_in_digits_that_differ():
    """A 3 cm envelope left at 4.2 cm: the reason must not read '0.0 m exceeds 0.03 m'."""
    import numpy as np

    from quadmpc.model.state import N_STATES, X
    from quadmpc.simulation.flight import Envelope, envelope_violation

    state = np.zeros(N_STATES)
    state[X] = 0.042
    reason = envelope_violation(Envelope(max_position_error=0.03), state, np.zeros(3))
    assert reason == "position error 0.042 m exceeds 0.03 m"


def test_the_configuration_shows_the_settings_that_flew():
    """lqr-i flies the [lqr] section with integral action on, whatever the file says."""
    from quadmpc.outputs.report_html import flown_sections
    from quadmpc.scenarios import builtin, scenario_to_table

    config = scenario_to_table(builtin("hover").with_(controller="lqr-i"))
    assert config["lqr"]["integral"] is False  # what the scenario holds
    assert flown_sections(config)["lqr"]["integral"] is True  # what flew
    assert flown_sections({**config, "controller": "lqr"})["lqr"]["integral"] is False
    assert flown_sections({**config, "controller": "lpv-mpc"}) == own_sections(
        {**config, "controller": "lpv-mpc"})
