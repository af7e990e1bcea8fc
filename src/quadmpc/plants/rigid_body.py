"""quadmpc's own plant: eq 1-16 (SPEC section 2), with motors and rotor aerodynamics as options.

With both options off (the default, the paper's plant) the rotors spin at the
saturated command at once and :func:`fly_held` flies eq 1-16 with the inputs held
(the same kernel as the simulator's one-call plant side). With either on, one compiled
RK4 (:func:`_rk4_extended`) integrates, per step,

- first-order motors ``Omega_i' = (Omega_cmd,i - Omega_i) / tau_m``, optionally
  rate-limited and with spin-up and spin-down constants of their own, solved exactly
  (:func:`motor_speeds`) at each stage's time;
- the thrust and drag torque of the rotors actually spinning (eq 13-14 through
  the layout's mixer), and the gyroscopic term of those speeds;
- rotor aerodynamics as in RotorPy (Folk et al. 2023, ``multirotor.py``): with
  ``v_i = R^T (v - w) + omega x r_i`` the air velocity at hub i (body frame),
  rotor drag ``H_i = -Omega_i diag(k_d, k_d, k_z) v_i``, translational lift
  ``k_h (v_ix^2 + v_iy^2)`` along the rotor axis, their moments ``r_i x F_i``,
  and parasitic body drag ``D = -|v_a| diag(c_D) v_a``;
- everything else through eq 11's own kernel
(:func:`quadmpc.model.dynamics.derivative_at_attitude`).

The compiled plant side (:mod:`quadmpc.plants._rigid_body_kernel`, and through it the
compiled flight) makes the same call through :func:`fly_extended`, the rotor speeds spinning
at the end of each sample carried to the next as the motors' state.
"""

from __future__ import annotations

import math

import numpy as np

from .._numba.jit import jit
from ..model.mixer import inputs_from_rotor_speeds, mixing_matrix, rotor_geometry
from ..model.mixer import SPIN, rotor_inputs, saturate_rotor_speeds
from ..model.params import QuadrotorParams
from ..model.dynamics import derivative_at_attitude, plant_constants, rk4_trajectory, substeps
from .interface import Airframe, MotorOptions, PlantSettings, PlantStep


@jit(inline=True)
def motor_speeds(omega0, cmd, tau_up, tau_down, rate_limit, t, out):
    """Rotor speeds (rad/s) ``t`` s after the command ``cmd`` was given to motors at ``omega0``.

    The exact solution of ``Omega' = clip((cmd - Omega) / tau, -L, L)`` with the
    command held: a ramp at the rate limit L while the gap exceeds L tau, then the
    exponential approach. ``tau`` is ``tau_up`` for a rotor speeding up (cmd above
    Omega) and ``tau_down`` for one slowing down (RotorS's motors): with the command held
    the gap never changes sign, so each rotor keeps one constant over the sample. Solving
    it exactly keeps the fast motor (tau = 5 ms) out of the RK4 step, so the plant keeps
    its step and its cost.
    """
    decay_up = math.exp(-t / tau_up)  # shared by every rotor off its ramp (the usual case)
    decay_down = decay_up if tau_down == tau_up else math.exp(-t / tau_down)
    for i in range(4):
        gap = cmd[i] - omega0[i]
        size = abs(gap)
        sign = 1.0 if gap >= 0.0 else -1.0
        tau, decay = (tau_up, decay_up) if gap >= 0.0 else (tau_down, decay_down)
        ramp = (size - rate_limit * tau) / rate_limit if size > rate_limit * tau else 0.0
        if ramp == 0.0:
            out[i] = cmd[i] - gap * decay
        elif t <= ramp:
            out[i] = omega0[i] + sign * rate_limit * t
        else:
            out[i] = cmd[i] - sign * rate_limit * tau * math.exp(-(t - ramp) / tau)


