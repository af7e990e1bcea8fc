"""quadmpc performance figures on the machine it runs on (issue 4).

    python benchmarks/run.py [--repeats 5] [--campaign-flights 200] [--campaign-workers 1,2]
                             [--only mpc|flight|reproduce|campaign|compiled|...]
                             [--seconds 100] [--no-cold] [--reproduce-runs 3]

The 1000-flight target:  python benchmarks/run.py --only campaign --campaign-flights 1000 \
                             --campaign-workers 2

Prints, as Markdown:
1. one 100 s paper flight (circle, disturbed): wall time and real-time factor;
2. the MPC inner step split into its parts (LPV update, discretization,
   condensing, rotor bounds, QP solve) and whole, median / p99 / max (us) over
   every step of a 100 s disturbed circle, median of ``--repeats`` passes;
3. the same step written the straightforward way (Euler, the paper's 36x36
   block matrices from matrix powers, scipy's general-purpose SLSQP) and the
   ratio to ours, measured in the same run;
4. ``quadmpc reproduce`` wall time (fresh process, warm compile cache) and the
   first run with a cold compile cache;
5. campaign throughput with 1 and 2 workers and peak memory;
6. the offset-free cascade against the paper's: MPC step and whole controller
   step (observer included), flown alternately in the same run, and the ratio;
7. plants: one RK4 step of the paper's plant and of the extended plant (motors
   + rotor aerodynamics), a 100 s flight on each, and one on the RotorPy backend;
8. estimation: the EKF's cost per IMU sample and a 100 s flight with it;
9. each controller's compiled flight against its sample-by-sample loop (``--only compiled``).

Every flight is 100 s unless ``--seconds`` says otherwise (the smoke test in
tests/test_benchmarks.py flies 2 s, one pass per median, and leaves out ``reproduce``: the
cold-cache run compiles every kernel, minutes; the warm one is the command tests/cli/ runs).

Re-executes itself with single-threaded BLAS (must be set before numpy loads).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if os.environ.get("OPENBLAS_NUM_THREADS") != "1":
    os.execve(sys.executable, [sys.executable, *sys.argv],
              {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"})

import numpy as np  # noqa: E402
from scipy.optimize import LinearConstraint, minimize  # noqa: E402

from quadmpc.controllers.lpv_mpc import _attitude_mpc_kernel as K  # noqa: E402
from quadmpc.model.linearization import discretize  # noqa: E402
from quadmpc.controllers.lpv_mpc.attitude_mpc import (AttitudeMpc, augmented_model,  # noqa: E402
                                                      lpv_matrices, rotor_constraint_rows)
from quadmpc.controllers.lpv_mpc.paper_condensing import paper_condensed_matrices, paper_linear_term  # noqa: E402
from quadmpc.scenarios import builtin, simulate  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from capture import capture_steps  # noqa: E402
from quadmpc.cli_arguments import whole_number  # noqa: E402

US = 1e6
SECONDS = 100.0
"""Length of every timed flight (s; ``--seconds``): 100, the paper's; the smoke test flies 2."""


def paper(name: str = "circle-disturbed"):
    """The built-in ``name`` at :data:`SECONDS` s."""
    return builtin(name).with_(duration=SECONDS)


def stats(samples_us) -> str:
    a = np.asarray(samples_us)
    return f"{np.median(a):.1f} | {np.percentile(a, 99):.1f} | {np.max(a):.1f}"


