"""Issue 13: a flight of built-in blocks (the cascades, the SE(3) and LQR trackers) as one compiled
call flies the numbers of the sample-by-sample loop, stops where it stops, and is taken only
when every block has a compiled twin."""

import dataclasses

import numpy as np
import pytest

import quadmpc.simulation.flight as simulator
from quadmpc.controllers.lpv_mpc.attitude_mpc import MpcSettings
from quadmpc.controllers.lpv_mpc.cascade import LpvMpcCascade
from quadmpc.environment.paper_disturbance import DisturbanceSettings
from quadmpc.estimation import EstimatorSettings
from quadmpc.environment.faults import FaultSettings
from quadmpc.controllers.lpv_mpc.disturbance_observer import OffsetFreeSettings
from quadmpc.model.params import QuadrotorParams
from quadmpc.plants import PlantSettings
from quadmpc.scenarios import builtin, simulate
from quadmpc.simulation.flight import Envelope
from quadmpc.trajectories import Circle
from quadmpc.environment.wind import WindSettings
from flight_checks import assert_same_flight

pytestmark = pytest.mark.skipif(not simulator.COMPILE_FLIGHTS,
                                reason="compiled flights need numba and a POSIX clock")

NOISE = (0.01, 0.02, 0.002, 0.01)
NARROW = QuadrotorParams(rotor_min_rpm=4650.0, rotor_max_rpm=4850.0)
CASES = {
    "paper, SNR noise": builtin("circle-disturbed"),
    "helix, offset-free": builtin("helix-disturbed").with_(controller="lpv-mpc-of"),
    "lemniscate, ramped references": builtin("lemniscate-disturbed").with_(
        mpc=MpcSettings(reference="ramp")),
    "hover, fixed noise": builtin("hover").with_(
        disturbance=DisturbanceSettings(enabled=True, noise_sigma=(0.2, 2e-3, 2e-3, 1e-3))),
    "gusty wind with drag, faults": builtin("helix").with_(
        controller="lpv-mpc-of", faults=FaultSettings(
            mass_error_pct=10.0, rotor_efficiency=(0.9, 1.0, 1.0, 0.95)),
        wind=WindSettings(enabled=True, mean_speed=4.0, turbulence="moderate",
                          gust_amplitude=2.0, gust_start=5.0, gust_duration=2.0)),
    "rotor limits bind": builtin("circle-disturbed").with_(params=NARROW),
    "se3, disturbed lemniscate": builtin("lemniscate-disturbed").with_(controller="se3"),
    "lqr, disturbed helix": builtin("helix-disturbed").with_(controller="lqr"),
    "lqr-i, take-off in gusty wind": builtin("helix-takeoff").with_(
        controller="lqr-i", wind=WindSettings(enabled=True, mean_speed=3.0,
                                              turbulence="light")),
    "se3, limits bind until it tilts over, constant yaw": builtin("helix-takeoff").with_(
        controller="se3", params=NARROW, trajectory=builtin("helix").trajectory.__class__(
            yaw=0.5)),
    "diverges (tilt)": builtin("helix-takeoff").with_(  # the 0.1 s law, no closing limit
        controller="lpv-mpc-of", offset_free=OffsetFreeSettings(
            inner_period=None, horizon_time=None, motor_model=False, outer_period=0.1,
            poles_xy=(-4.0, -6.0), poles_z=(-12.0, -18.0), attitude_q=(100.0, 100.0, 10.0),
            attitude_r=(1.156e-5, 1.156e-5, 3.6e-5), attitude_s=(200.0, 200.0, 20.0),
            max_closing_speed=100.0)),
    "state noise, offset-free": builtin("helix-disturbed").with_(
        controller="lpv-mpc-of", faults=FaultSettings(state_noise=NOISE)),
    "state noise, lqr-i": builtin("circle-disturbed").with_(
        controller="lqr-i", faults=FaultSettings(state_noise=NOISE)),
    "delay of 3 samples, se3": builtin("lemniscate-disturbed").with_(
        controller="se3", faults=FaultSettings(control_delay=0.03)),
    "delay and noise, lpv-mpc, tilts over": builtin("circle-disturbed").with_(
        faults=FaultSettings(control_delay=0.1, state_noise=NOISE)),
    "delay of 15 ms (samples split), se3, wind": builtin("circle-disturbed").with_(
        controller="se3", faults=FaultSettings(control_delay=0.015),
        wind=WindSettings(enabled=True, mean_speed=3.0, turbulence="light")),
    "delay of 1.35 samples, lqr-i": builtin("helix-disturbed").with_(
        controller="lqr-i", plant_step=0.01, faults=FaultSettings(control_delay=0.135)),
    # 15 ms (0.75 samples, split): at 30 ms the agile lpv-mpc-of flies on (the cascade before
    # it failed within seconds) with an 18 deg yaw oscillation that amplifies the loops'
    # last-bit differences (present at either delay) past the tolerance
    "delay of 0.75 samples, offset-free": builtin("circle-disturbed").with_(
        controller="lpv-mpc-of", faults=FaultSettings(control_delay=0.015)),
    "leaves the envelope (position)": builtin("circle-disturbed").with_(
        envelope=Envelope(max_position_error=0.03)),
}


def both_loops(scenario, monkeypatch, seed=4):
    compiled = simulate(scenario, seed=seed)
    monkeypatch.setattr(simulator, "COMPILE_FLIGHTS", False)
    by_sample = simulate(scenario, seed=seed)
    monkeypatch.setattr(simulator, "COMPILE_FLIGHTS", True)
    return compiled, by_sample


@pytest.mark.parametrize("name", list(CASES))
def test_the_compiled_flight_equals_the_sample_by_sample_loop(name, monkeypatch):
    compiled, by_sample = both_loops(CASES[name].with_(duration=40.0), monkeypatch)
    assert_same_flight(compiled, by_sample)
    assert np.array_equal(compiled.unit_noise, by_sample.unit_noise)


def test_the_cases_reach_what_they_are_named_for(monkeypatch):
    """The equivalence above covers binding limits, the offset-free estimate and both stops."""
    bound = simulate(CASES["rotor limits bind"].with_(duration=40.0), seed=4).log
    speeds = bound.rotor_speeds
    at_limit = (speeds <= NARROW.rotor_min + 0.01) | (speeds >= NARROW.rotor_max - 0.01)
    assert at_limit.mean() > 0.01 and bound.u1_limited.any()
    of = simulate(CASES["helix, offset-free"].with_(duration=40.0), seed=4).log
    assert np.isfinite(of.disturbance_estimate).all()
    assert np.abs(of.disturbance_estimate).max() > 0.0
    assert "tilt" in simulate(CASES["diverges (tilt)"], seed=4).reason
    assert "position error" in simulate(CASES["leaves the envelope (position)"], seed=4).reason
    delayed = simulate(CASES["delay of 3 samples, se3"].with_(duration=1.0), seed=4).log
    weight = CASES["delay of 3 samples, se3"].params.weight
    assert np.allclose(delayed.inputs[:3], [weight, 0.0, 0.0, 0.0])  # hover until it arrives
    assert not np.allclose(delayed.inputs[3], [weight, 0.0, 0.0, 0.0])
    assert np.isnan(delayed.attitude_ref[:3]).all() and np.isfinite(delayed.attitude_ref[3:]).all()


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
