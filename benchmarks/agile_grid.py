"""The agile figure-8 grid: trackers flown at speed, largest per-axis RMSE after 5 s.

    python benchmarks/agile_grid.py [--controllers lpv-mpc-of,se3] [--frequencies 0.1,0.2,0.3]
                                    [--presets hummingbird,crazyflie] [--plants ideal,real]
                                    [--duration 30] [--offset-free key=value ...]
                                    [--timing]

The path: ``base = "lemniscate"``, amplitude 2 m, yaw 0, no disturbance, ``start = "on-path"``.
"real" is ``[plant] motor_dynamics = true, rotor_aero = true`` at the preset's own motor lag
and ``[faults] control_delay = 0.01``. Each cell prints the largest per-axis position RMSE
(m) over t >= 5 s, or the flight's status when it did not end "ok". ``--offset-free`` passes
``[offset_free]`` overrides to ``lpv-mpc-of`` (numbers or true/false, tuples as ``a:b:c``) for
trying tunings. ``--timing`` adds each flight's median step (``log.solve_us``, µs) after its
RMSE. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import fields, replace

import numpy as np

from quadmpc.controllers.lpv_mpc.disturbance_observer import OffsetFreeSettings
from quadmpc.environment.faults import FaultSettings
from quadmpc.model.params import preset
from quadmpc.plants import PlantSettings
from quadmpc.scenarios import builtin, simulate
from quadmpc.trajectories import Lemniscate
from quadmpc.validation import ConfigError, unknown_setting

STEADY_FROM = 5.0


def cell_scenario(controller: str, vehicle: str, real: bool, frequency: float,
                  duration: float = 30.0, offset_free: dict | None = None):
    """The grid's flight of ``controller`` on ``vehicle`` at ``frequency`` (Hz)."""
    base = builtin("lemniscate")
    s = base.with_(controller=controller, params=preset(vehicle), duration=duration,
                   start="on-path",
                   trajectory=Lemniscate(amplitude=2.0, frequency=frequency,
                                         altitude=base.trajectory.altitude, yaw=0.0),
                   disturbance=replace(base.disturbance, enabled=False))
    if real:
        s = s.with_(plant=PlantSettings(motor_dynamics=True, rotor_aero=True),
                    faults=FaultSettings(control_delay=0.01))
    if offset_free:
        s = s.with_(offset_free=replace(s.offset_free, **offset_free))
    return s


def fly_cell(scenario, timing: bool = False):
    """(status, largest per-axis position RMSE after 5 s, m); with ``timing`` also the
    median step (µs) of the flight's ``solve_us``."""
    result = simulate(scenario)
    rmse = result.rmse(STEADY_FROM)
    worst = max(rmse["x"], rmse["y"], rmse["z"])
    if not timing:
        return result.status, worst
    us = np.asarray(result.log.solve_us, float)
    return result.status, worst, float(np.median(us[us > 0])) if np.any(us > 0) else 0.0


def _value(text: str):
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    if ":" in text:
        return tuple(float(v) for v in text.split(":"))
    try:
        return float(text)
    except ValueError:
        return text


def offset_free_overrides(items) -> dict:
    """``[offset_free]`` overrides from ``KEY=VALUE`` items (values as :func:`_value`), each
    key checked against the table and the values by its own validation: a bad item exits 2
    with one line, never a traceback (the agile_* scripts share this)."""
    try:
        pairs = []
        for item in items:
            if "=" not in item:
                raise ConfigError(f"--offset-free {item!r}: expected KEY=VALUE")
            key, text = item.split("=", 1)
            pairs.append((key.strip(), _value(text.strip())))
        known = {f.name for f in fields(OffsetFreeSettings)}
        for key, _ in pairs:
            if key not in known:
                raise unknown_setting(f"offset_free.{key}", key, known)
        overrides = dict(pairs)
        replace(OffsetFreeSettings(), **overrides)  # the values' own checks
        return overrides
    except ConfigError as error:
        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(2) from None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controllers", default="lpv-mpc-of")
    ap.add_argument("--frequencies", default="0.1,0.2,0.3")
    ap.add_argument("--presets", default="hummingbird,crazyflie")
    ap.add_argument("--plants", default="ideal,real")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--offset-free", nargs="*", default=[], metavar="KEY=VALUE")
    ap.add_argument("--timing", action="store_true")
    args = ap.parse_args(argv)
    overrides = offset_free_overrides(args.offset_free)
    freqs = [float(f) for f in args.frequencies.split(",")]
    controllers = args.controllers.split(",")
    print(f"| preset, plant | f (Hz) | {' | '.join(controllers)} |")
    print("|---|---|" + "---|" * len(controllers))
    for vehicle in args.presets.split(","):
        for plant in args.plants.split(","):
            cells = {c: [] for c in controllers}
            for c in controllers:
                for f in freqs:
                    s = cell_scenario(c, vehicle, plant == "real", f, args.duration,
                                      overrides if c == "lpv-mpc-of" else None)
                    status, worst, *us = fly_cell(s, args.timing)
                    cell = f"{worst:.3f}" if status == "ok" else status
                    cells[c].append(cell + (f" ({us[0]:.1f} µs)" if us else ""))
            row = " | ".join(" / ".join(cells[c]) for c in controllers)
            print(f"| {vehicle} {plant} | {' / '.join(f'{f:g}' for f in freqs)} | {row} |",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
