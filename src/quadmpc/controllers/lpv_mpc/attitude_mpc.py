"""Inner loop: LPV model-predictive attitude controller, eq 25-35 (SPEC section 5).

Model state ``x = [phi, phi_dot, theta, theta_dot, psi, psi_dot]``, input
``u = [U2, U3, U4]``, output ``y = [phi, theta, psi]``. At every inner step the
LPV matrices are rebuilt from the current Euler rates and net rotor speed,
discretized, condensed over the horizon in output space, and the Delta-u QP
with the per-rotor speed limits at every horizon step is solved.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ._actuator_mpc_kernel import attitude_step, lag_qp_data, spinning_moments_of
from ._attitude_mpc_kernel import MpcArrays, fallback_moments, qp_data, safe_moments_scaled
from ._qp_kernel import MAX_ITERATIONS
from ...model.mixer import inverse_mixing_matrix, mixing_matrix
from ...model.params import QuadrotorParams
from ...validation import ConfigError, bounded, one_of, validate
from ...model.dynamics import plant_constants
from .qp import SOLVERS, make_solver

N_MODEL_STATES, N_MOMENTS, N_OUTPUTS = 6, 3, 3
WEIGHT_PERIOD = 0.1
"""Sample time (s) at which the weights mean what they say (the paper's Table 2): at another
period the output weights scale with T / 0.1 and the Delta-u weights with 0.1 / T, so the
cost approximates the same integral (see :func:`weight_matrices`)."""

OUTPUT_MATRIX = np.zeros((N_OUTPUTS, N_MODEL_STATES))
OUTPUT_MATRIX[0, 0] = OUTPUT_MATRIX[1, 2] = OUTPUT_MATRIX[2, 4] = 1.0
"""C of eq 26: picks phi, theta, psi."""


@dataclass(frozen=True)
class MpcSettings:
    """Attitude MPC design (paper Table 2).

    Attributes
    ----------
    horizon : int
        N_p = N_c (steps).
    horizon_time : float or None
        The horizon in seconds instead (rounded to whole prediction steps); None:
        ``horizon`` steps.
    prediction_period : float or None
        The step of the prediction model (s), a whole multiple of ``period``: the MPC
        re-plans every ``period`` over a horizon of steps this long (each first move held
        for one step in the plan, applied for one sample); None: ``period`` (the paper).
        A long step keeps a fast loop's horizon long in seconds and its QP small.
    period : float
        Inner sample time Ts (s).
    q, r, s : tuple of float
        Diagonals of Q (output error, 1/rad^2), R (Delta-u, 1/(N m)^2) and the
        terminal S.
    discretization : str
        ``"zoh"`` (exact, default) or ``"euler"`` (A_d = I + Ts A).
    reference : str
        ``"hold"``: roll/pitch references held over the horizon; ``"ramp"``:
        extrapolated from the previous outer sample; ``"preview"``: the attitude of the
        reference's thrust vector at every horizon instant
        (:mod:`quadmpc.controllers.lpv_mpc._preview_kernel`; ``lpv-mpc-of``'s default).
    solver : str
        QP back-end, one of :data:`quadmpc.controllers.lpv_mpc.qp.SOLVERS`: ``"compiled"``
        (default: the whole step, QP and fallback included, in one compiled call,
        :func:`_actuator_mpc_kernel.attitude_step`), ``"daqp"`` (the reference, called from
        Python) or ``"quadprog"``.
    warm_start : bool
        Start the QP from the previous active set (off: measured slower, docs/solvers.md).
    qp_max_iterations : int
        The compiled QP's iteration cap; past it the step falls back (the unconstrained
        move scaled into the rotor limits). The exported C step shares it
        (docs/export.md: a cap that bounds its worst-case operations).
    """

    horizon: int = bounded(4, ge=1, le=50)
    horizon_time: float | None = bounded(None, gt=0.0, le=10.0)
    period: float = bounded(0.1, ge=1e-3, le=1.0)
    prediction_period: float | None = bounded(None, ge=1e-3, le=1.0)
    q: tuple[float, float, float] = bounded((10.0, 10.0, 10.0), ge=0.0, le=1e9)
    r: tuple[float, float, float] = bounded((10.0, 10.0, 10.0), gt=0.0, le=1e9)
    s: tuple[float, float, float] = bounded((20.0, 20.0, 20.0), ge=0.0, le=1e9)
    discretization: str = "zoh"
    reference: str = "hold"
    solver: str = "compiled"
    warm_start: bool = False
    qp_max_iterations: int = bounded(MAX_ITERATIONS, ge=1, le=100_000)

    def __post_init__(self) -> None:
        for name in ("horizon", "qp_max_iterations"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                raise ConfigError(f"mpc.{name}: must be a whole number, got {value!r}")
        validate(self, "mpc")
        stride = self.prediction_period / self.period if self.prediction_period else 1.0
        if abs(stride - round(stride)) > 1e-9 or round(stride) < 1:
            raise ConfigError(f"mpc.prediction_period: {self.prediction_period:g} s must be a "
                              f"whole multiple of mpc.period {self.period:g} s")
        if self.horizon_time is not None:
            steps = round(self.horizon_time / self.model_period)
            if not 1 <= steps <= 50:
                raise ConfigError(f"mpc.horizon_time: {self.horizon_time:g} s is {steps} steps "
                                  f"of {self.model_period:g} s; 1 to 50 are allowed")
            object.__setattr__(self, "horizon", steps)
        for name, allowed in (("discretization", ("zoh", "euler")),
                              ("reference", ("hold", "ramp", "preview")), ("solver", SOLVERS)):
            one_of(getattr(self, name), allowed, f"mpc.{name}")

    @property
    def model_period(self) -> float:
        """The prediction model's step (s): ``prediction_period`` or ``period``."""
        return self.prediction_period or self.period

    @property
    def stride(self) -> int:
        """Controller samples per prediction step."""
        return round(self.model_period / self.period)


def lpv_matrices(p: QuadrotorParams, phi_dot: float, theta_dot: float,
                 omega_net: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous LPV model (A 6x6, B 6x3) of eq 25-26 at the scheduling point.

    Parameters
    ----------
    phi_dot, theta_dot : float
        Current roll and pitch rates (rad/s).
    omega_net : float
        Net rotor speed Omega of eq 12 (rad/s).
    """
    ixx, iyy, izz, jtp = p.ixx, p.iyy, p.izz, p.jtp
    A = np.zeros((6, 6))
    A[0, 1] = A[2, 3] = A[4, 5] = 1.0
    A[1, 3] = -jtp * omega_net / ixx  # SPEC 2: -omega x h
    A[1, 5] = (iyy - izz) / ixx * theta_dot
    A[3, 1] = jtp * omega_net / iyy
    A[3, 5] = (izz - ixx) / iyy * phi_dot
    A[5, 1] = (ixx - iyy) / izz * theta_dot / 2.0
    A[5, 3] = (ixx - iyy) / izz * phi_dot / 2.0
    B = np.zeros((6, 3))
    B[1, 0], B[3, 1], B[5, 2] = 1.0 / ixx, 1.0 / iyy, 1.0 / izz
    return A, B


def augmented_model(Ad: np.ndarray, Bd: np.ndarray,
                    C: np.ndarray = OUTPUT_MATRIX) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Delta-u model of eq 29-30: state [x_k; u_{k-1}], input Delta u_k."""
    n, m = Bd.shape
    At = np.block([[Ad, Bd], [np.zeros((m, n)), np.eye(m)]])
    Bt = np.vstack([Bd, np.eye(m)])
    Ct = np.hstack([C, np.zeros((C.shape[0], m))])
    return At, Bt, Ct


def prediction_matrices(Ad: np.ndarray, Bd: np.ndarray, horizon: int,
                        C: np.ndarray = OUTPUT_MATRIX) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Condensed output prediction of eq 33 in output space.

    With ``Y = [y_{k+1}; ...; y_{k+N}]``: ``Y = Px x_k + Pu u_{k-1} + G dU``.
    Because C Ã^i B̃ = C sum_{j<=i} A_d^j B_d, the blocks are cumulative sums
    of A_d^j B_d; no 9x9 powers are formed.

    Returns
    -------
    Px : (3N, 6), Pu : (3N, 3), G : (3N, 3N) block lower-triangular.
    """
    ny, m = C.shape[0], Bd.shape[1]
    Px = np.empty((ny * horizon, Ad.shape[0]))
    Pu = np.empty((ny * horizon, m))
    G = np.zeros((ny * horizon, m * horizon))
    power = np.eye(Ad.shape[0])       # A_d^i
    step_response = np.zeros_like(Bd)  # sum_{j<i} A_d^j B_d
    blocks = []
    for i in range(horizon):
        step_response = step_response + power @ Bd
        power = Ad @ power
        Px[ny * i:ny * (i + 1)] = C @ power
        blocks.append(C @ step_response)
        Pu[ny * i:ny * (i + 1)] = blocks[i]
    for i in range(horizon):
        for j in range(i + 1):
            G[ny * i:ny * (i + 1), m * j:m * (j + 1)] = blocks[i - j]
    return Px, Pu, G


def weight_matrices(settings: MpcSettings) -> tuple[np.ndarray, np.ndarray]:
    """Stacked output weight diag(Q,...,Q,S) and input weight diag(R,...,R) of eq 32.

    Q and R are per step of :data:`WEIGHT_PERIOD`: the stage cost sum approximates
    ``int e'Q e dt / 0.1 + int u''R u' dt * 0.1``, so at a prediction step T
    (``settings.model_period``), Q scales by T / 0.1 and R
    (on Delta u = u' T) by 0.1 / T; S, a terminal cost, stays. At 0.1 s both factors are 1.0
    exactly: the paper's weights are unchanged.
    """
    n = settings.horizon
    ratio = settings.model_period / WEIGHT_PERIOD
    w_y = np.diag(np.concatenate([np.tile(np.asarray(settings.q) * ratio, n - 1), settings.s]))
    w_u = np.diag(np.tile(np.asarray(settings.r) / ratio, n))
    return w_y, w_u


def condensed_cost(G: np.ndarray, free_response: np.ndarray, reference: np.ndarray,
                   w_y: np.ndarray, w_u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """H and f of eq 34: J = 0.5 dU'H dU + f'dU, f = G'W(free - ref)."""
    gw = G.T @ w_y
    return gw @ G + w_u, gw @ (free_response - reference)


def rotor_constraint_rows(p: QuadrotorParams, horizon: int) -> np.ndarray:
    """Rows (4N x 3N) mapping dU to each rotor's Omega^2 / Omega_max^2 at every horizon step.

    Omega^2_{k+j} = M^-1 [U1; u_{k-1} + sum_{i<=j} dU_{k+i}], so the rows for
    step j are the moment columns of M^-1 repeated over the first j+1 blocks.
    Scaling by Omega_max^2 keeps the rows O(1): raw entries are ~1e6 and
    quadprog then reports feasible problems as inconsistent.
    """
    moment_cols = inverse_mixing_matrix(p)[:, 1:] / p.rotor_max**2
    rows = np.zeros((4 * horizon, 3 * horizon))
    for j in range(horizon):
        for i in range(j + 1):
            rows[4 * j:4 * (j + 1), 3 * i:3 * (i + 1)] = moment_cols
    return rows


def rotor_constraint_bounds(p: QuadrotorParams, u1: float, u_prev: np.ndarray,
                            horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Lower/upper bounds on :func:`rotor_constraint_rows` @ dU (scaled by Omega_max^2)."""
    scale = p.rotor_max**2
    base = inverse_mixing_matrix(p) @ np.concatenate([[u1], u_prev]) / scale
    lower = np.tile(p.rotor_min**2 / scale - base, horizon)
    upper = np.tile(1.0 - base, horizon)
    return lower, upper


def safe_moments(p: QuadrotorParams, u1: float, moments: np.ndarray) -> np.ndarray:
    """Largest alpha*moments (0 <= alpha <= 1) that keeps every rotor in its limits.

    With U1 already inside :func:`quadmpc.model.mixer.thrust_range`, zero moments are
    feasible, and the feasible set is convex, so this is always safe.
    """
    return safe_moments_scaled(float(u1), np.asarray(moments, float),
                               np.ascontiguousarray(inverse_mixing_matrix(p) / p.rotor_max**2),
                               p.rotor_min**2 / p.rotor_max**2)


@dataclass
class MpcStep:
    """What one inner step produced.

    Attributes
    ----------
    moments : ndarray (3,)
        U2..U4 to apply now (N m).
    plan : ndarray (3N,)
        The whole optimal Delta-u sequence (N m); zeros after a fallback.
    fallback : bool
        The QP failed and :func:`safe_moments` was used.
    solve_us : float
        Wall time of the whole step (us).
    """

    moments: np.ndarray
    plan: np.ndarray
    fallback: bool
    solve_us: float


class AttitudeMpc:
    """The LPV-MPC of eq 25-35; keeps the previous input and the solver's warm start."""

    def __init__(self, params: QuadrotorParams, settings: MpcSettings = MpcSettings(),
                 motor_lag: float = 0.0, large_angle: bool = False, control_delay: float = 0.0,
                 delay_state: bool = False):
        self.params = params
        self.settings = settings
        self.motor_lag = float(motor_lag)  # s; 0: the paper's model (moments act at once)
        self._mixing = np.ascontiguousarray(mixing_matrix(params))
        self._commanded_speeds = np.full(4, params.hover_rotor_speed)
        self.constraint_rows = rotor_constraint_rows(params, settings.horizon)
        self._constants = plant_constants(params)
        # the lag model's options (_actuator_mpc_kernel.LARGE_ANGLE, CONTROL_DELAY)
        predict = control_delay > 0.0 and self.motor_lag > 0.0
        if large_angle or predict:
            self._constants = np.append(self._constants, 1.0 if large_angle else 0.0)
        if predict:
            self._constants = np.append(self._constants, [float(control_delay),
                                                          float(delay_state)])
        w_y, w_u = weight_matrices(settings)
        self._w_y_diag, self._w_u_diag = np.diag(w_y).copy(), np.diag(w_u).copy()
        self._minv_scaled = np.ascontiguousarray(
            inverse_mixing_matrix(params) / params.rotor_max**2)
        self._lower_sq = params.rotor_min**2 / params.rotor_max**2
        self.fused = settings.solver == "compiled"  # no Python back-end: one compiled call
        self.solver = make_solver(settings.solver, self.constraint_rows.shape[0],
                                  settings.warm_start)
        self._static = MpcArrays(self._w_y_diag, self._w_u_diag, settings.model_period,
                                 settings.discretization == "euler", settings.horizon,
                                 self._minv_scaled, self._lower_sq, self.constraint_rows,
                                 self._mixing, self.motor_lag, settings.qp_max_iterations)
        self.u_prev = np.zeros(N_MOMENTS)
        self.fallbacks = 0
        self.last_iterations = -1  # active-set iterations of the last compiled step

    def reset(self, u_prev: np.ndarray | None = None) -> None:
        """Forget the previous input (and warm start) before a new flight."""
        self.u_prev = np.zeros(N_MOMENTS) if u_prev is None else np.array(u_prev, float)
        self.solver = make_solver(self.settings.solver, self.constraint_rows.shape[0],
                                  self.settings.warm_start)
        self.fallbacks = 0

    def kernel_arguments(self) -> tuple:
        """(constants, u_prev, the static arguments) of
        :func:`_actuator_mpc_kernel.attitude_step` for compiled callers, flat (the
        :class:`~._attitude_mpc_kernel.MpcArrays` fields last); :meth:`commit` takes the
        result."""
        return (self._constants, self.u_prev, *self._static)

    def kernel_parts(self) -> tuple:
        """(constants, u_prev, :class:`~._attitude_mpc_kernel.MpcArrays`): the arguments of
        :func:`_actuator_mpc_kernel.attitude_step` beyond the sample's state and inputs (the
        cascade's one-call sample)."""
        return self._constants, self.u_prev, self._static

    def commit(self, u: np.ndarray, fallbacks: int) -> None:
        """Record what a compiled caller flew (one step or a whole flight): the moments ``u``
        act now, after ``fallbacks`` QP fallbacks."""
        self.u_prev = u
        self.fallbacks += fallbacks

    def step(self, x: np.ndarray, omega_net: float, u1: float,
             references: np.ndarray, disturbance: np.ndarray | None = None,
             spinning: np.ndarray | None = None) -> MpcStep:
        """One receding-horizon step.

        Parameters
        ----------
        x : ndarray (6,)
            [phi, phi_dot, theta, theta_dot, psi, psi_dot] now (rad, rad/s).
        omega_net : float
            Net rotor speed (rad/s) for the LPV model.
        u1 : float
            Total thrust (N) the outer loop commands, already rotor-feasible.
        references : ndarray (N, 3)
            [phi, theta, psi] references (rad) at the N horizon instants.
        disturbance : ndarray (3,), optional
            Estimated moment disturbance (N m) acting with the inputs; the prediction
            (free response) includes it, the rotor limits apply to the inputs alone
            (offset-free MPC, Pannocchia & Rawlings 2003).
        spinning : ndarray (4,), optional
            Rotor speeds (rad/s) spinning now: the actuator-aware model (``motor_lag`` > 0)
            starts from the moments they give; default: what was commanded last.
        """
        start = time.perf_counter()
        moment = _NO_MOMENT if disturbance is None else np.asarray(disturbance, float)
        if spinning is None:  # used by the actuator-aware model only
            spinning = self._commanded_speeds if self.motor_lag <= 0.0 else \
                np.sqrt(np.maximum(self._mixing_inverse_of(self.u_prev, u1), 0.0))
        if self.fused:  # the whole step, QP and fallback included, in one compiled call
            u, du, status, self.last_iterations = attitude_step(
                self._constants, x, np.asarray(spinning, float), self.u_prev, moment, omega_net,
                u1, references.reshape(-1), self._static)
            self.fallbacks += status != 1
            self.u_prev = u
            return MpcStep(u.copy(), du, status != 1, (time.perf_counter() - start) * 1e6)
        H, f, lower, upper = self._qp_data(x, spinning, moment, omega_net, u1, references)
        du, ok = self.solver(H, f, self.constraint_rows, lower, upper)
        if ok:
            u = self.u_prev + du[:N_MOMENTS]                                   # eq 35
        else:
            self.fallbacks += 1
            u = fallback_moments(H, f, self.u_prev, u1, self._minv_scaled, self._lower_sq)
            du = np.zeros_like(f)
        self.u_prev = u
        return MpcStep(u.copy(), du, not ok, (time.perf_counter() - start) * 1e6)

    def _qp_data(self, x, spinning, moment, omega_net, u1, references):
        """H, f and the rotor bounds for a QP back-end called from Python."""
        w_y, w_u, period, euler, horizon, minv_scaled, lower_sq = self._static[:7]
        refs = references.reshape(-1)
        if self.motor_lag <= 0.0:
            return qp_data(self._constants, x, self.u_prev, self.u_prev + moment, omega_net, u1,
                           refs, w_y, w_u, period, euler, horizon, minv_scaled, lower_sq)
        spinning_moments = spinning_moments_of(self._mixing, np.asarray(spinning, float))
        return lag_qp_data(self._constants, x, spinning_moments, self.u_prev, moment, omega_net,
                           u1, refs, w_y, w_u, period, self.motor_lag, horizon, minv_scaled,
                           lower_sq)

    def _mixing_inverse_of(self, moments: np.ndarray, u1: float) -> np.ndarray:
        """Omega^2 (rad^2/s^2) of the inputs [u1, moments]."""
        return inverse_mixing_matrix(self.params) @ np.concatenate([[u1], moments])


_NO_MOMENT = np.zeros(N_MOMENTS)
