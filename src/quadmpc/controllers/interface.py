"""The interface every controller offers the simulator.

The simulator calls :meth:`Controller.step` once per controller sample with the
measured state, the rotor speeds now spinning and the trajectory (the path is
known ahead, so a predictive controller may look along it). The controller
returns the inputs U1..U4; the simulator mixes them into rotor speeds,
saturates those at the motor limits and flies the plant. See
``docs/controllers.md`` for a complete user-defined controller.

A controller that also offers :class:`CompiledController`'s two hooks can be flown, with
the built-in plant, as one compiled call (:mod:`quadmpc.simulation._flight_kernel`)
instead of sample by sample; the built-in controllers do.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from ..trajectories import Trajectory


@dataclass
class ControlCommand:
    """One controller sample's output.

    Attributes
    ----------
    inputs : ndarray (4,)
        U1 (N), U2, U3, U4 (N m).
    attitude_ref : ndarray (3,)
        The roll, pitch, yaw (rad) the controller is steering to, for the logs.
    solve_us : float
        Wall time of the optimisation (or the whole step) in microseconds.
    fallback : bool
        The optimiser failed and a safe fallback input was used.
    u1_limited : bool
        The thrust was limited to what the rotors can give.
    disturbance_estimate : ndarray (6,) or None
        A controller's estimate of the disturbance, for the logs: force (N, earth
        frame) and moment (N m, body frame); None when it estimates none.
    """

    inputs: np.ndarray
    attitude_ref: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    solve_us: float = 0.0
    fallback: bool = False
    u1_limited: bool = False
    disturbance_estimate: np.ndarray | None = None


@runtime_checkable
class Controller(Protocol):
    """What the simulator needs of a controller."""

    name: str
    sample_time: float  # s; the simulator calls step() every sample_time

    def reset(self, state: np.ndarray, rotor_speeds: np.ndarray) -> None:
        """Prepare for a new flight that starts at ``state`` with ``rotor_speeds`` (rad/s)."""

    def step(self, t: float, state: np.ndarray, rotor_speeds: np.ndarray,
             trajectory: Trajectory) -> ControlCommand:
        """Inputs to hold over [t, t + sample_time)."""


@runtime_checkable
class TakesDisturbances(Protocol):
    """A controller that can fly on an estimator's disturbance estimate instead of an
    observer of its own (``lpv-mpc-of``): the simulator hands it the flight's estimator
    before the flight starts."""

    def take_disturbances_from(self, estimator) -> None:
        """Fly on ``estimator``'s estimate (a
        :class:`~quadmpc.estimation.DisturbanceEstimator`), or on the controller's own
        observer when ``estimator`` is None (no estimator, or one that estimates none)."""


@runtime_checkable
class CompiledController(Controller, Protocol):
    """A :class:`Controller` with a compiled twin of its whole step: what the simulator
    asks before flying a flight as one compiled call (it flies the Python loop when the
    answer is None, or when a controller lacks these hooks)."""

    def flight_kernel_arguments(self) -> tuple | None:
        """``(kernel, lookahead, arguments)``: the name of the compiled flight in
        :data:`quadmpc.simulation._flight_kernel.KERNELS` (``"cascade"``, ``"se3"``,
        ``"lqr"``), how many reference samples it reads past the flight's end (the MPC's
        horizon), and the controller's arrays in that kernel's order (advanced in place);
        None when this instance has no compiled twin (another solver, a subclass)."""

    def after_compiled_flight(self, samples: int, u_prev: np.ndarray, fallbacks: int) -> None:
        """Take up the state the compiled flight left after ``samples`` samples: the last
        inner input ``u_prev`` and the number of QP fallbacks (as :meth:`step` would
        have left them)."""
