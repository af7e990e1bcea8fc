"""Issue 13: the compiled plant-side sample flies the same numbers as the blocks one by one.

Every case flies its 30 s ("ok"): two crashes agreeing state by state would say little. The
delays are inside lpv-mpc-of's margin on these plants (with 0.1 s, and 0.03 s on the lagging
spin-up/spin-down motors, it flipped within a second)."""

import numpy as np
import pytest

import quadmpc.simulation.flight as simulator
from quadmpc.environment.paper_disturbance import DisturbanceSettings
from quadmpc.estimation import EstimatorSettings
from quadmpc.environment.faults import FaultSettings
from quadmpc.plants import PlantSettings
from quadmpc.scenarios import builtin, simulate
from quadmpc.environment.wind import WindSettings

CASES = {
    "paper, SNR noise": builtin("circle-disturbed"),
    "helix, lqr-i": builtin("helix-disturbed").with_(controller="lqr-i"),
    "fixed noise, gusty wind with drag": builtin("helix").with_(
        disturbance=DisturbanceSettings(enabled=True, noise_sigma=(0.2, 2e-3, 2e-3, 1e-3)),
        wind=WindSettings(enabled=True, mean_speed=4.0, turbulence="moderate",
                          gust_amplitude=2.0, gust_start=5.0, gust_duration=2.0)),
    "faults and delay": builtin("circle-disturbed").with_(
        controller="lpv-mpc-of", faults=FaultSettings(
            mass_error_pct=10.0, rotor_efficiency=(0.9, 1.0, 1.0, 0.95), control_delay=0.02)),
    "saturating": builtin("helix-takeoff"),
    "EKF in the loop": builtin("circle-disturbed").with_(
        controller="lpv-mpc-of", estimator=EstimatorSettings(kind="ekf")),
    "spin-up and spin-down motors, rate limit, rotor aero, split delay": builtin(
        "circle-disturbed").with_(controller="lpv-mpc-of", plant=PlantSettings(
            motor_dynamics=True, motor_time_constant_up=0.0125, motor_time_constant_down=0.025,
            motor_rate_limit=2e4, rotor_aero=True), faults=FaultSettings(
            rotor_efficiency=(0.9, 1.0, 1.0, 0.95), control_delay=0.015)),
}
COLUMNS = ("state", "rotor_speeds", "applied_inputs", "force_earth", "wrench_body", "wind",
           "inputs", "estimate")


@pytest.mark.parametrize("name", list(CASES))
def test_the_fused_plant_side_equals_the_blocks(name, monkeypatch):
    monkeypatch.setattr(simulator, "COMPILE_FLIGHTS", False)  # the sample-by-sample loop
    scenario = CASES[name].with_(duration=30.0)
    fused = simulate(scenario, seed=4)
    monkeypatch.setattr(simulator, "FUSE_PLANT_SIDE", False)  # every block called from Python
    blocks = simulate(scenario, seed=4)
    assert fused.status == blocks.status == "ok", (fused.reason, blocks.reason)
    for column in COLUMNS:
        a, b = getattr(fused.log, column), getattr(blocks.log, column)
        scale = max(1.0, np.nanmax(np.abs(b), initial=0.0))
        same = (np.abs(a - b) <= 1e-12 * scale) | (np.isnan(a) & np.isnan(b))
        assert same.all(), column
    assert np.any(fused.log.wrench_body != 0.0) or "saturating" in name


def test_the_fused_path_is_the_one_flown(monkeypatch):
    """Flown sample by sample, the paper's plant takes the fused path (with or without
    sensors), the plant with motors too, but not with sensors (it flies an IMU period at a
    time)."""
    monkeypatch.setattr(simulator, "COMPILE_FLIGHTS", False)
    seen = []
    original = simulator.PlantSide._advance_fused

    def spy(self, t, command, then=None):
        seen.append(t)
        return original(self, t, command, then)

    simulator.PlantSide._advance_fused = spy
    try:
        simulate(builtin("circle").with_(duration=1.0))
        simulate(builtin("circle").with_(duration=1.0,
                                         estimator=EstimatorSettings(kind="ekf")))
        simulate(builtin("circle").with_(duration=1.0, plant=PlantSettings(motor_dynamics=True)))
        expected = len(seen) if simulator.FUSE_PLANT_SIDE else 0
        simulate(builtin("circle").with_(duration=1.0, plant=PlantSettings(motor_dynamics=True),
                                         estimator=EstimatorSettings(kind="ekf")))
    finally:
        simulator.PlantSide._advance_fused = original
    assert len(seen) == expected and (expected == 30 or not simulator.FUSE_PLANT_SIDE)
