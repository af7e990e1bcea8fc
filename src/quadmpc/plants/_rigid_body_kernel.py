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

import numpy as np

from .._numba.jit import jit
from ..environment.paper_disturbance import draw_disturbance
from ..model.mixer import SPIN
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


@jit(inline=True)
def advance_plant_side(t, inputs, minv, mix, rotor_limits, c, motors, state, spinning, h, n,
                       drag, wind_velocity, wind_dt, wind_on, dist_on, unit_noise, clock,
                       sum_squares, sigma_fixed, snr_db, period, force_earth, moment_body,
                       wrench, wind, path, out):
    """One controller sample of the plant side, in place.

    Parameters
    ----------
    t : float
        The sample's start (s); ``n`` RK4 steps of ``h`` s follow.
    inputs : ndarray (4,)
        Commanded U1 (N), U2..U4 (N m).
    minv, mix : ndarray (4, 4)
        The nominal inverse mixer, and the plant's mixer times each rotor's efficiency.
    rotor_limits : ndarray (2,)
        The plant's rotor speed range (rad/s); the plant itself flies through
        :func:`quadmpc.plants.rigid_body.fly_held` (or ``fly_extended``), as
        :class:`RigidBodyPlant` does.
    c, state, drag
        :func:`quadmpc.model.dynamics.plant_constants` of the plant, its 12-state, drag gains.
    motors : tuple
        :attr:`quadmpc.plants.rigid_body.RigidBodyPlant.kernel_motors`: whether the plant is
        the extended one, and its motor and aerodynamic options.
    spinning : ndarray (4,)
        The rotor speeds (rad/s) at the sample's start: where the motors start from (read
        only by the extended plant; may be ``out[4:8]``, read before it is written).
    wind_velocity, wind_dt, wind_on
        The flight's wind series (m/s, earth), its sample time (s), whether it blows.
    dist_on ... wrench
        The :class:`~quadmpc.environment.paper_disturbance.PaperDisturbance` arrays, advanced in
        place.
    wind : ndarray (n, 3), path : ndarray (n + 1, 12)
        Work arrays: the wind held over each step, the states after each step.
    out : ndarray (21,)
        Receives [commanded speeds (4), spinning speeds (4), inputs given (4), wind now (3),
        the air's force (3, N, earth) and moment (3, N m, body) on the body now
        (:func:`~quadmpc.plants.rigid_body.air_wrench`)].
    """
    commanded_speeds(minv, inputs, out[0:4])
    if dist_on:
        draw_disturbance(t, inputs, unit_noise, clock, sum_squares, sigma_fixed, snr_db, period,
                         moment_body, wrench)
    if wind_on:
        held_wind(wind_velocity, wind_dt, t, h, wind)
    else:
        wind[:] = 0.0
    for i in range(3):
        out[12 + i] = wind[0, i]
    if motors[0]:  # motors or rotor aerodynamics: the plant's extended RK4
        fly_extended(out[0:4], rotor_limits, mix, c, motors, state, spinning, force_earth,
                     wrench, h, n, wind, drag, out[4:8], out[8:12], path, out[15:21])
    else:
        if wind_on:  # the paper's plant feels the air through the body drag alone
            air_wrench(state, spinning, wind[0], drag, motors[5], motors[6], False, out[15:21])
        else:  # and without wind not at all: nothing to evaluate
            for i in range(15, 21):
                out[i] = 0.0
        fly_held(out[0:4], rotor_limits, mix, SPIN, c, state, force_earth, wrench, h, n, wind,
                 drag, out[4:8], out[8:12], path)


def fused_arrays(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The work arrays of :func:`advance_plant_side` for ``n`` RK4 steps: wind, path, out."""
    return np.zeros((n, 3)), np.empty((n + 1, 12)), np.empty(21)
