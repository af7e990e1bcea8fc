"""The multi-rate closed loop that wires Figure 2's blocks together.

Per controller sample (0.1 s for the paper's cascade):
reference -> controller (position 0.4 s -> attitude MPC 0.1 s) -> mixer ->
disturbance and wind -> plant (motors saturate; RK4, ``plant_step``) -> log;
with an estimator, the plant's states at the IMU instants -> sensors (IMU, pose)
-> estimator -> the state the controller sees at the next sample.
Faults sit on the plant side: the controllers see (possibly noisy) states and
are built from the nominal parameters; the plant flies the perturbed ones.
Everything the controller commanded and the plant received is logged at the
controller's sample instants. When every block has a compiled twin (built-in trajectory,
controller and plant; the true state, or the built-in sensors with the EKF or raw feedback)
the same loop runs as one compiled
call (:mod:`quadmpc.simulation._flight_kernel`); any other block flies this module's Python loop.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..model import mixer
from ..controllers.interface import (CompiledController, ControlCommand, Controller,
                                     TakesDisturbances)
from ..controllers.registry import resolve
from .._numba.jit import ENABLED as _JIT_ENABLED, HAS_CLOCK
from ._flight_kernel import INSIDE, KERNELS, PlantArguments, envelope_verdict, log_columns
from .envelope import Envelope, envelope_violation
from ..environment.paper_disturbance import DisturbanceSample, DisturbanceSettings, PaperDisturbance
from ..estimation import DisturbanceEstimator
from .delay_line import DelayLine, sensed_segments
from ..environment.faults import FaultSettings, plant_params
from ..model.params import QuadrotorParams
from ..model.dynamics import earth_velocity, substeps
from ..plants._rigid_body_kernel import PlantSideArrays, PlantWork, advance_plant_side, fused_arrays
from ..plants import (AirWrenchPlant, Airframe, CompiledPlant, Plant, PlantSettings,
                      RecordingPlant, make_plant)
from ..environment.wind import WindField, WindSettings
from .results import FlightLog, FlightResult
from ..estimation.sensors import SensorSettings, Sensors
from ..estimation._sensing_setup import idle_sensing
from ..estimation.sensing import Sensing
from ..trajectories import TRAJECTORIES, Trajectory


FUSE_PLANT_SIDE = _JIT_ENABLED
"""Fly quadmpc's paper plant through the one-call plant-side kernel
(:mod:`quadmpc.plants._rigid_body_kernel`) when compiled; False calls the blocks one by one (the
equivalence tests and the benchmarks compare the two)."""

COMPILE_FLIGHTS = _JIT_ENABLED and HAS_CLOCK
"""Fly a flight made only of blocks with compiled twins as one compiled call
(:mod:`quadmpc.simulation._flight_kernel`); False runs every flight sample by sample in Python."""

COMPILE_SENSING = True
"""With :data:`COMPILE_FLIGHTS`, a flight on the built-in sensors and the EKF or raw feedback
is one compiled call too (:mod:`quadmpc.estimation._sensing_kernel`); False flies it sample by
sample (the reference twin the equivalence tests and the benchmarks compare with)."""

NUMERICAL_ERRORS = (ArithmeticError, ValueError, np.linalg.LinAlgError)
"""Exceptions a flight turns into ``status = "failed"`` instead of raising."""


class PlantSide:
    """Everything downstream of the controller over one flight: actuators, plant, environment.

    Holds what persists through a flight: the plant (any :class:`~quadmpc.plants.Plant`),
    the wind field, the disturbance generator, the sensor-noise stream and the
    command delay line. The flight computer mixes with the nominal parameters; the
    plant, built from the perturbed ones, saturates and flies.
    """

    def __init__(self, params: QuadrotorParams, faults: FaultSettings, wind: WindSettings,
                 disturbance: DisturbanceSettings, duration: float, seed: int,
                 sample_time: float, plant_step: float,
                 plant: Plant | PlantSettings = PlantSettings(), sensing=None):
        """``plant``: the plant object to fly, or the settings of the built-in one (flown
        with ``params`` perturbed by ``faults``)."""
        self.model = params
        self.sensing = sensing
        if sensing is not None:  # RK4 steps that fall on the IMU's sample instants
            imu_dt = sensing.sensors.imu_dt
            self.steps_per_imu = int(math.ceil(imu_dt / plant_step - 1e-9))
            plant_step = imu_dt / self.steps_per_imu
        self.noise_sigma = faults.noise_sigma()
        self.sensor_rng = np.random.default_rng([seed, 2])
        self.sample_time = sample_time
        n_sub = substeps(sample_time, plant_step)
        self.n_sub, self._h = n_sub, sample_time / n_sub
        self.wind_enabled, self.air = wind.enabled, WindField(wind, duration + sample_time, seed)
        self.still_air = np.zeros((n_sub, 3))
        self.disturbance = PaperDisturbance(disturbance, duration, seed)
        built_in = isinstance(plant, PlantSettings)
        self.plant = make_plant(plant, plant_params(params, faults), plant_step,
                                faults.efficiency, wind.drag_gains) if built_in else plant
        self.records = (sensing is not None and isinstance(self.plant, RecordingPlant)
                        and self.plant.can_record)
        if self.records:
            self.plant.record = True
        self.fused = (FUSE_PLANT_SIDE and built_in and isinstance(self.plant, CompiledPlant)
                      and not (self.plant.extended and sensing is not None))
        if self.fused:  # the built-in plant: the whole sample in one compiled call (with
            # sensors only the paper's: the extended one flies an IMU period at a time)
            self._work = PlantWork(*fused_arrays(n_sub))
            self._fused = PlantSideArrays(
                np.ascontiguousarray(mixer.inverse_mixing_matrix(params)),
                Airframe(*self.plant.compiled_arrays()), self.air.velocity,
                self.air.settings.sample_time, self.wind_enabled, disturbance.enabled)
        hover = ControlCommand(inputs=np.array([params.weight, 0.0, 0.0, 0.0]))
        self.line = DelayLine(faults.control_delay, sample_time, plant_step, hover)

    def _advance_fused(self, t: float, command: ControlCommand,
                       then: ControlCommand | None = None):
        """:meth:`advance` for quadmpc's plant through
        :func:`quadmpc.plants._rigid_body_kernel.advance_plant_side`."""
        plant, out, n = self.plant, self._work.out, self._work.path.shape[0] - 1
        if then is None:
            advance_plant_side(t, np.asarray(command.inputs, float), self._fused,
                               self.disturbance.kernel_arrays(), self._fused.disturbance_on,
                               plant.state, plant.rotor_speeds, self._h, n, self._work)
            plant.state = self._work.path[n].copy()
        else:
            self._fused_split(t, command, then)
        plant.rotor_speeds = out[4:8].copy()
        if self.sensing is not None:  # the RK4 steps fall on the IMU instants
            self.sensing.feed(self._work.path[::self.steps_per_imu], plant.rotor_speeds)
        # views into the work arrays: the log copies them before the next sample
        dist = DisturbanceSample(self.disturbance.force_earth, self.disturbance.wrench)
        return (plant.state, plant.rotor_speeds, out[0:4], out[8:12], dist, out[12:15],
                out[15:21])

    def _fused_split(self, t: float, command: ControlCommand, then: ControlCommand) -> None:
        """The fused sample in its two parts (:class:`~quadmpc.simulation.delay_line.DelayLine`):
        ``command`` until the switch, ``then`` after it; the disturbance is drawn once, the
        log keeps the first part's commanded speeds and wind."""
        plant, out, side = self.plant, self._work.out, self._fused
        a, rest, n1, n2, wind1, path1, wind2, path2 = self.line.kernel_split()
        disturbance = self.disturbance.kernel_arrays()
        advance_plant_side(t, np.asarray(command.inputs, float), side, disturbance,
                           side.disturbance_on, plant.state, plant.rotor_speeds, a / n1, n1,
                           PlantWork(wind1, path1, out))
        first = out[0:4].copy(), out[12:21].copy()
        advance_plant_side(t + a, np.asarray(then.inputs, float), side, disturbance, False,
                           path1[n1], out[4:8], rest / n2, n2, PlantWork(wind2, path2, out))
        out[0:4], out[12:21] = first
        plant.state = path2[n2].copy()

    def kernel_arguments(self, n_steps: int) -> PlantArguments | None:
        """The plant side of a compiled flight of ``n_steps`` samples
        (:class:`quadmpc.simulation._flight_kernel.PlantArguments`): the arguments of
        :func:`quadmpc.plants._rigid_body_kernel.advance_plant_side`, the measurement noise
        of every sample drawn now (the same stream :meth:`measure` draws
        from, so the same numbers) and the delay line of command records; None when this
        plant side has Python in it (another plant, a user's estimator)."""
        if not self.fused or (self.sensing is not None and self.line.split_at is not None):
            return None  # a split sample with sensors flies segment by segment, from Python
        if self.sensing is None:
            sensing = idle_sensing()
        else:
            sensing = self.sensing.kernel_arguments(n_steps, self.steps_per_imu, self.n_sub) \
                if COMPILE_SENSING else None
            if sensing is None:
                return None
        noise = np.zeros((0, 12)) if self.noise_sigma is None or self.sensing is not None \
            else self.noise_sigma * self.sensor_rng.standard_normal((n_steps, 12))
        return PlantArguments(self._fused, self.disturbance.kernel_arrays(), self._h,
                              self._work.path.shape[0] - 1, self._work, noise,
                              self.line.records(), self.line.kernel_split(), sensing)

    def measure(self, state: np.ndarray) -> np.ndarray:
        """The state the controller sees: the estimate when sensors and an estimator are
        in the loop, else the true state (with white noise if ``faults.state_noise``)."""
        if self.sensing is not None:
            return self.sensing.estimate
        if self.noise_sigma is None:
            return state
        return state + self.noise_sigma * self.sensor_rng.standard_normal(12)

    def delayed(self, command: ControlCommand) -> tuple[ControlCommand, ControlCommand | None]:
        """The commands reaching the rotors over this sample (:meth:`DelayLine.push`)."""
        return self.line.push(command)

    def advance(self, t: float, command: ControlCommand, then: ControlCommand | None = None):
        """Mix, disturb and fly the plant over one controller sample: ``command`` from its
        start, ``then`` (if given) from the delay line's ``split_at`` s into it.

        Returns the new state, the rotor speeds now spinning, and what to log:
        commanded rotor speeds, the inputs the rotors produced, the disturbance
        sample, the wind and the air's wrench on the body (those three at the sample's
        start; NaN for a plant without ``air_wrench``).
        """
        if self.fused and (then is None or self.sensing is None):
            return self._advance_fused(t, command, then)
        commanded = mixer.rotor_speeds_from_inputs(self.model, command.inputs)
        dist = self.disturbance.sample(t, command.inputs)
        force = (self.plant.air_wrench(commanded, self._held(t, 1, self.sample_time)[0])
                 if isinstance(self.plant, AirWrenchPlant) else np.full(6, np.nan))
        if then is not None and self.sensing is not None:
            return *self._fly_sensed_split(t, commanded, mixer.rotor_speeds_from_inputs(
                self.model, then.inputs), dist), force
        if then is None:
            wind_now = self._held(t, self.n_sub, self.sample_time)
            step = self._fly(commanded, wind_now, dist)
        else:  # the two parts of a sample split by the delay (:class:`DelayLine`)
            (n1, n2), a = self.line.steps, self.line.split_at
            wind_now = self._held(t, n1, a)
            self._fly(commanded, wind_now, dist, a)
            step = self._fly(mixer.rotor_speeds_from_inputs(self.model, then.inputs),
                             self._held(t + a, n2, self.sample_time - a), dist,
                             self.sample_time - a)
        return (step.state, step.rotor_speeds, commanded, step.applied_inputs, dist, wind_now[0],
                force)

    def _fly_sensed_split(self, t: float, commanded, then, dist):
        """A sample split by the delay line with sensors in the loop: flown segment by
        segment between the IMU's instants and the switch (:func:`sensed_segments`), so the
        IMU reads the true state at its own instants whatever the delay; the estimator is
        fed once, as for any sample."""
        imu_dt = self.steps_per_imu * self._h
        states, wind_now = [self.plant.state.copy()], None
        for start, end, second, at_imu in sensed_segments(self.line.split_at,
                                                          self.sample_time, imu_dt):
            n = substeps(end - start, self._h)
            wind = self._held(t + start, n, end - start)
            wind_now = wind if wind_now is None else wind_now
            step = self.plant.advance(then if second else commanded, end - start, wind,
                                      dist.force_earth, dist.wrench_body)
            if at_imu:
                states.append(np.array(step.state, float))
        self.sensing.feed(np.array(states), step.rotor_speeds)
        return step.state, step.rotor_speeds, commanded, step.applied_inputs, dist, wind_now[0]

    def _held(self, t: float, n: int, duration: float) -> np.ndarray:
        """The wind (n, 3) over ``n`` equal RK4 steps covering ``duration`` s from ``t``."""
        if not self.wind_enabled:
            return self.still_air if n == self.n_sub else np.zeros((n, 3))
        return self.air.held(t, duration / n, n)

    def _fly(self, commanded, wind_now, dist, duration=None):
        """One sample (or ``duration`` s of it) of the plant; with sensors, the IMU and pose
        samples feed the estimator."""
        if self.sensing is None:
            return self.plant.advance(commanded, duration or self.sample_time, wind_now,
                                      dist.force_earth, dist.wrench_body)
        m = self.steps_per_imu
        if self.records:
            step = self.plant.advance(commanded, self.sample_time, wind_now, dist.force_earth,
                                      dist.wrench_body)
            path = step.trajectory[::m]
        else:  # a plant that cannot record: fly it one IMU period at a time
            states = []
            n_imu = len(wind_now) // m
            for j in range(n_imu):
                step = self.plant.advance(commanded, self.sample_time / n_imu,
                                          wind_now[j * m:(j + 1) * m], dist.force_earth,
                                          dist.wrench_body)
                states.append(step.state)
            path = np.vstack([self.sensing.last_state, *states])
        self.sensing.feed(path, step.rotor_speeds)
        return step


