"""Flight logs and the result object a user gets back from a simulation."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from . import metrics
from ..model.params import RPM_TO_RAD_S, QuadrotorParams
from ..model.state import STATE_NAMES


@dataclass
class FlightLog:
    """Everything logged at the controller's sample instants (row k is t_k = k Ts).

    Inputs and rotor speeds in row k are held over [t_k, t_k+1).
    """

    t: np.ndarray                 # (n,) s
    state: np.ndarray             # (n, 12), see quadmpc.model.state
    velocity: np.ndarray          # (n, 3) earth-frame velocity, m/s
    ref_position: np.ndarray      # (n, 3) m
    ref_velocity: np.ndarray      # (n, 3) m/s
    ref_yaw: np.ndarray           # (n,) rad
    attitude_ref: np.ndarray      # (n, 3) roll/pitch/yaw the controller steers to, rad
    inputs: np.ndarray            # (n, 4) commanded U1..U4, N and N m
    applied_inputs: np.ndarray    # (n, 4) what the saturated rotors produce
    rotor_speeds: np.ndarray      # (n, 4) commanded rotor speeds, rad/s (signed)
    force_earth: np.ndarray       # (n, 3) disturbance force, earth frame, N
    wrench_body: np.ndarray       # (n, 6) disturbance force (N) and moment (N m), body
    solve_us: np.ndarray          # (n,) controller optimisation time, us
    step_us: np.ndarray           # (n,) wall time of the whole controller step, us
    wind: np.ndarray              # (n, 3) wind velocity at t_k, earth frame, m/s
    wind_force: np.ndarray        # (n, 3) the air's force on the body at t_k (drag), earth, N
    wind_moment: np.ndarray       # (n, 3) its moment (rotor aerodynamics only), body, N m
    disturbance_estimate: np.ndarray  # (n, 6) controller's estimate: force earth N, moment body
                                      # N m (NaN for controllers that estimate none)
    estimate: np.ndarray          # (n, 12) the state the controller saw (NaN: the true state)
    bias_estimate: np.ndarray     # (n, 6) estimated gyro (rad/s), accel (m/s^2) biases
    bias_true: np.ndarray         # (n, 6) the sensors' true biases
    estimate_sigma: np.ndarray    # (n, 6) 1-sigma of position (m) and attitude (rad)
    pose_measurement: np.ndarray  # (n, 6) latest pose: position (m), rotation vector (rad)
    nees: np.ndarray              # (n,) normalized estimation error squared (15 states)
    nis: np.ndarray               # (n,) mean normalized innovation squared of the pose
                                  # updates in the sample before t_k (6 dof)
    fallback: np.ndarray          # (n,) bool, QP failed and fell back
    u1_limited: np.ndarray        # (n,) bool, thrust limited to the rotor range

    @classmethod
    def allocate(cls, n: int) -> "FlightLog":
        shapes = {"t": (n,), "state": (n, 12), "velocity": (n, 3), "ref_position": (n, 3),
                  "ref_velocity": (n, 3), "ref_yaw": (n,), "attitude_ref": (n, 3),
                  "inputs": (n, 4), "applied_inputs": (n, 4), "rotor_speeds": (n, 4),
                  "force_earth": (n, 3), "wrench_body": (n, 6), "solve_us": (n,),
                  "step_us": (n,), "wind": (n, 3), "wind_force": (n, 3), "wind_moment": (n, 3),
                  "disturbance_estimate": (n, 6),
                  "estimate": (n, 12), "bias_estimate": (n, 6), "bias_true": (n, 6),
                  "estimate_sigma": (n, 6), "pose_measurement": (n, 6), "nees": (n,),
                  "nis": (n,)}
        arrays = {k: np.full(s, np.nan) for k, s in shapes.items()}
        return cls(**arrays, fallback=np.zeros(n, bool), u1_limited=np.zeros(n, bool))

    def record(self, k, t, state, velocity, ref, command, step_us, flown) -> None:
        """Store sample ``k``: ``flown`` is what the plant side did over it
        (:meth:`quadmpc.simulation.flight.PlantSide.advance`: the new state, the rotor
        speeds spinning, the commanded rotor speeds, the inputs given, the disturbance, the
        wind and the air's force, earth, and moment, body)."""
        _, _, rotor_speeds, applied, dist, wind, air_wrench = flown
        self.t[k] = t
        self.state[k] = state
        self.velocity[k] = velocity
        self.ref_position[k] = ref.position
        self.ref_velocity[k] = ref.velocity
        self.ref_yaw[k] = ref.yaw
        self.attitude_ref[k] = command.attitude_ref
        self.inputs[k] = command.inputs
        self.applied_inputs[k] = applied
        self.rotor_speeds[k] = rotor_speeds
        self.force_earth[k] = dist.force_earth
        self.wrench_body[k] = dist.wrench_body
        self.solve_us[k] = command.solve_us
        self.step_us[k] = step_us
        self.wind[k] = wind
        self.wind_force[k], self.wind_moment[k] = air_wrench[:3], air_wrench[3:]
        self.fallback[k] = command.fallback
        self.u1_limited[k] = command.u1_limited
        if command.disturbance_estimate is not None:
            self.disturbance_estimate[k] = command.disturbance_estimate

    def record_estimate(self, k, seen, sensing, state) -> None:
        """Store what the estimator gave the controller at sample ``k`` (and its consistency)."""
        est, sensors = sensing.estimator, sensing.sensors
        self.estimate[k] = seen
        self.bias_true[k, :3], self.bias_true[k, 3:] = sensors.gyro_bias, sensors.accel_bias
        self.pose_measurement[k] = sensing.last_pose
        if hasattr(est, "log_into"):  # an estimator with a covariance (the EKF)
            self.nees[k] = est.log_into(state, sensors.gyro_bias, sensors.accel_bias,
                                        self.bias_estimate[k], self.estimate_sigma[k])
            self.nis[k] = est.last_nis

    def truncated(self, n: int) -> "FlightLog":
        """The first ``n`` rows."""
        return FlightLog(**{f.name: getattr(self, f.name)[:n] for f in fields(self)})

    def columns(self) -> dict[str, np.ndarray]:
        """Flat named columns, units in the names' documentation (docs/outputs.md)."""
        cols: dict[str, np.ndarray] = {"t": self.t}
        cols.update({n: self.state[:, i] for i, n in enumerate(STATE_NAMES)})
        for i, axis in enumerate("xyz"):
            cols[f"v{axis}"] = self.velocity[:, i]
            cols[f"{axis}_ref"] = self.ref_position[:, i]
            cols[f"v{axis}_ref"] = self.ref_velocity[:, i]
        cols["psi_ref"] = self.ref_yaw
        for i, n in enumerate(("phi_cmd", "theta_cmd", "psi_cmd")):
            cols[n] = self.attitude_ref[:, i]
        for i in range(4):
            cols[f"U{i + 1}"] = self.inputs[:, i]
            cols[f"U{i + 1}_applied"] = self.applied_inputs[:, i]
            cols[f"rotor{i + 1}_rpm"] = self.rotor_speeds[:, i] / RPM_TO_RAD_S
        for i, n in enumerate(("fx_earth", "fy_earth", "fz_earth")):
            cols[f"dist_{n}"] = self.force_earth[:, i]
        for i, n in enumerate(("fx", "fy", "fz", "mx", "my", "mz")):
            cols[f"dist_{n}_body"] = self.wrench_body[:, i]
        for i, axis in enumerate("xyz"):
            cols[f"wind_{axis}"] = self.wind[:, i]
        for i, axis in enumerate("xyz"):
            cols[f"wind_force_{axis}"] = self.wind_force[:, i]
        for i, axis in enumerate("xyz"):
            cols[f"wind_moment_{axis}"] = self.wind_moment[:, i]
        for i, n in enumerate(("fx_earth", "fy_earth", "fz_earth", "mx_body", "my_body",
                               "mz_body")):
            cols[f"dhat_{n}"] = self.disturbance_estimate[:, i]
        for i, n in enumerate(STATE_NAMES):
            cols[f"est_{n}"] = self.estimate[:, i]
        for i, n in enumerate(("bgx", "bgy", "bgz", "bax", "bay", "baz")):
            cols[f"est_{n}"] = self.bias_estimate[:, i]
            cols[f"true_{n}"] = self.bias_true[:, i]
        for i, n in enumerate(("x", "y", "z", "rx", "ry", "rz")):
            cols[f"pose_{n}"] = self.pose_measurement[:, i]
            cols[f"sigma_{n}"] = self.estimate_sigma[:, i]
        cols["nees"] = self.nees
        cols["nis"] = self.nis
        cols["solve_us"] = self.solve_us
        cols["step_us"] = self.step_us
        cols["qp_fallback"] = self.fallback
        cols["u1_limited"] = self.u1_limited
        return cols


@dataclass
class FlightResult:
    """One flight: its log, the plant parameters, status and the random draws used."""

    log: FlightLog
    params: QuadrotorParams
    status: str
    reason: str
    failed_at: float
    controller: str
    unit_noise: np.ndarray

    def to_dataframe(self):
        """The log as a pandas DataFrame, one row per controller sample."""
        import pandas as pd

        return pd.DataFrame(self.log.columns())

    def to_parquet(self, path) -> None:
        """Write the log as Parquet, one row per controller sample: the columns of
        :meth:`to_dataframe`, written by pyarrow without building the DataFrame."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        columns = self.log.columns()
        table = pa.Table.from_arrays([_arrow_column(v) for v in columns.values()],
                                     names=list(columns))
        # float columns never repeat enough for a dictionary: trying one tripled the write
        # time (36 ms against 12 for an se3 log, docs/performance.md)
        pq.write_table(table, path, use_dictionary=False)

    def rmse(self, t_from: float = 0.0) -> dict[str, float]:
        """RMSE of x, y, z (m) and yaw (deg) over samples with t >= ``t_from``."""
        return metrics.tracking_rmse(self.log, t_from)

    def metrics(self, steady_from: float = 20.0) -> dict:
        """All flight metrics (docs/outputs.md)."""
        return metrics.flight_metrics(self, steady_from)

    def plot(self, names=None, title: str = "") -> dict:
        """The usual figures of this flight (path, position, attitude, inputs, rotors,
        tracking error; or ``names`` of :data:`quadmpc.plots.FIGURES`) as
        ``{name: matplotlib Figure}`` (:func:`quadmpc.plots.draw`)."""
        from .. import plots  # the package's lazy attribute: outputs sit a layer above

        return plots.draw(self, plots.USUAL if names is None else names, title)


def _arrow_column(values: np.ndarray):
    """``pa.array(values)`` for a 1-D float, integer or bool column, from its buffer:
    ``pa.array``'s type checks import pandas (0.26 s in each process that writes a log,
    docs/performance.md)."""
    import pyarrow as pa

    values = np.ascontiguousarray(values)
    if values.dtype == bool:  # Arrow packs booleans one bit each, least significant first
        data = np.packbits(values, bitorder="little")
        return pa.Array.from_buffers(pa.bool_(), len(values), [None, pa.py_buffer(data)])
    return pa.Array.from_buffers(pa.from_numpy_dtype(values.dtype), len(values),
                                 [None, pa.py_buffer(values)])
