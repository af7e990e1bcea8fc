"""Physical wind: mean wind + Dryden turbulence + 1-cosine gust, felt through drag.

Turbulence follows MIL-F-8785C / MIL-HDBK-1797, low-altitude form (h < 1000 ft):
L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2 (ft), sigma_w = 0.1 W20,
sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4, W20 the wind speed at
20 ft (light 15 kt, moderate 30 kt, severe 45 kt). The Dryden filters are
discretized exactly (the sampled process has the Dryden autocorrelation at
every lag) and started in their stationary distribution. Components u, v, w
are along the mean-wind heading, across it, and up. The frozen field is
convected past the vehicle at ``max(|mean wind|, min_convection_speed)``.

The plant feels the air through drag on each body axis,
``F_i = k_i |a_i| a_i`` with ``a`` the air velocity relative to the body and
``k_i = 0.5 rho C_D,i A_i`` (:class:`WindSettings` documents the coefficients).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, solve_continuous_lyapunov

from .._numba.jit import jit
from ..validation import ConfigError, bounded, one_of, validate

FT = 0.3048  # m
KNOT = 0.514444  # m/s
W20_PRESETS = {"none": 0.0, "light": 15 * KNOT, "moderate": 30 * KNOT, "severe": 45 * KNOT}
"""Wind speed at 20 ft (m/s) for the MIL-HDBK-1797 intensity levels."""


@dataclass(frozen=True)
class WindSettings:
    """Wind acting on the plant (the controllers never see it).

    Attributes
    ----------
    enabled : bool
        Off: no wind and no drag (the paper's plant).
    mean_speed : float
        Mean horizontal wind (m/s), blowing towards ``mean_heading_deg``.
    mean_heading_deg : float
        Direction the mean wind blows to, from +x towards +y (deg).
    turbulence : str
        ``none``, ``light``, ``moderate`` or ``severe`` (sets W20).
    w20 : float or None
        Wind speed at 20 ft (m/s), overriding ``turbulence``.
    altitude : float
        Height (m) for the turbulence scales (clamped to >= 10 ft).
    min_convection_speed : float
        Lowest speed (m/s) the frozen field passes the vehicle at.
    gust_amplitude : float
        1-cosine gust peak (m/s); 0 disables it.
    gust_start : float
        Gust start time (s).
    gust_duration : float
        Gust duration (s), or ``gust_length`` (m) / convection speed if that is set.
    gust_length : float or None
        Gust length (m).
    gust_direction : tuple of float
        Earth-frame direction of the gust velocity (normalised).
    drag_area : tuple of float
        C_D A per body axis (m^2). Defaults are estimates for a Hummingbird-size
        airframe: C_D 1.0 on a 0.03 m^2 side area (x, y), 1.2 on 0.1 m^2 of
        rotor disc and frame seen from above (z).
    air_density : float
        rho (kg/m^3).
    sample_time : float
        Period of the wind series (s), held between samples.
    """

    enabled: bool = False
    mean_speed: float = bounded(0.0, ge=0.0, le=100.0)
    mean_heading_deg: float = bounded(0.0, ge=-360.0, le=360.0)
    turbulence: str = "none"
    w20: float | None = bounded(None, ge=0.0, le=100.0)
    altitude: float = bounded(5.0, gt=0.0, le=1e4)
    min_convection_speed: float = bounded(1.0, gt=0.0, le=100.0)
    gust_amplitude: float = bounded(0.0, ge=0.0, le=100.0)
    gust_start: float = bounded(10.0, ge=0.0, le=1e6)
    gust_duration: float = bounded(2.0, gt=0.0, le=1e4)
    gust_length: float | None = bounded(None, gt=0.0, le=1e6)
    gust_direction: tuple[float, float, float] = bounded((1.0, 0.0, 0.0), ge=-1e3, le=1e3)
    drag_area: tuple[float, float, float] = bounded((0.03, 0.03, 0.12), ge=0.0, le=100.0)
    air_density: float = bounded(1.225, ge=0.0, le=10.0)
    sample_time: float = bounded(0.02, ge=1e-3, le=10.0)

    def __post_init__(self) -> None:
        one_of(self.turbulence, W20_PRESETS, "wind.turbulence")
        validate(self, "wind")
        if self.gust_amplitude > 0 and math.hypot(*self.gust_direction) == 0:
            raise ConfigError("wind.gust_direction: must not be zero")

    @property
    def wind_speed_20ft(self) -> float:
        """W20 (m/s) from ``w20`` or the ``turbulence`` level."""
        return W20_PRESETS[self.turbulence] if self.w20 is None else self.w20

    @property
    def convection_speed(self) -> float:
        """Speed (m/s) of the frozen turbulence field past the vehicle."""
        return max(self.mean_speed, self.min_convection_speed)

    @property
    def drag_gains(self) -> np.ndarray:
        """k_i = 0.5 rho C_D A per body axis (kg/m); zero when wind is off."""
        if not self.enabled:
            return np.zeros(3)
        return 0.5 * self.air_density * np.array(self.drag_area, float)


@dataclass(frozen=True)
class DrydenScales:
    """Turbulence intensities (m/s) and length scales (m) of the u, v, w components."""

    sigma: tuple[float, float, float]
    length: tuple[float, float, float]


def dryden_low_altitude(altitude: float, w20: float) -> DrydenScales:
    """MIL-F-8785C low-altitude scales at ``altitude`` (m) for W20 ``w20`` (m/s)."""
    h = max(altitude / FT, 10.0)  # ft; the form is not defined at the ground
    if h >= 1000.0:
        raise ConfigError(f"wind.altitude: {altitude} m is above the low-altitude form (305 m)")
    base = 0.177 + 0.000823 * h
    l_uv = h / base**1.2 * FT
    sigma_w = 0.1 * w20
    sigma_uv = sigma_w / base**0.4
    return DrydenScales((sigma_uv, sigma_uv, sigma_w), (l_uv, l_uv, h * FT))


def dryden_autocorrelation(tau: np.ndarray, sigma: float, length: float, speed: float,
                           longitudinal: bool) -> np.ndarray:
    """Dryden R(tau): sigma^2 e^(-V tau / L) (u), sigma^2 (1 - V tau / 2L) e^(-V tau / L) (v, w)."""
    x = speed * np.abs(tau) / length
    shape = np.exp(-x) if longitudinal else (1.0 - 0.5 * x) * np.exp(-x)
    return sigma**2 * shape


def _transverse_model(sigma: float, time_constant: float, dt: float):
    """Exact discrete model (Phi, chol(Qd), C, chol(P)) of the v/w Dryden filter."""
    T = time_constant
    A = np.array([[0.0, 1.0], [-1.0 / T**2, -2.0 / T]])
    Bn = np.array([[0.0], [1.0]])
    C = np.array([1.0 / T**2, math.sqrt(3.0) / T])  # H ~ (1 + sqrt(3) T s) / (1 + T s)^2
    P = solve_continuous_lyapunov(A, -Bn @ Bn.T)  # stationary covariance, unit noise
    C = C * sigma / math.sqrt(C @ P @ C)          # scale the output variance to sigma^2
    n = 2  # Van Loan: process-noise covariance of the sampled system
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:], M[n:, n:] = -A, Bn @ Bn.T, A.T
    E = expm(M * dt)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    return Phi, np.linalg.cholesky(0.5 * (Qd + Qd.T)), C, np.linalg.cholesky(P)


@jit
def _run_transverse(Phi, Lq, C, x0, noise):
    out = np.empty(noise.shape[0])
    x = x0.copy()
    for k in range(noise.shape[0]):
        out[k] = C[0] * x[0] + C[1] * x[1]
        w0 = Lq[0, 0] * noise[k, 0]
        w1 = Lq[1, 0] * noise[k, 0] + Lq[1, 1] * noise[k, 1]
        x0n = Phi[0, 0] * x[0] + Phi[0, 1] * x[1] + w0
        x[1] = Phi[1, 0] * x[0] + Phi[1, 1] * x[1] + w1
        x[0] = x0n
    return out


@jit
def _run_longitudinal(a, sigma, first, noise):
    out = np.empty(noise.shape[0])
    x = first
    scale = sigma * math.sqrt(1.0 - a * a)
    for k in range(noise.shape[0]):
        out[k] = x
        x = a * x + scale * noise[k]
    return out


def dryden_series(scales: DrydenScales, speed: float, dt: float, n: int,
                  rng: np.random.Generator) -> np.ndarray:
    """``n`` samples (n, 3) of u, v, w turbulence (m/s) every ``dt`` s, stationary from k = 0."""
    out = np.zeros((n, 3))
    sigma_u, length_u = scales.sigma[0], scales.length[0]
    if sigma_u > 0:
        a = math.exp(-speed * dt / length_u)
        out[:, 0] = _run_longitudinal(a, sigma_u, sigma_u * rng.standard_normal(),
                                      rng.standard_normal(n))
    for axis in (1, 2):
        sigma, length = scales.sigma[axis], scales.length[axis]
        if sigma > 0:
            Phi, Lq, C, Lp = _transverse_model(sigma, length / speed, dt)
            x0 = Lp @ rng.standard_normal(2)
            out[:, axis] = _run_transverse(Phi, Lq, C, x0, rng.standard_normal((n, 2)))
    return out


def gust_velocity(settings: WindSettings, t: np.ndarray) -> np.ndarray:
    """1-cosine gust (n, 3) m/s: 0 before the start, peak at mid-duration, 0 after the end."""
    t = np.atleast_1d(np.asarray(t, float))
    duration = (settings.gust_length / settings.convection_speed
                if settings.gust_length is not None else settings.gust_duration)
    phase = (t - settings.gust_start) / duration
    inside = (phase >= 0.0) & (phase <= 1.0)
    pulse = 0.5 * settings.gust_amplitude * (1 - np.cos(2 * np.pi * phase))
    magnitude = np.where(inside, pulse, 0.0)
    direction = np.array(settings.gust_direction, float)
    direction = direction / (np.linalg.norm(direction) or 1.0)
    return magnitude[:, None] * direction[None, :]


class WindField:
    """The wind of one flight, earth frame (m/s), sampled every ``sample_time``."""

    def __init__(self, settings: WindSettings, duration: float, seed: int):
        self.settings = settings
        n = int(math.ceil(duration / settings.sample_time)) + 2
        self.times = np.arange(n) * settings.sample_time
        self.velocity = np.zeros((n, 3))
        if not settings.enabled:
            return
        heading = math.radians(settings.mean_heading_deg)
        along = np.array([math.cos(heading), math.sin(heading), 0.0])
        across = np.array([-math.sin(heading), math.cos(heading), 0.0])
        self.velocity += settings.mean_speed * along
        w20 = settings.wind_speed_20ft
        if w20 > 0:
            rng = np.random.default_rng([seed, 1])  # its own stream, apart from eq 15-16 noise
            scales = dryden_low_altitude(settings.altitude, w20)
            turb = dryden_series(scales, settings.convection_speed, settings.sample_time, n, rng)
            self.velocity += turb[:, :1] * along + turb[:, 1:2] * across
            self.velocity[:, 2] += turb[:, 2]
        if settings.gust_amplitude > 0:
            self.velocity += gust_velocity(settings, self.times)

    def held(self, t: float, h: float, n: int) -> np.ndarray:
        """The wind (n, 3) held over ``n`` steps of ``h`` s from ``t`` (:func:`held_wind`)."""
        out = np.empty((n, 3))
        held_wind(self.velocity, self.settings.sample_time, t, h, out)
        return out


@jit
def held_wind(velocity, sample_time, t, h, out):
    """``out[j]`` = the wind (m/s, earth) at ``t + j h``, held from the last sample of
    ``velocity`` (one every ``sample_time`` s) at or before it; for the plant's RK4 steps."""
    last = velocity.shape[0] - 1
    for j in range(out.shape[0]):
        k = min(max(int(math.floor((t + j * h) / sample_time + 1e-9)), 0), last)
        for i in range(3):
            out[j, i] = velocity[k, i]
