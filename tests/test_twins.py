"""The twin rule: each compiled kernel gives its Python twin's numbers.

:data:`TWINS` is the table, one row per (Python reference, compiled twin) pair: the tolerance
both must meet and the cases (random draws, or flights) they are compared on. One test flies
every row's every case; docs/architecture.md's twin table is checked against this one.

A tolerance is relative: every compared array (a log column, a QP's matrix) within
``tolerance`` times its own largest magnitude (at least 1), NaN where the other is NaN;
0 is bit for bit. Each flight compared asserts first how it ended: ``"ok"``, unless the
case's name says how it fails (:data:`FAILS`: two failed flights compared are named so).
"""

from __future__ import annotations

import dataclasses
import itertools
import re
from dataclasses import replace
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

import quadmpc.plants.rigid_body as rigid_body
import quadmpc.simulation.flight as simulator
from quadmpc.controllers.lpv_mpc import _attitude_mpc_kernel as attitude_kernel
from quadmpc.controllers.lpv_mpc._actuator_mpc_kernel import lag_model, zoh_block
from quadmpc.controllers.lpv_mpc.actuator_mpc import lag_model_matrices
from quadmpc.controllers.lpv_mpc.attitude_mpc import (MpcSettings, condensed_cost,
                                                      lpv_matrices, prediction_matrices,
                                                      rotor_constraint_bounds, weight_matrices)
from quadmpc.controllers.lpv_mpc.disturbance_observer import OffsetFreeSettings
from quadmpc.controllers.registry import make_controller
from quadmpc.environment.faults import FaultSettings
from quadmpc.environment.paper_disturbance import DisturbanceSettings
from quadmpc.environment.wind import WindSettings
from quadmpc.estimation import EstimatorSettings
from quadmpc.estimation.sensors import SensorSettings
from quadmpc.model.dynamics import plant_constants
from quadmpc.model.linearization import discretize
from quadmpc.model.params import QuadrotorParams, preset
from quadmpc.plants import PlantSettings
from quadmpc.scenarios import builtin, simulate
from quadmpc.simulation.flight import Envelope
from flight_checks import (ASYMMETRIC, HORIZON, RATES, SYMMETRIC, assert_same_flight,
                           attitude_kernel_args, random_attitude_case, real_vehicle)

COMPILED = simulator.COMPILE_FLIGHTS
"""Compiled flights need numba and a POSIX clock; without them the flight rows skip."""

DOCS = Path(__file__).resolve().parents[1] / "docs" / "architecture.md"


def assert_close(got, want, tolerance: float, what: str = "") -> None:
    """``got`` within ``tolerance`` of ``want``'s largest magnitude (at least 1)."""
    got, want = np.asarray(got, float), np.asarray(want, float)
    assert got.shape == want.shape, what
    scale = max(1.0, np.nanmax(np.abs(want), initial=0.0))
    same = (np.abs(got - want) <= tolerance * scale) | (np.isnan(got) & np.isnan(want))
    assert same.all(), (what, np.nanmax(np.abs(got - want)) / scale)


def expected_status(name: str) -> str:
    return FAILS.get(name, "ok")


def needs_compiled_flights():
    if not COMPILED:
        pytest.skip("compiled flights need numba and a POSIX clock")


# --- the checks, one per row: check(name, case, tolerance, monkeypatch)

def check_attitude_qp(name, euler, tolerance, monkeypatch):
    """The compiled QP data (eq 25-34 condensed) against the readable functions and scipy's
    matrix exponential, on 20 random states (offset-free: a moment disturbance in the
    prediction only)."""
    params, rng = QuadrotorParams(), np.random.default_rng(12345 + euler)
    for _ in range(20):
        x, u_prev, refs, omega, u1 = random_attitude_case(rng)
        moment_disturbance = rng.normal(size=3) * 1e-3
        got = attitude_kernel.qp_data(*attitude_kernel_args(params, x, u_prev, omega, u1, refs,
                                                            euler, u_prev + moment_disturbance))
        A, B = lpv_matrices(params, x[1], x[3], omega)
        Ad, Bd = discretize(A, B, 0.1, "euler" if euler else "zoh")  # scipy expm for ZOH
        Px, Pu, G = prediction_matrices(Ad, Bd, HORIZON)
        free = Px @ x + Pu @ (u_prev + moment_disturbance)
        want = (*condensed_cost(G, free, refs, *weight_matrices(MpcSettings())),
                *rotor_constraint_bounds(params, u1, u_prev, HORIZON))
        for what, a, b in zip(("H", "f", "lower", "upper"), got, want):
            assert_close(a, b, tolerance, what)


