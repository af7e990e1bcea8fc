"""The operating box ``quadmpc certify`` certifies over: per parameter group a lower and an
upper bound, and the grid of scheduling points.

The default, from the scenario (:func:`default_box`), has every group free: the attitude
error within :data:`DEFAULT_ERROR` rad about each axis; the moments the rotors give now, the
previous moments and the disturbance estimate within :data:`DEFAULT_SPINNING`,
:data:`DEFAULT_MOMENT` and :data:`DEFAULT_DISTURBANCE` times the largest moment the rotors can
give about that axis at hover thrust (the rotor limits of the QP's own rows); the thrust
within :data:`DEFAULT_THRUST` of hover (m g); the yaw reference's rate along the horizon
within :data:`DEFAULT_YAW_RAMP`; the scheduling grid the rates in {-1, 0, 1} x
:data:`DEFAULT_RATE` rad/s on each axis and the net rotor speed in {-1, 0, 1} x
:data:`DEFAULT_OMEGA_NET` rad/s. The moment groups are narrow because they move the QP most:
a moment of 1 % of the hover moments moves f as much as 0.1 rad of attitude error, and wider
ones did not finish in minutes (docs/export.md, "Certified worst case"). The firmware-in-the-loop
circle on the Crazyflie preset lies inside it.
A box file (TOML) gives any group as ``[group] lower = [...] upper = [...]`` (the group's size,
its units: :data:`quadmpc.export.certify_problem.GROUPS`), ``lower == upper`` fixing it, and
``[schedule] roll_rate, pitch_rate, yaw_rate, omega_net`` lists of grid values; what it does
not give stays the default.
"""

from __future__ import annotations

import itertools
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadmpc.export.certify_problem import QPBuilder, group_sizes
from quadmpc.validation import ConfigError

DEFAULT_ERROR = (0.15, 0.15, 0.05)
"""rad: the default box's attitude error about roll, pitch and yaw (8.6, 8.6, 2.9 degrees)."""
DEFAULT_SPINNING = 0.05
"""The default box's moments of the rotors spinning now, as a share of what the rotors give
at hover."""
DEFAULT_MOMENT = 0.08
"""The default box's previous moments, as a share of what the rotors give at hover."""
DEFAULT_DISTURBANCE = 0.05
"""The default box's moment disturbance estimate, as a share of what the rotors give at
hover."""
DEFAULT_THRUST = 0.2
"""The default box's thrust: hover (m g) times 1 -/+ this."""
DEFAULT_YAW_RAMP = 0.16
"""rad/s: the default box's yaw reference rate along the horizon (the Crazyflie's 1 m circle
turns at 0.157 rad/s)."""
DEFAULT_RATE = 1.0
"""rad/s: the default scheduling grid's rates are -1, 0, 1 times this on each axis."""
DEFAULT_OMEGA_NET = 30.0
"""rad/s: the default grid's net rotor speed is -1, 0, 1 times this (the Crazyflie's
firmware-in-the-loop circle spans -19 to 4 rad/s, its take-off -28 to 21)."""
SCHEDULE_KEYS = ("roll_rate", "pitch_rate", "yaw_rate", "omega_net")