def time_parts(steps, repeats: int) -> dict[str, np.ndarray]:
    """Per-step time (us) of each compiled part and of the whole step; median over repeats."""
    from dataclasses import replace

    scenario = builtin("circle-disturbed")
    mpc = AttitudeMpc(scenario.params, replace(scenario.mpc, solver="daqp"))
    fused = AttitudeMpc(scenario.params, scenario.mpc)  # the default: one compiled call
    c, s = mpc._constants, mpc.settings
    args = (mpc._w_y_diag, mpc._w_u_diag)
    parts = {k: np.zeros((repeats, len(steps))) for k in
             ("LPV update", "discretization (ZOH)", "condensing", "rotor bounds", "QP solve (DAQP)",
              "whole step, DAQP path (kernel + DAQP from Python)",
              "whole step (AttitudeMpc.step, one compiled call: the default)")}
    clock = time.perf_counter
    for r in range(repeats):
        for i, (x, omega, u1, refs, u_prev) in enumerate(steps):
            t0 = clock()
            A, B = K.lpv_model(c, x, omega)
            t1 = clock()
            Ad, Bd = K.discretize_attitude(A, B, s.period, False)
            t2 = clock()
            H, f = K.condense(Ad, Bd, x, u_prev, refs.reshape(-1), *args, s.horizon)
            t3 = clock()
            lo, hi = K.rotor_bounds(u1, u_prev, mpc._minv_scaled, mpc._lower_sq, s.horizon)
            t4 = clock()
            mpc.solver(H, f, mpc.constraint_rows, lo, hi)
            t5 = clock()
            mpc.u_prev = fused.u_prev = u_prev
            out = mpc.step(x, omega, u1, refs)
            for key, dt in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)):
                parts[key][r, i] = dt * US
            parts["whole step, DAQP path (kernel + DAQP from Python)"][r, i] = out.solve_us
            parts["whole step (AttitudeMpc.step, one compiled call: the default)"][r, i] = \
                fused.step(x, omega, u1, refs).solve_us
    return {k: np.median(v, axis=0) for k, v in parts.items()}


def straightforward_step(params, settings, rows, x, omega, u1, refs, u_prev):
    """The MPC step as a first implementation would write it."""
    A, B = lpv_matrices(params, x[1], x[3], omega)
    Ad, Bd = discretize(A, B, settings.period, "euler")
    At, Bt, Ct = augmented_model(Ad, Bd)
    H, F, _ = paper_condensed_matrices(At, Bt, Ct, settings.q, settings.r, settings.s,
                                       settings.horizon)
    f = paper_linear_term(F, np.concatenate([x, u_prev]), refs)
    from quadmpc.controllers.lpv_mpc.attitude_mpc import rotor_constraint_bounds

    lo, hi = rotor_constraint_bounds(params, u1, u_prev, settings.horizon)
    res = minimize(lambda z: 0.5 * z @ H @ z + f @ z, np.zeros(f.size),
                   jac=lambda z: H @ z + f, method="SLSQP",
                   constraints=[LinearConstraint(rows, lo, hi)])
    return u_prev + res.x[:3]


def time_straightforward(steps, n: int = 200) -> np.ndarray:
    scenario = builtin("circle-disturbed")
    rows = rotor_constraint_rows(scenario.params, scenario.mpc.horizon)
    out = []
    for x, omega, u1, refs, u_prev in steps[:n]:
        t0 = time.perf_counter()
        straightforward_step(scenario.params, scenario.mpc, rows, x, omega, u1, refs, u_prev)
        out.append((time.perf_counter() - t0) * US)
    return np.array(out)


def flight_time(repeats: int) -> list[float]:
    scenario = paper()
    simulate(scenario)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate(scenario)
        times.append(time.perf_counter() - t0)
    return times


def alternating_flight_times(flights: dict, repeats: int) -> dict[str, float]:
    """Median wall time (s) of each named scenario, flown in turn after one warm-up each."""
    for s in flights.values():
        simulate(s)
    times = {k: [] for k in flights}
    for _ in range(repeats):
        for name, s in flights.items():
            t0 = time.perf_counter()
            simulate(s)
            times[name].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def command_time(args: list[str], env=None) -> float:
    t0 = time.perf_counter()
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   env=env)
    return time.perf_counter() - t0


_CAMPAIGN_CODE = """
import json, resource, sys, time
from pathlib import Path
from quadmpc.experiments.campaign import campaign_from_table
from quadmpc.experiments.sweep import sweep
n, workers, out = int(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3])
table = {"name": "bench", "seeds": n, "duration": float(sys.argv[4]),
         "grid": {"controller": ["lpv-mpc"], "scenario": ["circle-disturbed"]}}
t0 = time.perf_counter()
result = sweep(campaign_from_table(table), out, workers=workers, progress=False)
wall = time.perf_counter() - t0
parent = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
worker = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024  # the largest child
print(json.dumps({"flights": result.stored, "wall": wall, "parent_mib": parent,
                  "worker_mib": worker}))
"""


