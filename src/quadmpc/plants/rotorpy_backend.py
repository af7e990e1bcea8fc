"""RotorPy's ``Multirotor`` as a quadmpc plant (``[plant] kind = "rotorpy"``).

RotorPy (Folk et al., 2023) is an independent simulator: quaternion attitude,
``scipy.integrate.solve_ivp`` (RK45), rotor aerodynamics, motor lag. The vehicle
is the scenario's, converted: mass and inertia, ``k_eta = Ct``, ``k_m = Cq``,
rotor positions from quadmpc's layout (:func:`quadmpc.model.mixer.rotor_geometry`) and
``rotor_directions = -spin`` (RotorPy's sign is that of the drag torque about
+z), rotor limits, and the aerodynamic coefficients and motor time constant of
``params``. What RotorPy lacks, this wrapper adds to its state derivative, so
both plants fly the same physics: the eq 15-16 disturbance (earth force, body
wrench), the gyroscopic torque ``-omega x h``, and, without rotor aerodynamics,
quadmpc's wind drag on the body. With motor dynamics off, the rotor speeds are
set to the saturated command before every step, so RotorPy's motor lag does not act.

Refused clearly: per-rotor efficiency faults (RotorPy has one thrust factor for
all rotors), ``motor_rate_limit`` (RotorPy's motors have none) and spin-up and
spin-down time constants that differ (RotorPy's motors have one).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..model.mixer import SPIN, inputs_from_rotor_speeds, rotor_geometry, saturate_rotor_speeds
from ..model.params import QuadrotorParams
from ..validation import ConfigError
from .interface import PlantSettings, PlantStep, require_rotorpy

INTEGRATOR = {"method": "RK45", "rtol": 1e-10, "atol": 1e-12}
"""solve_ivp settings: tight enough that the integrator adds < 1e-6 m over 100 s."""


def rotorpy_params(p: QuadrotorParams) -> dict:
    """RotorPy's ``quad_params`` for the quadmpc vehicle ``p``."""
    geometry = rotor_geometry(p)
    return {
        "mass": p.mass, "Ixx": p.ixx, "Iyy": p.iyy, "Izz": p.izz,
        "Ixy": 0.0, "Iyz": 0.0, "Ixz": 0.0,
        "num_rotors": 4, "rotor_radius": 0.1,
        "rotor_pos": {f"r{i + 1}": geometry[i] for i in range(4)},
        "rotor_directions": -SPIN,
        "rI": np.zeros(3),
        "c_Dx": p.parasitic_drag[0], "c_Dy": p.parasitic_drag[1], "c_Dz": p.parasitic_drag[2],
        "k_eta": p.thrust_factor, "k_m": p.torque_factor, "k_d": p.rotor_drag,
        "k_z": p.inflow_drag, "k_h": p.translational_lift, "k_flap": 0.0,
        "tau_m": p.motor_time_constant, "rotor_speed_min": p.rotor_min,
        "rotor_speed_max": p.rotor_max, "motor_noise_std": 0.0,
    }


def _euler_from_matrix(R: np.ndarray, previous_yaw: float) -> np.ndarray:
    """ZYX Euler angles of R, yaw on the branch nearest ``previous_yaw``."""
    yaw = math.atan2(R[1, 0], R[0, 0])
    yaw += 2.0 * math.pi * round((previous_yaw - yaw) / (2.0 * math.pi))
    return np.array([math.atan2(R[2, 1], R[2, 2]), -math.asin(max(-1.0, min(1.0, R[2, 0]))),
                     yaw])