@jit(inline=True)
def _aero_wrench(s, cf, sf, ct, st, cp, sp, omega, geom, aero, air, wb, wrench):
    """``wb`` plus rotor drag, inflow, translational lift and parasitic drag (module doc);
    ``cf`` ... ``sp`` are the cosines and sines of phi, theta, psi."""
    for k in range(6):
        wrench[k] = wb[k]
    # vehicle velocity relative to the air, body frame: V - R^T wind
    vax = s[0] - (ct * cp * air[0] + ct * sp * air[1] - st * air[2])
    vay = s[1] - ((sf * st * cp - cf * sp) * air[0] + (sf * st * sp + cf * cp) * air[1]
                  + sf * ct * air[2])
    vaz = s[2] - ((cf * st * cp + sf * sp) * air[0] + (cf * st * sp - sf * cp) * air[1]
                  + cf * ct * air[2])
    p, q, r = s[3], s[4], s[5]
    k_d, k_z, k_h = aero[0], aero[1], aero[2]
    speed = math.sqrt(vax * vax + vay * vay + vaz * vaz)
    wrench[0] -= speed * aero[3] * vax
    wrench[1] -= speed * aero[4] * vay
    wrench[2] -= speed * aero[5] * vaz
    for i in range(4):
        x, y = geom[i, 0], geom[i, 1]
        vx, vy, vz = vax - r * y, vay + r * x, vaz + p * y - q * x   # + omega x r_i
        fx = -omega[i] * k_d * vx
        fy = -omega[i] * k_d * vy
        fz = -omega[i] * k_z * vz + k_h * (vx * vx + vy * vy)
        wrench[0] += fx
        wrench[1] += fy
        wrench[2] += fz
        wrench[3] += y * fz          # r_i x F_i with r_i = (x, y, 0)
        wrench[4] -= x * fz
        wrench[5] += x * fy - y * fx


@jit(inline=True)
def air_wrench(s, rotors, wind, drag, geometry, aero, extended, out):
    """The air's force (N, earth frame) and moment (N m, body frame) on the airframe at
    ``s`` (12,) in the wind ``wind`` (3,) (m/s, earth), into ``out`` (6,): the wind's body
    drag ``k_i |a_i| a_i`` on ``a = R^T wind - V`` (``drag`` the gains k_i; no moment), plus,
    on the ``extended`` plant, the rotor drag, inflow, translational lift and parasitic drag
    of :func:`_aero_wrench` and their moments, with the rotors at ``rotors`` (rad/s;
    ``aero`` all zero: none). With the sample's start state, wind and rotor speeds it is
    what the plant's first RK4 stage of the sample applies."""
    cf, sf = math.cos(s[9]), math.sin(s[9])
    ct, st = math.cos(s[10]), math.sin(s[10])
    cp, sp = math.cos(s[11]), math.sin(s[11])
    r00, r01, r02 = ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp
    r10, r11, r12 = ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp
    r20, r21, r22 = -st, sf * ct, cf * ct
    ax = r00 * wind[0] + r10 * wind[1] + r20 * wind[2] - s[0]  # as derivative_at_attitude
    ay = r01 * wind[0] + r11 * wind[1] + r21 * wind[2] - s[1]
    az = r02 * wind[0] + r12 * wind[1] + r22 * wind[2] - s[2]
    fx, fy, fz = drag[0] * abs(ax) * ax, drag[1] * abs(ay) * ay, drag[2] * abs(az) * az
    out[3] = out[4] = out[5] = 0.0
    if extended:  # the paper's plant has no rotor aerodynamics: skip their arithmetic
        wrench = np.zeros(6)
        _aero_wrench(s, cf, sf, ct, st, cp, sp, rotors, geometry, aero, wind, wrench, wrench)
        fx, fy, fz = fx + wrench[0], fy + wrench[1], fz + wrench[2]
        out[3], out[4], out[5] = wrench[3], wrench[4], wrench[5]
    out[0] = r00 * fx + r01 * fy + r02 * fz
    out[1] = r10 * fx + r11 * fy + r12 * fz
    out[2] = r20 * fx + r21 * fy + r22 * fz


