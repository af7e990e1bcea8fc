"""Issue 19: ``quadmpc margins`` -- the loop identified at hover trim by pulse experiments on the
nonlinear flight -- predicts what the flight does: a physical control delay of 0.7 x the
predicted delay margin flies, 1.5 x diverges; the identification and the margin formulas
agree with a linear loop known in closed form and with python-control."""

import json
import math
import re

import control
import numpy as np
import pytest

from quadmpc.cli import main
from quadmpc.environment.faults import FaultSettings
from quadmpc.experiments.margins import (ALL, LOOPS, Identification, closed_loop_response,
                                         disk_gain_phase, frequency_grid, identify,
                                         loop_from_closed, margins, margins_of, mu_upper_bound)
from quadmpc.controllers.baselines.lqr import LqrSettings
from quadmpc.model.params import preset
from quadmpc.plants import PlantSettings
from quadmpc.scenarios import builtin, simulate

pytestmark = pytest.mark.slow  # flights, C builds, casadi: the quick loop leaves them out

PREDICTION_CASES = [  # (preset, controller, motor dynamics at the preset's lag)
    ("hummingbird", "lpv-mpc-of", True),
    ("crazyflie", "lpv-mpc-of", True),   # 72 ms motors, in its model
    ("hummingbird", "lqr", True),
    ("crazyflie", "lqr", True),
    ("crazyflie", "se3", True),
]


def scenario_for(preset_name, controller, motors):
    """The circle; lpv-mpc-of does not predict over the delay flown (a delay margin is that
    of a delay the controller does not know of)."""
    s = builtin("circle").with_(controller=controller, params=preset(preset_name),
                                plant=PlantSettings(motor_dynamics=motors))
    return s.with_(offset_free={"control_delay": 0.0})


def diverges(result) -> bool:
    """Failed, or an oscillation growing: the last 5 s err 3x more than the 5 s before."""
    if result.status != "ok":
        return True
    error = np.linalg.norm(result.log.state[:, 6:9] - result.log.ref_position, axis=1)
    n = int(round(5.0 / (result.log.t[1] - result.log.t[0])))
    return error[-n:].max() > 3.0 * error[-2 * n:-n].max()


@pytest.mark.parametrize("preset_name, controller, motors", PREDICTION_CASES)
def test_the_predicted_delay_margin_separates_flying_from_diverging(preset_name, controller,
                                                                    motors):
    scenario = scenario_for(preset_name, controller, motors)
    result, ident = margins(scenario)
    assert ident.tail < 1e-3  # the responses decayed inside the record
    tau = result[ALL].delay_margin_s
    assert 0.0 < tau < 1.0
    fly = lambda factor: simulate(scenario.with_(  # noqa: E731
        duration=20.0, faults=FaultSettings(control_delay=factor * tau)))
    inside, outside = fly(0.7), fly(1.5)
    error = np.linalg.norm(inside.log.state[:, 6:9] - inside.log.ref_position, axis=1)
    assert inside.status == "ok" and error.max() < 0.3 and not diverges(inside)
    assert diverges(outside)


def analytic_lqr_identification(scenario, samples):
    """The LQR loop in closed form: the controller's own discrete model is the exact ZOH
    linearisation of the paper's plant at hover, so from an input pulse d the controller
    answers h_k = -K (Ad - Bd K)^(k-1) Bd."""
    from quadmpc.controllers.registry import make_controller

    lqr = make_controller(scenario)
    k, ad, bd = lqr.gain, lqr.model_a, lqr.model_b
    closed, h = ad - bd @ k, np.zeros((samples, 4, 4))
    power = np.eye(ad.shape[0])
    for i in range(1, samples):
        h[i] = -k @ power @ bd
        power = closed @ power
    return Identification(h, lqr.sample_time, 0, lqr.sample_time, 0.0), (k, ad, bd)


STATIC_LQR = LqrSettings(motor_model=False)
"""The LQR as a static gain (no lagged-input states in the law): its loop has a closed form."""


def test_the_identified_lqr_loop_is_the_closed_form_one():
    scenario = builtin("hover").with_(controller="lqr", lqr=STATIC_LQR)
    ident = identify(scenario)
    exact, _ = analytic_lqr_identification(scenario, ident.h.shape[0])
    peak = np.abs(exact.h).max(axis=(0, 2))  # per output channel (their units differ)
    assert (np.abs(ident.h - exact.h).max(axis=(0, 2)) <= 1e-5 * peak).all()


def python_control_margins(scenario, omega) -> dict[str, tuple[float, float, float, float]]:
    """Per loop (the others closed): python-control's disk, gain (dB) and phase (deg)
    margins and the delay margin (s, phase margin over crossover) of the LQR's closed-form
    linear loop (:func:`analytic_lqr_identification`) on the frequencies ``omega``: an
    identification of quadmpc's own computed the independent way."""
    exact, (k, ad, bd) = analytic_lqr_identification(scenario, 2)
    closed = control.ss(ad - bd @ k, bd, -k, np.zeros((4, 4)), exact.sample_time)
    out = {}
    for name, i in LOOPS.items():
        loop = control.feedback(-closed[i, i], -1)  # L_i = -T_ii / (1 + T_ii)
        dm, dgm, dpm = control.disk_margins(loop, omega)
        # on the frequency response: python-control 0.10's polynomial crossover search
        # reports |L| = 1 crossings of this 50 Hz loop that its own response does not have
        _, pm, _, _, wgc, _ = control.stability_margins(control.frd(loop, omega))
        out[name] = (float(dm), float(dgm), float(dpm), math.radians(pm) / wgc)
    return out


