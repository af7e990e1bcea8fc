"""A nonlinear MPC with CasADi: the field's reference for accuracy, as a peer.

The model is the package's own: :func:`quadmpc.model.dynamics.model_derivative` evaluates
the plant's compiled equations (eq 1, 3, 11) from their one Python source with
casadi's symbols. Multiple shooting over a horizon in seconds, RK4 per shooting
interval, the four rotor speeds (scaled by the hover speed) as inputs with the
rotor limits as bounds, a least-squares cost on the state and input errors from
the trajectory, warm-started from the previous solution shifted by one sample.
Solved by SQP real-time iteration (one Gauss-Newton QP per sample, qpOASES) or
Ipopt to convergence (``solver``); docs/controllers.md derives the problem and
docs/performance.md measures both. ``casadi`` is the optional extra ``quadmpc[peers]``.

On a vehicle with lagging motors the rotor speeds are four more states, each following its
command at the params' time constant (solved exactly within each RK4 step, which stays stable
for any lag), the commands are the inputs; a control delay is compensated by predicting the
state over it with the commands already on their way. Far from the reference (a take-off),
the reference is moved to within ``max_reference_distance`` of the vehicle, so the catch-up
asks for a bounded pull instead of a flip.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .nmpc_rti import RealTimeIteration, holds_builds, linearized_intervals
from .peer_reference import horizon_references, nearest_turn
from ..interface import ControlCommand
from ...model.mixer import SPIN, mixing_matrix
from ...model.params import QuadrotorParams
from ...model.dynamics import model_derivative, plant_constants
from ...model.state import N_STATES, PHI, PSI, X, Z
from ...trajectories import Trajectory
from ...validation import ConfigError, bounded, one_of, validate

SOLVERS = ("rti", "ipopt")
QP_SOLVERS = ("daqp", "qpoases")


@dataclass(frozen=True)
class NmpcSettings:
    """``[nmpc]``: horizon, integration, weights (Bryson's rule) and solver of the NMPC.

    Attributes
    ----------
    sample_time : float
        Controller sample and shooting interval (s).
    horizon : float
        Prediction horizon (s); a whole number of shooting intervals.
    rk4_steps : int
        RK4 steps per shooting interval.
    solver : str
        ``"rti"``: one SQP (Gauss-Newton) iteration per sample, its QP by qpOASES;
        ``"ipopt"``: Ipopt to convergence from the shifted previous solution.
    max_position_error, max_velocity_error : float
        Bryson's weights 1/e^2: m, m/s.
    max_tilt_error, max_yaw_error : float
        rad.
    max_rate_error : float
        rad/s.
    max_rotor_deviation : float
        Rotor speed about the feed-forward speed, relative to the hover speed.
    terminal_factor : float
        The last knot's state weight, times the stage weight.
    qp_solver : str
        The real-time iteration's QP solver: ``"daqp"`` or ``"qpoases"``.
    compile_model : bool
        Compile the model's sensitivities to C (casadi's jit with the system C compiler,
        built once per process and vehicle); off: casadi's virtual machine evaluates them.
    ipopt_max_iterations : int
        Iteration limit of Ipopt per sample (a sample that reaches it is a fallback).
    motor_model : bool or None
        The rotor speeds as states lagging their commands at ``params.motor_time_constant``;
        None: when the scenario's plant has motor dynamics (``[plant] motor_dynamics``).
    control_delay : float or None
        The command delay (s) compensated by predicting the state over it; None: the
        scenario's ``[faults] control_delay``.
    max_reference_distance : float
        Farthest the reference's first knot may be from the vehicle (m); farther, the whole
        horizon's reference positions are moved toward the vehicle by the excess.
    """

    sample_time: float = bounded(0.05, ge=1e-3, le=1.0)
    horizon: float = bounded(1.0, gt=0.0, le=10.0)
    rk4_steps: int = bounded(2, ge=1, le=100)
    solver: str = "rti"
    max_position_error: float = bounded(0.05, gt=0.0, le=1e3)
    max_velocity_error: float = bounded(0.2, gt=0.0, le=1e3)
    max_tilt_error: float = bounded(0.3, gt=0.0, le=10.0)
    max_yaw_error: float = bounded(0.05, gt=0.0, le=10.0)
    max_rate_error: float = bounded(2.0, gt=0.0, le=1e3)
    max_rotor_deviation: float = bounded(0.1, gt=0.0, le=10.0)
    terminal_factor: float = bounded(10.0, ge=0.0, le=1e6)
    qp_solver: str = "daqp"
    compile_model: bool = True
    ipopt_max_iterations: int = bounded(50, ge=1, le=10_000)
    motor_model: bool | None = None
    control_delay: float | None = bounded(None, ge=0.0, le=10.0)
    max_reference_distance: float = bounded(1.0, gt=0.0, le=1e6)

    def __post_init__(self) -> None:
        validate(self, "nmpc")
        one_of(self.solver, SOLVERS, "nmpc.solver")
        one_of(self.qp_solver, QP_SOLVERS, "nmpc.qp_solver")
        if self.horizon < self.sample_time or self.horizon / self.sample_time > 400:
            raise ConfigError(f"nmpc.horizon: {self.horizon:g} s must hold 1 to 400 shooting "
                              f"intervals of nmpc.sample_time {self.sample_time:g} s")

    @property
    def intervals(self) -> int:
        """Shooting intervals N over the horizon."""
        return max(1, round(self.horizon / self.sample_time))

    def weights(self, motor_model: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Diagonal state (12, or 16 with the rotor speeds) and input (4) weights,
        1 / (largest acceptable error)^2; a rotor speed state weighs as its command."""
        per_state = ([self.max_velocity_error] * 3 + [self.max_rate_error] * 3
                     + [self.max_position_error] * 3 + [self.max_tilt_error] * 2
                     + [self.max_yaw_error]
                     + [self.max_rotor_deviation] * (4 if motor_model else 0))
        return 1.0 / np.square(per_state), np.full(4, 1.0 / self.max_rotor_deviation**2)


