"""Can the vehicle fly this path at all? What the reference demands, before flight.

From the reference's flat outputs (:mod:`quadmpc.model.flatness`) over the whole flight,
the worst demand of each kind, with its time, against what the vehicle gives:

- ``peak_acceleration_g``: the largest ``||a||`` of the reference (3-D, in g; information);
- ``thrust_to_weight``: ``||a + g e_z|| / g``, against the rotors' ``4 k_f w_max^2 / (m g)``;
- ``tilt_deg``: the thrust axis from the vertical, against the envelope's ``max_tilt_deg``
  (beyond it the flight is stopped); above the position loop's ``max_tilt_deg`` (its clamp)
  the path is marginal;
- ``body_rate_deg_s`` (roll and pitch, ``||(p, q)||``) and ``yaw_rate_deg_s``: information;
  what they cost shows in the rotor speeds;
- ``rotor_speed_high_rpm`` / ``rotor_speed_low_rpm``: the rotor speeds that give the thrust
  and the moments (eq 11 with the gyroscopic term), against the rotor limits;
- ``rotor_slew_rpm_s``: the fastest change of a rotor speed, against the largest a
  first-order motor lag of ``motor_time_constant`` gives, ``(w_max - w_min) / tau``, when the
  plant has motor dynamics.

The verdict follows :data:`RULE`. Acceleration, thrust and tilt are computed on a 10 ms grid
(vectorised); the rates and rotor speeds, which take the full flat map per instant, on
:data:`STATE_POINTS` instants; every peak is then refined on a grid 10 times finer around it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.flatness import flat_state, rotor_speeds_on_path, thrust_per_mass, tilt
from ..model.mixer import thrust_range
from ..model.params import RPM_TO_RAD_S

MARGINAL = 0.8
"""A demand above this fraction of its limit makes the path marginal."""
GRID_STEP = 0.01
"""Step (s) of the vectorised demands (acceleration, thrust, tilt)."""
MAX_GRID = 100_001
"""Most instants of that grid (a longer flight gets a coarser step)."""
STATE_POINTS = (60, 10.0, 200)
"""Instants at which the rates and rotor speeds are computed before refining the peaks: 10
a second of flight, at least 60 and at most 200."""
_SLEW_STEP = 1e-3  # s: the rotor speeds' rate, by a forward difference
RULE = ("infeasible if a demand exceeds its limit (rotor speeds outside the rotors' range, "
        "thrust-to-weight above the rotors', tilt beyond the envelope, a rotor speed changing "
        "faster than the motor lag allows) or the path asks for free fall or a horizontal "
        "thrust axis; marginal if a demand exceeds 80 % of its limit or the tilt exceeds the "
        "position loop's max_tilt_deg; feasible otherwise")


@dataclass(frozen=True)
class Demand:
    """The worst of one demand over the flight.

    Attributes
    ----------
    name, unit : str
        Key in the JSON, unit of ``peak`` and ``limit``.
    peak : float
        The worst value (the lowest for a ``floor`` limit).
    at : float
        When (s).
    limit : float or None
        What the vehicle gives; None: information only.
    floor : bool
        The limit is a lower bound (the slowest rotor speed).
    """

    name: str
    unit: str
    peak: float
    at: float
    limit: float | None = None
    floor: bool = False

    @property
    def use(self) -> float:
        """Fraction of the limit used (> 1: beyond it); NaN without a limit."""
        if self.limit is None:
            return math.nan
        if self.floor:
            return math.inf if self.peak <= 0.0 else self.limit / self.peak
        return self.peak / self.limit


@dataclass(frozen=True)
class Feasibility:
    """A path's demands and the verdict (:func:`check`)."""

    label: str
    verdict: str
    demands: tuple[Demand, ...]
    reasons: tuple[str, ...]
    duration: float

    def demand(self, name: str) -> Demand:
        """The demand called ``name``."""
        return next(d for d in self.demands if d.name == name)

    def as_json(self) -> dict:
        """The JSON of ``quadmpc check --json`` and of ``summary.json``."""
        return {"scenario": self.label, "verdict": self.verdict, "rule": RULE,
                "duration_s": self.duration,
                "peak_acceleration_g": self.demand("peak_acceleration_g").peak,
                "thrust_to_weight": self.demand("thrust_to_weight").peak,
                "reasons": list(self.reasons),
                "demands": {d.name: {"peak": d.peak, "at_s": d.at, "limit": d.limit,
                                     "unit": d.unit,
                                     "use": d.use if math.isfinite(d.use) else None}
                            for d in self.demands}}

    def text(self) -> str:
        """A table of the demands, then the verdict with its reasons."""
        lines = [f"{'demand':<24}{'worst':>11}{'at (s)':>9}{'limit':>11}{'use':>7}  unit"]
        for d in self.demands:
            limit = "" if d.limit is None else f"{d.limit:.4g}"
            use = "" if d.limit is None else f"{d.use:.0%}"
            lines.append(f"{d.name:<24}{d.peak:>11.4g}{d.at:>9.2f}{limit:>11}{use:>7}  {d.unit}")
        why = f": {'; '.join(self.reasons)}" if self.reasons else ""
        lines.append(f"verdict: {self.verdict}{why}")
        lines.append(f"rule: {RULE}")
        return "\n".join(lines)

    def warning(self) -> str | None:
        """One line for a marginal or infeasible path, else None."""
        if self.verdict == "feasible":
            return None
        return (f"quadmpc: warning: {self.label}: the path is {self.verdict} "
                f"({'; '.join(self.reasons)}); flying it anyway")