def campaign(n: int, workers: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run([sys.executable, "-c", _CAMPAIGN_CODE, str(n), str(workers), tmp,
                              str(SECONDS)],
                             check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def section_mpc(args) -> None:
    steps = capture_steps(duration=SECONDS)
    parts = time_parts(steps, args.repeats)
    print(f"## MPC inner step, {len(steps)} steps of the {SECONDS:g} s disturbed circle "
          f"(median of {args.repeats} passes per step)\n")
    print("| part | median (us) | p99 (us) | max (us) |\n|---|---|---|---|")
    for name, samples in parts.items():
        print(f"| {name} | {stats(samples)} |")
    plain = time_straightforward(steps)
    ours = float(np.median(parts["whole step (AttitudeMpc.step, one compiled call: the default)"]))
    print(f"| straightforward (Euler, 36x36 blocks, SLSQP), first {plain.size} steps | "
          f"{stats(plain)} |")
    print(f"\nstraightforward / ours (median): {np.median(plain) / ours:.0f}x\n")


def section_flight(args) -> None:
    times = flight_time(max(args.repeats, 9))
    med = statistics.median(times)
    print(f"## One {SECONDS:g} s flight (circle, disturbed, lpv-mpc)\n\nmedian {med:.3f} s over "
          f"{len(times)} (min {min(times):.3f}, max {max(times):.3f}): "
          f"real-time factor {SECONDS / med:.0f}x\n")


def section_reproduce(args) -> None:
    exe = [sys.executable, "-m", "quadmpc.cli", "reproduce"]
    with tempfile.TemporaryDirectory() as tmp:
        cold_env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "numba")}
        cold = command_time(exe + ["--out", str(Path(tmp) / "cold")], cold_env) if args.cold \
            else None
        warm = [command_time(exe + ["--out", str(Path(tmp) / f"w{i}")])
                for i in range(args.reproduce_runs)]
    timed = (f"median {statistics.median(warm):.1f} s over {len(warm)} "
             f"({', '.join(f'{w:.1f}' for w in warm)})" if warm else
             "not timed (--reproduce-runs 0)")
    print(f"## quadmpc reproduce (4 paper flights + 12 baseline flights, 18 figures)\n\n"
          f"warm compile cache: {timed}; cold cache (first run ever): "
          + (f"{cold:.1f} s\n" if cold is not None else "not timed (--no-cold)\n"))


def section_campaign(args) -> None:
    n = args.campaign_flights
    results = {w: campaign(n, w) for w in args.campaign_workers}
    print(f"## Campaign of {n} flights ({SECONDS:g} s, circle disturbed, lpv-mpc)\n")
    print("| workers | wall (s) | flights/s | peak memory (MiB): parent / largest worker |\n"
          "|---|---|---|---|")
    for w, r in results.items():
        print(f"| {w} | {r['wall']:.1f} | {r['flights'] / r['wall']:.1f} | "
              f"{r['parent_mib']:.0f} / {r['worker_mib']:.0f} |")
    if 1 in results and 2 in results:
        print(f"\n2-worker speed-up: {results[1]['wall'] / results[2]['wall']:.2f}x")
    if 2 in results:
        print(f"1000 flights at 2 workers: {1000 * results[2]['wall'] / n:.0f} s "
              f"({'measured' if n == 1000 else 'extrapolated'})")


