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
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .nmpc_rti import RealTimeIteration, linearized_intervals
from .peer_reference import horizon_references, nearest_turn
from ..interface import ControlCommand
from ...model.mixer import SPIN, mixing_matrix
from ...model.params import QuadrotorParams
from ...model.dynamics import model_derivative, plant_constants
from ...model.state import N_STATES, PHI, PSI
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

    def weights(self) -> tuple[np.ndarray, np.ndarray]:
        """Diagonal state (12) and input (4) weights, 1 / (largest acceptable error)^2."""
        per_state = ([self.max_velocity_error] * 3 + [self.max_rate_error] * 3
                     + [self.max_position_error] * 3 + [self.max_tilt_error] * 2
                     + [self.max_yaw_error])
        return 1.0 / np.square(per_state), np.full(4, 1.0 / self.max_rotor_deviation**2)


def shooting_function(p: QuadrotorParams, interval: float, rk4_steps: int):
    """casadi ``F(x, u) -> x+``: RK4 over ``interval`` (s) of the plant's equations with
    the rotor speeds ``u * hover speed`` held (eq 12-14 for U and Omega)."""
    import casadi as ca

    x, u = ca.SX.sym("x", N_STATES), ca.SX.sym("u", 4)
    speeds = p.hover_rotor_speed * u
    inputs = ca.mtimes(ca.DM(np.asarray(mixing_matrix(p))), speeds * speeds)
    net = ca.dot(ca.DM(SPIN), speeds)
    c = plant_constants(p)

    def f(s):
        return ca.vertcat(*model_derivative(c, s, inputs, net, ca.cos, ca.sin))

    h, s = interval / rk4_steps, x
    for _ in range(rk4_steps):
        k1 = f(s)
        k2 = f(s + 0.5 * h * k1)
        k3 = f(s + 0.5 * h * k2)
        k4 = f(s + h * k3)
        s = s + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return ca.Function("F", [x, u], [s])


@lru_cache(maxsize=8)
def _linearized(p: QuadrotorParams, interval: float, rk4_steps: int, intervals: int,
                compile_c: bool):
    """:func:`quadmpc.controllers.baselines.nmpc_rti.linearized_intervals`, built once per
    process (a compare flies many flights of one vehicle in each worker)."""
    try:
        return linearized_intervals(shooting_function(p, interval, rk4_steps), intervals,
                                    compile_c)
    except RuntimeError as exc:  # casadi found no working C compiler
        if not compile_c:
            raise
        raise ConfigError(f"nmpc.compile_model: casadi could not compile the model to C "
                          f"({str(exc).splitlines()[0][:80]}); set it false") from None