def shooting_function(p: QuadrotorParams, interval: float, rk4_steps: int, tau: float = 0.0):
    """casadi ``F(x, u) -> x+``: RK4 over ``interval`` (s) of the plant's equations with
    the rotor speeds ``u * hover speed`` held (eq 12-14 for U and Omega); with a motor time
    constant ``tau`` > 0 (s) the state carries the rotor speeds (over the hover speed, 4 more)
    and they follow ``u`` as ``w = u + (w0 - u) exp(-t / tau)`` within each RK4 step: exact,
    so a lag far shorter than the step stays stable."""
    import casadi as ca

    x, u = ca.SX.sym("x", N_STATES + (4 if tau > 0.0 else 0)), ca.SX.sym("u", 4)
    mix, c = ca.DM(np.asarray(mixing_matrix(p))), plant_constants(p)

    def f(s, w):
        speeds = p.hover_rotor_speed * w
        inputs = ca.mtimes(mix, speeds * speeds)
        net = ca.dot(ca.DM(SPIN), speeds)
        return ca.vertcat(*model_derivative(c, s, inputs, net, ca.cos, ca.sin))

    h = interval / rk4_steps
    s, w = (x, u) if tau <= 0.0 else (x[:N_STATES], x[N_STATES:])
    for _ in range(rk4_steps):
        half, full = ((u, u) if tau <= 0.0 else
                      (u + (w - u) * math.exp(-0.5 * h / tau), u + (w - u) * math.exp(-h / tau)))
        k1 = f(s, w)
        k2 = f(s + 0.5 * h * k1, half)
        k3 = f(s + 0.5 * h * k2, half)
        k4 = f(s + h * k3, full)
        s = s + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        w = full
    return ca.Function("F", [x, u], [s if tau <= 0.0 else ca.vertcat(s, w)])


@holds_builds
@lru_cache(maxsize=8)
def _linearized(p: QuadrotorParams, interval: float, rk4_steps: int, intervals: int,
                compile_c: bool, tau: float = 0.0):
    """:func:`quadmpc.controllers.baselines.nmpc_rti.linearized_intervals`, built once per
    process (a compare flies many flights of one vehicle in each worker)."""
    try:
        return linearized_intervals(shooting_function(p, interval, rk4_steps, tau), intervals,
                                    compile_c)
    except RuntimeError as exc:  # casadi found no working C compiler
        if not compile_c:
            raise
        raise ConfigError(f"nmpc.compile_model: casadi could not compile the model to C "
                          f"({str(exc).splitlines()[0][:80]}); set it false") from None


