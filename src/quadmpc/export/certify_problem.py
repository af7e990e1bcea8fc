"""The exported attitude QP as a parametric QP: H fixed at a scheduling point, f and the
rotor bounds affine in the parameter theta.

The step's QP is ``min 0.5 x'Hx + f'x  s.t.  lower <= A x <= upper`` (the compiled dual
active set, :func:`quadmpc.controllers.lpv_mpc._qp_kernel.solve_qp`). Its matrices H (and the
free response's maps) change with the LPV model's scheduling variables, the Euler rates and
the net rotor speed; A (the rotor rows) never does. At a fixed scheduling point f is linear in
the free-response error and the bounds in the thrust and the previous moments, so both are
affine in the rest of the QP's inputs, theta (:data:`GROUPS`). The maps are read off the
package's own QP builder (``lag_qp_data`` or ``qp_data``, run as plain Python) at theta = 0
and the unit vectors, and checked at a random theta (a builder that is not affine is refused).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadmpc.controllers.lpv_mpc.qp import plain_qp_data
from quadmpc.controllers.registry import make_controller
from quadmpc.export.data import _check_exportable
from quadmpc.validation import ConfigError

GROUPS = (("attitude_error", 3, "rad: roll, pitch and yaw minus their references (held "
                                  "over the horizon): the QP sees only the difference"),
          ("spinning_moments", 3, "N m: the moments the rotors give now (the lag states)"),
          ("previous_input", 3, "N m: the moments commanded last step"),
          ("disturbance", 3, "N m: the observer's moment estimate"),
          ("thrust", 1, "N: U1 of the position loop"),
          ("yaw_ramp", 1, "rad/s: the yaw reference's rate along the horizon (the step's "
                          "horizon yaws: the reference now plus this rate times each "
                          "prediction instant)"))
"""The parameter groups of theta, in order: (name, size, unit and meaning)."""
SCHEDULE = (("rates", 3, "rad/s: roll, pitch and yaw rates"),
            ("omega_net", 1, "rad/s: the net rotor speed"))
"""The scheduling variables: the model (so H) changes with them; certified on a grid."""
AFFINE_CHECK = 1e-9
"""Largest relative mismatch between the builder and its affine maps at a random theta."""


@dataclass(frozen=True)
class ParametricQP:
    """``min 0.5 x'Hx + f'x, lower <= A x <= upper`` with f = F theta + f0, lower = L theta +
    l0, upper = U theta + u0 (theta in the units of :data:`GROUPS`)."""

    H: np.ndarray
    A: np.ndarray
    F: np.ndarray
    f0: np.ndarray
    L: np.ndarray
    l0: np.ndarray
    U: np.ndarray
    u0: np.ndarray

    def data(self, theta: np.ndarray) -> tuple:
        """(f, lower, upper) at ``theta`` (d,)."""
        return self.F @ theta + self.f0, self.L @ theta + self.l0, self.U @ theta + self.u0


def group_names(lag: bool) -> list[str]:
    """The groups theta has: without the motor lag the rotors' moments are not an input."""
    return [g for g, _, _ in GROUPS if lag or g != "spinning_moments"]


def group_sizes() -> dict:
    return {g: n for g, n, _ in GROUPS}


@dataclass(frozen=True)
class QPBuilder:
    """The package's QP builder for one scenario's attitude MPC (``kernel_arguments``)."""

    arguments: tuple
    max_iterations: int

    @property
    def lag(self) -> bool:
        return self.arguments[10] > 0.0

    @property
    def names(self) -> list[str]:
        return group_names(self.lag)

    @property
    def dimension(self) -> int:
        sizes = group_sizes()
        return sum(sizes[g] for g in self.names)

    @property
    def rows(self) -> np.ndarray:
        return np.ascontiguousarray(self.arguments[8], dtype=float)

    def split(self, theta: np.ndarray) -> dict:
        """theta (d,) as {group: values}."""
        out, k, sizes = {}, 0, group_sizes()
        for g in self.names:
            out[g] = np.asarray(theta[k:k + sizes[g]], dtype=float)
            k += sizes[g]
        return out

    def qp(self, theta: np.ndarray, schedule: np.ndarray, attitude=np.zeros(3)) -> tuple:
        """(H, f, lower, upper) of the package's builder at ``theta`` and ``schedule``
        ([rates (3), omega_net]): the references at ``attitude`` (the yaw's ramped along the
        horizon by theta's yaw ramp), the angles that plus the error."""
        c, w_y, w_u, period, euler, horizon, minv, lower_sq, _, _, tau, _ = self.arguments
        p = self.split(theta)
        angles = attitude + p["attitude_error"]
        x = np.array([angles[0], schedule[0], angles[1], schedule[1], angles[2],
                      schedule[2]])
        refs = np.tile(attitude, (horizon, 1))
        refs[:, 2] += float(p["yaw_ramp"][0]) * period * np.arange(1, horizon + 1)
        refs = refs.reshape(-1)
        u_prev, moment, u1 = p["previous_input"], p["disturbance"], float(p["thrust"][0])
        if self.lag:
            return plain_qp_data(True)(c, x, p["spinning_moments"], u_prev, moment,
                                       float(schedule[3]), u1, refs, w_y, w_u, period, tau,
                                       horizon, minv, lower_sq)
        return plain_qp_data(False)(c, x, u_prev, u_prev + moment, float(schedule[3]), u1,
                                    refs, w_y, w_u, period, euler, horizon, minv, lower_sq)

    def parametric(self, schedule: np.ndarray) -> ParametricQP:
        """The affine maps at ``schedule``, checked at a random theta."""
        d = self.dimension
        H, f0, l0, u0 = self.qp(np.zeros(d), schedule)
        cols = [self.qp(e, schedule) for e in np.eye(d)]
        F = np.column_stack([q[1] - f0 for q in cols])
        L = np.column_stack([q[2] - l0 for q in cols])
        U = np.column_stack([q[3] - u0 for q in cols])
        pqp = ParametricQP(H, self.rows, F, f0, L, l0, U, u0)
        rng = np.random.default_rng(0)
        theta = rng.uniform(-0.5, 0.5, d)
        H1, f1, l1, up1 = self.qp(theta, schedule, rng.uniform(-0.5, 0.5, 3))
        f, lo, up = pqp.data(theta)
        scale = max(np.abs(f1).max(), 1.0)
        if (np.abs(H1 - H).max() > AFFINE_CHECK * np.abs(H).max()
                or np.abs(f1 - f).max() > AFFINE_CHECK * scale
                or max(np.abs(l1 - lo).max(), np.abs(up1 - up).max()) > AFFINE_CHECK):
            raise ConfigError("certify: the QP's data is not affine in its parameters at a "
                              "fixed scheduling point (or depends on the attitude, not only "
                              "on its error); the certifier cannot express it")
        return pqp


def builder(scenario) -> QPBuilder:
    """The QP builder of ``scenario``'s exported controller (lpv-mpc-of or lpv-mpc).

    Raises
    ------
    ConfigError
        The scenario's controller is not one ``quadmpc export`` writes.
    """
    _check_exportable(scenario)
    cascade = make_controller(scenario)
    arguments = cascade.mpc.kernel_arguments()
    arguments = (arguments[0], *arguments[2:])   # drop u_prev (a parameter here)
    return QPBuilder(arguments=arguments, max_iterations=int(arguments[-1]))