class RotorPyPlant:
    """quadmpc's plant interface over RotorPy's Multirotor."""

    name = "rotorpy"

    def __init__(self, params: QuadrotorParams, settings: PlantSettings = PlantSettings(),
                 efficiency: np.ndarray | None = None, drag: np.ndarray | None = None):
        require_rotorpy()
        if efficiency is not None:
            raise ConfigError("faults.rotor_efficiency: the RotorPy backend has one thrust "
                              "factor for all rotors; per-rotor efficiency is quadmpc-only")
        if settings.motor_rate_limit is not None:
            raise ConfigError("plant.motor_rate_limit: RotorPy's motors have no rate limit")
        up, down = settings.motor_time_constants(params)
        if up != down:
            raise ConfigError(f"plant.motor_time_constant_up: RotorPy's motors have one time "
                              f"constant; spin-up {up:g} s and spin-down {down:g} s differ "
                              f"(asymmetric motors are quadmpc-only)")
        params = replace(params, motor_time_constant=up)
        from scipy.spatial.transform import Rotation

        self._rotation = Rotation
        self.params, self.settings = params, settings
        self.vehicle = _make_vehicle(params, settings,
                                     np.zeros(3) if drag is None or settings.rotor_aero
                                     else np.asarray(drag, float))
        self.rotor_speeds = np.zeros(4)
        self.state = np.zeros(12)
        self._rp = None
        self._drag = np.zeros(3) if drag is None or settings.rotor_aero else np.asarray(drag)
        self._geometry = np.ascontiguousarray(rotor_geometry(params))
        self._aero = np.array([params.rotor_drag, params.inflow_drag, params.translational_lift,
                               *params.parasitic_drag]) * float(settings.rotor_aero)

    def air_wrench(self, commanded_speeds: np.ndarray, wind: np.ndarray) -> np.ndarray:
        """The air's force (N, earth) and moment (N m, body) (6,) on the body now, as
        :meth:`quadmpc.plants.rigid_body.RigidBodyPlant.air_wrench` evaluates it: quadmpc's
        body drag, or RotorPy's lumped rotor aerodynamics (quadmpc's copy of its formulas)."""
        from .rigid_body import air_wrench

        rotors = (self.rotor_speeds if self.settings.motor_dynamics
                  else saturate_rotor_speeds(self.params, np.asarray(commanded_speeds, float)))
        out = np.empty(6)
        air_wrench(self.state, rotors, np.asarray(wind, float), self._drag, self._geometry,
                   self._aero, bool(self.settings.rotor_aero), out)
        return out

    def reset(self, state: np.ndarray, rotor_speeds: np.ndarray) -> None:
        s = np.array(state, float)
        R = self._rotation.from_euler("ZYX", [s[11], s[10], s[9]])
        self.state = s
        self.rotor_speeds = saturate_rotor_speeds(self.params, np.array(rotor_speeds, float))
        self._rp = {"x": s[6:9].copy(), "v": R.apply(s[0:3]), "q": R.as_quat(),
                    "w": s[3:6].copy(), "wind": np.zeros(3),
                    "rotor_speeds": self.rotor_speeds.copy()}

    def advance(self, commanded_speeds, duration, wind, force_earth, wrench_body) -> PlantStep:
        target = saturate_rotor_speeds(self.params, commanded_speeds)
        rp = dict(self._rp)
        rp["wind"] = np.asarray(wind, float)[0]
        if not self.settings.motor_dynamics:
            rp["rotor_speeds"] = target.copy()
        self.vehicle.disturbance = (np.asarray(force_earth, float), np.asarray(wrench_body, float))
        rp = self.vehicle.step(rp, {"cmd_motor_speeds": target}, duration)
        self._rp = rp
        R = self._rotation.from_quat(rp["q"]).as_matrix()
        s = np.empty(12)
        s[0:3] = R.T @ rp["v"]
        s[3:6] = rp["w"]
        s[6:9] = rp["x"]
        s[9:12] = _euler_from_matrix(R, self.state[11])
        self.state = s
        self.rotor_speeds = np.array(rp["rotor_speeds"], float)
        return PlantStep(s, self.rotor_speeds,
                         inputs_from_rotor_speeds(self.params, self.rotor_speeds))


def _make_vehicle(params: QuadrotorParams, settings: PlantSettings, drag: np.ndarray):
    """A RotorPy Multirotor whose derivative also carries what RotorPy lacks (module doc)."""
    from rotorpy.vehicles.multirotor import Multirotor
    from scipy.spatial.transform import Rotation

    jtp, spin, mass = params.jtp, SPIN, params.mass

    class _Multirotor(Multirotor):
        disturbance = (np.zeros(3), np.zeros(6))

        def _s_dot_fn(self, t, s, cmd_rotor_speeds):
            s_dot = super()._s_dot_fn(t, s, cmd_rotor_speeds)
            R = Rotation.from_quat(s[6:10]).as_matrix()
            w, omega = s[10:13], s[16:20]
            force_earth, wrench = self.disturbance
            body_force = wrench[:3].copy()
            if drag.any():  # quadmpc's body drag k |a| a on the air velocity a = R^T wind - V
                air = R.T @ (s[13:16] - s[3:6])
                body_force += drag * np.abs(air) * air
            s_dot[3:6] += (force_earth + R @ body_force) / mass
            h = np.array([0.0, 0.0, jtp * float(spin @ omega)])
            s_dot[10:13] += self.inv_inertia @ (wrench[3:] - np.cross(w, h))
            return s_dot

    return _Multirotor(rotorpy_params(params), control_abstraction="cmd_motor_speeds",
                       aero=settings.rotor_aero, integrator_kwargs=dict(INTEGRATOR))