def test_the_margins_match_python_control_on_the_lqr_loop():
    scenario = builtin("hover").with_(controller="lqr", lqr=STATIC_LQR)
    exact, (k, ad, bd) = analytic_lqr_identification(scenario, 400)
    ours = margins_of(exact, points=6000)
    ts = exact.sample_time
    omega = frequency_grid(ts, 6000)
    for name, (dm, dgm, dpm, delay) in python_control_margins(scenario, omega).items():
        assert ours[name].disk_margin == pytest.approx(dm, rel=1e-6), name
        assert ours[name].gain_margin_db == pytest.approx(dgm, rel=1e-6), name
        assert ours[name].phase_margin_deg == pytest.approx(dpm, rel=1e-6), name
        assert ours[name].delay_margin_s == pytest.approx(delay, rel=1e-3)
    # all loops at once: the broken-open loop is K (zI - Ad)^-1 Bd, and no simultaneous
    # margin exceeds the weakest single loop's
    loop = control.ss(ad, bd, k, np.zeros((4, 4)), ts)
    response = control.frequency_response(loop, omega).frdata.transpose(2, 0, 1)
    ours_l = loop_from_closed(closed_loop_response(exact.h, ts, omega))
    eye = np.eye(4)  # compared through S = (I + L)^-1: L itself reaches 1e6 at low frequency
    assert np.allclose(np.linalg.inv(eye + ours_l), np.linalg.inv(eye + response), atol=1e-6)
    assert ours[ALL].disk_margin <= min(ours[n].disk_margin for n in LOOPS) + 1e-9


def test_the_disk_formulas_and_the_scaled_mu_bound():
    assert disk_gain_phase(0.5) == pytest.approx((20 * math.log10(1.25 / 0.75),
                                                  math.degrees(math.acos(2 / (0.75 / 1.25
                                                                              + 1.25 / 0.75)))))
    assert disk_gain_phase(2.5) == (math.inf, 90.0)
    # coupled one way only (triangular): det(I - M Delta) is the product of the diagonal's
    # factors, so mu = max |m_ii| however large the coupling makes the plain norm
    m = np.diag([0.3, 0.9 + 0.2j, 0.5, 0.1])
    m[0, 1], m[2, 3], m[0, 3] = 5.0, -3.0, 2.0j
    assert np.linalg.norm(m, 2) > 5.0
    assert mu_upper_bound(m) == pytest.approx(abs(0.9 + 0.2j), rel=1e-2)
    full = np.array([[0.2, 0.4j], [0.4, 0.1]])  # mu = rho for a 2x2 with equal |coupling|
    assert mu_upper_bound(full) >= max(abs(np.linalg.eigvals(full))) - 1e-9


STATIC_LQR_HOVER = """base = "hover"
controller = "lqr"

[lqr]
motor_model = false
"""
"""The static LQR at hover as a scenario file (the command's input)."""


def test_the_command_prints_json_with_a_key_per_loop(capsys, tmp_path):
    """``quadmpc margins --json`` on the static LQR at hover: per loop, the four margins
    python-control gives on its closed-form linear loop (measured: within 1e-6 relative
    of the identification on the nonlinear flight; bound 1e-5, the delay's 1e-3 as above)."""
    path = tmp_path / "lqr-hover.toml"
    path.write_text(STATIC_LQR_HOVER)
    assert main(["margins", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"roll", "pitch", "yaw", "thrust", "all"}
    scenario = builtin("hover").with_(controller="lqr", lqr=STATIC_LQR)
    expected = python_control_margins(scenario, frequency_grid(make_lqr(scenario).sample_time))
    for name, (dm, dgm, dpm, delay) in expected.items():
        values = out[name]
        assert values["disk_margin"] == pytest.approx(dm, rel=1e-5), name
        assert values["gain_margin_db"] == pytest.approx(dgm, rel=1e-5), name
        assert values["phase_margin_deg"] == pytest.approx(dpm, rel=1e-5), name
        assert values["delay_margin_s"] == pytest.approx(delay, rel=1e-3), name
    assert set(out["all"]) == set(out["roll"])
    assert out["all"]["disk_margin"] <= min(out[n]["disk_margin"] for n in LOOPS) + 1e-9
    assert main(["margins", "hover", "--controller", "nope"]) == 2
    assert "controller" in capsys.readouterr().err


def make_lqr(scenario):
    from quadmpc.controllers.registry import make_controller

    return make_controller(scenario)


def test_the_report_shows_each_controllers_margins(tmp_path):
    """The report's table for the static LQR at hover shows, per loop, python-control's
    margins of its closed-form linear loop (to the page's four decimals; the delay in ms)."""
    from quadmpc.experiments.margins import margins_job
    from quadmpc.outputs.report_html import write_report

    scenario = builtin("hover").with_(controller="lqr", lqr=STATIC_LQR)
    margins_job((tmp_path, scenario))
    page = write_report(tmp_path).read_text()
    assert "Stability margins" in page and "lqr on hover" in page
    expected = python_control_margins(scenario, frequency_grid(make_lqr(scenario).sample_time))
    for name, (dm, dgm, dpm, delay) in expected.items():
        row = re.search(rf"<tr><td>{name}</td>((?:<td>[^<]*</td>){{4}})</tr>", page)
        assert row is not None, name
        shown = [float(v) for v in re.findall(r"<td>([^<]*)</td>", row.group(1))]
        for value, exact in zip(shown, (dm, dgm, dpm, 1e3 * delay)):
            assert value == pytest.approx(exact, abs=1e-4 + 1e-3 * abs(exact)), name
