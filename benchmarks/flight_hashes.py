"""Hash every log column of a fixed set of short flights, to show a refactoring leaves the
flights bit for bit unchanged.

    python benchmarks/flight_hashes.py [--out hashes.json] [--check hashes.json] [--only TEXT]

Every built-in scenario with each compiled controller (lpv-mpc, lpv-mpc-of, lqr, lqr-i, se3),
then the paper's disturbed circle sample by sample (whole-flight compilation off), on the
built-in sensors with the EKF and with raw feedback, with motors and rotor aerodynamics, with
a control delay, with wind, with the estimator's disturbance channel, and the optional peers
(tinympc, nmpc) when installed: 5 s each (2 s for the peers), seed 0. The timing columns
(``solve_us``, ``step_us``) are left out: they are wall time. ``--check`` compares with a
file written by ``--out`` and exits 1 naming every flight and column that differs. Prints a
Markdown table: each flight, its status, samples, columns hashed and a digest of them all.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import json
import sys

import numpy as np

COMPILED = ("lpv-mpc", "lpv-mpc-of", "lqr", "lqr-i", "se3")
SECONDS = 5.0
TIMING = {"solve_us", "step_us"}


def flights() -> list[tuple[str, object, bool]]:
    """``(label, scenario, compiled)`` of every hashed flight."""
    from quadmpc.environment.faults import FaultSettings
    from quadmpc.environment.wind import WindSettings
    from quadmpc.estimation import EstimatorSettings
    from quadmpc.plants import PlantSettings
    from quadmpc.scenarios import BUILTINS, builtin

    out = []
    for name in BUILTINS:
        for controller in COMPILED:
            out.append((f"{name}/{controller}", builtin(name).with_(
                controller=controller, duration=SECONDS, steady_from=None), True))
    base = builtin("circle-disturbed").with_(duration=SECONDS, steady_from=None)
    for controller in COMPILED:
        out.append((f"sample-by-sample/{controller}", base.with_(controller=controller), False))
    variants = {
        "ekf": {"estimator": EstimatorSettings(kind="ekf")},
        "raw": {"estimator": EstimatorSettings(kind="raw")},
        "motors": {"plant": PlantSettings(motor_dynamics=True, rotor_aero=True)},
        "delay": {"faults": FaultSettings(control_delay=0.015)},
        "wind": {"wind": WindSettings(enabled=True, mean_speed=2.0)},
        "motors+ekf": {"plant": PlantSettings(motor_dynamics=True, rotor_aero=True),
                       "estimator": EstimatorSettings(kind="ekf")},
        "delay+ekf": {"estimator": EstimatorSettings(kind="ekf"),
                      "faults": FaultSettings(control_delay=0.015)},
    }
    for label, change in variants.items():
        for controller in ("lpv-mpc-of", "lqr-i", "se3"):
            out.append((f"{label}/{controller}", base.with_(controller=controller, **change),
                        True))
    out.append(("ekf-disturbances/lpv-mpc-of", base.with_(
        controller="lpv-mpc-of", estimator={"kind": "ekf", "disturbances": True},
        offset_free={"disturbance_source": "estimator"}), True))
    for peer, package in (("tinympc", "tinympc"), ("nmpc", "casadi")):
        if importlib.util.find_spec(package) is not None:
            out.append((f"peer/{peer}", base.with_(controller=peer, duration=2.0), True))
    return out


def column_hashes(result) -> dict[str, str]:
    cols = {"status": np.frombuffer(f"{result.status}|{result.reason}|{result.failed_at!r}"
                                     .encode(), np.uint8)}
    log = result.log
    for name, value in vars(log).items():
        if name not in TIMING:
            cols[name] = np.ascontiguousarray(value)
    cols["unit_noise"] = np.ascontiguousarray(result.unit_noise)
    return {name: hashlib.sha256(value.tobytes() + str(value.shape).encode()).hexdigest()[:16]
            for name, value in cols.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out")
    parser.add_argument("--check")
    parser.add_argument("--only", help="fly only labels containing this text")
    args = parser.parse_args(argv)
    from quadmpc.scenarios import simulate
    from quadmpc.simulation import flight

    hashes = {}
    print("| flight | status | samples | columns | digest |\n|---|---|---|---|---|")
    for label, scenario, compiled in flights():
        if args.only and args.only not in label:
            continue
        whole, flight.COMPILE_FLIGHTS = flight.COMPILE_FLIGHTS, compiled and flight.COMPILE_FLIGHTS
        try:
            result = simulate(scenario, seed=0)
        finally:
            flight.COMPILE_FLIGHTS = whole
        hashes[label] = column_hashes(result)
        digest = hashlib.sha256(json.dumps(hashes[label], sort_keys=True).encode()).hexdigest()
        print(f"| {label} | {result.status} | {len(result.log.t)} | {len(hashes[label])} | "
              f"{digest[:16]} |", flush=True)
    print(f"\n{len(hashes)} flights")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(hashes, f, indent=1, sort_keys=True)
    if args.check:
        with open(args.check) as f:
            want = json.load(f)
        bad = [f"{label}: {col}" for label in hashes for col in hashes[label]
               if want.get(label, {}).get(col) != hashes[label][col]]
        bad += [f"{label}: missing" for label in want if label not in hashes and not args.only]
        print("\n".join(bad) if bad else "identical")
        return 1 if bad else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
