"""The paper's external disturbances, eq 15-16 (SPEC section 6).

``d_i = d_ic + d_is``: a constant part (a static-wind force in the earth frame
and a body moment) plus white Gaussian noise on each commanded channel U1..U4
at a given signal-to-noise ratio. The signal power is the running mean square
of that channel's commanded values so far (causal form of MATLAB's
``awgn(., snr, 'measured')``). One sample every ``period`` (the paper's inner
sample, 0.1 s), held over it, whatever the controller's own sample time, so
that every controller meets the same random sequence at the same instants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._numba.jit import jit
from ..validation import bounded, validate


@dataclass(frozen=True)
class DisturbanceSettings:
    """Settings of the paper's disturbance model.

    Attributes
    ----------
    enabled : bool
        Off gives exactly zero disturbance.
    force_earth : tuple of float
        Constant force d_1c in the earth frame (N).
    moment_body : tuple of float
        Constant moment d_2c in the body frame (N m).
    snr_db : float
        Signal-to-noise ratio of the stochastic part (dB).
    noise_sigma : tuple of float or None
        If set, fixed noise standard deviations on U1..U4 (N, N m) instead of
        the SNR rule, so the noise does not depend on the controller's signal.
    period : float
        Time between noise draws (s); each draw is held over its period.
    """

    enabled: bool = False
    force_earth: tuple[float, float, float] = bounded((0.1, 0.1, 0.0), ge=-1e3, le=1e3)
    moment_body: tuple[float, float, float] = bounded((1e-3, 1e-3, 5e-4), ge=-1e2, le=1e2)
    snr_db: float = bounded(30.0, ge=-60.0, le=300.0)
    noise_sigma: tuple[float, float, float, float] | None = bounded(None, ge=0.0, le=1e3)
    period: float = bounded(0.1, ge=1e-3, le=100.0)

    def __post_init__(self) -> None:
        validate(self, "disturbance")


@dataclass(frozen=True)
class DisturbanceSample:
    """Disturbance over one inner step: earth-frame force (3,) and body wrench (6,)."""

    force_earth: np.ndarray
    wrench_body: np.ndarray


@jit(inline=True)
def noise_sigma_from_snr(signal_power: float, snr_db: float) -> float:
    """Standard deviation giving ``snr_db`` against ``signal_power`` (one channel)."""
    return math.sqrt(signal_power / 10.0 ** (snr_db / 10.0))


@jit(inline=True)
def draw_disturbance(t, commanded, unit_noise, clock, sum_squares, sigma_fixed, snr_db,
                     period, moment_body, wrench):
    """The eq 15-16 wrench at ``t`` (s), in place (compiled; :class:`PaperDisturbance`).

    ``clock`` = [index of the current draw, draws so far]; a new draw is made when ``t``
    enters a new period, the signal power of the SNR rule (``sum_squares`` / draws)
    updated with the ``commanded`` inputs at those instants; ``sigma_fixed[0] < 0``
    selects the SNR rule. ``wrench`` (6,) = [0, 0, noise on U1, moment + noise on U2..U4].
    """
    k = int(math.floor(t / period + 1e-9))
    if k == clock[0]:
        return
    clock[0] = k
    clock[1] += 1.0
    for i in range(4):
        sum_squares[i] += commanded[i] * commanded[i]
        if sigma_fixed[0] < 0.0:
            sigma = noise_sigma_from_snr(sum_squares[i] / clock[1], snr_db)
        else:
            sigma = sigma_fixed[i]
        noise = sigma * unit_noise[k, i]
        if i == 0:
            wrench[2] = noise
        else:
            wrench[2 + i] = moment_body[i - 1] + noise


class DisturbanceArrays(NamedTuple):
    """A :class:`PaperDisturbance`'s running state as the compiled plant side advances it
    (:func:`draw_disturbance`'s arrays and settings)."""

    unit_noise: np.ndarray
    clock: np.ndarray
    sum_squares: np.ndarray
    sigma_fixed: np.ndarray
    snr_db: float
    period: float
    force_earth: np.ndarray
    """The constant force (3,) (N, earth), zeros when the disturbance is off."""
    moment_body: np.ndarray
    wrench: np.ndarray
    """The current draw (6,), advanced in place."""


class PaperDisturbance:
    """Seeded generator of the eq 15-16 disturbance on a fixed ``period`` clock.

    The standard-normal draws are made up front from ``seed``, so every
    controller flown with the same seed meets the same random sequence. The
    running state (draw index and count, sum of squares, current wrench) lives in
    arrays so that the compiled plant-side sample (:mod:`quadmpc.plants._rigid_body_kernel`)
    advances the same generator.
    """

    def __init__(self, settings: DisturbanceSettings, duration: float, seed: int):
        self.settings = settings
        n_draws = int(math.ceil(duration / settings.period - 1e-9)) + 1
        self.unit_noise = np.random.default_rng(seed).standard_normal((n_draws, 4))
        self.sum_squares = np.zeros(4)
        self.clock = np.array([-1.0, 0.0])
        self.force_earth = np.array(settings.force_earth, float) if settings.enabled \
            else np.zeros(3)
        self.moment_body = np.array(settings.moment_body, float)
        self.sigma_fixed = (np.full(4, -1.0) if settings.noise_sigma is None
                            else np.array(settings.noise_sigma, float))
        self.wrench = np.zeros(6)

    def kernel_arrays(self) -> DisturbanceArrays:
        """This generator's arrays (shared, not copied) for the compiled plant side."""
        return DisturbanceArrays(self.unit_noise, self.clock, self.sum_squares, self.sigma_fixed,
                                 self.settings.snr_db, self.settings.period, self.force_earth,
                                 self.moment_body, self.wrench)

    def sample(self, t: float, commanded: np.ndarray) -> DisturbanceSample:
        """Disturbance at ``t`` (s) given the inputs just commanded (U1..U4).

        A new draw is made when ``t`` enters a new period; the signal power of
        the SNR rule is updated with the inputs commanded at those instants.
        """
        if self.settings.enabled:
            draw_disturbance(t, np.asarray(commanded, float), self.unit_noise, self.clock,
                             self.sum_squares, self.sigma_fixed, self.settings.snr_db,
                             self.settings.period, self.moment_body, self.wrench)
        return DisturbanceSample(self.force_earth, self.wrench.copy())