def shooting_problem(p: QuadrotorParams, s: NmpcSettings) -> dict:
    """The multiple-shooting NLP: decision ``w`` = [x_0..x_N, u_0..u_N-1], parameters
    [x_measured, x_ref (12 (N + 1)), u_ref (4 N)], the gaps ``g(w) = 0``, the cost, and
    its constant Hessian (a least squares: the Gauss-Newton Hessian is exact for it)."""
    import casadi as ca

    n = s.intervals
    F = shooting_function(p, s.sample_time, s.rk4_steps).expand()
    X, Uv = ca.SX.sym("X", N_STATES, n + 1), ca.SX.sym("U", 4, n)
    x0, xr, ur = ca.SX.sym("x0", N_STATES), ca.SX.sym("xr", N_STATES, n + 1), \
        ca.SX.sym("ur", 4, n)
    gaps = [X[:, 0] - x0] + [F(X[:, k], Uv[:, k]) - X[:, k + 1] for k in range(n)]
    qx, qu = s.weights()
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
    """

    name = "nmpc"

    def __init__(self, params: QuadrotorParams, settings: NmpcSettings = NmpcSettings()):
        import casadi as ca  # the optional extra; the registry refuses the name without it

        self.params, self.settings = params, settings
        self.sample_time, self.n = settings.sample_time, settings.intervals
        qx, qu = settings.weights()
        self.q = np.tile(qx, (self.n + 1, 1))
        self.q[-1] *= settings.terminal_factor
        self.r = np.tile(qu, self.n)
        self.low = params.rotor_min / params.hover_rotor_speed
        self.high = params.rotor_max / params.hover_rotor_speed
        if settings.solver == "rti":
            self._rti = RealTimeIteration(
                _linearized(params, settings.sample_time, settings.rk4_steps, self.n,
                            settings.compile_model), N_STATES, 4, self.n, settings.qp_solver)
        else:
            nlp = shooting_problem(params, settings)
            self._nlp = ca.nlpsol("nmpc", "ipopt", {
                "x": nlp["w"], "p": ca.vertcat(nlp["x0"], nlp["ref"]), "f": nlp["cost"],
                "g": nlp["g"]}, {"print_time": False, "error_on_fail": False, "ipopt": {
                    "print_level": 0, "sb": "yes", "max_iter": settings.ipopt_max_iterations,
                    "warm_start_init_point": "yes"}})
        self._mix = np.asarray(mixing_matrix(params))
        self.plan: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self, state: np.ndarray, rotor_speeds: np.ndarray) -> None:
        """Forget the last plan: the first sample starts from the references."""
        self.plan = None
        if self.settings.solver == "rti":
            self._rti.reset()

    def references(self, t: float, yaw: float,
                   trajectory: Trajectory) -> tuple[np.ndarray, np.ndarray]:
        """(x_ref (N + 1, 12), u_ref (N, 4)) of the sample at ``t`` (s), the yaw moved by
        whole turns next to the vehicle's ``yaw``; u_ref: equal rotor speeds giving the
        feed-forward thrust, over the hover speed."""
        p = self.params
        times = t + self.sample_time * np.arange(self.n + 1)
        states, thrust = horizon_references(trajectory, times, p.mass, p.gravity)
        states[:, PSI] += nearest_turn(yaw, float(states[0, PSI])) - states[0, PSI]
        speeds = np.sqrt(thrust[:-1] / (4.0 * p.thrust_factor)) / p.hover_rotor_speed
        return states, np.repeat(speeds[:, None], 4, axis=1)

    def _shifted(self, xref: np.ndarray, uref: np.ndarray,
                 yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """The previous plan moved one interval on (the warm start), or the references; its
        yaw moved by whole turns next to the vehicle's ``yaw`` (rad), so a measured yaw on
        another branch is not a 2 pi step for the linearization."""
        if self.plan is None:
            return xref.copy(), np.clip(uref, self.low, self.high)
        X, Uv = self.plan
        X = np.vstack([X[1:], X[-1:]])
        X[:, PSI] -= nearest_turn(float(X[0, PSI]), yaw) - yaw  # -2 pi k
        return X, np.vstack([Uv[1:], Uv[-1:]])

    def _solve(self, X, Uv, state, xref, uref):
        """(X, Uv, succeeded) of one sample's problem from the guess (X, Uv)."""
        if self.settings.solver == "rti":
            return self._rti.iterate(X, Uv, state, xref, uref, self.q, self.r, self.low,
                                     self.high)
        nx = X.size
        lbw = np.concatenate([np.full(nx, -np.inf), np.full(Uv.size, self.low)])
        ubw = np.concatenate([np.full(nx, np.inf), np.full(Uv.size, self.high)])
        out = self._nlp(x0=np.concatenate([X.ravel(), Uv.ravel()]),
                        p=np.concatenate([state, xref.ravel(), uref.ravel()]),
                        lbx=lbw, ubx=ubw, lbg=0.0, ubg=0.0)
        w = np.asarray(out["x"]).ravel()
        return (w[:nx].reshape(X.shape), w[nx:].reshape(Uv.shape),
                bool(self._nlp.stats()["success"]))

    def step(self, t: float, state: np.ndarray, rotor_speeds: np.ndarray,
             trajectory: Trajectory) -> ControlCommand:
        state = np.asarray(state, float)
        xref, uref = self.references(t, float(state[PSI]), trajectory)
        guess = self._shifted(xref, uref, float(state[PSI]))
        started = time.perf_counter()
        X, Uv, ok = self._solve(*guess, state, xref, uref)
        solve_us = (time.perf_counter() - started) * 1e6
        ok = ok and bool(np.all(np.isfinite(X)) and np.all(np.isfinite(Uv)))
        self.plan = (X, Uv) if ok else guess
        speeds = self.params.hover_rotor_speed * np.clip(self.plan[1][0], self.low, self.high)
        return ControlCommand(inputs=self._mix @ (speeds * speeds),
                              attitude_ref=xref[0, PHI:PSI + 1].copy(), solve_us=solve_us,
                              fallback=not ok)
