"""A tiny controller from outside the package: a cascaded PD that holds the reference's
position, what a user adding a controller writes (one module and one registry entry;
tests/test_adding_a_controller.py registers it, docs/architecture.md "Adding a block")."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadmpc.controllers.interface import ControlCommand
from quadmpc.model.dynamics import earth_velocity
from quadmpc.validation import bounded, validate


@dataclass(frozen=True)
class HoverPdSettings:
    """``[hover_pd]``: the PD's rate and gains.

    Attributes
    ----------
    sample_time : float
        s.
    position_frequency, attitude_frequency : float
        Natural frequencies (rad/s) of the position and attitude loops, damping 0.9.
    """

    sample_time: float = bounded(0.02, gt=0.0, le=0.1)
    position_frequency: float = bounded(1.0, gt=0.0, le=5.0)
    attitude_frequency: float = bounded(8.0, gt=0.0, le=30.0)

    def __post_init__(self) -> None:
        validate(self, "hover_pd")


class HoverPd:
    """Position PD -> tilt references -> attitude PD: U1..U4 with the nominal parameters."""

    name = "hover-pd"

    def __init__(self, params, settings: HoverPdSettings = HoverPdSettings()):
        self.params, self.settings = params, settings
        self.sample_time = settings.sample_time

    def reset(self, state, rotor_speeds) -> None:
        pass

    def step(self, t, state, rotor_speeds, trajectory) -> ControlCommand:
        p, ref = self.params, trajectory.sample(t)
        wp, wa = self.settings.position_frequency, self.settings.attitude_frequency
        accel = (wp * wp * (ref.position - state[6:9])
                 + 1.8 * wp * (ref.velocity - earth_velocity(state)))
        phi, theta, psi = state[9:12]
        thrust = p.mass * (p.gravity + accel[2]) / max(math.cos(phi) * math.cos(theta), 0.5)
        roll_ref = (accel[0] * math.sin(psi) - accel[1] * math.cos(psi)) / p.gravity
        pitch_ref = (accel[0] * math.cos(psi) + accel[1] * math.sin(psi)) / p.gravity
        tilt = np.clip([roll_ref, pitch_ref], -0.3, 0.3)
        yaw_error = math.remainder(ref.yaw - psi, 2.0 * math.pi)
        moments = np.array([p.ixx, p.iyy, p.izz]) * (
            wa * wa * np.array([tilt[0] - phi, tilt[1] - theta, yaw_error])
            - 1.8 * wa * state[3:6])
        return ControlCommand(inputs=np.array([thrust, *moments]),
                              attitude_ref=np.array([tilt[0], tilt[1], ref.yaw]))