def check_actuator_model(name, case, tolerance, monkeypatch):
    """The compiled lag model and its zero-order hold against the readable matrices and
    scipy's matrix exponential (the Crazyflie, a random state)."""
    period, tau, seed = case
    p, x = preset("crazyflie"), np.random.default_rng(seed).normal(size=6)
    A, G = lag_model(plant_constants(p), x, 300.0, tau)
    A_ref, G_ref = lag_model_matrices(p, x[1], x[3], 300.0, tau)
    Phi, Gamma = zoh_block(A, G, period)
    Phi_ref, Gamma_ref = discretize(A_ref, G_ref, period)
    for what, a, b in (("A", A, A_ref), ("G", G, G_ref), ("Phi", Phi, Phi_ref),
                       ("Gamma", Gamma, Gamma_ref)):
        assert_close(a, b, tolerance, what)


def check_cascade(name, case, tolerance, monkeypatch):
    """``("flight", scenario)``: the default flight (each inner sample one compiled call,
    the cascade's blocks and the MPC step with its QP) against the blocks called one by
    one with DAQP from Python. ``("per sample", scenario)``: both controllers fed the same
    state at every sample of one flight, commanding the same inputs, limits and fallbacks."""
    kind, scenario = case
    slow_mpc = MpcSettings(reference=scenario.mpc.reference, solver="daqp")
    if kind == "flight":
        compiled, reference = simulate(scenario), simulate(scenario.with_(mpc=slow_mpc))
        assert compiled.status == reference.status == expected_status(name)
        for column in ("state", "inputs", "attitude_ref", "u1_limited", "fallback"):
            assert_close(getattr(compiled.log, column), getattr(reference.log, column),
                         tolerance, column)
        return
    fast, slow = make_controller(scenario), make_controller(scenario.with_(mpc=slow_mpc))
    commands = []

    class Twin:
        name, sample_time = fast.name, fast.sample_time

        def reset(self, state, rotor_speeds):
            fast.reset(state, rotor_speeds)
            slow.reset(state, rotor_speeds)

        def step(self, t, state, rotor_speeds, trajectory):
            commands.append((fast.step(t, state, rotor_speeds, trajectory),
                             slow.step(t, state, rotor_speeds, trajectory)))
            return commands[-1][0]

    assert simulate(scenario, controller=Twin(), seed=2).status == expected_status(name)
    a, b = (np.array([c[i].inputs for c in commands]) for i in (0, 1))
    for column in range(4):
        assert_close(a[:, column], b[:, column], tolerance, f"inputs[{column}]")
    assert [c[0].u1_limited for c in commands] == [c[1].u1_limited for c in commands]
    assert [c[0].fallback for c in commands] == [c[1].fallback for c in commands]
    assert any(c[0].u1_limited for c in commands) or "limits bind" not in name


PLANT_COLUMNS = ("state", "rotor_speeds", "applied_inputs", "force_earth", "wrench_body", "wind",
                 "inputs", "estimate")


def check_plant_side(name, case, tolerance, monkeypatch):
    """``("fused", scenario)``: flown sample by sample, the compiled plant-side sample
    against every block called from Python. ``("plain", scenario)``: the plant's own kernels
    (motors, stages, rotor aerodynamics) compiled against the same source as plain Python."""
    kind, scenario = case
    monkeypatch.setattr(simulator, "COMPILE_FLIGHTS", False)  # the sample-by-sample loop
    if kind == "fused":
        compiled = simulate(scenario, seed=4)
        monkeypatch.setattr(simulator, "FUSE_PLANT_SIDE", False)  # every block from Python
        python = simulate(scenario, seed=4)
        columns = PLANT_COLUMNS
    else:
        monkeypatch.setattr(simulator, "FUSE_PLANT_SIDE", False)  # where the py_func swap acts
        compiled = simulate(scenario, seed=2)
        for kernel in ("_rk4_extended", "motor_speeds", "_stage", "_aero_wrench"):
            monkeypatch.setattr(rigid_body, kernel, getattr(rigid_body, kernel).py_func)
        python = simulate(scenario, seed=2)
        columns = ("state", "rotor_speeds", "applied_inputs")
    assert compiled.status == python.status == expected_status(name), (compiled.reason,
                                                                       python.reason)
    for column in columns:
        assert_close(getattr(compiled.log, column), getattr(python.log, column), tolerance,
                     column)
    assert np.any(compiled.log.wrench_body != 0.0) or "saturating" in name or kind == "plain"