def section_offset_free(args) -> None:
    """lpv-mpc-of against lpv-mpc on the disturbed circle, alternating, same process."""
    medians = {"lpv-mpc": {"mpc": [], "step": []}, "lpv-mpc-of": {"mpc": [], "step": []}}
    scenario = paper()
    for name in medians:  # warm: compile and cache
        simulate(scenario.with_(controller=name))
    for _ in range(args.repeats):
        for name, m in medians.items():
            log = simulate(scenario.with_(controller=name)).log
            m["mpc"].append(float(np.median(log.solve_us)))
            m["step"].append(float(np.median(log.step_us)))
    flights = len(medians["lpv-mpc"]["mpc"])
    print(f"## Offset-free cascade, {SECONDS:g} s disturbed circle, medians of per-flight "
          f"medians over {flights} alternating flights\n")
    print("| controller | solve_us: the compiled inner sample (us) | controller step, observer "
          "included (us) |\n|---|---|---|")
    for name, m in medians.items():
        print(f"| {name} | {statistics.median(m['mpc']):.1f} | "
              f"{statistics.median(m['step']):.1f} |")
    ratio = {k: statistics.median(medians["lpv-mpc-of"][k]) / statistics.median(
        medians["lpv-mpc"][k]) for k in ("mpc", "step")}
    print(f"\nlpv-mpc-of / lpv-mpc: inner sample {ratio['mpc']:.2f}x, controller step "
          f"{ratio['step']:.2f}x\n")


def section_plants(args) -> None:
    """The extended plant and the RotorPy backend against the paper's plant, same run."""
    import math

    from quadmpc.model.mixer import mixing_matrix, rotor_geometry
    from quadmpc.model.dynamics import _rk4, plant_constants
    from quadmpc.plants import Airframe, MotorOptions, PlantSettings
    from quadmpc.plants.rigid_body import _rk4_extended

    scenario = paper()
    p = scenario.params
    c, s = plant_constants(p), simulate(scenario.with_(duration=10.0)).log.state[-1].copy()
    fe, wb, drag = np.array([0.1, 0.1, 0.0]), np.zeros(6), np.zeros(3)
    hover = np.full(4, p.hover_rotor_speed)
    inputs, cmd = np.array([p.weight, 0.0, 0.0, 0.0]), hover * 1.01
    # writable, as the plant's own mixer: a read-only one would be another signature
    mix, geom = np.array(mixing_matrix(p)), np.ascontiguousarray(rotor_geometry(p))
    aero = np.array([p.rotor_drag, p.inflow_drag, p.translational_lift, *p.parasitic_drag])
    print("## Plants\n\nOne RK4 step of 0.02 s, compiled kernels, median over "
          f"{args.repeats} passes: as flown (5 steps per call, the call's dispatch "
          "shared by them) and the step itself (500 steps per call).\n\n"
          "| one RK4 step | as flown (us) | ratio | step itself (us) | ratio |\n"
          "|---|---|---|---|---|")
    rows = {}
    for steps in (5, 500):
        wind, h = np.zeros((steps, 3)), 0.1 / steps

        def extended(motors, aero_on, wind=wind, h=h, steps=steps):
            coefficients = aero * aero_on
            tau = p.motor_time_constant  # symmetric: the same lag up and down
            airframe = Airframe(mix, np.array([p.rotor_min, p.rotor_max]), c, MotorOptions(
                True, motors, tau, tau, math.inf, geom, coefficients), drag)
            return lambda: _rk4_extended(airframe, s, hover, cmd, fe, wb, h, steps, wind)

        calls = {"paper plant (`plant._rk4`)": lambda wind=wind, h=h, steps=steps: _rk4(
                     c, s, inputs, 0.0, fe, wb, h, steps, wind, drag),
                 "motors": extended(True, False), "rotor aero": extended(False, True),
                 "motors + rotor aero": extended(True, True)}
        for f in calls.values():
            f()
        per_step = {k: [] for k in calls}
        calls_per_pass = 50000 // steps
        for _ in range(args.repeats):
            for name, f in calls.items():
                t0 = time.perf_counter()
                for _ in range(calls_per_pass):
                    f()
                per_step[name].append((time.perf_counter() - t0) / calls_per_pass / steps * US)
        base = statistics.median(per_step["paper plant (`plant._rk4`)"])
        for name, v in per_step.items():
            rows.setdefault(name, []).extend([statistics.median(v), statistics.median(v) / base])
    for name, (a, ra, b, rb) in rows.items():
        print(f"| {name} | {a:.2f} | {ra:.2f}x | {b:.2f} | {rb:.2f}x |")
    print()
    effects = PlantSettings(motor_dynamics=True, rotor_aero=True)
    flights = {"paper plant": scenario, "motors + aero": scenario.with_(plant=effects)}
    med = alternating_flight_times(flights, args.repeats)
    print(f"| {SECONDS:g} s flight, lpv-mpc, circle disturbed | median (s) |\n|---|---|")
    for name, v in med.items():
        print(f"| {name} | {v:.3f} |")
    print(f"\nmotors + aero / paper plant, whole flight: "
          f"{med['motors + aero'] / med['paper plant']:.2f}x")
    try:
        import rotorpy  # noqa: F401
    except ImportError:
        print("\nRotorPy not installed: its flight is not timed\n")
        return
    t0 = time.perf_counter()
    seconds = args.rotorpy_seconds
    simulate(scenario.with_(plant=PlantSettings(kind="rotorpy"), duration=seconds))
    print(f"\nRotorPy backend, the same flight's first {seconds:g} s: "
          f"{time.perf_counter() - t0:.1f} s (one flight)\n")


