"""Software in the loop: the exported C step flown through the package's simulator.

:class:`ExportedStep` loads a folder's C (compiled by
:func:`quadmpc.export.build.shared_library`) through ctypes; :class:`ExportedController` is a
:class:`~quadmpc.controllers.interface.Controller` that flies it sample by sample in
:func:`quadmpc.simulation.flight.fly`'s Python loop, and steps the package's own
``lpv-mpc-of`` (its compiled one-call sample) on the same inputs beside it, so every
sample's commands are compared and both steps are timed in the same run.
"""

from __future__ import annotations

import ctypes
import re
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from quadmpc.controllers.interface import ControlCommand
from quadmpc.export.build import shared_library, sources
from quadmpc.export.codegen import header_text, params_text
from quadmpc.export.data import controller_data
from quadmpc.model.mixer import rotor_speeds_from_inputs
from quadmpc.controllers.registry import make_controller
from quadmpc.scenarios import simulate
from quadmpc.validation import ConfigError

OUT_SIZE = 23
"""Doubles ``qmpc_sil_step`` writes (templates/sil_harness.c)."""
ROTORS, INPUTS, ATTITUDE, DISTURBANCE, STATUS, ITERATIONS, FALLBACK, LIMITED, NS, FLOPS = \
    slice(0, 4), slice(4, 8), slice(8, 11), slice(11, 17), 17, 18, 19, 20, 21, 22
NUMERICAL_ERROR = -1


class ExportedStep:
    """The exported step in a shared library, called with float64 arrays."""

    def __init__(self, library: Path):
        self._lib = ctypes.CDLL(str(library))
        self.horizon = self._lib.qmpc_sil_horizon()
        self.single = bool(self._lib.qmpc_sil_single())
        pointer = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
        self._lib.qmpc_sil_init.argtypes = [pointer]
        self._lib.qmpc_sil_step.argtypes = [pointer, pointer]
        self._lib.qmpc_sil_step.restype = ctypes.c_int
        self._in = np.zeros(27 + self.horizon)
        self.out = np.zeros(OUT_SIZE)
        self.recorded = None  # a list: every call's (inputs, outputs) appended (the replay)

    def qp_data(self, nv: int, nc: int) -> tuple[np.ndarray, ...]:
        """The last step's H (nv, nv), f, constraint rows (nc, nv), lower, upper."""
        H, f, Ac = np.zeros((nv, nv)), np.zeros(nv), np.zeros((nc, nv))
        lower, upper = np.zeros(nc), np.zeros(nc)
        pointer = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
        self._lib.qmpc_sil_qp_data.argtypes = [pointer] * 5
        self._lib.qmpc_sil_qp_data(H, f, Ac, lower, upper)
        return H, f, Ac, lower, upper

    def init(self, state: np.ndarray) -> None:
        self._lib.qmpc_sil_init(np.ascontiguousarray(state, float))

    def step(self, t, state, rotor_speeds, reference, yaw_now, horizon_yaws) -> int:
        """One step; its outputs in :attr:`out` (the layout of the slices above)."""
        v = self._in
        v[0], v[1:13], v[13:17], v[17:26], v[26] = t, state, rotor_speeds, reference, yaw_now
        v[27:] = horizon_yaws
        status = self._lib.qmpc_sil_step(v, self.out)
        if self.recorded is not None:
            self.recorded.append((v.copy(), self.out.copy()))
        return status


def qp_sentence(max_iterations: int) -> str:
    """The most QP iterations a step of the flight took, in words: none means that no
    rotor limit was ever active (the unconstrained optimum was feasible), not that no QP
    ran."""
    if max_iterations == 0:
        return "no active constraint in any step (0 iterations: every QP's optimum lay " \
               "inside the rotor limits)"
    return f"at most {max_iterations} iterations a step"


@dataclass
class StepRecord:
    """Per sample: both steps' rotor-speed commands (rad/s), their times (us), QP figures."""

    c_rotors: list
    package_rotors: list
    c_us: list
    package_us: list
    iterations: list
    flops: list
    tinympc_us: list


