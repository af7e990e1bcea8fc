"""The interface every controller offers the simulator.

The simulator calls :meth:`Controller.step` once per controller sample with the
measured state, the rotor speeds now spinning and the trajectory (the path is
known ahead, so a predictive controller may look along it). The controller
returns the inputs U1..U4; the simulator mixes them into rotor speeds,
saturates those at the motor limits and flies the plant. See
``docs/controllers.md`` for a complete user-defined controller.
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
