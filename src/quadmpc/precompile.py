"""Compile the built-in flights ahead of the first run, into numba's on-disk cache.

``pip install .`` runs this on the freshly built package (``setup.py``'s ``build_py``), so
the machine code ships inside the wheel, next to the sources, in ``__pycache__``: the first
``quadmpc reproduce`` then loads it instead of compiling. numba (>= 0.68) keys a cache
entry on the source file's contents, the function's bytecode, the numba version, the Python
version and the CPU it was compiled for; where any of those differ from the machine that
built the wheel, numba compiles on first use as it would without this step.

``python -m quadmpc.precompile`` runs it by hand (e.g. after installing a wheel built on
another machine); ``QUADMPC_PRECOMPILE=0`` skips it at build time.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

from ._numba.cache import write_manifest
from ._numba.jit import ENABLED
from .controllers.registry import CONTROLLERS, controllers_in
from .environment.faults import FaultSettings
from .estimation import EstimatorSettings
from .plants import PlantSettings

ALL_CONTROLLERS = controllers_in("precompile")
"""The controllers with a compiled flight the build compiles: the registry's ``precompile``
list."""


def _kernel(controller: str) -> str | None:
    return CONTROLLERS.entry(controller).flight_kernel


@dataclass(frozen=True)
class Flights:
    """A group of compiling flights: each of ``controllers`` flies the paper's four scenarios
    once per variant (scenario fields to change), :data:`SECONDS` each.

    Attributes
    ----------
    name : str
        What the build prints beside its time.
    controllers : tuple of str
    variants : tuple of dict
    sample_by_sample : bool
        Fly with whole-flight compilation off (``simulation.flight.COMPILE_FLIGHTS``): each
        controller's sample and the plant's side of it as compiled calls from Python.
    """

    name: str
    controllers: tuple[str, ...]
    variants: tuple[dict, ...]
    sample_by_sample: bool = False

    def run(self) -> None:
        """Fly the group (compiling, or loading, every kernel its flights use)."""
        from .scenarios import simulate
        from .simulation import flight

        whole = flight.COMPILE_FLIGHTS
        flight.COMPILE_FLIGHTS = whole and not self.sample_by_sample
        try:
            for scenario in variant_scenarios(self.controllers, self.variants):
                simulate(scenario, seed=0)
        finally:
            flight.COMPILE_FLIGHTS = whole


@dataclass(frozen=True)
class KernelCalls:
    """A group that flies nothing: it calls kernels from Python, once each
    (``call``, a module-level function, so that the group pickles for the pool)."""

    name: str
    call: Callable[[], None]

    def run(self) -> None:
        """Call the kernels (compiling, or loading, each call's signature)."""
        self.call()


SECONDS = 1.0
"""Length of each compiling flight (s): the kernels' types do not depend on it."""


def variant_scenarios(controllers: tuple[str, ...], variants: tuple[dict, ...]) -> list:
    """The compiling flights: ``SECONDS`` of each paper scenario, per controller and
    variant."""
    from .scenarios import PAPER_SCENARIOS, builtin

    return [builtin(name).with_(controller=controller, duration=SECONDS, steady_from=None,
                                **variant)
            for variant in variants for controller in controllers for name in PAPER_SCENARIOS]


def call_kernels_from_python() -> None:
    """Call once, from Python, each kernel the compiled flights only inline: numba compiles
    a call from Python on its own (its own cache entry), so without this the first caller
    compiles it. The argument types are those the package's wrappers pass (float64,
    C-contiguous); a caller passing others compiles those on first use. The tests call
    these kernels so: a fresh install's first ``pytest`` compiled 18 of them, for about a
    minute of one worker's time (docs/testing.md)."""
    _call_attitude_kernels()
    _call_plant_kernels()


def _call_attitude_kernels() -> None:
    """The attitude MPC stepped as an object and its QP data for a Python back-end, each
    with and without the motor lag, its plain step (which calls its stages compiled) and the QP
    with and without its iteration cap."""
    import numpy as np

    from .controllers.lpv_mpc import _attitude_mpc_kernel as attitude
    from .controllers.lpv_mpc._actuator_mpc_kernel import (lag_model, predicted_with_block,
                                                            zoh_block)
    from .controllers.lpv_mpc._qp_kernel import solve_qp
    from .controllers.lpv_mpc.attitude_mpc import AttitudeMpc, MpcSettings
    from .model.params import QuadrotorParams

    p, x = QuadrotorParams(), np.zeros(6)
    spinning = np.full(4, p.hover_rotor_speed)
    for lag in (0.0, 0.05):
        mpc = AttitudeMpc(p, MpcSettings(), motor_lag=lag)
        refs = np.zeros((mpc.settings.horizon, 3))
        mpc.step(x, 0.0, p.weight, refs)
        # what a Python QP back-end is handed (its solvers are no build requirement)
        mpc._qp_data(x, spinning, np.zeros(3), 0.0, p.weight, refs)
    u_prev, rows = np.zeros(3), mpc.constraint_rows
    args = (mpc._constants, x, u_prev, u_prev, 0.0, p.weight, refs.reshape(-1),
            *mpc._static[:7])
    H, f, lower, upper = attitude.qp_data(*args)
    step = (*args[:7], mpc._static)  # the step's static arrays: one MpcArrays record
    attitude.mpc_step.py_func(*step)
    attitude.mpc_step(*step)
    solve_qp(H, f, rows, lower, upper)
    solve_qp(H, f, rows, lower, upper, 200)
    _call_condensed_costs(attitude)
    A, G = lag_model(mpc._constants, x, 0.0, 0.05)
    refs = refs.reshape(-1)
    Phi_d, Gamma_d = zoh_block(A, G, 0.01)
    predicted_with_block(Phi_d, Gamma_d, np.zeros(9), u_prev, u_prev, refs, 0.01, 0.02,
                         len(refs) // 3, True)


def _call_condensed_costs(attitude) -> None:
    """The condensed cost's two forms with the types the tests pass (the flights compile
    their own calls with the flights' types)."""
    import numpy as np

    horizon = 2
    blocks, err = np.zeros((horizon, 3, 3)), np.zeros(3 * horizon)
    w_y, w_u = np.ones(3 * horizon), np.ones(3 * horizon)
    attitude.cost_from_step_responses(blocks, err, w_y, w_u, horizon)
    attitude.toeplitz_cost(blocks, err, w_y, w_u, horizon)
    attitude.toeplitz_hessian(blocks, w_y, w_u, horizon)


def _call_plant_kernels() -> None:
    """The plant's integrator, derivatives, mixer, motors and rotor aerodynamics, the
    observer's drag model, the position law's closing-speed limit, the Dryden filters and
    the clock."""
    import math

    import numpy as np

    from ._numba.jit import clock_us
    from .controllers.lpv_mpc.disturbance_observer import drag_acceleration, drag_constants
    from .controllers.lpv_mpc.position import closing_limited_error
    from .environment.wind import dryden_low_altitude, dryden_series
    from .model.dynamics import (derivative_at_attitude, integrate, plant_constants,
                                 state_derivative)
    from .model.mixer import SPIN, mixing_matrix, rotor_geometry, rotor_inputs
    from .model.params import QuadrotorParams
    from .plants.rigid_body import _aero_wrench, motor_speeds

    p, state, level = QuadrotorParams(), np.zeros(12), (1.0, 0.0, 1.0, 0.0, 1.0, 0.0)
    inputs, omega = np.array([p.weight, 0.0, 0.0, 0.0]), np.full(4, p.hover_rotor_speed)
    state_derivative(p, state, inputs, 0.0, np.zeros(3), np.zeros(6))
    derivative_at_attitude(plant_constants(p), state, *level, inputs, 0.0, np.zeros(3),
                           np.zeros(6), np.zeros(3), np.zeros(3), np.empty(12))
    integrate(p, state, inputs, 0.0, np.zeros(3), np.zeros(6), 0.02, 0.005)
    rotor_inputs(np.array(mixing_matrix(p)), np.array(SPIN, float), omega, np.empty(4))
    motor_speeds(omega, omega, 0.03, 0.03, math.inf, 0.01, np.empty(4))
    aero = np.array([p.rotor_drag, p.inflow_drag, p.translational_lift, *p.parasitic_drag])
    _aero_wrench(state, *level, omega, np.ascontiguousarray(rotor_geometry(p)), aero,
                 np.zeros(3), np.zeros(6), np.zeros(6))
    drag_acceleration(np.concatenate([plant_constants(p), drag_constants(p)]), state,
                      p.weight, np.zeros(3))
    closing_limited_error(-np.ones(3), -np.ones(3), np.ones(3), 2.0)
    dryden_series(dryden_low_altitude(10.0, 5.0), 5.0, 0.01, 10, np.random.default_rng(0))
    clock_us(np.zeros(2, np.int64))


GROUPS = (
    Flights("estimators", ALL_CONTROLLERS, ({"estimator": EstimatorSettings(kind="ekf")},
                                            {"estimator": EstimatorSettings(kind="raw")})),
    Flights("cascades", tuple(c for c in ALL_CONTROLLERS if _kernel(c) == "cascade"), ({},)),
    Flights("baselines", tuple(c for c in ALL_CONTROLLERS if _kernel(c) != "cascade"), ({},)),
    Flights("plant effects", ALL_CONTROLLERS,
            ({"plant": PlantSettings(motor_dynamics=True, rotor_aero=True)},)),
    Flights("plant effects with sensors", ("lqr-i",),
            tuple({"plant": PlantSettings(motor_dynamics=True, rotor_aero=True),
                   "estimator": EstimatorSettings(kind=kind)} for kind in ("ekf", "raw"))),
    Flights("sample by sample", ALL_CONTROLLERS, ({},), sample_by_sample=True),
    Flights("delay between samples with sensors", ("lqr-i",),
            ({"estimator": EstimatorSettings(kind="ekf"),
              "faults": FaultSettings(control_delay=0.015)},)),
    KernelCalls("kernels called from Python", call_kernels_from_python),
)
"""What is compiled: :class:`Flights` (each controller flies the paper's four scenarios once
per variant) and :class:`KernelCalls`. The cascades and the baselines fly as one compiled
call each: on the paper's plant, with the built-in estimators (and their sensors) and with
the plant's extra effects (motors, rotor aerodynamics: the same compiled flight, whatever
the motors' constants, rates or delays); with an estimator and the plant's effects together
the plant flies from Python (its own RK4 kernel, and the raw feedback's ``raw_state``, the
same for every controller: one controller flies it). Longest first, so that two processes
finish together: the groups share few kernels, and each process compiles what it needs only
once. The group ``sample by sample`` flies so (:attr:`Flights.sample_by_sample`): each
controller's sample and the plant's side of it as compiled calls from Python
(``simulation.flight.COMPILE_FLIGHTS`` off), the path a user's plant or controller takes and
the tests comparing the two paths fly (one plant signature covers the paper's plant and the
extended one). With sensors, a delay between samples flies its samples in segments from
Python (the plant object's own kernel, called from Python). The last, ``kernels called from
Python`` (:class:`KernelCalls`), flies nothing: it calls once each kernel that the flights
only inline (:func:`call_kernels_from_python`)."""


def compile_group(group: Flights | KernelCalls) -> float:
    """Run a group of :data:`GROUPS` (compiling, or loading, every kernel it uses); returns
    the wall time (s)."""
    start = time.perf_counter()
    group.run()
    return time.perf_counter() - start


def precompile(workers: int = 2) -> list[float]:
    """Compile every group of :data:`GROUPS` on up to ``workers`` processes; returns each
    group's wall time (s). Does nothing (returns ``[]``) when numba is off."""
    if not ENABLED:
        return []
    if workers <= 1:
        return [compile_group(group) for group in GROUPS]
    with ProcessPoolExecutor(max_workers=min(workers, len(GROUPS))) as pool:
        return list(pool.map(compile_group, GROUPS))


def main() -> int:
    """Entry point of ``python -m quadmpc.precompile``: compile, print the times."""
    start = time.perf_counter()
    times = precompile()
    if not times:
        print("quadmpc: numba is off (QUADMPC_JIT=0 or not installed); nothing compiled")
        return 0
    write_manifest()
    groups = ", ".join(f"{group.name} {t:.1f} s" for group, t in zip(GROUPS, times))
    print(f"quadmpc: compiled the built-in flights in {time.perf_counter() - start:.1f} s "
          f"({groups})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
