"""The agile preview's no-regression check: ``lpv-mpc-of`` with and without its agile preview.

    python benchmarks/agile_regression.py [--seeds 0,1,2] [--duration 100]
                                          [--only TEXT] [--offset-free KEY=VALUE ...]
                                          [--controller NAME]

Flies the paper's four scenarios, the real vehicles (``examples/hummingbird-real.toml``,
``examples/crazyflie-real.toml``: motor lag, wind) with each real-vehicle campaign's hardest
fault (a 60 % / 85 % rotor, model errors, state noise, 20 ms delay) and
``examples/hard.toml``'s case, and the real vehicles with the same faults and their wind on
the agile grid's 0.2 and 0.3 Hz figure-8 (``agile_grid.py``; RMSE from 5 s), each by
``lpv-mpc-of`` at its defaults ("agile") and with ``[offset_free] preview = false,
large_angle_model = false`` ("held": without the agile preview and large-angle model).
Prints per scenario the status and the steady-window RMSE (x, y, z, m), the mean over the
seeds. Markdown.
``--only`` flies the scenarios whose label contains TEXT; ``--offset-free`` passes
``[offset_free]`` overrides to the "agile" column (as ``agile_grid.py``'s);
``--controller`` flies another tracker at its defaults instead (one column).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from quadmpc.environment.faults import FaultSettings
from quadmpc.environment.wind import WindSettings
from quadmpc.scenarios import builtin, load_scenario, simulate
from quadmpc.trajectories import Lemniscate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from agile_grid import offset_free_overrides  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
HARDEST = {  # each real-vehicle campaign's hardest fault (examples/real-vehicle*.toml)
    "hummingbird": FaultSettings(rotor_efficiency=(0.6, 1.0, 1.0, 1.0), mass_error_pct=10.0,
                                 inertia_error_pct=15.0, thrust_factor_error_pct=-5.0,
                                 state_noise=(0.005, 0.01, 0.002, 0.01), control_delay=0.02),
    "crazyflie": FaultSettings(rotor_efficiency=(0.85, 1.0, 1.0, 1.0), mass_error_pct=10.0,
                               inertia_error_pct=15.0, thrust_factor_error_pct=-5.0,
                               state_noise=(0.002, 0.005, 0.002, 0.01), control_delay=0.02)}


def scenarios(duration: float) -> dict:
    """The flights compared, by label."""
    out = {name: builtin(name) for name in ("circle", "helix", "circle-disturbed",
                                             "helix-disturbed")}
    for vehicle in ("hummingbird", "crazyflie"):
        s = load_scenario(EXAMPLES / f"{vehicle}-real.toml")
        out[f"{vehicle}-real"] = s
        out[f"{vehicle}-real, weak rotor, noise, 20 ms"] = s.with_(faults=HARDEST[vehicle])
        fast = builtin("lemniscate").with_(  # at speed: the agile grid's 0.2 Hz cell
            params=s.params, plant=s.plant, wind=s.wind, faults=HARDEST[vehicle],
            start="on-path", duration=30.0, steady_from=5.0,
            trajectory=Lemniscate(amplitude=2.0, frequency=0.2, yaw=0.0,
                                  altitude=builtin("lemniscate").trajectory.altitude),
            disturbance=replace(builtin("lemniscate").disturbance, enabled=False))
        out[f"{vehicle}-real, the same faults, figure-8 0.2 Hz"] = fast
        out[f"{vehicle}-real, the same faults, figure-8 0.3 Hz"] = fast.with_(
            trajectory=replace(fast.trajectory, frequency=0.3))
    out["hard (helix, 4 m/s moderate wind, heavy plant)"] = builtin("helix").with_(
        wind=WindSettings(enabled=True, mean_speed=4.0, turbulence="moderate"),
        faults=FaultSettings(mass_error_pct=15.0, inertia_error_pct=20.0))
    return {k: v.with_(controller="lpv-mpc-of", duration=min(duration, v.duration))
            for k, v in out.items()}


def held(s):
    """``s`` flown by lpv-mpc-of without the agile preview and large-angle model."""
    return s.with_(offset_free=replace(s.offset_free, preview=False, large_angle_model=False))


def summary(s, seeds) -> str:
    rows, statuses = [], set()
    for seed in seeds:
        r = simulate(s, seed=seed)
        statuses.add(r.status)
        rmse = r.rmse(s.steady_start)
        rows.append([rmse["x"], rmse["y"], rmse["z"]])
    if statuses != {"ok"}:
        return "/".join(sorted(statuses))
    return " / ".join(f"{v:.4f}" for v in np.mean(rows, axis=0))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--duration", type=float, default=100.0)
    ap.add_argument("--only", default="")
    ap.add_argument("--offset-free", nargs="*", default=[], metavar="KEY=VALUE")
    ap.add_argument("--controller", default="lpv-mpc-of")
    args = ap.parse_args(argv)
    seeds = [int(v) for v in args.seeds.split(",")]
    overrides = offset_free_overrides(args.offset_free)
    other = args.controller != "lpv-mpc-of"
    print(f"| scenario | {args.controller} x / y / z (m) |" if other else
          "| scenario | agile x / y / z (m) | held x / y / z (m) |")
    print("|---|---|" if other else "|---|---|---|")
    for label, s in scenarios(args.duration).items():
        if args.only not in label:
            continue
        if other:
            print(f"| {label} | {summary(s.with_(controller=args.controller), seeds)} |",
                  flush=True)
            continue
        agile = s.with_(offset_free=replace(s.offset_free, **overrides))
        print(f"| {label} | {summary(agile, seeds)} | {summary(held(s), seeds)} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