BASELINE = "truth feedback, plant side block by block (the issue's baseline)"


def section_estimation(args) -> None:
    """The EKF's cost per IMU sample, and a 100 s flight with it against truth feedback."""
    from quadmpc.estimation import EstimatorSettings
    from quadmpc.estimation.ekf import Ekf

    scenario = paper().with_(controller="lqr-i")
    ekf = scenario.with_(estimator=EstimatorSettings(kind="ekf"))
    captured, speeds = [], [np.full(4, scenario.params.hover_rotor_speed)]
    original, original_inputs = Ekf.step, Ekf.observe_inputs

    def recording(self, imu, poses):
        captured.append((self.x.copy(), self.P.copy(), imu.copy(), list(poses), speeds[-1]))
        return original(self, imu, poses)

    def inputs(self, params, rotor_speeds):
        speeds.append(np.array(rotor_speeds, float))
        return original_inputs(self, params, rotor_speeds)

    import quadmpc.simulation.flight as flight

    # the compiled EKF flight never calls Ekf.step: record on the sample-by-sample loop
    Ekf.step, Ekf.observe_inputs = recording, inputs
    whole, flight.COMPILE_FLIGHTS = flight.COMPILE_FLIGHTS, False
    try:
        simulate(ekf)
    finally:
        Ekf.step, Ekf.observe_inputs = original, original_inputs
        flight.COMPILE_FLIGHTS = whole
    from quadmpc.estimation.sensors import Sensors

    filters = {"with the disturbance channel": Ekf(),
               "without it": Ekf(EstimatorSettings(kind="ekf", disturbances=False))}
    for filt in filters.values():
        filt.reset(scenario.initial_state(), Sensors(ekf.sensors, scenario.params.gravity, 0))
    per_sample = {name: [] for name in filters}
    for _ in range(args.repeats):
        for name, filt in filters.items():
            t0 = time.perf_counter()
            n_imu = 0
            for x, P, imu, poses, rotor_speeds in captured:
                filt.x, filt.P = x.copy(), P.copy()
                filt.observe_inputs(scenario.params, rotor_speeds)
                filt.step(imu, poses)
                n_imu += imu.shape[0]
            per_sample[name].append((time.perf_counter() - t0) / n_imu * US)
    import quadmpc.simulation.flight as simulator
    from dataclasses import replace

    # The EKF flight runs the sample-by-sample loop; issue 10's ratio compares it with truth
    # feedback on that same loop. The truth flight's whole-flight compiled call (issue 13)
    # is timed too, for scale, but it is not the ratio's denominator.
    repeats = args.repeats
    simulator.COMPILE_FLIGHTS, compiled = False, simulator.COMPILE_FLIGHTS
    try:
        med = alternating_flight_times({TRUTH: scenario, EKF_FLIGHT: ekf}, repeats)
    finally:
        simulator.COMPILE_FLIGHTS = compiled
    med.update(alternating_flight_times({TRUTH_COMPILED: scenario}, repeats))
    # the truth-feedback flight as it flew when issue 10 was filed: every plant-side block from
    # Python (this controller, lqr-i, has no QP)
    simulator.FUSE_PLANT_SIDE, fused = False, simulator.FUSE_PLANT_SIDE
    simulator.COMPILE_FLIGHTS = False
    try:
        med.update(alternating_flight_times(
            {BASELINE: scenario.with_(mpc=replace(scenario.mpc, solver="daqp"))}, repeats))
    finally:
        simulator.FUSE_PLANT_SIDE, simulator.COMPILE_FLIGHTS = fused, compiled
    print("## Estimation (lqr-i, circle disturbed)\n\nEKF update per IMU sample (propagation, "
          "pose updates, the Python call around them, amortised), median over "
          f"{repeats} passes:\n")
    for name, v in per_sample.items():
        print(f"- {name}: {statistics.median(v):.2f} us")
    print()
    print(f"| {SECONDS:g} s flight | median (s) |\n|---|---|")
    for name, v in med.items():
        print(f"| {name} | {v:.3f} |")
    print(f"\nEKF / truth feedback on the same loop: {med[EKF_FLIGHT] / med[TRUTH]:.2f}x; "
          f"against the issue's baseline path: {med[EKF_FLIGHT] / med[BASELINE]:.2f}x; "
          f"against the compiled truth flight: {med[EKF_FLIGHT] / med[TRUTH_COMPILED]:.1f}x\n")


