"""The compiled plant-side sample is the path flown sample by sample where it can be (that it
flies the blocks' numbers: tests/test_twins.py, whose cases fly their 30 s "ok"; the delays
there are inside lpv-mpc-of's margin on these plants: with 0.1 s, and 0.03 s on the lagging
spin-up/spin-down motors, it flipped within a second)."""


import quadmpc.simulation.flight as simulator
from quadmpc.estimation import EstimatorSettings
from quadmpc.plants import PlantSettings
from quadmpc.scenarios import builtin, simulate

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