def fly(params: QuadrotorParams, trajectory: Trajectory, controller: Controller,
        initial_state: np.ndarray, duration: float, *, plant_step: float = 0.02,
        disturbance: DisturbanceSettings = DisturbanceSettings(),
        wind: WindSettings = WindSettings(), faults: FaultSettings = FaultSettings(),
        seed: int = 0, envelope: Envelope = Envelope(), plant: Plant | None = None,
        plant_settings: PlantSettings = PlantSettings(),
        sensors: SensorSettings = SensorSettings(), estimator=None,
        rotor_speeds: np.ndarray | None = None) -> FlightResult:
    """Fly ``controller`` along ``trajectory`` for ``duration`` seconds.

    Parameters
    ----------
    params : QuadrotorParams
        The nominal parameters: what the controllers (and their mixer) assume.
        The plant flies with them perturbed by ``faults``.
    initial_state : ndarray (12,)
        Plant state at t = 0.
    plant_step : float
        Largest RK4 step (s) of the plant integration.
    disturbance, wind, faults
        The paper's eq 15-16 disturbance; physical wind; faults (all off by default).
    seed : int
        Seeds every random draw of the flight (separate streams per source).
    plant : Plant, optional
        Fly this plant object instead of the one ``plant_settings`` describes.
    sensors, estimator
        With an estimator (any :class:`~quadmpc.estimation.Estimator`), the IMU and
        pose source of ``sensors`` fly along and the controller sees the estimate.
    rotor_speeds : ndarray (4,), optional
        Rotor speeds (rad/s) at t = 0; the nominal hover speed by default.

    Returns
    -------
    FlightResult
        Logs and status; a numerical failure is recorded there, never raised.
    """
    ts = controller.sample_time
    n_steps = int(round(duration / ts))
    state = np.array(initial_state, float)
    sensing = None if estimator is None else Sensing(
        Sensors(sensors, params.gravity, seed), estimator, state, params)
    if isinstance(controller, TakesDisturbances):  # one estimator, not two (lpv-mpc-of, EKF)
        controller.take_disturbances_from(
            estimator if isinstance(estimator, DisturbanceEstimator) else None)
    side = PlantSide(params, faults, wind, disturbance, duration, seed, ts, plant_step,
                     plant_settings if plant is None else plant, sensing)
    rotor_speeds = (np.full(4, params.hover_rotor_speed) if rotor_speeds is None
                    else np.array(rotor_speeds, float))
    side.plant.reset(state, rotor_speeds)
    controller.reset(state, rotor_speeds)
    log = FlightLog.allocate(n_steps)
    kernel = _compiled_flight(controller, side, trajectory, n_steps)
    if kernel is not None:
        k, reason, state = _fly_compiled(kernel, controller, side, trajectory, envelope, state,
                                         log)
    else:
        k, reason, state = _fly_samples(controller, side, trajectory, envelope, state,
                                        rotor_speeds, log)
    if k == n_steps and not reason:
        reason = envelope_violation(envelope, state, trajectory.sample(duration).position) or ""
    status = "lost" if reason.startswith("lost") else "failed" if reason else "ok"
    failed_at = min(k * ts, duration) if reason else math.nan
    return FlightResult(log=log.truncated(k), params=params, status=status, reason=reason,
                        failed_at=failed_at, controller=controller.name,
                        unit_noise=side.disturbance.unit_noise)


