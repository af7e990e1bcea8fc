"""The plant side of one controller sample as one compiled call, for quadmpc's own plant.

Per sample, downstream of the controller: the flight computer's mixer turns the
commanded inputs into rotor speeds (eq 14 inverted, nominal parameters), the eq 15-16
disturbance is drawn, the wind looked up, the motors saturate, the rotors give their
inputs (eq 13-14 with the plant's parameters and rotor efficiency) and RK4 flies the
sub-steps. :class:`quadmpc.simulation.flight.PlantSide` runs those blocks one by one for any
plant; for quadmpc's own plant it calls :func:`advance_plant_side` instead: the same
formulas and the same disturbance and RK4 kernels, without the Python between them. The
paper's plant flies :func:`~quadmpc.plants.rigid_body.fly_held`; with motors or rotor
aerodynamics on, :func:`~quadmpc.plants.rigid_body.fly_extended` integrates the motors from
the rotor speeds spinning at the sample's start (the motors' state, which the caller carries
from sample to sample). With sensors (the paper's plant only), the RK4 steps fall on the IMU
instants and the path feeds them (``tests/test_twins.py`` checks that both paths
fly the same numbers).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._numba.jit import jit
from ..environment.paper_disturbance import draw_disturbance
from .interface import Airframe
from .rigid_body import air_wrench, fly_extended, fly_held
from ..environment.wind import held_wind


@jit(inline=True)
def commanded_speeds(minv, inputs, out):
    """Rotor speeds (rad/s) giving ``inputs`` exactly (``mixer.rotor_speeds_from_inputs``):
    ``M^-1 U``, a negative square returned as ``-sqrt(|.|)`` so it shows as out of range."""
    for i in range(4):
        w = 0.0
        for k in range(4):
            w += minv[i, k] * inputs[k]
        out[i] = math.copysign(math.sqrt(abs(w)), w)


class PlantSideArrays(NamedTuple):
    """What :func:`advance_plant_side` flies with over a whole flight."""

    minv: np.ndarray
    """The nominal inverse mixer (4, 4): the flight computer's."""
    airframe: Airframe
    """The plant's arrays (:meth:`quadmpc.plants.CompiledPlant.compiled_arrays`)."""
    wind_velocity: np.ndarray
    """The flight's wind series (m/s, earth)."""
    wind_dt: float
    """Its sample time (s)."""
    wind_on: bool
    disturbance_on: bool
    """Whether the eq 15-16 disturbance is drawn."""


class PlantWork(NamedTuple):
    """The work arrays of :func:`advance_plant_side` (:func:`fused_arrays`)."""

    wind: np.ndarray
    """(n, 3): the wind held over each RK4 step."""
    path: np.ndarray
    """(n + 1, 12): the states after each step."""
    out: np.ndarray
    """(21,): commanded speeds (4), spinning speeds (4), inputs given (4), wind now (3), the
    air's force (3, N, earth) and moment (3, N m, body) on the body now
    (:func:`~quadmpc.plants.rigid_body.air_wrench`)."""


@jit(inline=True)
def advance_plant_side(t, inputs, side, disturbance, draw, state, spinning, h, n, work):
    """One controller sample of the plant side, in place.

    Parameters
    ----------
    t : float
        The sample's start (s); ``n`` RK4 steps of ``h`` s follow.
    inputs : ndarray (4,)
        Commanded U1 (N), U2..U4 (N m).
    side : PlantSideArrays
        The nominal inverse mixer, the plant (which flies through
        :func:`quadmpc.plants.rigid_body.fly_held` or ``fly_extended``, as
        :class:`RigidBodyPlant` does) and the wind series.
    disturbance : DisturbanceArrays
        The :class:`~quadmpc.environment.paper_disturbance.PaperDisturbance` arrays,
        advanced in place when ``draw`` (a new draw may fall in this sample).
    state : ndarray (12,)
        The plant's state at the sample's start.
    spinning : ndarray (4,)
        The rotor speeds (rad/s) at the sample's start: where the motors start from (read
        only by the extended plant; may be ``work.out[4:8]``, read before it is written).
    work : PlantWork (or a tuple of its three arrays)
        Receives the wind held over each step, the states after each step and ``out``
        (21,) (:class:`PlantWork`).
    """
    minv, airframe, wind_velocity, wind_dt, wind_on, _ = side
    unit_noise, clock, sum_squares, sigma_fixed, snr_db, period, force_earth, moment_body, \
        wrench = disturbance
    wind, path, out = work
    motors, drag = airframe.motors, airframe.drag
    commanded_speeds(minv, inputs, out[0:4])
    if draw:
        draw_disturbance(t, inputs, unit_noise, clock, sum_squares, sigma_fixed, snr_db, period,
                         moment_body, wrench)
    if wind_on:
        held_wind(wind_velocity, wind_dt, t, h, wind)
    else:
        wind[:] = 0.0
    for i in range(3):
        out[12 + i] = wind[0, i]
    if motors.extended:  # motors or rotor aerodynamics: the plant's extended RK4
        fly_extended(airframe, state, spinning, force_earth, wrench, h, n, wind, path, out)
    else:
        if wind_on:  # the paper's plant feels the air through the body drag alone
            air_wrench(state, spinning, wind[0], drag, motors.geometry, motors.aero, False,
                       out[15:21])
        else:  # and without wind not at all: nothing to evaluate
            for i in range(15, 21):
                out[i] = 0.0
        fly_held(out[0:4], airframe, state, force_earth, wrench, h, n, wind, out[4:12], path)


def fused_arrays(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The work arrays of :func:`advance_plant_side` for ``n`` RK4 steps: wind, path, out."""
    return np.zeros((n, 3)), np.empty((n + 1, 12)), np.empty(21)
