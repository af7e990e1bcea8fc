"""TinyMPC (Nguyen, Schoedel et al., ICRA 2024) as a peer of the paper's cascade.

TinyMPC solves a linear MPC with box limits by ADMM on cached infinite-horizon
Riccati factors. It is flown here as its own quadrotor example flies it: the
full 12-state model linearized at hover, discretized by zero-order hold at the
controller's own rate (50 Hz, N = 20 by default), the four rotor thrusts about
hover as inputs with the rotor limits as the box, a state reference along the
horizon, and no offset-free augmentation. The linear model is built at yaw 0,
so each sample expresses the state and the references in the frame of the
current reference heading (as :mod:`quadmpc.controllers.baselines.lqr` does). The
``tinympc`` package is the optional extra ``quadmpc[peers]``; docs/controllers.md
derives the formulation.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass

import numpy as np

from ...model.linearization import discretize, hover_jacobians
from .peer_reference import horizon_references, nearest_turn
from ..interface import ControlCommand
from ...model.mixer import mixing_matrix
from ...model.params import QuadrotorParams
from ...model.dynamics import earth_velocity
from ...model.state import PHI, PSI, THETA, U, W, X, Z
from ...trajectories import Trajectory
from ...validation import bounded, validate


@dataclass(frozen=True)
class TinyMpcSettings:
    """``[tinympc]``: rate, horizon, weights and ADMM settings of the TinyMPC peer.

    The weights are those of TinyMPC's quadrotor example (``Q`` 100 on position, 4 on
    velocity and tilt, 400 on yaw, 2.04 / 4 on the body rates, ``R`` 4) with its inputs
    rescaled to the rotor thrust about hover divided by the hover thrust.

    Attributes
    ----------
    sample_time : float
        Controller sample and model discretization step (s).
    horizon : int
        Knot points N (N - 1 inputs).
    position_weight, velocity_weight, tilt_weight, yaw_weight : float
        Diagonal of Q on position (1/m^2), velocity (s^2/m^2), roll/pitch and yaw (1/rad^2).
    rate_weight, yaw_rate_weight : float
        Q on the roll/pitch rates and the yaw rate (s^2/rad^2).
    input_weight : float
        R on each rotor's thrust about hover, relative to the hover thrust.
    rho : float
        ADMM penalty.
    max_iterations : int
        ADMM iterations per sample; a sample that stops here unconverged is a fallback.
    tolerance : float
        Primal and dual residual tolerance of the ADMM.
    """

    sample_time: float = bounded(0.02, ge=1e-3, le=1.0)
    horizon: int = bounded(20, ge=2, le=500)
    position_weight: float = bounded(100.0, gt=0.0, le=1e9)
    velocity_weight: float = bounded(4.0, ge=0.0, le=1e9)
    tilt_weight: float = bounded(4.0, ge=0.0, le=1e9)
    yaw_weight: float = bounded(400.0, gt=0.0, le=1e9)
    rate_weight: float = bounded(2.0408163, ge=0.0, le=1e9)
    yaw_rate_weight: float = bounded(4.0, ge=0.0, le=1e9)
    input_weight: float = bounded(4.0, gt=0.0, le=1e9)
    rho: float = bounded(5.0, gt=0.0, le=1e6)
    max_iterations: int = bounded(100, ge=1, le=100_000)
    tolerance: float = bounded(1e-3, gt=0.0, le=1.0)

    def __post_init__(self) -> None:
        validate(self, "tinympc")


def tinympc_weights(s: TinyMpcSettings) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal Q (12) and R (4) in :mod:`quadmpc.model.state`'s order."""
    q = ([s.velocity_weight] * 3 + [s.rate_weight] * 2 + [s.yaw_rate_weight]
         + [s.position_weight] * 3 + [s.tilt_weight] * 2 + [s.yaw_weight])
    return np.diag(q), s.input_weight * np.eye(4)


def rotor_thrust_model(p: QuadrotorParams, sample_time: float) -> tuple[np.ndarray, np.ndarray]:
    """(A_d, B_d): the hover linearization at yaw 0, zero-order hold at ``sample_time`` (s),
    with inputs the four rotor thrusts about hover divided by the hover thrust mg/4."""
    A, B = hover_jacobians(p)
    per_thrust = mixing_matrix(p) / p.thrust_factor  # U = per_thrust @ T (eq 13-14)
    return discretize(A, B @ per_thrust * (p.weight / 4.0), sample_time)


def rotor_thrust_box(p: QuadrotorParams) -> tuple[float, float]:
    """The rotor limits as bounds on each normalized thrust input (T_i - T_h) / T_h."""
    hover = p.weight / 4.0
    return (p.thrust_factor * p.rotor_min**2 / hover - 1.0,
            p.thrust_factor * p.rotor_max**2 / hover - 1.0)