def _fly_samples(controller, side, trajectory, envelope, state, rotor_speeds, log):
    """:func:`fly`'s loop sample by sample, for any blocks: (samples flown, why it stopped
    early or "", the last state)."""
    ts, sensing = controller.sample_time, side.sensing
    bounds, progress = envelope.as_array(ts), np.zeros(3, np.int64)
    for k in range(log.t.shape[0]):
        t = k * ts
        ref = trajectory.sample(t)
        verdict = envelope_verdict(state, ref.position, bounds, progress)
        if verdict != INSIDE:
            return k, envelope_violation(envelope, state, ref.position, verdict), state
        started = time.perf_counter()
        try:
            seen = side.measure(state)
            if sensing is not None:  # the estimate at t, beside the truth at t
                log.record_estimate(k, seen, sensing, state)
            command = controller.step(t, seen, rotor_speeds, trajectory)
            step_us = (time.perf_counter() - started) * 1e6
            command, then = side.delayed(command)
            flown = side.advance(t, command, then)
        except NUMERICAL_ERRORS as exc:  # recorded in the results, never raised
            return k, f"numerical failure: {type(exc).__name__}: {exc}", state
        log.record(k, t, state, earth_velocity(state), ref, command, step_us, flown)
        state, rotor_speeds = flown[0], flown[1]
    return log.t.shape[0], "", state


