"""A flight of built-in blocks (the cascades, the SE(3) and LQR trackers) as one compiled call:
taken only when every block has a compiled twin, carrying the controller on, timed, failing
where it fails. That it flies the sample-by-sample loop's numbers: tests/test_twins.py."""

import dataclasses

import numpy as np
import pytest

import quadmpc.simulation.flight as simulator
from quadmpc.controllers.lpv_mpc.attitude_mpc import MpcSettings
from quadmpc.controllers.lpv_mpc.cascade import LpvMpcCascade
from quadmpc.estimation import EstimatorSettings
from quadmpc.environment.faults import FaultSettings
from quadmpc.model.params import QuadrotorParams
from quadmpc.plants import PlantSettings
from quadmpc.scenarios import builtin, simulate
from quadmpc.trajectories import Circle

pytestmark = pytest.mark.skipif(not simulator.COMPILE_FLIGHTS,
                                reason="compiled flights need numba and a POSIX clock")

NOISE = (0.01, 0.02, 0.002, 0.01)
NARROW = QuadrotorParams(rotor_min_rpm=4650.0, rotor_max_rpm=4850.0)


def test_the_controller_carries_on_from_a_compiled_flight(monkeypatch):
    """After the flight the controller holds what the sample-by-sample loop leaves it."""
    scenario = builtin("circle-disturbed").with_(duration=20.0, params=NARROW)
    ends = []
    for compile_flights in (True, False):
        monkeypatch.setattr(simulator, "COMPILE_FLIGHTS", compile_flights)
        cascade = LpvMpcCascade(scenario.params, scenario.position, scenario.mpc)
        simulate(scenario, seed=1, controller=cascade)
        ends.append((cascade._tick, cascade.mpc.fallbacks, cascade.mpc.u_prev.copy(),
                     cascade._memory.copy()))
    (tick_a, fall_a, u_a, mem_a), (tick_b, fall_b, u_b, mem_b) = ends
    assert tick_a == tick_b == 200 and fall_a == fall_b
    assert np.allclose(u_a, u_b, rtol=1e-9, atol=1e-12)
    assert np.allclose(mem_a, mem_b, rtol=1e-9, atol=1e-12)


class _OwnStep(LpvMpcCascade):
    def step(self, t, state, rotor_speeds, trajectory):
        return super().step(t, state, rotor_speeds, trajectory)


@dataclasses.dataclass(frozen=True, eq=False)
class _OwnCircle(Circle):
    pass


def test_the_compiled_flight_is_taken_only_when_every_block_has_a_twin(monkeypatch):
    taken = []
    kernels = dict(simulator.KERNELS)

    def spying(kernel):
        def spy(*args):
            taken.append(True)
            return kernel(*args)
        return spy

    for name, kernel in kernels.items():
        monkeypatch.setitem(simulator.KERNELS, name, spying(kernel))
    base = builtin("circle").with_(duration=1.0)

    def flies_compiled(scenario, **kw):
        taken.clear()
        simulate(scenario, **kw)
        return bool(taken)

    assert flies_compiled(base)
    assert flies_compiled(base.with_(controller="lpv-mpc-of"))
    assert not flies_compiled(base.with_(mpc=MpcSettings(solver="daqp")))
    assert flies_compiled(base.with_(controller="se3"))
    assert flies_compiled(base.with_(controller="lqr"))
    assert flies_compiled(base.with_(controller="lqr-i"))
    assert flies_compiled(base.with_(estimator=EstimatorSettings(kind="ekf")))
    assert flies_compiled(base.with_(estimator=EstimatorSettings(kind="raw")))
    monkeypatch.setattr(simulator, "COMPILE_SENSING", False)
    assert not flies_compiled(base.with_(estimator=EstimatorSettings(kind="ekf")))
    monkeypatch.setattr(simulator, "COMPILE_SENSING", True)
    assert flies_compiled(base.with_(faults=FaultSettings(control_delay=0.1)))
    assert flies_compiled(base.with_(faults=FaultSettings(state_noise=NOISE)))
    assert flies_compiled(base.with_(plant=PlantSettings(motor_dynamics=True)))
    assert flies_compiled(base.with_(plant=PlantSettings(rotor_aero=True)))
    assert not flies_compiled(base.with_(plant=PlantSettings(motor_dynamics=True),
                                         estimator=EstimatorSettings(kind="ekf")))
    assert not flies_compiled(base, controller=_OwnStep(base.params))
    assert not flies_compiled(base.with_(trajectory=_OwnCircle()))


def test_compiled_flight_timings_describe_the_controller():
    """Timed inside the compiled loop: every step timed, the whole step at least its solve,
    in microseconds: against the flight's wall time measured around it in this process
    (a ratio, not a wall-clock bound) the steps add up to less than the flight, and to
    more than a thousandth of it (the controller is most of a flight's work)."""
    import time

    scenario = builtin("circle-disturbed").with_(duration=20.0)
    simulate(scenario.with_(duration=1.0))  # compiled or loaded before the timed flight
    started = time.perf_counter()
    log = simulate(scenario).log
    wall_us = (time.perf_counter() - started) * 1e6
    assert np.all(np.isfinite(log.solve_us)) and np.all(log.solve_us > 0.0)
    assert np.all(log.step_us >= log.solve_us)
    assert log.step_us.sum() < wall_us  # microseconds (in ns, or s, this fails)
    assert log.step_us.sum() > 1e-3 * wall_us


def test_a_numerical_failure_in_a_compiled_flight_is_recorded_not_raised(monkeypatch):
    """The kernel stops at a sample with an exception: the flight is failed there, its
    earlier rows kept."""
    kernel = simulator.KERNELS["cascade"]

    def breaks_at_sample_20(n_steps, *args):
        kernel(20, *args)  # flies 20 samples and leaves progress at 20
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setitem(simulator.KERNELS, "cascade", breaks_at_sample_20)
    result = simulate(builtin("circle").with_(duration=5.0))
    assert result.status == "failed" and result.failed_at == pytest.approx(2.0)
    assert "ZeroDivisionError" in result.reason and len(result.log.t) == 20
    assert np.isfinite(result.log.state).all() and result.log.t[-1] == pytest.approx(1.9)
