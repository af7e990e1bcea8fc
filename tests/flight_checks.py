"""Checks and cases shared by the tests that fly (or step) one thing through two paths."""

import dataclasses
from dataclasses import replace

import numpy as np

from quadmpc.controllers.lpv_mpc.attitude_mpc import MpcSettings, weight_matrices
from quadmpc.environment.faults import FaultSettings
from quadmpc.environment.wind import WindSettings
from quadmpc.model.dynamics import plant_constants
from quadmpc.model.mixer import inverse_mixing_matrix
from quadmpc.model.params import preset
from quadmpc.plants import PlantSettings
from quadmpc.scenarios import builtin

TIMINGS = ("solve_us", "step_us")
"""Log columns that measure the host, not the flight."""


def assert_same_flight(compiled, by_sample, rtol: float = 1e-9):
    """Every logged column within ``rtol`` of the column's largest value (at least 1), the
    same stop, reason and sample."""
    assert (compiled.status, compiled.reason, compiled.failed_at) == \
        (by_sample.status, by_sample.reason, by_sample.failed_at)
    for field in dataclasses.fields(compiled.log):
        a, b = getattr(compiled.log, field.name), getattr(by_sample.log, field.name)
        assert a.shape == b.shape, field.name
        if field.name in TIMINGS:
            continue
        a, b = a.astype(float), b.astype(float)
        scale = max(1.0, np.nanmax(np.abs(b), initial=0.0))
        same = (np.abs(a - b) <= rtol * scale) | (np.isnan(a) & np.isnan(b))
        assert same.all(), field.name


# --- the attitude MPC's QP data, random cases (tests/test_twins.py, controllers/test_kernels.py)

HORIZON = 4



def assert_flies_compiled_as_by_sample(monkeypatch, scenario, what: str):
    """Fly ``scenario`` compiled (asserting the compiled loop ran: ``what`` names the path in
    the message) and sample by sample; both ``ok`` and the same flight."""
    import quadmpc.simulation.flight as simulator
    from quadmpc.scenarios import simulate

    calls = []
    compiled_loop = simulator._fly_compiled
    monkeypatch.setattr(simulator, "_fly_compiled",
                        lambda *a: calls.append(1) or compiled_loop(*a))
    compiled = simulate(scenario)
    assert calls, f"the {what} did not fly compiled"
    monkeypatch.setattr(simulator, "COMPILE_FLIGHTS", False)
    by_sample = simulate(scenario)
    assert compiled.status == by_sample.status == "ok"
    assert_same_flight(compiled, by_sample)

def random_attitude_case(rng):
    """A state, previous input, references, rotor net speed and thrust for the attitude MPC."""
    x = rng.normal(size=6) * [0.1, 0.5, 0.1, 0.5, 1.0, 0.3]
    u_prev = rng.normal(size=3) * 1e-3
    refs = rng.normal(size=3 * HORIZON) * 0.1
    return x, u_prev, refs, float(rng.uniform(-200, 200)), float(rng.uniform(5.0, 9.0))


def attitude_kernel_args(params, x, u_prev, omega, u1, refs, euler=False, u_free=None):
    """The arguments of ``_attitude_mpc_kernel.qp_data`` for one case."""
    w_y, w_u = weight_matrices(MpcSettings())
    u_free = u_prev if u_free is None else u_free
    return (plant_constants(params), x, u_prev, u_free, omega, u1, refs, np.diag(w_y).copy(),
            np.diag(w_u).copy(), 0.1, euler, HORIZON,
            np.ascontiguousarray(inverse_mixing_matrix(params) / params.rotor_max**2),
            params.rotor_min**2 / params.rotor_max**2)


# --- flights with the plant's motors (tests/test_twins.py, tests/simulation/test_motor_kernel.py)

SYMMETRIC = PlantSettings(motor_dynamics=True)
ASYMMETRIC = PlantSettings(motor_dynamics=True, motor_time_constant_up=0.0125,
                           motor_time_constant_down=0.025)  # RotorS's motors
RATES = {"50 Hz": 0.02, "500 Hz": 0.002}
DELAYS = {("none", "50 Hz"): 0.0, ("none", "500 Hz"): 0.0, ("split", "50 Hz"): 0.01,
          ("split", "500 Hz"): 0.003}
"""Command delays (s): none, or between samples (half a 50 Hz sample, 1.5 at 500 Hz), where
the motors' state passes from one part of a sample to the next."""


def at_rate(scenario, period: float):
    """``scenario`` with each controller's (inner) sample at ``period`` s."""
    return scenario.with_(offset_free=replace(scenario.offset_free, inner_period=period),
                          lqr=replace(scenario.lqr, sample_time=period),
                          se3=replace(scenario.se3, sample_time=period))


def real_vehicle(vehicle: str, controller: str, motors: PlantSettings, rate: str,
                 delay: str = "none"):
    """A disturbed flight of ``controller`` on ``vehicle``'s preset with ``motors``: the paper's
    disturbance on the Hummingbird, a mass error and light turbulence on the Crazyflie (the
    paper's disturbance is sized for the Hummingbird); a command delay of :data:`DELAYS`."""
    period = RATES[rate]
    base = builtin("circle-disturbed") if vehicle == "hummingbird" else builtin("circle").with_(
        wind=WindSettings(enabled=True, mean_speed=1.0, turbulence="light"))
    scenario = base.with_(params=preset(vehicle), controller=controller, plant=motors,
                          duration=8.0 if period == 0.02 else 2.0,
                          faults=FaultSettings(control_delay=DELAYS[delay, rate],
                                               mass_error_pct=0.0 if vehicle == "hummingbird"
                                               else 5.0))
    return at_rate(scenario, period)