def shooting_problem(p: QuadrotorParams, s: NmpcSettings, tau: float = 0.0) -> dict:
    """The multiple-shooting NLP: decision ``w`` = [x_0..x_N, u_0..u_N-1], parameters
    [x_measured, x_ref (nx (N + 1)), u_ref (4 N)], the gaps ``g(w) = 0``, the cost, and
    its constant Hessian (a least squares: the Gauss-Newton Hessian is exact for it);
    nx = 12, or 16 with the rotor speeds lagging at ``tau`` > 0 (s)."""
    import casadi as ca

    n, nx = s.intervals, N_STATES + (4 if tau > 0.0 else 0)
    F = shooting_function(p, s.sample_time, s.rk4_steps, tau).expand()
    X, Uv = ca.SX.sym("X", nx, n + 1), ca.SX.sym("U", 4, n)
    x0, xr, ur = ca.SX.sym("x0", nx), ca.SX.sym("xr", nx, n + 1), ca.SX.sym("ur", 4, n)
    gaps = [X[:, 0] - x0] + [F(X[:, k], Uv[:, k]) - X[:, k + 1] for k in range(n)]
    qx, qu = s.weights(tau > 0.0)
    stage = np.concatenate([np.tile(qx, n), qx * s.terminal_factor])
    hess = np.concatenate([stage, np.tile(qu, n)])
    w, ref = ca.vertcat(ca.vec(X), ca.vec(Uv)), ca.vertcat(ca.vec(xr), ca.vec(ur))
    cost = 0.5 * ca.sum1(ca.DM(hess) * (w - ref) ** 2)
    return {"w": w, "ref": ref, "x0": x0, "g": ca.vertcat(*gaps), "cost": cost,
            "hessian": hess, "n": n}


