"""Stability margins of any controller, measured on the nonlinear loop at hover trim.

The sampled loop is broken at the plant input (U1..U4) and identified by small-signal
experiments on the real closed loop, so the method needs nothing of the controller's
insides (MPCs, LQR, SE(3), a user's controller alike):

1. Trim: the scenario's vehicle and plant (motor dynamics and rotor aerodynamics as set)
   holding its start point, constant yaw, with disturbances, wind, noise, faults and delay
   off (:func:`trim_scenario`).
2. After ``settle`` s, a pulse of +-eps is added to one input channel U_j at the plant
   input for one controller sample; the controller's own outputs are recorded for
   ``record`` s. A multirate controller's loop is periodic (``lpv-mpc``: four 0.1 s
   samples in each 0.4 s outer one), so the pulse is given at each phase of the outer
   period in turn and each margin reported is the worst phase's (:func:`margins`). Central
   differences of the two flights cancel the trim and second-order terms:
   ``h_k[i, j] = (u_i^+ - u_i^-)[k0 + k] / (2 eps_j)``.
3. That is the closed-loop response T from an input disturbance d to the controller's
   output u: with u = -L (u + d), ``T = -(I + L)^-1 L``, so per frequency
   ``L = -(I + T)^-1 T`` with ``T(e^{jw Ts}) = sum_k h_k e^{-jw Ts k}``.
4. Per loop (loop-at-a-time, the others closed): ``L_i = -T_ii / (1 + T_ii)``; all loops
   at once: the 4 x 4 L. Balanced disk margin (skew 0): ``alpha = 1 / max_w mu(S - I/2)``
   (SISO: ``|S - 1/2|``, as :func:`control.disk_margins`; MIMO: the D-scaled upper bound
   of mu for four independent complex perturbations, what SLICOT's AB13MD computes), its
   gain (dB) and phase (deg) margins, and the delay margin: the smallest delay tau that
   puts an eigenvalue of ``L(e^{jw Ts}) e^{-jw tau}`` on -1.

The delay is modelled as ``e^{-jw tau}`` on the sampled loop's frequency response: exact
for whole samples, an approximation below the Nyquist frequency otherwise (the test of
the prediction flies the delay itself, tests/experiments/test_margins.py).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, replace
from itertools import permutations
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from quadmpc.controllers.interface import ControlCommand, TakesDisturbances
from quadmpc.environment.paper_disturbance import DisturbanceSettings
from quadmpc.estimation import EstimatorSettings
from quadmpc.environment.faults import FaultSettings
from quadmpc.outputs.folders import safe_stem
from quadmpc.controllers.registry import (controller_outer_period, controller_sample_time,
                                          make_controller)
from quadmpc.scenarios import Scenario, simulate
from quadmpc.estimation.sensors import SensorSettings
from quadmpc.trajectories import Hover
from quadmpc.environment.wind import WindSettings

U1, U2, U3, U4 = range(4)
LOOPS = {"roll": U2, "pitch": U3, "yaw": U4, "thrust": U1}
"""Each single loop by the plant-input channel it is broken at."""
ALL = "all"
PULSE = 1e-3
"""Pulse size relative to each channel's scale (:func:`pulse_sizes`)."""
UNDECAYED = 1e-2
"""A response whose last tenth still reaches this fraction of its peak has not decayed:
the loop is (nearly) unstable or slower than the record, its margins only an estimate."""


class TrimFailed(RuntimeError):
    """The controller does not hold the trim (its hover flight failed): no margins there."""


@dataclass(frozen=True)
class LoopMargins:
    """Margins of one loop (or of all at once).

    Attributes
    ----------
    disk_margin : float
        Balanced (skew 0) disk margin alpha: the loop stays stable for every
        simultaneous gain and phase change inside the disk of that size.
    gain_margin_db, phase_margin_deg : float
        The disk's gain (dB) and phase (deg) margins.
    delay_margin_s : float
        Smallest extra delay (s) at the plant input that destabilises the loop
        (inf when the loop gain never reaches 1).
    """

    disk_margin: float
    gain_margin_db: float
    phase_margin_deg: float
    delay_margin_s: float