def _refined(trajectory, value, times: np.ndarray, i: int, lowest: bool = False):
    """The extreme of ``value(times)`` near ``times[i]``, on a grid 10 times finer."""
    step = times[1] - times[0] if times.size > 1 else 0.0
    fine = np.clip(np.linspace(times[i] - step, times[i] + step, 21), times[0], times[-1])
    values = value(fine)
    j = int(np.argmin(values) if lowest else np.argmax(values))
    return float(values[j]), float(fine[j])


def _kinematic_demands(s, times: np.ndarray) -> list[Demand]:
    g = s.params.gravity

    def acc(t):
        return np.asarray(s.trajectory.kinematics(t)[2], float).reshape(3, -1)

    def speed(t):
        return np.linalg.norm(np.asarray(s.trajectory.kinematics(t)[1], float).reshape(3, -1),
                              axis=0)

    quantities = (("peak_speed", "m/s", speed, None),
                  ("peak_acceleration_g", "g", lambda t: np.linalg.norm(acc(t), axis=0) / g,
                   None),
                  ("thrust_to_weight", "", lambda t: thrust_per_mass(acc(t), g) / g,
                   thrust_range(s.params)[1] / s.params.weight),
                  ("tilt_deg", "deg", lambda t: np.degrees(tilt(acc(t), g)),
                   s.envelope.max_tilt_deg))
    out = []
    for name, unit, value, limit in quantities:
        peak, at = _refined(s.trajectory, value, times, int(np.argmax(value(times))))
        out.append(Demand(name, unit, peak, at, limit))
    return out


def _state_at(s, t: float) -> np.ndarray:
    """[roll/pitch rate (deg/s), yaw rate (deg/s), rotor speeds (rad/s) x 4] at ``t``."""
    p = s.params
    flat = s.trajectory.flat_outputs(float(t))
    state = flat_state(flat, p.gravity)
    speeds = rotor_speeds_on_path(flat, p, state=state)  # unclipped: a demand shows whole
    rates = np.degrees(state.body_rates)
    return np.concatenate([[math.hypot(rates[0], rates[1]), abs(math.degrees(flat.yaw_rate))],
                           speeds])


def _rotor_demands(s, times: np.ndarray) -> list[Demand]:
    low, per_second, high = STATE_POINTS
    count = int(min(max(low, per_second * (times[-1] - times[0])), high, times.size))
    coarse = np.linspace(times[0], times[-1], count)
    p = s.params

    def series(t):
        return np.array([_state_at(s, float(x)) for x in np.atleast_1d(t)])

    def slew(t, now=None):
        t = np.minimum(np.atleast_1d(t), max(times[-1] - _SLEW_STEP, 0.0))
        now = series(t) if now is None else now
        rate = (series(t + _SLEW_STEP)[:, 2:] - now[:, 2:]) / _SLEW_STEP
        return np.abs(rate).max(axis=1) / RPM_TO_RAD_S

    coarse = np.minimum(coarse, max(times[-1] - _SLEW_STEP, 0.0))
    table = series(coarse)
    lag = s.plant.motor_dynamics
    specs = (("body_rate_deg_s", "deg/s", lambda t: series(t)[:, 0], None, False),
             ("yaw_rate_deg_s", "deg/s", lambda t: series(t)[:, 1], None, False),
             ("rotor_speed_high_rpm", "rpm", lambda t: series(t)[:, 2:].max(axis=1)
              / RPM_TO_RAD_S, p.rotor_max_rpm, False),
             ("rotor_speed_low_rpm", "rpm", lambda t: series(t)[:, 2:].min(axis=1)
              / RPM_TO_RAD_S, p.rotor_min_rpm, True))
    columns = (table[:, 0], table[:, 1], table[:, 2:].max(axis=1) / RPM_TO_RAD_S,
               table[:, 2:].min(axis=1) / RPM_TO_RAD_S)
    out = []
    for (name, unit, value, limit, floor), column in zip(specs, columns):
        i = int(np.argmin(column) if floor else np.argmax(column))
        peak, at = _refined(s.trajectory, value, coarse, i, lowest=floor)
        out.append(Demand(name, unit, peak, at, limit, floor))
    rates = slew(coarse, table)
    peak, at = _refined(s.trajectory, slew, coarse, int(np.argmax(rates)))
    out.append(Demand("rotor_slew_rpm_s", "rpm/s", peak, at,
                      (p.rotor_max_rpm - p.rotor_min_rpm) / p.motor_time_constant
                      if lag else None))
    return out