def fly_both_loops(scenario, monkeypatch, seed, switch="COMPILE_FLIGHTS"):
    """The flight as one compiled call (checked to be taken) and with ``switch`` off."""
    taken = []
    for kernel_name, kernel in dict(simulator.KERNELS).items():
        def spy(*args, kernel=kernel):
            taken.append(True)
            return kernel(*args)
        monkeypatch.setitem(simulator.KERNELS, kernel_name, spy)
    compiled = simulate(scenario, seed=seed)
    assert taken, "the compiled flight was not taken"
    monkeypatch.setattr(simulator, switch, False)
    taken.clear()
    by_sample = simulate(scenario, seed=seed)
    assert not taken, "the sample-by-sample flight took the compiled one"
    monkeypatch.setattr(simulator, switch, True)
    return compiled, by_sample


def check_flight(name, case, tolerance, monkeypatch):
    """``(scenario, seed)`` as one compiled call and sample by sample: every log column, the
    same stop, the same unit noise."""
    needs_compiled_flights()
    scenario, seed = case
    compiled, by_sample = fly_both_loops(scenario, monkeypatch, seed)
    assert compiled.status == expected_status(name), compiled.reason
    assert_same_flight(compiled, by_sample, rtol=tolerance)
    assert np.array_equal(compiled.unit_noise, by_sample.unit_noise)


def check_sensing(name, scenario, tolerance, monkeypatch):
    """The sensors and the estimator in the compiled flight against the sample-by-sample
    ``Sensing`` block (the same random streams, drawn in the same order)."""
    needs_compiled_flights()
    compiled, by_sample = fly_both_loops(scenario, monkeypatch, 5, switch="COMPILE_SENSING")
    assert compiled.status == expected_status(name), compiled.reason
    assert_same_flight(compiled, by_sample, rtol=tolerance)
    assert np.array_equal(compiled.unit_noise, by_sample.unit_noise)


# --- the cases

ATTITUDE_CASES = {"ZOH, 20 random states": False, "Euler, 20 random states": True}

ACTUATOR_CASES = {f"{period * 1e3:g} ms samples, tau {tau * 1e3:g} ms": (period, tau, seed)
                  for seed, (period, tau) in enumerate(
                      ((0.002, 0.072), (0.02, 0.005), (0.1, 0.005), (0.1, 0.3)))}

CASCADE_CASES = {
    **{f"{name}, {controller}": ("flight", builtin(name).with_(controller=controller))
       for name in ("circle-disturbed", "helix-disturbed")
       for controller in ("lpv-mpc", "lpv-mpc-of")},
    "lpv-mpc, take-off in gusts, ramped references, limits bind": ("per sample", builtin(
        "helix-takeoff").with_(controller="lpv-mpc", duration=30.0,
                               mpc=MpcSettings(reference="ramp"),
                               params=QuadrotorParams(rotor_min_rpm=3500.0,
                                                      rotor_max_rpm=5600.0),
                               wind=WindSettings(enabled=True, mean_speed=3.0,
                                                 turbulence="moderate"))),
    "lpv-mpc-of, narrow rotors": ("per sample", builtin("circle-disturbed").with_(
        controller="lpv-mpc-of", duration=30.0,
        params=QuadrotorParams(rotor_min_rpm=4200.0, rotor_max_rpm=5300.0))),
}

_RIGID_ASYMMETRIC = PlantSettings(motor_dynamics=True, motor_time_constant_up=0.0125,
                                  motor_time_constant_down=0.025)