def heading_frame_state(state: np.ndarray, frame_yaw: float) -> np.ndarray:
    """``state`` in the coordinates of the yaw-0 hover model turned by ``frame_yaw`` (rad):
    earth velocity and position in that frame, the body rates, roll, pitch, and the yaw
    relative to ``frame_yaw`` (within pi)."""
    c, s = math.cos(frame_yaw), math.sin(frame_yaw)
    turn = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # Rz(frame_yaw)^T
    out = np.array(state, float)
    out[U:W + 1] = turn @ earth_velocity(out)
    out[X:Z + 1] = turn @ out[X:Z + 1]
    out[PSI] = state[PSI] - nearest_turn(float(state[PSI]), frame_yaw)
    return out


class TinyMpcPeer:
    """TinyMPC's ADMM on the hover model; named ``"tinympc"``.

    A sample whose ADMM stops at ``max_iterations`` unconverged flies its last iterate
    (projected on the box, so within the rotor limits), as TinyMPC does on a vehicle, and
    is recorded as a fallback; ``u1_limited`` marks a sample with a rotor at its limit.
    """

    name = "tinympc"

    def __init__(self, params: QuadrotorParams, settings: TinyMpcSettings = TinyMpcSettings()):
        import tinympc  # the optional extra; the registry refuses the name without it

        self._tinympc = tinympc
        self.params, self.settings = params, settings
        self.sample_time = settings.sample_time
        self.model_a, self.model_b = rotor_thrust_model(params, settings.sample_time)
        self.box = rotor_thrust_box(params)
        self._per_thrust = mixing_matrix(params) / params.thrust_factor  # U = this @ T
        self.reset(np.zeros(12), np.zeros(4))

    def reset(self, state: np.ndarray, rotor_speeds: np.ndarray) -> None:
        """A fresh solver (TinyMPC keeps its iterates from solve to solve, its warm start,
        and has no call to clear them), so every flight starts alike."""
        s = self.settings
        Q, Rw = tinympc_weights(s)
        self.solver = self._tinympc.TinyMPC()
        self.solver.setup(self.model_a, self.model_b, Q, Rw, s.horizon, rho=s.rho,
                          max_iter=s.max_iterations, abs_pri_tol=s.tolerance,
                          abs_dua_tol=s.tolerance, u_min=np.full(4, self.box[0]),
                          u_max=np.full(4, self.box[1]))

    def references(self, t: float, trajectory: Trajectory) -> tuple[float, np.ndarray,
                                                                    np.ndarray]:
        """(frame yaw (rad), x_ref (12, N), u_ref (4, N - 1)) of the sample at ``t`` (s):
        the trajectory at the horizon's instants in the frame of the heading at ``t``."""
        s, p = self.settings, self.params
        times = t + s.sample_time * np.arange(s.horizon)
        frame_yaw = trajectory.yaw_at(float(t))
        states, thrust = horizon_references(trajectory, times, p.mass, p.gravity, frame_yaw)
        u_ref = np.tile((thrust[:-1] - p.weight) / p.weight, (4, 1))  # an equal share each
        return frame_yaw, np.ascontiguousarray(states.T), u_ref

    def step(self, t: float, state: np.ndarray, rotor_speeds: np.ndarray,
             trajectory: Trajectory) -> ControlCommand:
        frame_yaw, x_ref, u_ref = self.references(t, trajectory)
        x0 = heading_frame_state(np.asarray(state, float), frame_yaw)
        with _quiet_stdout():
            started = time.perf_counter()
            self.solver.set_x0(x0)
            self.solver.set_x_ref(x_ref)
            self.solver.set_u_ref(u_ref)
            self.solver.solve()
            solve_us = (time.perf_counter() - started) * 1e6
        solution = self.solver._solver.solution  # solve() hides the convergence flag
        first = np.array(solution.u[:, 0], float)
        if not np.all(np.isfinite(first)):
            raise ArithmeticError("tinympc: the ADMM iterate is not finite")
        thrusts = self.params.weight / 4.0 * (1.0 + first)
        attitude_ref = np.array([x_ref[PHI, 0], x_ref[THETA, 0], x_ref[PSI, 0] + frame_yaw])
        at_limit = bool(np.any(first <= self.box[0] + 1e-9) or np.any(first >= self.box[1] - 1e-9))
        return ControlCommand(inputs=self._per_thrust @ thrusts, attitude_ref=attitude_ref,
                              solve_us=solve_us, fallback=not bool(solution.solved),
                              u1_limited=at_limit)


class _quiet_stdout:
    """File descriptor 1 sent to the null device for a moment: TinyMPC's C++ prints a
    line on every converged solve (``admm.cpp``), which would flood a campaign's output."""

    _null: int | None = None

    def __enter__(self):
        if _quiet_stdout._null is None:
            _quiet_stdout._null = os.open(os.devnull, os.O_WRONLY)
        sys.stdout.flush()
        self._saved = os.dup(1)
        os.dup2(_quiet_stdout._null, 1)

    def __exit__(self, *_):
        os.dup2(self._saved, 1)
        os.close(self._saved)
