"""Firmware in the loop: a ``--target crazyflie`` export flown as the firmware calls it.

:class:`FirmwareController` is a controller of the package's simulator that runs at the
stabilizer's 1 kHz tick. Each tick it writes the plant's state as the firmware's estimator
gives it (``state_t``: quaternion, world position and velocity, Euler angles in degrees with
the legacy inverted pitch; ``sensorData_t``: gyro in deg/s), the scenario's reference as the
high-level commander's position setpoint (m, m/s, m/s², yaw in degrees, its rate in deg/s;
written on the commander's 100 Hz ticks and held in between, as the firmware does) and
calls the app's ``controllerOutOfTree`` through the harness (``templates/cf_sil_harness.c``);
``control_t``'s force and torques fly. The adapter itself
decides on which ticks the step and its position loop run. :func:`run_firmware_sil`
compares the flight with the package's own ``lpv-mpc-of`` flight at the same rates and the
same plant step (the tick).
"""

from __future__ import annotations

import ctypes
import math
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadmpc.controllers.interface import ControlCommand
from quadmpc.export.build import STRICT_FLAGS, _run
from quadmpc.export.codegen import template
from quadmpc.export.crazyflie import MAIN_LOOP_HZ, app_sources
from quadmpc.export.sil import at_folder_cap, check_exported_from
from quadmpc.scenarios import simulate
from quadmpc.validation import ConfigError

TICK = 1.0 / MAIN_LOOP_HZ
"""s: the stabilizer's tick, the SIL controller's sample time and the plant step."""
FIRST_TICK = 1000
"""The firmware's tick at t = 0: a multiple of every rate's divisor, so that both the
step's and the position loop's ticks fall on t = 0, as the package's flight starts."""
IN_SIZE, OUT_SIZE = 37, 19
"""Doubles ``qmpc_cf_sil_tick`` reads and writes."""
HL_COMMANDER_HZ = 100
"""The high-level commander's rate (the firmware's RATE_HL_COMMANDER): it writes a new
setpoint on these ticks only, and the stabilizer holds it in between."""
GRAV = 9.81
"""m/s²: the gravity of the firmware's trajectory evaluation (pptraj.c's GRAV)."""


def firmware_library(folder: Path, work: Path, compiler: str = "cc") -> Path:
    """The app's sources and the harness as a host shared library (ctypes).

    Parameters
    ----------
    folder : Path
        A ``--target crazyflie`` export.
    work : Path
        A folder for the harness's source and the library.
    compiler : str
        The host's C compiler.

    Returns
    -------
    Path
        The library.

    Raises
    ------
    ConfigError
        Without the compiler, or when the folder holds no app.
    """
    if shutil.which(compiler) is None:
        raise ConfigError(f"--exported: the SIL needs a C compiler ({compiler!r} not found)")
    harness = work / "cf_sil_harness.c"
    harness.write_text(template("cf_sil_harness.c"), encoding="utf-8")
    out = work / "libqmpc_cf.so"
    _run([compiler, *STRICT_FLAGS, "-fshort-enums", "-fPIC", "-shared",
          f"-I{folder / 'src'}", *map(str, app_sources(folder)), str(harness), "-o", str(out),
          "-lm"])
    return out


def rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """R = Rz(psi) Ry(theta) Rx(phi), body to world.

    Parameters
    ----------
    phi, theta, psi : float
        ZYX Euler angles (rad).

    Returns
    -------
    ndarray, shape (3, 3)
        The rotation matrix.
    """
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([[cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
                     [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
                     [-st, ct * sf, ct * cf]])


def quaternion(phi: float, theta: float, psi: float) -> np.ndarray:
    """The unit quaternion of :func:`rotation`.

    Parameters
    ----------
    phi, theta, psi : float
        ZYX Euler angles (rad).

    Returns
    -------
    ndarray, shape (4,)
        (w, x, y, z).
    """
    c = [math.cos(0.5 * a) for a in (phi, theta, psi)]
    s = [math.sin(0.5 * a) for a in (phi, theta, psi)]
    return np.array([c[2] * c[1] * c[0] + s[2] * s[1] * s[0],
                     c[2] * c[1] * s[0] - s[2] * s[1] * c[0],
                     c[2] * s[1] * c[0] + s[2] * c[1] * s[0],
                     s[2] * c[1] * c[0] - c[2] * s[1] * s[0]])


def commander_yaw_rate(yaw_rate: float, acceleration) -> float:
    """The yaw rate the high-level commander sets: the flat output's body rate.

    Parameters
    ----------
    yaw_rate : float
        The reference's yaw rate dψ/dt (rad/s).
    acceleration : array_like
        The reference's acceleration (m/s², world, z up).

    Returns
    -------
    float
        ω_z = dψ/dt times the z component of the thrust direction a + g e_z normalized
        (rad/s), as pptraj.c's ``poly4d_eval`` fills ``omega.z``.
    """
    thrust = np.asarray(acceleration, dtype=float) + (0.0, 0.0, GRAV)
    return float(yaw_rate * thrust[2] / np.linalg.norm(thrust))


def firmware_inputs(state: np.ndarray, ref, yaw: float, yaw_rate: float) -> np.ndarray:
    """The harness's state_t / sensorData_t / setpoint_t numbers (firmware units).

    Parameters
    ----------
    state : ndarray, shape (12,)
        The package state [u v w p q r x y z phi theta psi] (m/s body, rad/s, m, rad).
    ref : reference sample
        The reference (``position`` m, ``velocity`` m/s, ``acceleration`` m/s², world).
    yaw, yaw_rate : float
        The setpoint's yaw (rad) and yaw rate (rad/s).

    Returns
    -------
    ndarray, shape (IN_SIZE,)
        The harness's input: quaternion, m, m/s, deg, deg/s, the setpoint in m, m/s, m/s²,
        deg and deg/s, a position setpoint (its tick and rotor speeds left to the caller).
    """
    phi, theta, psi = state[9:12]
    v = np.zeros(IN_SIZE)
    v[1:5] = quaternion(phi, theta, psi)
    v[5:8] = state[6:9]
    v[8:11] = rotation(phi, theta, psi) @ state[0:3]
    v[11:14] = np.degrees([phi, -theta, psi])     # legacy CF2 frame: pitch inverted
    v[14:17] = np.degrees(state[3:6])
    v[17:20] = (0.0, 0.0, 1.0)                    # g; the adapter does not read it
    v[20:23], v[23:26], v[26:29] = ref.position, ref.velocity, ref.acceleration
    v[29], v[30] = math.degrees(yaw), math.degrees(yaw_rate)
    v[36] = 1.0                                   # a position setpoint (modes absolute)
    return v


class FirmwareController:
    """The app called every tick, as a controller of the package's simulator;
    ``measured``: the plant's rotor speeds are handed to ``qmpcCfSetRotorSpeeds`` each tick
    (else the adapter models them)."""

    name = "lpv-mpc-of-crazyflie"
    sample_time = TICK

    def __init__(self, library: Path, measured: bool = True):
        """Load the app's host build.

        Parameters
        ----------
        library : Path
            The shared library of :func:`firmware_library`.
        measured : bool
            Hand the plant's rotor speeds (rad/s) to the adapter each tick.
        """
        self._setpoint = None
        self._lib = ctypes.CDLL(str(library))
        pointer = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
        self._lib.qmpc_cf_sil_tick.argtypes = [pointer, pointer]
        self.single = bool(self._lib.qmpc_cf_sil_single())
        self.measured = measured
        self.out = np.zeros(OUT_SIZE)
        self.steps, self.iterations, self.step_us, self.fallbacks = 0, [], [], 0

    def reset(self, state: np.ndarray, rotor_speeds: np.ndarray) -> None:
        """Start a flight: the adapter's ``controllerOutOfTreeInit`` and a zero control_t.

        Parameters
        ----------
        state, rotor_speeds : ndarray
            Unused (the adapter starts from the first state it is given).
        """
        self._setpoint = None
        self._lib.qmpc_cf_sil_init()
        self.steps, self.iterations, self.step_us, self.fallbacks = 0, [], [], 0

    def tick(self, tick: int, inputs: np.ndarray) -> np.ndarray:
        """One stabilizer tick.

        Parameters
        ----------
        tick : int
            The stabilizer's tick (1 kHz).
        inputs : ndarray, shape (IN_SIZE,)
            :func:`firmware_inputs`' numbers (its slot 0 is set to ``tick``).

        Returns
        -------
        ndarray, shape (OUT_SIZE,)
            The harness's outputs (thrustSi N, torque N m, mode, steps, ...); reused.
        """
        inputs[0] = tick
        self._lib.qmpc_cf_sil_tick(inputs, self.out)
        return self.out

    def step(self, t, state, rotor_speeds, trajectory) -> ControlCommand:
        """One tick of the package's simulator: the plant's state in, control_t out.

        The setpoint is the high-level commander's: the reference sampled on its
        :data:`HL_COMMANDER_HZ` ticks (its yaw rate :func:`commander_yaw_rate`) and held
        in between.

        Parameters
        ----------
        t : float
            Time (s); tick ``FIRST_TICK + t / TICK``.
        state : ndarray, shape (12,)
            The plant's state (m/s body, rad/s, m, rad).
        rotor_speeds : ndarray, shape (4,)
            The plant's rotor speeds (rad/s).
        trajectory : reference trajectory
            The scenario's reference.

        Returns
        -------
        ControlCommand
            U1 (N) and U2..U4 (N m) from control_t, and the step's figures.
        """
        tick = FIRST_TICK + round(t / TICK)
        if self._setpoint is None or tick % (MAIN_LOOP_HZ // HL_COMMANDER_HZ) == 0:
            ref = trajectory.sample(t)
            self._setpoint = (ref, trajectory.yaw_at(t),
                              commander_yaw_rate(trajectory.yaw_rate_at(t), ref.acceleration))
        v = firmware_inputs(state, *self._setpoint)
        v[31:35], v[35] = rotor_speeds, float(self.measured)
        out = self.tick(tick, v)
        if int(out[5]) > self.steps:   # the step ran on this tick
            self.steps = int(out[5])
            self.iterations.append(int(out[6]))
            self.step_us.append(out[18] * 1e-3)
            self.fallbacks += int(out[7])
        return ControlCommand(inputs=out[0:4].copy(), attitude_ref=out[8:11].copy(),
                              solve_us=out[18] * 1e-3, fallback=bool(out[7]),
                              u1_limited=bool(out[17]), disturbance_estimate=out[11:17].copy())


@dataclass(frozen=True)
class FirmwareSilReport:
    """What ``quadmpc sil --target crazyflie`` prints: the firmware-in-the-loop flight
    against the package's own at the same rates (positions at the step's instants, m)."""

    scenario: str
    precision: str
    ticks: int
    steps: int
    status: str
    package_status: str
    position_rmse: float
    position_difference: float
    step_us: float
    max_iterations: int
    fallbacks: int

    def lines(self) -> list[str]:
        """The report as printed: three lines (positions in m, the step's time in µs)."""
        return [
            f"firmware-in-the-loop {self.scenario} ({self.precision}): {self.ticks} ticks at "
            f"1 kHz, {self.steps} steps; app flight {self.status}, package flight "
            f"{self.package_status}",
            f"  against the package's flight: position RMS {self.position_rmse:.3g} m, "
            f"largest {self.position_difference:.3g} m",
            f"  step median {self.step_us:.2f} us (host); QP at most {self.max_iterations} "
            f"iterations, {self.fallbacks} steps fell back",
        ]


def at_tick(scenario):
    """``scenario`` with the plant integrated at the tick (1 ms; both flights alike).

    Parameters
    ----------
    scenario : Scenario
        Any scenario.

    Returns
    -------
    Scenario
        A copy with ``plant_step`` = :data:`TICK`.
    """
    return scenario.with_(plant_step=TICK)


def fly_firmware(scenario, folder: Path, measured: bool = True, controller_class=None):
    """``scenario`` flown with the app of ``folder`` at 1 kHz ticks.

    Parameters
    ----------
    scenario : Scenario
        The scenario the app was exported from.
    folder : Path
        A ``--target crazyflie`` export.
    measured : bool
        Hand the plant's rotor speeds to the adapter (else it models them).
    controller_class : type or None
        The adapter's caller: :class:`FirmwareController` (None) or a subclass of it (the
        certificate's recording one, :mod:`quadmpc.export.certify_flight`).

    Returns
    -------
    tuple
        (the flight's result, the controller that flew it).
    """
    folder = Path(folder)
    app_sources(folder)
    check_exported_from(scenario, folder / "src")
    scenario = at_tick(at_folder_cap(scenario, folder / "src"))
    with tempfile.TemporaryDirectory() as tmp:
        controller = (controller_class or FirmwareController)(
            firmware_library(folder, Path(tmp)), measured)
        result = simulate(scenario, controller=controller)
    return result, controller


def compare(result, package, ratio: int) -> tuple[float, float]:
    """The position difference of a tick flight against the package's.

    Parameters
    ----------
    result, package : flight results
        The app's flight (samples every tick) and the package's (every ``ratio`` ticks).
    ratio : int
        Ticks per package sample.

    Returns
    -------
    tuple of float
        (RMS, largest) distance between the positions at the package's samples (m).
    """
    mine = result.log.state[::ratio, 6:9]
    n = min(len(mine), len(package.log.state))
    gap = np.linalg.norm(mine[:n] - package.log.state[:n, 6:9], axis=1)
    return float(np.sqrt(np.mean(gap**2))), float(gap.max())


def run_firmware_sil(scenario, folder: Path, measured: bool = True) -> FirmwareSilReport:
    """Fly the app and the package's own lpv-mpc-of at the same rates, and compare.

    Parameters
    ----------
    scenario : Scenario
        The scenario the app was exported from.
    folder : Path
        A ``--target crazyflie`` export.
    measured : bool
        Hand the plant's rotor speeds to the adapter (else it models them).

    Returns
    -------
    FirmwareSilReport
        Both flights' status and their position difference (m).
    """
    result, controller = fly_firmware(scenario, folder, measured)
    package = simulate(at_tick(at_folder_cap(scenario, Path(folder) / "src")))
    period = package.log.t[1] - package.log.t[0]
    rms, largest = compare(result, package, round(period / TICK))
    return FirmwareSilReport(
        scenario=scenario.label, precision="float32" if controller.single else "float64",
        ticks=len(result.log.t), steps=controller.steps, status=result.status,
        package_status=package.status, position_rmse=rms, position_difference=largest,
        step_us=float(np.median(controller.step_us)) if controller.step_us else math.nan,
        max_iterations=max(controller.iterations, default=0),
        fallbacks=controller.fallbacks)