@dataclass(frozen=True)
class Box:
    """Bounds per group (name -> (lower, upper) arrays) and the scheduling grid (one list of
    values per :data:`SCHEDULE_KEYS`)."""

    bounds: dict
    grid: tuple

    def vectors(self, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of theta for the groups ``names`` in order."""
        return (np.concatenate([self.bounds[g][0] for g in names]),
                np.concatenate([self.bounds[g][1] for g in names]))

    def points(self) -> list[np.ndarray]:
        """Every scheduling point of the grid ([rates (3), omega_net])."""
        return [np.array(p, float) for p in itertools.product(*self.grid)]

    def as_dict(self) -> dict:
        return {"bounds": {g: [lo.tolist(), hi.tolist()] for g, (lo, hi) in
                           self.bounds.items()},
                "schedule": dict(zip(SCHEDULE_KEYS, [list(v) for v in self.grid]))}


def hover_moments(builder: QPBuilder) -> np.ndarray:
    """The largest moment (N m) about each axis the rotors give alone at hover thrust (the
    rows' upper limit over the moment's coefficient, the smallest over the rotors)."""
    c, minv = builder.arguments[0], builder.arguments[6]
    room = 1.0 - minv[:, 0] * c[0] * c[1]
    return np.min(room[:, None] / np.abs(minv[:, 1:]), axis=0)


def default_box(builder: QPBuilder) -> Box:
    """The default box of the module docstring for the scenario's QP."""
    c = builder.arguments[0]
    hover = c[0] * c[1]
    moments = hover_moments(builder)

    def within(share):   # -/+ share of the hover moments
        return -share * moments, share * moments

    error = np.array(DEFAULT_ERROR)
    bounds = {"attitude_error": (-error, error.copy()),
              "spinning_moments": within(DEFAULT_SPINNING),
              "previous_input": within(DEFAULT_MOMENT),
              "disturbance": within(DEFAULT_DISTURBANCE),
              "thrust": (np.array([hover * (1.0 - DEFAULT_THRUST)]),
                         np.array([hover * (1.0 + DEFAULT_THRUST)])),
              "yaw_ramp": (np.array([-DEFAULT_YAW_RAMP]), np.array([DEFAULT_YAW_RAMP]))}
    rates = tuple(DEFAULT_RATE * r for r in (-1.0, 0.0, 1.0))
    spins = tuple(DEFAULT_OMEGA_NET * r for r in (-1.0, 0.0, 1.0))
    return Box(bounds={g: bounds[g] for g in builder.names}, grid=(rates, rates, rates, spins))


def _bounds_of(group: str, table, size: int) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(table, dict) or set(table) != {"lower", "upper"}:
        raise ConfigError(f"--box: [{group}] needs exactly 'lower' and 'upper'")
    try:
        lo, hi = (np.array(table[k], dtype=float).reshape(-1) for k in ("lower", "upper"))
    except (TypeError, ValueError):
        raise ConfigError(f"--box: [{group}] lower and upper must be lists of numbers") \
            from None
    if lo.shape != (size,) or hi.shape != (size,):
        raise ConfigError(f"--box: [{group}] lower and upper need {size} values each")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))) or np.any(lo > hi):
        raise ConfigError(f"--box: [{group}] needs finite lower <= upper")
    return lo, hi


def _grid_of(table, grid: tuple) -> tuple:
    if not isinstance(table, dict) or not set(table) <= set(SCHEDULE_KEYS):
        raise ConfigError(f"--box: [schedule] takes only {', '.join(SCHEDULE_KEYS)}")
    out = list(grid)
    for i, key in enumerate(SCHEDULE_KEYS):
        if key in table:
            values = table[key]
            if (not isinstance(values, list) or not values or not all(
                    isinstance(v, (int, float)) and math.isfinite(v) for v in values)):
                raise ConfigError(f"--box: [schedule] {key} must be a non-empty list of "
                                  f"finite numbers")
            out[i] = tuple(float(v) for v in values)
    return tuple(out)


def load_box(path: str | Path, builder: QPBuilder) -> Box:
    """The box file at ``path`` over the default (one ConfigError line on a bad file)."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"--box: cannot read {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"--box: {path} is not valid TOML: {exc}") from None
    box, sizes = default_box(builder), group_sizes()
    bounds, grid = dict(box.bounds), box.grid
    for key, table in doc.items():
        if key == "schedule":
            grid = _grid_of(table, grid)
        elif key in builder.names:
            bounds[key] = _bounds_of(key, table, sizes[key])
        else:
            raise ConfigError(f"--box: unknown group [{key}]; the groups are "
                              f"{', '.join(builder.names + ['schedule'])}")
    return Box(bounds=bounds, grid=grid)
