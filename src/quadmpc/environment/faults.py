"""Faults and model uncertainty: the plant differs from what the controllers assume.

The controllers are always built from the scenario's nominal parameters; the
plant flies with them perturbed by :class:`FaultSettings`, its rotors may lose
efficiency, the controllers may see a noisy state, and their commands may
arrive late. The delay is a physical time (s), the same for every controller and
not rounded: the command computed at t reaches the rotors at t + delay. The delay
line holds :func:`delay_steps` commands (the delay rounded up to whole controller
samples), and when the delay is not a whole number of samples each sample is flown in
two parts, split at the instant the next command arrives (:func:`delay_split`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..model.params import QuadrotorParams
from ..validation import ConfigError, bounded, validate


@dataclass(frozen=True)
class FaultSettings:
    """Plant-side faults.

    Attributes
    ----------
    mass_error_pct, inertia_error_pct, thrust_factor_error_pct : float
        The plant's mass, inertias (all three) and thrust factor differ from
        the controllers' model by this percentage (+20 = 20 % larger).
    rotor_efficiency : tuple of float
        Thrust and torque of each rotor are scaled by this (1 = healthy).
    state_noise : tuple of float
        Standard deviations of white noise on the state the controllers receive:
        position (m), body velocity (m/s), Euler angles (rad), body rates (rad/s).
    control_delay : float
        Commands reach the rotors this late (s): the command computed at t acts
        from t + control_delay, at the plant's resolution (:func:`delay_split`).
    """

    mass_error_pct: float = bounded(0.0, gt=-100.0, le=1000.0)
    inertia_error_pct: float = bounded(0.0, gt=-100.0, le=1000.0)
    thrust_factor_error_pct: float = bounded(0.0, gt=-100.0, le=1000.0)
    rotor_efficiency: tuple[float, float, float, float] = bounded((1.0, 1.0, 1.0, 1.0),
                                                                  gt=0.0, le=1.5)
    state_noise: tuple[float, float, float, float] = bounded((0.0, 0.0, 0.0, 0.0),
                                                             ge=0.0, le=100.0)
    control_delay: float = bounded(0.0, ge=0.0, le=10.0)

    def __post_init__(self) -> None:
        validate(self, "faults")

    @property
    def efficiency(self) -> np.ndarray | None:
        """Per-rotor efficiency array, or None when every rotor is healthy."""
        eff = np.array(self.rotor_efficiency, float)
        return None if np.all(eff == 1.0) else eff

    def noise_sigma(self) -> np.ndarray | None:
        """Per-state noise standard deviations (12,), or None without noise."""
        pos, vel, ang, rate = self.state_noise
        if not any(self.state_noise):
            return None
        return np.array([vel] * 3 + [rate] * 3 + [pos] * 3 + [ang] * 3)


def delay_steps(delay: float, sample_time: float) -> int:
    """Whole controller samples (of ``sample_time`` s) covering ``delay`` s, rounded up."""
    return int(math.ceil(delay / sample_time - 1e-9)) if delay > 0 else 0


def delay_split(delay: float, sample_time: float) -> float | None:
    """When, within each controller sample, the next delayed command reaches the rotors.

    With ``L = delay_steps(delay, sample_time)`` commands in the delay line, sample k
    (from k Ts) is flown with the command of sample k - L until
    ``k Ts + delay - (L - 1) Ts``, and with the command of sample k - L + 1 after it.

    Returns
    -------
    float or None
        That instant from the sample's start (s, in (0, Ts)); None when the delay is a
        whole number of samples (zero included): the sample flies one command throughout.
    """
    lines = delay_steps(delay, sample_time)
    first = delay - (lines - 1) * sample_time
    if lines == 0 or abs(first - sample_time) <= 1e-9 * sample_time:
        return None
    return first


def plant_params(nominal: QuadrotorParams, faults: FaultSettings) -> QuadrotorParams:
    """The plant's true parameters: ``nominal`` perturbed by ``faults``."""
    scale = lambda pct: 1.0 + pct / 100.0  # noqa: E731
    try:
        return replace(nominal, mass=nominal.mass * scale(faults.mass_error_pct),
                       ixx=nominal.ixx * scale(faults.inertia_error_pct),
                       iyy=nominal.iyy * scale(faults.inertia_error_pct),
                       izz=nominal.izz * scale(faults.inertia_error_pct),
                       thrust_factor=nominal.thrust_factor * scale(faults.thrust_factor_error_pct))
    except ConfigError as exc:
        raise ConfigError(f"faults: the perturbed plant is refused: {exc}") from None