class NonlinearMpc:
    """Multiple-shooting NMPC on the plant's own equations; named ``"nmpc"``.

    A sample whose solver fails (or returns non-finite numbers) flies the previous plan's
    next input (the shifted warm start) and is recorded as a fallback.

    Parameters
    ----------
    motor_lag : bool
        Model the rotor speeds lagging their commands (``settings.motor_model`` resolved).
    control_delay : float
        The command delay (s) to compensate (``settings.control_delay`` resolved).
    """

    name = "nmpc"

    def __init__(self, params: QuadrotorParams, settings: NmpcSettings = NmpcSettings(),
                 motor_lag: bool = False, control_delay: float = 0.0):
        import casadi as ca  # the optional extra; the registry refuses the name without it

        self.params, self.settings = params, settings
        self.sample_time, self.n = settings.sample_time, settings.intervals
        self.tau = params.motor_time_constant if motor_lag else 0.0
        self.nx = N_STATES + (4 if motor_lag else 0)
        qx, qu = settings.weights(motor_lag)
        self.q = np.tile(qx, (self.n + 1, 1))
        self.q[-1] *= settings.terminal_factor
        self.r = np.tile(qu, self.n)
        self.low = params.rotor_min / params.hover_rotor_speed
        self.high = params.rotor_max / params.hover_rotor_speed
        if settings.solver == "rti":
            self._rti = RealTimeIteration(
                _linearized(params, settings.sample_time, settings.rk4_steps, self.n,
                            settings.compile_model, self.tau), self.nx, 4, self.n,
                settings.qp_solver)
        else:
            nlp = shooting_problem(params, settings, self.tau)
            self._nlp = ca.nlpsol("nmpc", "ipopt", {
                "x": nlp["w"], "p": ca.vertcat(nlp["x0"], nlp["ref"]), "f": nlp["cost"],
                "g": nlp["g"]}, {"print_time": False, "error_on_fail": False, "ipopt": {
                    "print_level": 0, "sb": "yes", "max_iter": settings.ipopt_max_iterations,
                    "warm_start_init_point": "yes"}})
        self._mix = np.asarray(mixing_matrix(params))
        self.plan: tuple[np.ndarray, np.ndarray] | None = None
        self._setup_delay(control_delay)

    def _setup_delay(self, delay: float) -> None:
        """The prediction over ``delay`` (s): as the delay line flies it
        (:func:`quadmpc.environment.faults.delay_split`), the oldest of the L commands on
        their way for ``delay - (L - 1) ts``, each later one for a whole sample."""
        ts = self.sample_time
        lines = 0 if delay <= 1e-12 else int(math.ceil(delay / ts - 1e-9))
        first = delay - (lines - 1) * ts
        self.delay = delay
        self._pending: deque = deque(maxlen=max(lines, 1))
        self._predict = [] if lines == 0 else [
            shooting_function(self.params, first, max(1, math.ceil(
                self.settings.rk4_steps * first / ts - 1e-9)), self.tau)] + \
            [shooting_function(self.params, ts, self.settings.rk4_steps, self.tau)] * (lines - 1)

    def reset(self, state: np.ndarray, rotor_speeds: np.ndarray) -> None:
        """Forget the last plan: the first sample starts from the references; the commands
        on their way are the delay line's initial hover commands."""
        self.plan = None
        self._pending.clear()
        self._pending.extend([np.ones(4)] * len(self._predict))
        if self.settings.solver == "rti":
            self._rti.reset()

    def references(self, t: float, yaw: float,
                   trajectory: Trajectory) -> tuple[np.ndarray, np.ndarray]:
        """(x_ref (N + 1, nx), u_ref (N, 4)) of the sample at ``t`` (s), the yaw moved by
        whole turns next to the vehicle's ``yaw``; u_ref: equal rotor speeds giving the
        feed-forward thrust, over the hover speed (the rotor speed states' reference too)."""
        p = self.params
        times = t + self.sample_time * np.arange(self.n + 1)
        states, thrust = horizon_references(trajectory, times, p.mass, p.gravity)
        states[:, PSI] += nearest_turn(yaw, float(states[0, PSI])) - states[0, PSI]
        speeds = np.sqrt(thrust / (4.0 * p.thrust_factor)) / p.hover_rotor_speed
        if self.tau > 0.0:
            states = np.hstack([states, np.repeat(speeds[:, None], 4, axis=1)])
        return states, np.repeat(speeds[:-1, None], 4, axis=1)

    def _closer(self, xref: np.ndarray, state: np.ndarray) -> np.ndarray:
        """``xref`` with its positions moved toward the vehicle when the first knot is
        farther than ``max_reference_distance``: the catch-up pulls at that distance."""
        gap = xref[0, X:Z + 1] - state[X:Z + 1]
        distance, limit = float(np.linalg.norm(gap)), self.settings.max_reference_distance
        if distance > limit:
            xref = xref.copy()
            xref[:, X:Z + 1] -= gap * (1.0 - limit / distance)
        return xref

    def _shifted(self, xref: np.ndarray, uref: np.ndarray,
                 yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """The previous plan moved one interval on (the warm start), or the references; its
        yaw moved by whole turns next to the vehicle's ``yaw`` (rad), so a measured yaw on
        another branch is not a 2 pi step for the linearization."""
        if self.plan is None:
            return xref.copy(), np.clip(uref, self.low, self.high)
        X_, Uv = self.plan
        X_ = np.vstack([X_[1:], X_[-1:]])
        X_[:, PSI] -= nearest_turn(float(X_[0, PSI]), yaw) - yaw  # -2 pi k
        return X_, np.vstack([Uv[1:], Uv[-1:]])

    def _solve(self, X_, Uv, state, xref, uref):
        """(X, Uv, succeeded) of one sample's problem from the guess (X, Uv)."""
        if self.settings.solver == "rti":
            return self._rti.iterate(X_, Uv, state, xref, uref, self.q, self.r, self.low,
                                     self.high)
        nx = X_.size
        lbw = np.concatenate([np.full(nx, -np.inf), np.full(Uv.size, self.low)])
        ubw = np.concatenate([np.full(nx, np.inf), np.full(Uv.size, self.high)])
        out = self._nlp(x0=np.concatenate([X_.ravel(), Uv.ravel()]),
                        p=np.concatenate([state, xref.ravel(), uref.ravel()]),
                        lbx=lbw, ubx=ubw, lbg=0.0, ubg=0.0)
        w = np.asarray(out["x"]).ravel()
        return (w[:nx].reshape(X_.shape), w[nx:].reshape(Uv.shape),
                bool(self._nlp.stats()["success"]))

    def _start(self, state: np.ndarray, rotor_speeds: np.ndarray) -> np.ndarray:
        """The problem's initial state: the measured one (with the rotor speeds over the
        hover speed when they are states), predicted over the delay with the commands on
        their way."""
        x = np.asarray(state, float)
        if self.tau > 0.0:
            x = np.concatenate([x, np.asarray(rotor_speeds, float) / self.params.hover_rotor_speed])
        for predict, command in zip(self._predict, self._pending):
            x = np.asarray(predict(x, command)).ravel()
        return x

    def step(self, t: float, state: np.ndarray, rotor_speeds: np.ndarray,
             trajectory: Trajectory) -> ControlCommand:
        start = self._start(state, rotor_speeds)
        xref, uref = self.references(t + self.delay, float(start[PSI]), trajectory)
        xref = self._closer(xref, start)
        guess = self._shifted(xref, uref, float(start[PSI]))
        started = time.perf_counter()
        X_, Uv, ok = self._solve(*guess, start, xref, uref)
        solve_us = (time.perf_counter() - started) * 1e6
        ok = ok and bool(np.all(np.isfinite(X_)) and np.all(np.isfinite(Uv)))
        self.plan = (X_, Uv) if ok else guess
        command = np.clip(self.plan[1][0], self.low, self.high)
        if self._predict:
            self._pending.append(command)
        speeds = self.params.hover_rotor_speed * command
        return ControlCommand(inputs=self._mix @ (speeds * speeds),
                              attitude_ref=xref[0, PHI:PSI + 1].copy(), solve_us=solve_us,
                              fallback=not ok)
