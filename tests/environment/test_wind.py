"""Wind: Dryden statistics (sigma, autocorrelation, PSD), exact gust shape, drag."""

import math

import numpy as np
import pytest
from scipy.signal import welch

from quadmpc.model.params import ConfigError
from quadmpc.model.dynamics import state_derivative
from quadmpc.model.state import state_at_rest
from quadmpc.environment.wind import (FT, W20_PRESETS, DrydenScales, WindField, WindSettings,
                                      dryden_autocorrelation, dryden_low_altitude, dryden_series,
                                      gust_velocity)

SCALES = DrydenScales(sigma=(1.5, 1.5, 0.8), length=(40.0, 40.0, 6.0))
SPEED, DT, N = 5.0, 0.05, 1_000_000  # 50 000 s: ~6000 correlation times of u


@pytest.fixture(scope="module")
def series():
    rng = np.random.default_rng(2024)
    return dryden_series(SCALES, SPEED, DT, N, rng)


def test_low_altitude_scales_follow_mil_f_8785c():
    h_ft = 50.0
    s = dryden_low_altitude(h_ft * FT, W20_PRESETS["moderate"])
    base = 0.177 + 0.000823 * h_ft
    assert s.length[2] == pytest.approx(h_ft * FT)
    assert s.length[0] == pytest.approx(h_ft / base**1.2 * FT)
    assert s.sigma[2] == pytest.approx(0.1 * 30 * 0.514444)
    assert s.sigma[0] == pytest.approx(s.sigma[2] / base**0.4)
    with pytest.raises(ConfigError, match="wind.altitude"):
        dryden_low_altitude(400.0, 5.0)


def test_dryden_standard_deviation_within_5_percent(series):
    for axis in range(3):
        assert np.std(series[:, axis]) == pytest.approx(SCALES.sigma[axis], rel=0.05)
        assert abs(np.mean(series[:, axis])) < 0.05 * SCALES.sigma[axis]


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_dryden_autocorrelation_follows_the_dryden_form(series, axis):
    x = series[:, axis]
    sigma, length = SCALES.sigma[axis], SCALES.length[axis]
    for lag_time in np.array([0.25, 0.5, 1.0, 2.0]) * length / SPEED:
        lag = int(round(lag_time / DT))
        measured = np.mean(x[:-lag] * x[lag:])
        expected = dryden_autocorrelation(lag * DT, sigma, length, SPEED, axis == 0)
        assert measured == pytest.approx(expected, abs=0.05 * sigma**2)


@pytest.mark.parametrize("axis", [0, 2])
def test_dryden_psd_follows_the_dryden_form(series, axis):
    # one-sided PSD in Hz: Phi(omega) of MIL-F-8785C times 2 pi
    sigma, length = SCALES.sigma[axis], SCALES.length[axis]
    freq, psd = welch(series[:, axis], fs=1 / DT, nperseg=2**14)
    w = 2 * np.pi * freq
    x = length * w / SPEED
    if axis == 0:
        model = sigma**2 * 2 * length / (np.pi * SPEED) / (1 + x**2)
    else:
        model = sigma**2 * length / (np.pi * SPEED) * (1 + 3 * x**2) / (1 + x**2) ** 2
    model = model * 2 * np.pi
    corner = SPEED / (2 * np.pi * length)
    band = (freq > 0.1 * corner) & (freq < 5 * corner) & (freq < 0.2 / DT)
    ratio = psd[band] / model[band]
    assert np.median(np.abs(ratio - 1)) < 0.1  # within 10 % across the band
    assert np.all(np.abs(ratio - 1) < 0.35)


def test_gust_shape_start_peak_end():
    s = WindSettings(enabled=True, gust_amplitude=4.0, gust_start=10.0, gust_duration=2.0,
                     gust_direction=(0.0, 3.0, 4.0))
    t = np.array([9.999, 10.0, 10.5, 11.0, 11.5, 12.0, 12.001])
    v = gust_velocity(s, t)
    speed = np.linalg.norm(v, axis=1)
    assert speed[0] == 0.0 and speed[-1] == 0.0
    assert speed[1] == pytest.approx(0.0, abs=1e-15) and speed[5] == pytest.approx(0.0, abs=1e-12)
    assert speed[3] == pytest.approx(4.0, abs=1e-12)  # peak at mid-duration
    assert speed[2] == pytest.approx(2.0, abs=1e-12) and speed[4] == pytest.approx(2.0, abs=1e-12)
    assert np.allclose(v[3], [0.0, 2.4, 3.2])
    by_length = WindSettings(enabled=True, mean_speed=5.0, gust_amplitude=1.0, gust_start=0.0,
                             gust_length=20.0)
    assert np.linalg.norm(gust_velocity(by_length, [2.0])) == pytest.approx(1.0)  # 4 s gust


def test_wind_field_is_seeded_and_off_means_zero():
    s = WindSettings(enabled=True, mean_speed=2.0, turbulence="light")
    a, b, c = WindField(s, 20.0, 1), WindField(s, 20.0, 1), WindField(s, 20.0, 2)
    assert np.array_equal(a.velocity, b.velocity) and not np.array_equal(a.velocity, c.velocity)
    calm = WindField(WindSettings(enabled=True, mean_speed=2.0, mean_heading_deg=90.0), 20.0, 1)
    assert np.allclose(calm.velocity, [0.0, 2.0, 0.0], atol=1e-15)  # mean wind, no turbulence
    assert np.std(a.velocity[:, 2]) > 0.05  # turbulence on top of it
    assert not WindField(WindSettings(), 20.0, 1).velocity.any()
    assert not WindSettings().drag_gains.any()


def test_drag_pushes_along_the_relative_air(params):
    s = WindSettings(enabled=True)
    k = s.drag_gains
    state = state_at_rest([0, 0, 5], yaw=math.pi / 2)
    hover = [params.weight, 0, 0, 0]
    d = state_derivative(params, state, hover, 0.0, np.zeros(3), np.zeros(6),
                         wind=np.array([3.0, 0.0, 0.0]), drag=k)
    # +x earth wind is -y body at 90 degrees of yaw: force k_y * 9 N along -y body
    assert d[1] == pytest.approx(-k[1] * 9.0 / params.mass, rel=1e-12)
    assert d[0] == pytest.approx(0.0, abs=1e-12)
    assert k[0] == pytest.approx(0.5 * 1.225 * 0.03)


def test_bad_wind_settings_are_named():
    with pytest.raises(ConfigError, match="wind.turbulence"):
        WindSettings(turbulence="hurricane")
    with pytest.raises(ConfigError, match="wind.gust_duration"):
        WindSettings(gust_duration=0.0)


def test_the_plant_holds_each_wind_sample_until_the_next():
    """At a sample instant the plant sees that sample, until just before the next one; past
    the series' end the last sample holds."""
    field = WindField(WindSettings(enabled=True, mean_speed=3.0, turbulence="moderate"), 2.0, 1)
    dt = field.settings.sample_time
    k = 7
    held = field.held(k * dt, dt / 4, 4)
    assert np.array_equal(held, np.repeat(field.velocity[k:k + 1], 4, axis=0))
    assert np.array_equal(field.held(k * dt - dt / 4, dt / 4, 2), field.velocity[[k - 1, k]])
    assert np.array_equal(field.held(1e3, 0.1, 3), np.repeat(field.velocity[-1:], 3, axis=0))
    assert not np.array_equal(field.velocity[k - 1], field.velocity[k])  # it does vary
