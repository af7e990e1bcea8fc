"""Recording the MPC's inputs during a flight, for the benchmarks that replay them."""

from __future__ import annotations

from dataclasses import replace

from quadmpc.controllers.lpv_mpc.attitude_mpc import AttitudeMpc
from quadmpc.scenarios import builtin, simulate


def capture_steps(name: str = "circle-disturbed", seed: int = 0,
                  duration: float | None = None) -> list:
    """Every inner step's MPC inputs (x, Omega, U1, references, previous moments) of a flight
    of the built-in ``name`` (its own length, 100 s, or ``duration`` s). It flies the blocks
    path (DAQP), the one that calls :meth:`AttitudeMpc.step`; the default path calls the
    step's kernel from compiled code."""
    scenario = builtin(name) if duration is None else builtin(name).with_(duration=duration)
    steps, original = [], AttitudeMpc.step

    def recording(self, x, omega_net, u1, references, disturbance=None, spinning=None):
        steps.append((x.copy(), omega_net, u1, references.copy(), self.u_prev.copy()))
        return original(self, x, omega_net, u1, references, disturbance, spinning)

    AttitudeMpc.step = recording
    try:
        simulate(scenario.with_(mpc=replace(scenario.mpc, solver="daqp")), seed=seed)
    finally:
        AttitudeMpc.step = original
    return steps
