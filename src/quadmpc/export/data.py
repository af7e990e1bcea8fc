"""What the exported C step is built from: every number taken from the package at export.

Nothing here is typed by hand: the LPV model's affine basis is the package's own model
function (``lpv_model``, or ``lag_model`` with the motor lag, of
:mod:`quadmpc.controllers.lpv_mpc`) evaluated at the origin and at unit
scheduling points (exact, since A and B are affine in the state and the rotor speed, and
checked at a random point), the rotor-limit rows and bounds are the package's
(:attr:`AttitudeMpc.constraint_rows`, ``_attitude_mpc_kernel.rotor_bounds``, their affine
coefficients read the same way), and weights, gains, limits, mixer and observer gains are
the arrays the compiled flight passes its kernels (``kernel_arguments``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadmpc.controllers.lpv_mpc._attitude_mpc_kernel import lpv_model, rotor_bounds
from quadmpc.controllers.lpv_mpc.attitude_mpc import OUTPUT_MATRIX
from quadmpc.controllers.lpv_mpc.cascade import OffsetFreeCascade
from quadmpc.model.mixer import SPIN, inverse_mixing_matrix
from quadmpc.controllers.lpv_mpc.disturbance_observer import DisturbanceObserver, OffsetFreeSettings
from quadmpc.controllers.lpv_mpc._qp_kernel import DEPENDENCE, MAX_ITERATIONS, TOLERANCE
from quadmpc.controllers.registry import make_controller
from quadmpc.validation import ConfigError

EXPORTABLE = ("lpv-mpc-of", "lpv-mpc")
"""The controllers ``quadmpc export`` writes as C (the cascade's two variants)."""
AFFINE_CHECK = 1e-12
"""Largest relative mismatch allowed between the package's model and its affine basis at a
random scheduling point (a model that is not affine in the scheduling variables is refused)."""
SINGLE_QP_TOLERANCE = 1e-6
"""The QP's violation and dependence tolerances in float32 builds (the package's 1e-10
is below single precision's resolution of the O(1) scaled rotor rows)."""
MODEL_STATES = 6
"""[phi, phi_dot, theta, theta_dot, psi, psi_dot]: what ``qmpc_step`` builds from the state."""
SERIES_TOLERANCE = 1e-18
"""Zero-order-hold series tolerance (quadmpc.controllers.lpv_mpc._attitude_mpc_kernel)."""


@dataclass(frozen=True)
class ExportData:
    """Sizes and arrays of one exported controller (the fields of ``qmpc_params``)."""

    sizes: dict
    arrays: dict
    scenario: str
    controller: str = "lpv-mpc-of"


def _affine_basis(c: np.ndarray, nx: int) -> tuple[np.ndarray, ...]:
    """(A0, B0, sched, Ap, Bp): the package's lpv_model at z = [x, Omega] = 0 and the change
    along each unit z_i that changes it; verified at a random point."""
    zero = np.zeros(nx)
    A0, B0 = (np.array(m) for m in lpv_model(c, zero, 0.0))
    sched, Ap, Bp = [], [], []
    for i in range(nx + 1):
        z = np.zeros(nx + 1)
        z[i] = 1.0
        A, B = lpv_model(c, z[:nx], z[nx])
        dA, dB = np.array(A) - A0, np.array(B) - B0
        if np.any(dA != 0.0) or np.any(dB != 0.0):
            sched.append(i)
            Ap.append(dA)
            Bp.append(dB)
    rng = np.random.default_rng(0)
    z = rng.uniform(-5.0, 5.0, nx + 1) * np.r_[np.ones(nx), 300.0]
    A, B = lpv_model(c, z[:nx], z[nx])
    A_aff = A0 + sum(z[i] * a for i, a in zip(sched, Ap))
    B_aff = B0 + sum(z[i] * b for i, b in zip(sched, Bp))
    scale = max(np.abs(A).max(), np.abs(B).max(), 1.0)
    if max(np.abs(A - A_aff).max(), np.abs(B - B_aff).max()) > AFFINE_CHECK * scale:
        raise ConfigError("export: the attitude model is not affine in its scheduling "
                          "variables; the exporter cannot express it")
    return A0, B0, np.array(sched, dtype=int), np.array(Ap), np.array(Bp)


def _pattern(A0: np.ndarray, Ap: np.ndarray) -> np.ndarray:
    """(row, column) of every entry of A(rho) that can be nonzero, column by column, rows
    ascending (the discretization's products skip the others)."""
    nonzero = (A0 != 0.0) | np.any(np.reshape(Ap, (-1, *A0.shape)) != 0.0, axis=0)
    return np.array([(r, c) for c in range(A0.shape[1]) for r in range(A0.shape[0])
                     if nonzero[r, c]], dtype=int).reshape(-1, 2)


def _constraint_data(cascade: OffsetFreeCascade, horizon: int) -> dict:
    """Per-row data of the rotor-limit constraints: Eu (the rows' moment columns), e1, lo, hi
    with ``lo - e1 u1 - Eu u_prev <= rows dU <= hi - ...``, read off the package's rows and
    bounds (affine in u1 and u_prev) and checked against its block pattern."""
    rows = cascade.mpc.constraint_rows
    *_, minv_scaled, lower_sq, _ = cascade.mpc.kernel_arguments()
    nu = rows.shape[1] // horizon
    nr = rows.shape[0] // horizon
    Eu = rows[:nr, :nu].copy()
    for j in range(horizon):
        for i in range(horizon):
            block = rows[nr * j:nr * (j + 1), nu * i:nu * (i + 1)]
            if not np.array_equal(block, Eu if i <= j else np.zeros_like(Eu)):
                raise ConfigError("export: the rotor-limit rows are not the cumulative "
                                  "pattern the exporter expects")
    lo0, hi0 = rotor_bounds(0.0, np.zeros(nu), minv_scaled, lower_sq, horizon)
    lo1, _ = rotor_bounds(1.0, np.zeros(nu), minv_scaled, lower_sq, horizon)
    e1 = lo0[:nr] - lo1[:nr]
    u_prev = np.random.default_rng(1).normal(size=nu) * 0.01
    lo, hi = rotor_bounds(2.0, u_prev, minv_scaled, lower_sq, horizon)
    expect = lo0[:nr] - e1 * 2.0 - Eu @ u_prev
    if not np.allclose(np.tile(expect, horizon), lo, rtol=0, atol=1e-12):
        raise ConfigError("export: the rotor bounds are not affine in U1 and the last moments")
    return {"Eu": Eu, "e1": e1, "lo": lo0[:nr].copy(), "hi": hi0[:nr].copy()}


def controller_data(scenario, precision: str = "float64",
                    max_iterations: int = MAX_ITERATIONS) -> ExportData:
    """The sizes and arrays of ``scenario``'s lpv-mpc-of (or lpv-mpc) step, from the
    package's own objects. The paper's ``lpv-mpc`` is the same sample without disturbance
    estimates: its observer runs with zero disturbance gains (its estimates stay zero).

    Raises
    ------
    ConfigError
        ``--controller`` is not lpv-mpc-of, or the controller is not one the C can express
        (another QP solver than the compiled one, the EKF's disturbances as its source).
    """
    if scenario.controller not in EXPORTABLE:
        raise ConfigError(f"--controller: only {' and '.join(EXPORTABLE)} can be exported, "
                          f"got {scenario.controller}")
    if scenario.mpc.solver != "compiled":
        raise ConfigError(f"mpc.solver: the export flies the compiled QP; got "
                          f"{scenario.mpc.solver!r}")
    source, est = scenario.offset_free.disturbance_source, scenario.estimator
    if source == "estimator" or (source == "auto" and est.kind == "ekf" and est.disturbances):
        raise ConfigError("offset_free.disturbance_source: the export has only its own "
                          "observer; set it to 'observer'")
    cascade = make_controller(scenario)
    c, _, w_y, w_u, period, euler, horizon, _, _, _ = cascade.mpc.kernel_arguments()
    if isinstance(cascade, OffsetFreeCascade):
        observer = cascade.observer
    else:  # lpv-mpc: no estimate; the observer's arrays with zero disturbance gains
        observer = DisturbanceObserver(scenario.model_params, OffsetFreeSettings(
            estimate_force=False, estimate_moment=False), period)
    _, _, _, _, l1, l2, scale, mix, obs_period = observer.kernel_arguments()
    nx = OUTPUT_MATRIX.shape[1]
    if nx != MODEL_STATES:  # the engine is generic; its glue maps the 6-state model only
        raise ConfigError(f"export: the attitude model has {nx} states; the export maps the "
                          f"measured state into a {MODEL_STATES}-state model only")
    A0, B0, sched, Ap, Bp = _affine_basis(c, nx)
    nu = B0.shape[1]
    pattern = _pattern(A0, Ap)
    constraints = _constraint_data(cascade, horizon)
    nr = constraints["Eu"].shape[0]
    k1, k2 = cascade._gains
    v = cascade._vehicle
    single = precision == "float32"
    if obs_period != period:
        raise ConfigError("export: the observer must run at the inner period")
    arrays = {
        "mass": c[0], "gravity": c[1], "ixx": c[2], "iyy": c[3], "izz": c[4], "jtp": c[5],
        "A0": A0, "Ap": Ap if len(sched) else np.zeros((1, nx, nx)),
        "B0": B0, "Bp": Bp if len(sched) else np.zeros((1, nx, nu)),
        "sched": sched if len(sched) else np.zeros(1, int),
        "a_row": pattern[:, 0], "a_col": pattern[:, 1],
        "Cq": OUTPUT_MATRIX, "period": period, "euler": int(euler),
        "series_tolerance": SERIES_TOLERANCE, "w_y": w_y, "w_u": w_u,
        **constraints,
        "qp_tolerance": SINGLE_QP_TOLERANCE if single else TOLERANCE,
        "qp_dependence": SINGLE_QP_TOLERANCE if single else DEPENDENCE,
        "ratio": cascade._ratio, "ramp": int(cascade._ramp), "k1": k1, "k2": k2,
        "max_tilt": v[2], "thrust_min": v[3], "thrust_max": v[4], "outer_period": v[5],
        "max_closing_speed": v[6] if math.isfinite(v[6]) else 1e30,
        "mix": mix, "minv": np.asarray(inverse_mixing_matrix(scenario.model_params)),
        "spin": SPIN, "obs_l1": l1, "obs_l2": l2, "obs_scale": scale,
    }
    sizes = {"NX": nx, "NU": nu, "NY": OUTPUT_MATRIX.shape[0], "NP": len(sched),
             "NNZ": len(pattern), "N": horizon, "NR": nr, "NQ": OUTPUT_MATRIX.shape[0],
             "STATE_CONSTRAINTS": 0,
             "MAX_ITERATIONS": max_iterations, "SINGLE": int(single)}
    return ExportData(sizes=sizes, arrays=arrays, scenario=scenario.label,
                      controller=scenario.controller)