@dataclass(frozen=True)
class Identification:
    """The identified closed loop: impulse responses ``h`` (K, 4, 4) from the input
    disturbance (columns) to the controller's outputs (rows) at ``sample_time`` s; the
    pulse sample ``k0`` and the outer period (s) it is aligned to; ``tail``: the largest
    |h| in the last tenth over the largest |h| (how well the response decayed); ``phase``:
    the samples after an outer instant the pulse came, of ``phases`` in an outer period."""

    h: np.ndarray
    sample_time: float
    k0: int
    outer_period: float
    tail: float
    phase: int = 0
    phases: int = 1


def trim_scenario(scenario: Scenario, duration: float) -> Scenario:
    """``scenario`` hovering at its start point: its vehicle, controller settings and plant,
    a constant reference there, and nothing else acting (no disturbance, wind, noise,
    faults, delay or estimator)."""
    start = scenario.initial_state()
    return scenario.with_(
        trajectory=Hover(x=float(start[6]), y=float(start[7]), altitude=float(start[8]),
                         yaw=float(start[11])),
        start="reference", duration=duration, steady_from=None,
        disturbance=DisturbanceSettings(), wind=WindSettings(), faults=FaultSettings(),
        sensors=SensorSettings(), estimator=EstimatorSettings())


def outer_period(scenario: Scenario) -> float:
    """The slowest loop's period (s) of the controller (its registry entry's
    ``outer_period``; the sample time for single-rate ones and a user's controller): the
    pulse is given at one of its instants."""
    return controller_outer_period(scenario)


def pulse_sizes(params) -> np.ndarray:
    """eps per channel: :data:`PULSE` times the weight (N), the weight times the arm (N m)
    and the weight times the torque-to-thrust ratio (N m)."""
    w = params.weight
    return PULSE * np.array([w, w * params.arm_length, w * params.arm_length,
                             w * params.torque_factor / params.thrust_factor])


class Pulsed:
    """A controller wrapped to add ``pulse`` (4,) to its command at sample ``k0`` and to
    record its own outputs (the inputs before the pulse) in ``outputs`` (K, 4)."""

    def __init__(self, inner, k0: int, pulse: np.ndarray, samples: int):
        self.inner, self.k0, self.pulse = inner, k0, pulse
        self.name, self.sample_time = inner.name, inner.sample_time
        self.outputs, self._k = np.full((samples, 4), np.nan), 0
        if isinstance(inner, TakesDisturbances):  # the wrapper offers what the inner one does
            self.take_disturbances_from = inner.take_disturbances_from

    def reset(self, state, rotor_speeds):
        self._k = 0
        self.inner.reset(state, rotor_speeds)

    def step(self, t, state, rotor_speeds, trajectory):
        command = self.inner.step(t, state, rotor_speeds, trajectory)
        k, inputs = self._k, np.array(command.inputs, float)
        if k < self.outputs.shape[0]:
            self.outputs[k] = inputs
        self._k += 1
        if k == self.k0:
            inputs = inputs + self.pulse
        return ControlCommand(inputs=inputs, attitude_ref=command.attitude_ref,
                              solve_us=command.solve_us, fallback=command.fallback,
                              u1_limited=command.u1_limited,
                              disturbance_estimate=command.disturbance_estimate)


def phases(scenario: Scenario) -> int:
    """Controller samples in an outer period: the phases a pulse may come at."""
    return max(1, round(outer_period(scenario) / controller_sample_time(scenario)))