PLANT_CASES = {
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
PLANT_CASES = {
    **{name: ("fused", s.with_(duration=30.0)) for name, s in PLANT_CASES.items()},
    **{f"plain Python plant, spin-up/spin-down motors{label}, se3": ("plain", builtin(
        "circle-disturbed").with_(controller="se3", duration=3.0,
                                  plant=replace(_RIGID_ASYMMETRIC, **extra)))
       for label, extra in (("", {}), (", rate limit", {"motor_rate_limit": 3e4}),
                            (", rotor aero", {"rotor_aero": True}))},
}

NOISE = (0.01, 0.02, 0.002, 0.01)
NARROW = QuadrotorParams(rotor_min_rpm=4650.0, rotor_max_rpm=4850.0)
FLIGHT_CASES = {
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
    # the take-off from the ground tilts lqr-i over (81 deg at 2.4 s, with or without wind)
    "lqr-i, gusty wind": builtin("helix").with_(
        controller="lqr-i", wind=WindSettings(enabled=True, mean_speed=3.0,
                                              turbulence="light")),
    "se3, limits bind until it is lost, constant yaw": builtin("helix-takeoff").with_(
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
    "delay of 1.35 samples, lqr-i": builtin("helix-disturbed").with_(  # 20 ms samples
        controller="lqr-i", plant_step=0.01, faults=FaultSettings(control_delay=0.027)),
    # 15 ms (0.75 samples, split): at 30 ms the agile lpv-mpc-of flies on (the cascade before
    # it failed within seconds) with an 18 deg yaw oscillation that amplifies the loops'
    # last-bit differences (present at either delay) past the tolerance
    "delay of 0.75 samples, offset-free": builtin("circle-disturbed").with_(
        controller="lpv-mpc-of", faults=FaultSettings(control_delay=0.015)),
    "leaves the envelope (position)": builtin("circle-disturbed").with_(
        envelope=Envelope(max_position_error=0.03)),
}
FLIGHT_CASES = {name: (s.with_(duration=40.0), 4) for name, s in FLIGHT_CASES.items()}

MOTOR_MATRIX = list(itertools.product(("lpv-mpc-of", "lqr-i", "se3"), ("hummingbird", "crazyflie"),
                                      ("symmetric", "asymmetric"), tuple(RATES),
                                      ("none", "split")))
MOTOR_QUICK = {("lpv-mpc-of", "hummingbird", "asymmetric", "500 Hz", "split"),
               ("lpv-mpc-of", "crazyflie", "symmetric", "50 Hz", "split"),
               ("lqr-i", "hummingbird", "symmetric", "500 Hz", "none"),
               ("lqr-i", "crazyflie", "asymmetric", "50 Hz", "split"),
               ("se3", "hummingbird", "symmetric", "50 Hz", "split"),
               ("se3", "crazyflie", "asymmetric", "500 Hz", "split")}
"""The quick loop's share of the motor matrix: every controller on both presets, both motor
models, both rates and the split delay; the rest run with the slow tests."""


MOTOR_TILTS_OVER = {("se3", "crazyflie", "symmetric", "50 Hz", "split")}
"""The motor cells whose flight tilts over (86 deg at 2.3 s of 8 s: SE(3) knows nothing of
the Crazyflie's 72 ms lag, and the 10 ms delay adds to it)."""


def motor_name(case: tuple) -> str:
    return "motors, " + "-".join(case) + (", tilts over" if case in MOTOR_TILTS_OVER else "")


def _motor_case(controller, vehicle, motors, rate, delay):
    return real_vehicle(vehicle, controller, SYMMETRIC if motors == "symmetric" else ASYMMETRIC,
                        rate, delay), 3


FLIGHT_CASES.update({motor_name(case): _motor_case(*case) for case in MOTOR_MATRIX})
FLIGHT_CASES.update({
    "motors, rate limit, rotor aerodynamics, gusts, lpv-mpc": (builtin(
        "helix-disturbed").with_(duration=20.0, plant=replace(
            ASYMMETRIC, motor_rate_limit=2e4, rotor_aero=True), wind=WindSettings(
            enabled=True, mean_speed=3.0, turbulence="moderate", gust_amplitude=2.0,
            gust_start=5.0, gust_duration=2.0)), 3),
    "rotor aerodynamics only, rotor faults, lqr": (builtin("lemniscate-disturbed").with_(
        controller="lqr", duration=20.0, plant=PlantSettings(rotor_aero=True),
        faults=FaultSettings(rotor_efficiency=(0.9, 1.0, 1.0, 0.95), control_delay=0.03)), 3),
    "motors, the lag left out of the model: the Crazyflie flips": (real_vehicle(
        "crazyflie", "lqr-i", SYMMETRIC, "50 Hz").with_(
        duration=10.0, lqr=replace(builtin("circle").lqr, motor_model=False)), 3),
})
SLOW_FLIGHTS = frozenset(motor_name(case) for case in MOTOR_MATRIX if case not in MOTOR_QUICK)

EKF = EstimatorSettings(kind="ekf")
LATE = SensorSettings(pose_latency=0.03)
SENSING_BASE = builtin("circle-disturbed").with_(duration=8.0)
SENSING_CASES = {
    "ekf, lpv-mpc": SENSING_BASE.with_(estimator=EKF),
    "ekf, disturbance channel into lpv-mpc-of": SENSING_BASE.with_(controller="lpv-mpc-of",
                                                                   estimator=EKF),
    "ekf, poses 30 ms late, lqr-i": SENSING_BASE.with_(controller="lqr-i", sensors=LATE,
                                                       estimator=EKF),
    # a delay of 2 samples (40 ms) tilts the agile lpv-mpc-of over within a second here
    "ekf, late poses and the channel, lpv-mpc-of, a delay of 1 sample": SENSING_BASE.with_(
        controller="lpv-mpc-of", sensors=SensorSettings(pose_latency=0.046, pose_rate=250.0),
        estimator=EKF, faults=FaultSettings(control_delay=0.02)),
    "ekf without the channel, lqr": SENSING_BASE.with_(
        controller="lqr", estimator=EstimatorSettings(kind="ekf", disturbances=False)),
    "raw, lqr-i": SENSING_BASE.with_(controller="lqr-i", estimator=EstimatorSettings(kind="raw")),
    "raw, late poses, lpv-mpc": SENSING_BASE.with_(sensors=LATE,
                                                   estimator=EstimatorSettings(kind="raw")),
    "ekf, leaves the envelope": SENSING_BASE.with_(controller="lqr-i", estimator=EKF,
                                                   envelope=Envelope(max_position_error=0.004)),
}

FAILS = {
    "se3, limits bind until it is lost, constant yaw": "lost",
    "diverges (tilt)": "failed",
    "delay and noise, lpv-mpc, tilts over": "failed",
    "leaves the envelope (position)": "failed",
    "motors, the lag left out of the model: the Crazyflie flips": "failed",
    "ekf, leaves the envelope": "failed",
    **{motor_name(case): "failed" for case in MOTOR_TILTS_OVER},
}
"""The cases whose flights fail, and how (every other flight must end "ok")."""
FAILING_WORDS = ("tilts over", "diverges", "flips", "leaves the envelope", "is lost")


@dataclasses.dataclass(frozen=True)
class Twin:
    """One row of the twin table."""

    reference: str
    """The Python twin (paths under ``src/quadmpc/``), what a reader follows."""
    kernel: str
    """The compiled twin."""
    tolerance: float
    """Relative, per compared array (module doc); 0 is bit for bit."""
    cases: dict
    """Case name -> what :attr:`check` compares on."""
    check: Callable
    """``check(name, case, tolerance, monkeypatch)``: compares the two on one case."""
    slow: frozenset = frozenset()
    """Cases left to the slow tests."""


TWINS = (
    Twin("controllers/lpv_mpc/attitude_mpc.py", "controllers/lpv_mpc/_attitude_mpc_kernel.py",
         1e-13, ATTITUDE_CASES, check_attitude_qp),
    Twin("controllers/lpv_mpc/actuator_mpc.py", "controllers/lpv_mpc/_actuator_mpc_kernel.py",
         1e-12, ACTUATOR_CASES, check_actuator_model),
    Twin("controllers/lpv_mpc/cascade.py + qp.py (DAQP)",
         "controllers/lpv_mpc/_cascade_kernel.py + _qp_kernel.py", 1e-9, CASCADE_CASES,
         check_cascade),
    Twin("plants/rigid_body.py + simulation/flight.PlantSide",
         "plants/_rigid_body_kernel.py", 1e-12, PLANT_CASES, check_plant_side),
    Twin("simulation/flight.py (sample by sample)", "simulation/_flight_kernel.py", 1e-9,
         FLIGHT_CASES, check_flight, SLOW_FLIGHTS),
    Twin("estimation/sensing.py + sensors.py, ekf.py (sample by sample)",
         "estimation/_sensing_kernel.py", 0.0, SENSING_CASES, check_sensing),
)
"""The twin table (docs/architecture.md "Compiled twins" is checked against it)."""


def _kernel_id(twin: Twin) -> str:
    return Path(twin.kernel.split(" ")[0]).stem


PAIRS = [pytest.param(twin, name, id=f"{_kernel_id(twin)}: {name}",
                      marks=[pytest.mark.slow] if name in twin.slow else [])
         for twin in TWINS for name in twin.cases]


@pytest.mark.parametrize("twin,name", PAIRS)
def test_the_compiled_twin_equals_its_python_reference(twin, name, monkeypatch):
    twin.check(name, twin.cases[name], twin.tolerance, monkeypatch)


def test_the_failing_cases_say_so_in_their_names():
    names = {name for twin in TWINS for name in twin.cases}
    assert set(FAILS) <= names
    for name in names:
        assert (name in FAILS) == any(word in name for word in FAILING_WORDS), name


def test_the_kernels_named_exist():
    source = Path(rigid_body.__file__).resolve().parents[1]
    for twin in TWINS:
        for side in (twin.reference, twin.kernel):
            folder = None
            for part in re.findall(r"[\w/]+\.py", side):
                path = source / part if "/" in part else source / folder / part
                assert path.exists(), path
                folder = path.parent.relative_to(source)


def docs_table() -> list[list[str]]:
    """The rows of docs/architecture.md's twin table (cells, backticks stripped)."""
    text = DOCS.read_text().split("## Compiled twins", 1)[1]
    rows = [line for line in text.splitlines() if line.startswith("|")]
    cells = [[c.strip().strip("`") for c in row.strip().strip("|").split("|")] for row in rows]
    assert cells[0] == ["Python reference", "compiled twin", "tolerance", "cases"], cells[0]
    return cells[2:]


def test_the_docs_table_is_this_table():
    rows = [(reference, kernel, float(tolerance.split()[0]), int(cases))
            for reference, kernel, tolerance, cases in docs_table()]
    assert rows == [(twin.reference, twin.kernel, twin.tolerance, len(twin.cases))
                    for twin in TWINS]


def test_the_cases_reach_what_they_are_named_for():
    """The flights above cover binding limits, the offset-free estimate, both stops, a late
    first command, and (with sensors) the NEES and NIS columns, late poses, the channel's
    estimates in the cascade and the raw feedback."""
    needs_compiled_flights()
    bound = simulate(FLIGHT_CASES["rotor limits bind"][0], seed=4).log
    speeds = bound.rotor_speeds
    at_limit = (speeds <= NARROW.rotor_min + 0.01) | (speeds >= NARROW.rotor_max - 0.01)
    assert at_limit.mean() > 0.01 and bound.u1_limited.any()
    of = simulate(FLIGHT_CASES["helix, offset-free"][0], seed=4).log
    assert np.isfinite(of.disturbance_estimate).all()
    assert np.abs(of.disturbance_estimate).max() > 0.0
    assert "tilt" in simulate(FLIGHT_CASES["diverges (tilt)"][0], seed=4).reason
    assert "position error" in simulate(FLIGHT_CASES["leaves the envelope (position)"][0],
                                        seed=4).reason
    delayed_case = FLIGHT_CASES["delay of 3 samples, se3"][0]
    delayed = simulate(delayed_case.with_(duration=1.0), seed=4).log
    weight = delayed_case.params.weight
    assert np.allclose(delayed.inputs[:3], [weight, 0.0, 0.0, 0.0])  # hover until it arrives
    assert not np.allclose(delayed.inputs[3], [weight, 0.0, 0.0, 0.0])
    assert np.isnan(delayed.attitude_ref[:3]).all() and np.isfinite(delayed.attitude_ref[3:]).all()
    ekf = simulate(SENSING_CASES["ekf, lpv-mpc"], seed=5).log
    assert np.isfinite(ekf.nees).all() and np.isfinite(ekf.nis[1:]).all()
    assert 1.0 < np.mean(ekf.nees) < 100.0 and np.isfinite(ekf.bias_estimate).all()
    channel = simulate(SENSING_CASES["ekf, disturbance channel into lpv-mpc-of"], seed=5).log
    assert np.abs(channel.disturbance_estimate).max() > 0.0
    late = simulate(SENSING_CASES["ekf, poses 30 ms late, lqr-i"], seed=5).log
    assert np.isnan(late.nis[:1]).all() and np.isfinite(late.nis[2:]).all()
    raw = simulate(SENSING_CASES["raw, lqr-i"], seed=5).log
    assert np.isnan(raw.nees).all() and np.isfinite(raw.pose_measurement[1:]).all()
    stopped = simulate(SENSING_CASES["ekf, leaves the envelope"], seed=5)
    assert stopped.status == "failed" and "position error" in stopped.reason