@jit(inline=True)
def _stage(c, s, omega, inputs, net, geom, aero, fe, wb, air, drag, wrench, out):
    """The 12-state derivative at one RK4 stage with the rotors at ``omega`` giving ``inputs``.

    The aerodynamic wrench is always evaluated (all-zero coefficients when it is off):
    a branch here made the whole step twice as slow (the attitude's sines and cosines
    are then no longer fused into one ``sincos`` per angle), its arithmetic costs 15 %.
    """
    cf, sf = math.cos(s[9]), math.sin(s[9])  # once per stage, for the aero and eq 11
    ct, st = math.cos(s[10]), math.sin(s[10])
    cp, sp = math.cos(s[11]), math.sin(s[11])
    _aero_wrench(s, cf, sf, ct, st, cp, sp, omega, geom, aero, air, wb, wrench)
    derivative_at_attitude(c, s, cf, sf, ct, st, cp, sp, inputs, net, fe, wrench, air, drag,
                           out)


@jit
def _rk4_extended(airframe, s0, omega0, cmd, fe, wb, h, n, wind):
    """``n`` RK4 steps of ``h`` s of the plant ``airframe`` (:class:`Airframe`) from ``s0``
    (12,), the motors at ``omega0`` (4,, rad/s) commanded to ``cmd``, under the disturbance
    force ``fe`` (3,, N, earth) and wrench ``wb`` (6,); the rotors follow
    :func:`motor_speeds` (or the command) at each stage's own time, ``wind[k]`` is held over
    step k; the options' ``aero`` all zero turns the rotor aerodynamics off. Returns
    (state, rotor speeds)."""
    mix, _, c, motors, drag = airframe
    _, motor_on, tau, tau_down, rate_limit, geom, aero = motors
    spin = SPIN
    # one allocation for all the scratch vectors (views cost nothing; allocations do)
    work = np.empty(6 * 12 + 6 * 4 + 6)
    s, k1, k2, k3 = work[0:12], work[12:24], work[24:36], work[36:48]
    k4, tmp, wrench = work[48:60], work[60:72], work[72:78]
    w0, wm, w1 = work[78:82], work[82:86], work[86:90]
    u0, um, u1 = work[90:94], work[94:98], work[98:102]
    for i in range(12):
        s[i] = s0[i]
    for i in range(4):
        w0[i] = wm[i] = w1[i] = cmd[i]
    net0 = net1 = netm = rotor_inputs(mix, spin, cmd, u1)
    um[:] = u1
    if motor_on:
        motor_speeds(omega0, cmd, tau, tau_down, rate_limit, 0.0, w1)
        net1 = rotor_inputs(mix, spin, w1, u1)
    for step in range(n):
        air = wind[step]
        if motor_on:  # the rotors at this step's start, middle and end (exact)
            for i in range(4):
                w0[i], u0[i] = w1[i], u1[i]
            net0 = net1
            motor_speeds(omega0, cmd, tau, tau_down, rate_limit, (step + 0.5) * h, wm)
            netm = rotor_inputs(mix, spin, wm, um)
            motor_speeds(omega0, cmd, tau, tau_down, rate_limit, (step + 1.0) * h, w1)
            net1 = rotor_inputs(mix, spin, w1, u1)
        else:
            for i in range(4):
                u0[i] = u1[i]
        _stage(c, s, w0, u0, net0, geom, aero, fe, wb, air, drag, wrench, k1)
        for i in range(12):
            tmp[i] = s[i] + 0.5 * h * k1[i]
        _stage(c, tmp, wm, um, netm, geom, aero, fe, wb, air, drag, wrench, k2)
        for i in range(12):
            tmp[i] = s[i] + 0.5 * h * k2[i]
        _stage(c, tmp, wm, um, netm, geom, aero, fe, wb, air, drag, wrench, k3)
        for i in range(12):
            tmp[i] = s[i] + h * k3[i]
        _stage(c, tmp, w1, u1, net1, geom, aero, fe, wb, air, drag, wrench, k4)
        for i in range(12):
            s[i] = s[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return s.copy(), w1.copy()


@jit(inline=True)
def fly_held(commanded, airframe, state, fe, wb, h, n, wind, rotors, path):
    """The paper's plant ``airframe`` (:class:`Airframe`) over ``n`` RK4 steps of ``h`` s
    from ``state``, under the disturbance force ``fe`` and wrench ``wb``: the rotors spin at
    the command clipped to the rotor limits (into ``rotors[0:4]``), give
    ``mix @ spinning^2`` (into ``rotors[4:8]``, held), and ``path`` (n + 1, 12) receives the
    states (path[0] = ``state``)."""
    mix, rotor_limits, c, _, drag = airframe
    spinning, applied = rotors[0:4], rotors[4:8]
    spin = SPIN
    for i in range(4):
        spinning[i] = min(max(commanded[i], rotor_limits[0]), rotor_limits[1])
    net = rotor_inputs(mix, spin, spinning, applied)
    rk4_trajectory(c, state, applied, net, fe, wb, h, n, wind, drag, path)


@jit
def fly_extended(airframe, state, spinning, fe, wb, h, n, wind, path, out):
    """:meth:`RigidBodyPlant.advance` with motors or rotor aerodynamics on, for compiled
    callers: the commanded speeds ``out[0:4]`` clipped to the rotor limits (rad/s) drive the
    motors spinning at ``spinning`` through :func:`_rk4_extended` (``n`` RK4 steps of ``h``
    s), the very call the Python plant makes. Writes the rotor speeds at the end into
    ``out[4:8]`` (the motors' state, carried to the next sample by the caller), the inputs
    they give into ``out[8:12]`` and the end state into ``path[n]`` (``path[0]`` = ``state``;
    the rows between are not written: the Python plant cannot record them either,
    :attr:`RigidBodyPlant.can_record`), and the air's wrench at the start
    (:func:`air_wrench`, the rotors spinning or, without motor lag, at the command) into
    ``out[15:21]`` (the layout of
    :func:`quadmpc.plants._rigid_body_kernel.advance_plant_side`)."""
    mix, rotor_limits, c, motors, drag = airframe
    _, motor_on, tau_up, tau_down, rate_limit, geometry, aero = motors
    commanded, end_speeds, applied, air = out[0:4], out[4:8], out[8:12], out[15:21]
    cmd = np.empty(4)
    for i in range(4):  # saturate_rotor_speeds
        cmd[i] = min(max(commanded[i], rotor_limits[0]), rotor_limits[1])
    if motor_on:  # before the motors move on (``end_speeds`` may be ``spinning``)
        air_wrench(state, spinning, wind[0], drag, geometry, aero, True, air)
    else:
        air_wrench(state, cmd, wind[0], drag, geometry, aero, True, air)
    end, speeds = _rk4_extended(airframe, state, spinning, cmd, fe, wb, h, n, wind)
    path[0] = state
    path[n] = end
    end_speeds[:] = speeds
    rotor_inputs(mix, SPIN, speeds, applied)


class RigidBodyPlant:
    """quadmpc's plant (``[plant] kind = "quadmpc"``): holds the state over a flight."""

    name = "quadmpc"

    def __init__(self, params: QuadrotorParams, settings: PlantSettings = PlantSettings(),
                 plant_step: float = 0.02, efficiency: np.ndarray | None = None,
                 drag: np.ndarray | None = None):
        self.params, self.settings, self.plant_step = params, settings, plant_step
        self.efficiency = efficiency
        self.constants = plant_constants(params)
        self.extended = settings.motor_dynamics or settings.rotor_aero
        # with rotor aerodynamics, its parasitic drag replaces the wind module's body drag
        self.drag = np.zeros(3) if drag is None or settings.rotor_aero else np.asarray(drag)
        eff = np.ones(4) if efficiency is None else np.asarray(efficiency, float)
        self._mix = np.ascontiguousarray(mixing_matrix(params) * eff)
        self._geometry = np.ascontiguousarray(rotor_geometry(params))
        self._aero = np.array([params.rotor_drag, params.inflow_drag, params.translational_lift,
                               *params.parasitic_drag]) * float(settings.rotor_aero)
        self._rate_limit = settings.motor_rate_limit or math.inf
        self._tau_up, self._tau_down = settings.motor_time_constants(params)
        self.rotor_limits = np.array([params.rotor_min, params.rotor_max])
        self.state = np.zeros(12)
        self.rotor_speeds = np.zeros(4)
        self.record = False  # the simulator sets it when an IMU needs the sub-step states

    @property
    def rotor_mixing(self) -> np.ndarray:
        """The plant's eq 13-14 mixer (4, 4) with each rotor's efficiency in its column."""
        return self._mix

    @property
    def can_record(self) -> bool:
        """Whether :meth:`advance` can return the sub-step states (the paper's plant can)."""
        return not self.extended

    @property
    def kernel_motors(self) -> MotorOptions:
        """The extended plant's options as its kernels take them (:class:`MotorOptions`)."""
        return MotorOptions(bool(self.extended), bool(self.settings.motor_dynamics),
                            float(self._tau_up), float(self._tau_down), float(self._rate_limit),
                            self._geometry, self._aero)

    def compiled_arrays(self) -> Airframe:
        """:meth:`quadmpc.plants.CompiledPlant.compiled_arrays`: the arrays the compiled
        plant side flies this plant with."""
        return Airframe(self.rotor_mixing, self.rotor_limits, self.constants, self.kernel_motors,
                        self.drag)

    def air_wrench(self, commanded_speeds: np.ndarray, wind: np.ndarray) -> np.ndarray:
        """The air's force (N, earth) and moment (N m, body) (6,) on the body now
        (:func:`air_wrench`), in the wind ``wind`` (3,) (m/s, earth), the rotors at the start
        of a sample commanded to ``commanded_speeds`` (rad/s): spinning with motor dynamics,
        at the command without."""
        rotors = (self.rotor_speeds if self.settings.motor_dynamics
                  else saturate_rotor_speeds(self.params, np.asarray(commanded_speeds, float)))
        out = np.empty(6)
        air_wrench(self.state, rotors, np.asarray(wind, float), self.drag, self._geometry,
                   self._aero, self.extended, out)
        return out

    def reset(self, state: np.ndarray, rotor_speeds: np.ndarray) -> None:
        self.state = np.array(state, float)
        self.rotor_speeds = saturate_rotor_speeds(self.params, np.array(rotor_speeds, float))

    def advance(self, commanded_speeds, duration, wind, force_earth, wrench_body) -> PlantStep:
        n = substeps(duration, self.plant_step)
        if not self.extended:  # the paper's plant: rotors at the command, inputs held
            path, rotors = np.empty((n + 1, 12)), np.empty(8)
            fly_held(np.asarray(commanded_speeds, float), self.compiled_arrays(), self.state,
                     np.asarray(force_earth, float), np.asarray(wrench_body, float),
                     duration / n, n, np.asarray(wind, float), rotors, path)
            spinning, applied = rotors[0:4], rotors[4:8]
            self.state, self.rotor_speeds = path[n].copy(), spinning
            return PlantStep(self.state, spinning, applied, path if self.record else None)
        self.state, end_speeds = _rk4_extended(
            self.compiled_arrays(), self.state, self.rotor_speeds,
            saturate_rotor_speeds(self.params, commanded_speeds), np.asarray(force_earth, float),
            np.asarray(wrench_body, float), duration / n, n, np.asarray(wind, float))
        self.rotor_speeds = end_speeds
        return PlantStep(self.state, end_speeds,
                         inputs_from_rotor_speeds(self.params, end_speeds, self.efficiency))