def identify(scenario: Scenario, settle: float = 2.0, record: float = 15.0,
             controller_factory=make_controller, phase: int = 0) -> Identification:
    """Impulse responses of the trimmed closed loop (module doc, steps 1-3) to pulses
    ``phase`` samples after an outer-loop instant: 8 flights."""
    ts, outer = controller_sample_time(scenario), outer_period(scenario)
    ratio = phases(scenario)
    k0 = ratio * math.ceil(settle / (ratio * ts)) + phase % ratio
    samples = k0 + int(math.ceil(record / ts))
    trim = trim_scenario(scenario, samples * ts)
    eps = pulse_sizes(scenario.params)
    h = np.empty((samples - k0, 4, 4))
    for j in range(4):
        runs = []
        for sign in (1.0, -1.0):
            pulse = np.zeros(4)
            pulse[j] = sign * eps[j]
            wrapped = Pulsed(controller_factory(trim), k0, pulse, samples)
            result = simulate(trim, controller=wrapped)
            if result.status != "ok":
                raise TrimFailed(f"margins: the trim flight of {scenario.controller} failed "
                                 f"({result.reason}); no margins at this trim")
            runs.append(wrapped.outputs[k0:])
        h[:, :, j] = (runs[0] - runs[1]) / (2.0 * eps[j])
    size = np.abs(h).max()
    tail = float(np.abs(h[-max(1, len(h) // 10):]).max() / size) if size > 0 else 0.0
    return Identification(h, ts, k0, outer, tail, phase % ratio, ratio)


def frequency_grid(sample_time: float, points: int = 3000) -> np.ndarray:
    """Frequencies (rad/s) from 1e-4 of the Nyquist frequency up to it, log-spaced."""
    nyquist = math.pi / sample_time
    return np.logspace(math.log10(nyquist) - 4.0, math.log10(nyquist), points)


def closed_loop_response(h: np.ndarray, sample_time: float, omega: np.ndarray) -> np.ndarray:
    """T(e^{jw Ts}) (nw, m, m) of the impulse responses ``h`` (K, m, m)."""
    k = np.arange(h.shape[0])
    phasors = np.exp(-1j * np.outer(omega * sample_time, k))
    return np.einsum("wk,kij->wij", phasors, h)


def loop_from_closed(t: np.ndarray) -> np.ndarray:
    """L = -(I + T)^-1 T per frequency, for T (nw, m, m)."""
    eye = np.eye(t.shape[-1])
    return -np.linalg.solve(eye + t, t)


def disk_gain_phase(alpha: float) -> tuple[float, float]:
    """Gain (dB) and phase (deg) margins of a balanced disk of size ``alpha`` (the
    formulas of :func:`control.disk_margins` at skew 0)."""
    if alpha >= 2.0:
        return math.inf, 90.0
    low, high = (1.0 - alpha / 2.0) / (1.0 + alpha / 2.0), (1.0 + alpha / 2.0) / (1.0 - alpha / 2.0)
    return 20.0 * math.log10(high), math.degrees(math.acos((1.0 + low * high) / (low + high)))


def _scaled_norm(m: np.ndarray, x: np.ndarray) -> float:
    d = np.exp(np.concatenate(([0.0], x)))
    return float(np.linalg.norm(d[:, None] * m / d[None, :], 2))


def mu_upper_bound(m: np.ndarray) -> float:
    """inf_D sigma_max(D M D^-1) over positive diagonal D: the upper bound of the
    structured singular value of ``m`` for independent complex scalar perturbations."""
    if m.shape[0] == 1:
        return float(abs(m[0, 0]))
    best = minimize(lambda x: _scaled_norm(m, x), np.zeros(m.shape[0] - 1), method="Nelder-Mead",
                    options={"xatol": 1e-6, "fatol": 1e-9, "maxiter": 2000})
    return min(float(best.fun), _scaled_norm(m, np.zeros(m.shape[0] - 1)))


def disk_margin(sensitivity: np.ndarray) -> float:
    """Balanced disk margin ``1 / max_w mu(S - I/2)`` of the sensitivity S (nw, m, m);
    mu is only evaluated where the unscaled norm (its upper bound) could beat the best."""
    balanced = sensitivity - 0.5 * np.eye(sensitivity.shape[-1])
    norms = np.linalg.norm(balanced, 2, axis=(1, 2))
    worst = 0.0
    for w in np.argsort(norms)[::-1]:
        if norms[w] <= worst:
            break
        worst = max(worst, mu_upper_bound(balanced[w]))
    return math.inf if worst == 0.0 else 1.0 / worst


def eigen_branches(loop: np.ndarray) -> np.ndarray:
    """Eigenvalues (nw, m) of L (nw, m, m), ordered so each column is one continuous
    eigenlocus (at each frequency the order closest to the previous one)."""
    eigs = np.linalg.eigvals(loop)
    orders = np.array(list(permutations(range(loop.shape[-1]))))
    for w in range(1, eigs.shape[0]):
        cost = np.abs(eigs[w][orders] - eigs[w - 1][None, :]).sum(axis=1)
        eigs[w] = eigs[w][orders[np.argmin(cost)]]
    return eigs


def delay_margin(branches: np.ndarray, omega: np.ndarray) -> float:
    """Smallest delay (s) rotating an eigenlocus (columns of ``branches``) onto -1: at each
    crossing of |lambda| = 1 (interpolated in log |lambda|), the phase margin
    ``arg(lambda) + pi`` (in [0, 2 pi)) over the crossing frequency."""
    best = math.inf
    gain = np.log(np.abs(branches))
    for b in range(branches.shape[1]):
        g = gain[:, b]
        for w in np.flatnonzero(np.sign(g[:-1]) != np.sign(g[1:])):
            f = g[w] / (g[w] - g[w + 1])
            phase = np.angle(branches[w, b]) + f * np.angle(branches[w + 1, b] / branches[w, b])
            crossing = omega[w] + f * (omega[w + 1] - omega[w])
            best = min(best, ((phase + math.pi) % (2.0 * math.pi)) / crossing)
    return best


def loop_margins(closed: np.ndarray, omega: np.ndarray) -> LoopMargins:
    """The margins of the loop whose closed-loop response (input disturbance to
    controller output) is ``closed`` (nw, m, m): S = I + T, L = -(I + T)^-1 T."""
    alpha = disk_margin(np.eye(closed.shape[-1]) + closed)
    gm, pm = disk_gain_phase(alpha)
    return LoopMargins(alpha, gm, pm, delay_margin(eigen_branches(loop_from_closed(closed)),
                                                   omega))


def margins_of(ident: Identification, points: int = 3000) -> dict[str, LoopMargins]:
    """Per loop (the others closed) and all loops at once, from an identification."""
    omega = frequency_grid(ident.sample_time, points)
    closed = closed_loop_response(ident.h, ident.sample_time, omega)
    out = {name: loop_margins(closed[:, i:i + 1, i:i + 1], omega) for name, i in LOOPS.items()}
    out[ALL] = loop_margins(closed, omega)
    return out


def worst(per_phase: list[dict[str, LoopMargins]]) -> dict[str, LoopMargins]:
    """Per loop, each margin's smallest value over the phases (the disk's gain and phase
    margins grow with its size, so they come from the same phase as the disk margin)."""
    out = {}
    for name in per_phase[0]:
        weakest = min((m[name] for m in per_phase), key=lambda m: m.disk_margin)
        out[name] = LoopMargins(weakest.disk_margin, weakest.gain_margin_db,
                                weakest.phase_margin_deg,
                                min(m[name].delay_margin_s for m in per_phase))
    return out


def margins(scenario: Scenario, **identify_options) -> tuple[dict[str, LoopMargins],
                                                             Identification]:
    """:func:`identify` then :func:`margins_of` at every phase of the outer period: the
    margins of ``scenario.controller``, each the worst phase's, and the identification of
    the phase with the smallest all-loop disk margin (its ``tail`` the largest of all)."""
    idents = [identify(scenario, phase=p, **identify_options) for p in range(phases(scenario))]
    per_phase = [margins_of(ident) for ident in idents]
    weakest = min(range(len(idents)), key=lambda p: per_phase[p][ALL].disk_margin)
    ident = replace(idents[weakest], tail=max(i.tail for i in idents))
    return worst(per_phase), ident


def as_json(result: dict[str, LoopMargins]) -> dict:
    """One object, a key per loop, each with the four margins (inf as None)."""
    clean = lambda v: None if not math.isfinite(v) else float(v)  # noqa: E731
    return {name: {k: clean(v) for k, v in asdict(m).items()} for name, m in result.items()}


def margins_table(result: dict[str, LoopMargins]) -> str:
    """The margins as a Markdown table, a row per loop."""
    lines = ["| loop | disk margin | gain margin (dB) | phase margin (deg) | delay margin (ms) |",
             "|---|---|---|---|---|"]
    for name, m in result.items():
        lines.append(f"| {name} | {m.disk_margin:.3f} | {m.gain_margin_db:.2f} | "
                     f"{m.phase_margin_deg:.1f} | {1e3 * m.delay_margin_s:.1f} |")
    return "\n".join(lines)


THIN_GAIN_DB = 6.0
"""A gain margin below this (dB) is thin: the classical 6 dB rule (a factor of 2)."""
THIN_PHASE_DEG = 30.0
"""A phase margin below this (deg) is thin: the classical 30 deg rule."""
THIN_DELAY_SAMPLES = 2.0
"""A delay margin below this many controller samples is thin: two late commands away."""


def margins_reading(result: dict[str, LoopMargins], sample_time: float) -> str:
    """What the margins mean, in words: the loops whose margins are thin and by which
    rule, or that none is. The gain and phase rules are the classical ones, applied to the
    disk's margins (stricter than the classical margins, which vary one at a time)."""
    thin = []
    for name, m in result.items():
        why = []
        if m.gain_margin_db < THIN_GAIN_DB:
            why.append(f"gain {m.gain_margin_db:.1f} dB < {THIN_GAIN_DB:g} dB")
        if m.phase_margin_deg < THIN_PHASE_DEG:
            why.append(f"phase {m.phase_margin_deg:.1f} deg < {THIN_PHASE_DEG:g} deg")
        if m.delay_margin_s < THIN_DELAY_SAMPLES * sample_time:
            why.append(f"delay {1e3 * m.delay_margin_s:.1f} ms < {THIN_DELAY_SAMPLES:g} "
                       f"samples ({1e3 * THIN_DELAY_SAMPLES * sample_time:g} ms)")
        if why:
            thin.append(f"{name} ({', '.join(why)})")
    rule = (f"rule: thin below {THIN_GAIN_DB:g} dB of gain, {THIN_PHASE_DEG:g} deg of phase "
            f"(the disk's margins) or {THIN_DELAY_SAMPLES:g} samples of delay")
    if not thin:
        return f"No loop has thin margins ({rule})."
    return f"Thin margins: {'; '.join(thin)} ({rule})."


def margins_job(job: tuple) -> Path:
    """Write the margins of one ``(out, scenario)`` (its controller) as
    ``out/margins/<scenario>-<controller>.json`` for the report (called by
    :func:`quadmpc.experiments.compare.write_comparison`). A controller that cannot hold
    the trim gets its reason instead of margins."""
    out, scenario = job
    folder = Path(out) / "margins"
    folder.mkdir(parents=True, exist_ok=True)
    entry = {"scenario": scenario.label, "controller": scenario.controller}
    started = time.perf_counter()
    try:
        result, ident = margins(scenario)
        entry.update(margins=as_json(result), sample_time=ident.sample_time,
                     outer_period=ident.outer_period, tail=ident.tail)
    except TrimFailed as exc:
        entry["error"] = str(exc)
    entry["seconds"] = time.perf_counter() - started
    path = folder / f"{safe_stem(scenario.label)}-{safe_stem(scenario.controller)}.json"
    path.write_text(json.dumps(entry, indent=2))
    return path
