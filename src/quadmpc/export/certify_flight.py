"""The QPs a firmware-in-the-loop flight solved, as the certifier's parameters, and which lie
in a certified box.

:class:`RecordingController` is the SIL's :class:`quadmpc.export.cf_sil.FirmwareController`
that keeps, at every tick the step ran, the plant's state, the rotor speeds and the app's
outputs. :func:`flight_qps` turns those into theta (:data:`quadmpc.export.certify_problem.GROUPS`)
and the scheduling point as the exported step forms them (``model_state``, ``qmpc_step``):
the attitude error against the step's references, the moments the measured rotors give, the
moments commanded the step before, the observer's moment estimate and the thrust; the rates
[phi_dot, theta_dot, psi_dot] and the net rotor speed. It rebuilds each QP with the package's
builder and solves it with the compiled kernel: its count and the moments it commands must
be the app's (the check that the parameters are the ones the app's QP had).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quadmpc.controllers.lpv_mpc._qp_kernel import solve_qp
from quadmpc.export.certify_box import Box
from quadmpc.export.cf_sil import FirmwareController, fly_firmware
from quadmpc.export.data import controller_data

INSIDE = 1e-12
"""Relative slack of the box test (a parameter on a face is inside)."""


class RecordingController(FirmwareController):
    """The SIL's firmware controller, keeping (state, rotor speeds, outputs) per step."""

    def __init__(self, library: Path, measured: bool = True):
        super().__init__(library, measured)
        self.records = []

    def step(self, t, state, rotor_speeds, trajectory):
        before = self.steps
        command = super().step(t, state, rotor_speeds, trajectory)
        if self.steps > before:   # the app's step ran on this tick (its setpoint's yaw rate)
            self.records.append((np.array(state, float), np.array(rotor_speeds, float),
                                 self.out.copy(), float(self._setpoint[2])))
        return command


def fly_recorded(scenario, folder: Path, measured: bool = True):
    """``scenario`` flown firmware-in-the-loop with the app of ``folder`` (as
    :func:`quadmpc.export.cf_sil.fly_firmware`); (result, :class:`RecordingController`)."""
    return fly_firmware(scenario, folder, measured, controller_class=RecordingController)


def step_parameters(records, scenario) -> dict:
    """theta (k, 14), schedule (k, 4), the references (k, 3), the app's counts (k,), its
    fallbacks (k,), the moments it commanded (k, 3) and the setpoint's yaw rate (k,: the
    step ramps its yaw references with it) at the recorded steps (moments in N m, angles in
    rad, rates in rad/s)."""
    arrays = controller_data(scenario).arrays
    lag_mix, spin = np.asarray(arrays["lag_mix"]), np.asarray(arrays["spin"])
    thetas, schedules, refs, counts, fallbacks, moments, ramps = [], [], [], [], [], [], []
    u_prev = np.zeros(3)     # the step starts from zero moments (qmpc_init)
    for state, speeds, out, yaw_rate in records:
        phi, theta, psi = state[9:12]
        p, q, r = state[3:6]
        lateral = np.sin(phi) * q + np.cos(phi) * r
        rates = [p + lateral * np.tan(theta), np.cos(phi) * q - np.sin(phi) * r,
                 lateral / np.cos(theta)]
        ref = out[8:11]
        thetas.append(np.concatenate([state[9:12] - ref, lag_mix @ speeds**2, u_prev,
                                      out[14:17], out[0:1], [yaw_rate]]))
        schedules.append(np.array([*rates, spin @ speeds]))
        refs.append(ref.copy())
        counts.append(int(out[6]))
        fallbacks.append(bool(out[7]))
        moments.append(out[1:4].copy())
        ramps.append(yaw_rate)
        u_prev = out[1:4].copy()
    return {"theta": np.array(thetas), "schedule": np.array(schedules),
            "refs": np.array(refs), "app_iterations": np.array(counts),
            "fallback": np.array(fallbacks), "moments": np.array(moments),
            "yaw_rate": np.array(ramps)}


def replay(qp_builder, qps: dict, cap: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """The compiled kernel on each recorded QP, rebuilt by the package's builder: its counts
    (k,) and the moments it commands (k, 3: the previous ones plus the first move, eq 35)."""
    counts, moments = [], []
    for theta, schedule, ref in zip(qps["theta"], qps["schedule"], qps["refs"]):
        H, f, lower, upper = qp_builder.qp(theta, schedule, ref)
        x, _, iterations, _ = solve_qp(H, f, qp_builder.rows, lower, upper, cap)
        counts.append(iterations)
        moments.append(theta[6:9] + x[:3])
    return np.array(counts), np.array(moments)


def inside(box: Box, names: list[str], qps: dict) -> np.ndarray:
    """Which recorded QPs lie in ``box``: theta within its bounds, the scheduling point in
    the grid's hull (per variable, between its smallest and largest grid value)."""
    lower, upper = box.vectors(names)
    slack = INSIDE * np.maximum(np.abs(lower), np.abs(upper))
    ok = np.all((qps["theta"] >= lower - slack) & (qps["theta"] <= upper + slack), axis=1)
    for k, values in enumerate(box.grid):
        s = qps["schedule"][:, k]
        ok &= (s >= min(values) - 1e-12) & (s <= max(values) + 1e-12)
    return ok