def check(scenario) -> Feasibility:
    """The demands of ``scenario``'s reference over its flight, and the verdict."""
    s = scenario
    n = int(min(MAX_GRID, math.ceil(s.duration / GRID_STEP) + 1))
    times = np.linspace(0.0, s.duration, max(n, 2))
    demands = _kinematic_demands(s, times)
    reasons = []
    try:
        demands += _rotor_demands(s, times)
    except ValueError as exc:  # free fall or a horizontal thrust axis: no attitude flies it
        reasons.append(str(exc).split(":")[0])
    for d in demands:
        if d.limit is not None and not d.use <= 1.0:
            reasons.append(f"{d.name} {d.peak:.4g} {d.unit} at {d.at:.2f} s beyond "
                           f"{d.limit:.4g}".replace("  ", " "))
    verdict = "infeasible" if reasons else "feasible"
    if not reasons:
        for d in demands:
            if d.limit is not None and d.use > MARGINAL:
                reasons.append(f"{d.name} at {d.use:.0%} of its limit")
        clamp, tilted = s.position.max_tilt_deg, next(d for d in demands if d.name == "tilt_deg")
        if tilted.peak > clamp:
            reasons.append(f"tilt {tilted.peak:.1f} deg above the position loop's "
                           f"max_tilt_deg {clamp:g}")
        verdict = "marginal" if reasons else "feasible"
    return Feasibility(s.label, verdict, tuple(demands), tuple(reasons), s.duration)


def warn(scenarios, record=None, stream=None,
         checks: dict[str, Feasibility] | None = None) -> dict[str, Feasibility]:
    """Check each distinct scenario and print one warning line per marginal or infeasible
    path to ``stream`` (stderr); with ``record`` (a path), write every check there as JSON
    (``{"paths": [...]}``, which ``report.html`` shows); return the checks by label.

    ``checks`` (label -> :class:`Feasibility`) are checks already made (``agility``'s, one
    per cell): each is warned about first, in order, and a scenario of that label is not
    checked again.
    """
    import json
    import sys

    def say(found: Feasibility) -> None:
        line = found.warning()
        if line:
            print(line, file=stream or sys.stderr)

    checks = dict(checks or {})
    for found in checks.values():
        say(found)
    for s in scenarios:
        if s.label not in checks:
            checks[s.label] = check(s)
            say(checks[s.label])
    if record is not None:
        paths = [c.as_json() for c in checks.values()]
        record.write_text(json.dumps({"paths": paths}, indent=2) + "\n")
    return checks


def add_check_command(sub, load_scenario) -> None:
    """``quadmpc check SCENARIO [--json]`` on the command line's subparsers ``sub``;
    ``load_scenario`` turns the argument into a scenario (a name or a TOML file)."""
    p = sub.add_parser("check", help="what a scenario's path demands of the vehicle, with a "
                       "verdict (feasible, marginal, infeasible), before any flight")
    p.add_argument("scenario", help="a name from 'quadmpc scenarios' or a .toml file")
    p.add_argument("--json", action="store_true", help="one JSON object")
    p.set_defaults(func=lambda args: _check_command(load_scenario(args.scenario), args.json))


def _check_command(scenario, as_json: bool) -> int:
    """Print the check; exit status 1 for an infeasible path, else 0."""
    import json

    result = check(scenario)
    if as_json:
        print(json.dumps(result.as_json(), indent=2))
    else:
        print(f"{result.label}: what its reference asks of the vehicle (mass "
              f"{scenario.params.mass:g} kg) over {result.duration:g} s")
        print(result.text())
    return 1 if result.verdict == "infeasible" else 0