def _compiled_flight(controller, side: PlantSide, trajectory, n_steps: int) -> tuple | None:
    """The controller's and plant side's kernel arguments when every block of the flight
    has a compiled twin (:mod:`quadmpc.simulation._flight_kernel`), else None (and no random draw
    taken: the Python loop then draws the same numbers)."""
    if not COMPILE_FLIGHTS or type(trajectory) not in TRAJECTORIES.values():
        return None
    if not isinstance(controller, CompiledController):
        return None
    controller_side = controller.flight_kernel_arguments()
    plant_side = None if controller_side is None else side.kernel_arguments(n_steps)
    return None if plant_side is None else (*controller_side, plant_side)


def _fly_compiled(kernel, controller, side, trajectory, envelope, state, log):
    """:func:`fly`'s loop as one compiled call: (samples flown, why it stopped early or "",
    the last state)."""
    name, lookahead, arguments, plant_side = kernel
    n_steps, ts = log.t.shape[0], controller.sample_time
    times = np.arange(n_steps + lookahead + 1) * ts  # the flight's instants, then a horizon
    reference = trajectory.table(times)
    plant, progress = side.plant, np.zeros(3, np.int64)
    state, spinning = np.array(state, float), np.array(plant.rotor_speeds, float)
    reason = ""
    try:
        fly_whole = KERNELS[name] if name in KERNELS else resolve(name)  # "module:function"
        ends = fly_whole(n_steps, ts, reference, envelope.as_array(ts), state, spinning,
                         arguments, plant_side, log_columns(log), progress)
        controller.after_compiled_flight(int(progress[0]), *ends)
    except NUMERICAL_ERRORS as exc:  # recorded in the results, never raised
        reason = f"numerical failure: {type(exc).__name__}: {exc}"
    k = int(progress[0])
    if progress[1] != INSIDE:
        reason = envelope_violation(envelope, state, reference[0][k, :3], int(progress[1]))
    plant.state, plant.rotor_speeds = state, spinning
    if side.sensing is not None:
        side.sensing.after_compiled_flight(plant_side.sensing, state, spinning)
    log.t[:k], log.ref_yaw[:k] = times[:k], reference[1][:k]
    log.ref_position[:k], log.ref_velocity[:k] = reference[0][:k, :3], reference[0][:k, 3:6]
    return k, reason, state