class ExportedController:
    """The exported C step as a controller; the package's step runs beside it (``shadow``)
    on the same measurements, for the per-sample comparison and the timings."""

    name = "lpv-mpc-of-c"

    def __init__(self, scenario, step: ExportedStep, shadow: bool = True):
        self.scenario, self._c = scenario, step
        own = make_controller(scenario)
        self.sample_time = own.sample_time                 # the inner period
        self._stride = own.mpc_settings.stride             # inner samples per prediction step
        self._shadow = own if shadow else None
        self.record = StepRecord([], [], [], [], [], [], [])
        self._peer = None
        if shadow:
            from quadmpc.export.peer import make_peer
            from quadmpc.model.dynamics import plant_constants

            self._peer = make_peer(scenario, plant_constants(scenario.model_params))

    def reset(self, state: np.ndarray, rotor_speeds: np.ndarray) -> None:
        self._c.init(state)
        if self._shadow is not None:
            # one throw-away step first: compiling (or loading the cache) is not timed
            self._shadow.reset(state, rotor_speeds)
            self._shadow.step(0.0, state, rotor_speeds, self.scenario.trajectory)
            self._shadow.reset(state, rotor_speeds)

    def step(self, t, state, rotor_speeds, trajectory) -> ControlCommand:
        ts = self.sample_time
        k = round(t / ts)
        ref = trajectory.sample(t)
        reference = np.concatenate([ref.position, ref.velocity, ref.acceleration])
        yaws = [trajectory.yaw_at((k + (i + 1) * self._stride) * ts)   # prediction instants
                for i in range(self._c.horizon)]
        status = self._c.step(t, state, rotor_speeds, reference, trajectory.yaw_at(t), yaws)
        out = self._c.out.copy()
        if status == NUMERICAL_ERROR:  # what the package's step raises there
            raise np.linalg.LinAlgError("exported step: singular QP data")
        rec = self.record
        rec.c_rotors.append(out[ROTORS])
        rec.c_us.append(out[NS] * 1e-3)
        rec.iterations.append(int(out[ITERATIONS]))
        rec.flops.append(int(out[FLOPS]))
        if self._shadow is not None:
            mine = self._shadow.step(t, state, rotor_speeds, trajectory)
            rec.package_rotors.append(
                rotor_speeds_from_inputs(self.scenario.model_params, mine.inputs))
            rec.package_us.append(mine.solve_us)
        if self._peer is not None:
            rec.tinympc_us.append(self._peer.time_step(state, out[ATTITUDE]))
        return ControlCommand(inputs=out[INPUTS], attitude_ref=out[ATTITUDE],
                              solve_us=out[NS] * 1e-3, fallback=bool(out[FALLBACK]),
                              u1_limited=bool(out[LIMITED]),
                              disturbance_estimate=out[DISTURBANCE])


@dataclass(frozen=True)
class SilReport:
    """What ``quadmpc sil`` prints.

    Attributes
    ----------
    step_relative : float
        Largest relative difference of the rotor-speed commands of the C step and the
        package's step on the same measurements (every sample).
    rotor_difference, position_difference : float
        Largest difference (rad/s, m) of the commanded rotor speeds and the positions of the
        SIL flight against the package's own (compiled) flight.
    position_rmse : float
        RMS of the position difference (m) over the flight.
    c_us, package_us : tuple of float
        (median, p99) time per call (us) of the C step and of the package's compiled step.
    tinympc_us : tuple of float or None
        The same for TinyMPC's step (:mod:`quadmpc.export.peer`); None without tinympc.
    samples, status, package_status : int, str, str
    max_iterations : int
        Most QP iterations the C step took.
    """

    scenario: str
    precision: str
    samples: int
    status: str
    package_status: str
    step_relative: float
    rotor_difference: float
    position_difference: float
    position_rmse: float
    c_us: tuple
    package_us: tuple
    max_iterations: int
    fallbacks: int
    tinympc_us: tuple | None = None

    def lines(self) -> list[str]:
        return [
            f"SIL {self.scenario} ({self.precision}, {self.samples} samples): "
            f"C flight {self.status}, package flight {self.package_status}",
            f"  same measurements, rotor commands: largest relative difference "
            f"{self.step_relative:.3g}",
            f"  against the package's flight: rotor commands {self.rotor_difference:.3g} rad/s, "
            f"position {self.position_difference:.3g} m (RMS {self.position_rmse:.3g} m)",
            f"  time per call: C step median {self.c_us[0]:.2f} us, p99 {self.c_us[1]:.2f} us;"
            f" package compiled step median {self.package_us[0]:.2f} us, "
            f"p99 {self.package_us[1]:.2f} us",
            f"  QP: {qp_sentence(self.max_iterations)}, {self.fallbacks} fallbacks",
        ] + ([] if self.tinympc_us is None else [
            f"  TinyMPC (hover-linearized attitude model, same N and weights, box limits on the"
            f" moments; from Python): median {self.tinympc_us[0]:.2f} us, "
            f"p99 {self.tinympc_us[1]:.2f} us"])