TRUTH = "truth feedback, sample by sample (the EKF flight's loop)"
TRUTH_COMPILED = "truth feedback, the whole flight compiled"
EKF_FLIGHT = "EKF, 500 Hz IMU + 100 Hz pose"


def section_compiled(args) -> None:
    """Each controller with a compiled flight: that flight against the same blocks flown
    sample by sample from Python, alternating in the same process."""
    import quadmpc.simulation.flight as simulator

    repeats = args.repeats
    print(f"## Compiled flights against the sample-by-sample loop ({SECONDS:g} s disturbed helix, "
          f"median of {repeats}, alternating)\n")
    print("| controller | compiled (s) | sample by sample (s) | ratio |\n|---|---|---|---|")
    for controller in ("lpv-mpc", "lpv-mpc-of", "se3", "lqr", "lqr-i"):
        scenario = paper("helix-disturbed").with_(controller=controller)
        times = {True: [], False: []}
        for _ in range(repeats + 1):  # the first round warms both paths up
            for compiled in times:
                simulator.COMPILE_FLIGHTS = compiled
                t0 = time.perf_counter()
                simulate(scenario)
                times[compiled].append(time.perf_counter() - t0)
        simulator.COMPILE_FLIGHTS = True
        on, off = (statistics.median(times[c][1:]) for c in (True, False))
        print(f"| {controller} | {on:.4f} | {off:.4f} | {off / on:.1f}x |")
    print()


SECTIONS = {"flight": section_flight, "compiled": section_compiled, "mpc": section_mpc,
            "reproduce": section_reproduce, "campaign": section_campaign,
            "offset-free": section_offset_free, "plants": section_plants,
            "estimation": section_estimation}


def main() -> int:
    global SECONDS
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=whole_number(1), default=5,
                        help="passes (flights) per median in every section; the single "
                             "flight's at least 9")
    parser.add_argument("--campaign-flights", type=int, default=200)
    parser.add_argument("--campaign-workers", default="1,2",
                        type=lambda v: [int(w) for w in v.split(",")])
    parser.add_argument("--only", choices=sorted(SECTIONS), action="append")
    parser.add_argument("--seconds", type=float, default=SECONDS,
                        help="length of every timed flight (s; default 100, the paper's)")
    parser.add_argument("--cold", action=argparse.BooleanOptionalAction, default=True,
                        help="time the first reproduce with an empty compile cache (minutes)")
    parser.add_argument("--reproduce-runs", type=int, default=3,
                        help="warm-cache reproduce runs timed (default 3; 0: none, the "
                             "suite's smoke run, which tests/cli/ runs reproduce for)")
    parser.add_argument("--rotorpy-seconds", type=float, default=100.0,
                        help="length of the RotorPy backend's flight (s; default 100)")
    args = parser.parse_args()
    SECONDS = args.seconds
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}, "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}\n")
    for name in args.only or SECTIONS:
        SECTIONS[name](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