def _percentiles(values) -> tuple:
    v = np.asarray(values, float)
    return (float(np.median(v)), float(np.percentile(v, 99))) if v.size else (np.nan, np.nan)


def check_exported_from(scenario, folder: Path) -> None:
    """Refuse (ConfigError) a folder whose sizes or numbers are not ``scenario``'s export
    (at the folder's own precision and QP cap)."""
    header = (Path(folder) / "qmpc.h").read_text(encoding="utf-8")
    found = dict(re.findall(r"#define QMPC_(SINGLE|MAX_ITERATIONS) (\d+)", header))
    precision = "float32" if found.get("SINGLE") == "1" else "float64"
    data = controller_data(scenario, precision, int(found.get("MAX_ITERATIONS", 0)))
    same = (header == header_text(data, precision) and params_text(data)
            == (Path(folder) / "qmpc_params.c").read_text(encoding="utf-8"))
    if not same:
        raise ConfigError(f"--exported: {folder} was not exported from this scenario "
                          f"(export it again: quadmpc export SCENARIO --out {folder})")


def at_folder_cap(scenario, folder: Path):
    """``scenario`` with the package's QP cap set to the exported folder's
    (``QMPC_MAX_ITERATIONS``): the package's step beside the C one flies the same settings."""
    header = (Path(folder) / "qmpc.h").read_text(encoding="utf-8")
    cap = re.search(r"#define QMPC_MAX_ITERATIONS (\d+)", header)
    if cap is None or int(cap.group(1)) == scenario.mpc.qp_max_iterations:
        return scenario
    return scenario.with_(mpc=replace(scenario.mpc, qp_max_iterations=int(cap.group(1))))


def fly_exported(scenario, folder: Path, count_flops: bool = False, record: bool = False):
    """(SIL flight result, its :class:`ExportedController`): ``scenario`` flown with the C of
    ``folder`` (compiled by the host's ``cc``; the package's step beside it at the folder's
    QP cap); ``record``: every call's inputs and outputs kept in ``controller.recorded``."""
    sources(Path(folder))
    check_exported_from(scenario, folder)
    scenario = at_folder_cap(scenario, folder)
    with tempfile.TemporaryDirectory() as tmp:
        library = shared_library(Path(folder), Path(tmp), count_flops=count_flops)
        step = ExportedStep(library)
        step.recorded = [] if record else None
        controller = ExportedController(scenario, step)
        result = simulate(scenario, controller=controller)
    controller.recorded = step.recorded
    return result, controller


def run_sil(scenario, folder: Path) -> SilReport:
    """Fly ``scenario`` with the exported step and with the package's, and compare."""
    result, controller = fly_exported(scenario, folder)
    package = simulate(at_folder_cap(scenario, folder))
    rec = controller.record
    c, mine = np.array(rec.c_rotors), np.array(rec.package_rotors)
    step_relative = float(np.max(np.abs(c - mine) / np.maximum(np.abs(mine), 1.0)))
    n = min(len(result.log.t), len(package.log.t))
    rotor = np.abs(result.log.rotor_speeds[:n] - package.log.rotor_speeds[:n])
    gap = np.linalg.norm(result.log.state[:n, 6:9] - package.log.state[:n, 6:9], axis=1)
    return SilReport(
        scenario=scenario.label, precision="float32" if controller._c.single else "float64",
        samples=len(result.log.t), status=result.status, package_status=package.status,
        step_relative=step_relative, rotor_difference=float(rotor.max()),
        position_difference=float(gap.max()), position_rmse=float(np.sqrt(np.mean(gap**2))),
        c_us=_percentiles(rec.c_us), package_us=_percentiles(rec.package_us),
        max_iterations=max(rec.iterations), fallbacks=int(result.log.fallback.sum()),
        tinympc_us=_percentiles(rec.tinympc_us) if rec.tinympc_us else None)
