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
from dataclasses import dataclass, field

import numpy as np

from quadmpc.controllers.lpv_mpc._actuator_mpc_kernel import lag_model, spinning_moments_of
from quadmpc.controllers.lpv_mpc._attitude_mpc_kernel import lpv_model, rotor_bounds
from quadmpc.controllers.lpv_mpc._qp_kernel import DEPENDENCE, TOLERANCE
from quadmpc.controllers.lpv_mpc.attitude_mpc import OUTPUT_MATRIX
from quadmpc.controllers.lpv_mpc.cascade import OffsetFreeCascade
from quadmpc.controllers.lpv_mpc.disturbance_observer import (DisturbanceObserver,
                                                              OffsetFreeSettings)
from quadmpc.controllers.registry import controllers_in, make_controller
from quadmpc.model.mixer import SPIN, inverse_mixing_matrix
from quadmpc.export.zoh import check_block_zoh, disc_pattern, zoh_tables
from quadmpc.validation import ConfigError

DEFAULT_CONTROLLER = "lpv-mpc-of"
"""What ``quadmpc export`` writes unless told."""


def exportable() -> tuple[str, ...]:
    """The controllers ``quadmpc export`` writes as C (the registry's ``export`` list, read
    when asked, so an entry registered later counts: the cascade's two variants), the
    default first."""
    return tuple(sorted(controllers_in("export"), key=lambda name: name != DEFAULT_CONTROLLER))


EXPORTABLE = exportable()
""":func:`exportable` as the package registers it (kept for earlier callers)."""
AFFINE_CHECK = 1e-12
"""Largest relative mismatch allowed between the package's model and its affine basis at a
random scheduling point (a model that is not affine in the scheduling variables is refused)."""
SINGLE_QP_TOLERANCE = 1e-6
"""The QP's violation and dependence tolerances in float32 builds (the package's 1e-10
is below single precision's resolution of the O(1) scaled rotor rows)."""
MODEL_STATES = 6
"""[phi, phi_dot, theta, theta_dot, psi, psi_dot]: what ``qmpc_step`` builds from the state;
the model's further states (the lag's) come from the rotor speeds spinning."""
WORST_RATE = 20.0
"""rad/s: the largest Euler rate the worst-case FLOP count assumes (it sets how many terms
the zero-order hold's series takes, docs/export.md)."""
@dataclass(frozen=True)
class ExportData:
    """Sizes and arrays of one exported controller (the fields of ``qmpc_params``)."""

    sizes: dict
    arrays: dict
    scenario: str
    controller: str = DEFAULT_CONTROLLER
    figures: dict = field(default_factory=dict)
    """What the FLOP count needs beyond the sizes (the ZOH's terms at the worst rates, ...)."""

    @property
    def flop_sizes(self) -> dict:
        """The sizes and figures :mod:`quadmpc.export.flops` counts from."""
        return {**self.sizes, **self.figures}


def model_function(c: np.ndarray, tau: float):
    """The package's continuous attitude model as ``f(x6, Omega) -> (A, G)``: the
    actuator-aware ``lag_model`` (G = [commanded moments, moment disturbance]) when the
    controller models the motor lag ``tau`` > 0, else eq 25-26's ``lpv_model`` (G = B; the
    disturbance then enters with the inputs)."""
    if tau > 0.0:
        return lambda x, omega: tuple(np.array(m) for m in lag_model(c, x, omega, tau))
    return lambda x, omega: tuple(np.array(m) for m in lpv_model(c, x, omega))


def _affine_basis(model) -> tuple[np.ndarray, ...]:
    """(A0, G0, sched, Ap, Gp): the package's ``model`` at z = [x, Omega] = 0 and the change
    along each unit z_i that changes it; verified at a random point. ``sched`` indexes the
    C's z = [model state (NX), Omega]: an attitude state by its index, Omega by NX."""
    nz = MODEL_STATES + 1
    A0, G0 = model(np.zeros(MODEL_STATES), 0.0)
    nx = A0.shape[0]
    sched, Ap, Gp = [], [], []
    for i in range(nz):
        z = np.zeros(nz)
        z[i] = 1.0
        A, G = model(z[:MODEL_STATES], z[MODEL_STATES])
        dA, dG = A - A0, G - G0
        if np.any(dA != 0.0) or np.any(dG != 0.0):
            sched.append(i if i < MODEL_STATES else nx)
            Ap.append(dA)
            Gp.append(dG)
    z = np.random.default_rng(0).uniform(-5.0, 5.0, nz) * np.r_[np.ones(MODEL_STATES), 300.0]
    A, G = model(z[:MODEL_STATES], z[MODEL_STATES])
    rho = [z[i] if i < MODEL_STATES else z[MODEL_STATES] for i in sched]
    A_aff = A0 + sum(r * a for r, a in zip(rho, Ap))
    G_aff = G0 + sum(r * g for r, g in zip(rho, Gp))
    scale = max(np.abs(A).max(), np.abs(G).max(), 1.0)
    if max(np.abs(A - A_aff).max(), np.abs(G - G_aff).max()) > AFFINE_CHECK * scale:
        raise ConfigError("export: the attitude model is not affine in its scheduling "
                          "variables; the exporter cannot express it")
    return A0, G0, np.array(sched, dtype=int), np.array(Ap), np.array(Gp)


def _affine_entries(Ap: np.ndarray, sched: np.ndarray) -> dict:
    """The scheduled entries of A as lists (parameter, row, column, coefficient): A(rho) =
    A0 + sum rho_p A_p touches only these (the rate block W)."""
    entries = [(k, i, j, Ap[k, i, j]) for k in range(len(sched))
               for i in range(Ap.shape[1]) for j in range(Ap.shape[2]) if Ap[k, i, j] != 0.0]
    if not entries:
        entries = [(0, 0, 0, 0.0)]
    k, i, j, v = (np.array(c) for c in zip(*entries))
    return {"aff_p": k.astype(int), "aff_i": i.astype(int), "aff_j": j.astype(int),
            "aff_v": v.astype(float)}


def _check_models_exportable(cascade) -> None:
    """Refuse the lag rule's delay prediction and the observer's drag model, which the C step
    does not have (docs/controllers.md, "Agile flight" items 5-6)."""
    from quadmpc.controllers.lpv_mpc._actuator_mpc_kernel import CONTROL_DELAY
    from quadmpc.controllers.lpv_mpc.disturbance_observer import DRAG

    if cascade.mpc.kernel_arguments()[0].shape[0] > CONTROL_DELAY:
        raise ConfigError("offset_free.control_delay: the exported step does not predict over "
                          "the control delay; set offset_free.control_delay = 0")
    observer = getattr(cascade, "observer", None)  # the paper's cascade has none
    if observer is not None and observer.kernel_arguments()[0].shape[0] > DRAG:
        raise ConfigError("offset_free.drag_model: the exported observer has no rotor-drag "
                          "model; set offset_free.drag_model = false")


def _check_weights(w_y: np.ndarray, horizon: int) -> None:
    """The exported cost needs the output weights the same at every step but the last (the
    package's Q, then S): ConfigError otherwise."""
    steps = np.reshape(w_y, (horizon, -1))
    if not np.all(steps[:-1] == steps[0]):
        raise ConfigError("export: the output weights must be the same at every horizon step "
                          "but the last")


def _worst_points(omega: float) -> list:
    """Scheduling points (x6, Omega) where the zero-order hold's series is longest: Euler
    rates of :data:`WORST_RATE` of either sign, the largest net rotor speed; and a random
    one (the exporter checks the block series against expm there)."""
    points = []
    for signs in ((1, 1, 1), (1, -1, 1), (-1, 1, -1), (1, 1, -1)):
        x = np.zeros(MODEL_STATES)
        x[1::2] = WORST_RATE * np.array(signs, float)
        points += [(x, omega), (x, -omega)]
    rng = np.random.default_rng(2)
    points.append((rng.uniform(-1.0, 1.0, MODEL_STATES) * 3.0, 0.3 * omega))
    return points


def _constraint_data(rows: np.ndarray, minv_scaled: np.ndarray, lower_sq: float,
                     horizon: int) -> dict:
    """Per-row data of the rotor-limit constraints: Eu (the rows' moment columns), e1, lo, hi
    with ``lo - e1 u1 - Eu u_prev <= rows dU <= hi - ...``, read off the package's rows and
    bounds (affine in u1 and u_prev) and checked against its block pattern."""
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


def _lag_start(mixing: np.ndarray, c: np.ndarray, nl: int) -> dict:
    """How the lag states start from the rotor speeds spinning: ``lag_mix`` (NL, 4) maps
    Omega^2 to the spinning moments (``spinning_moments_of``, read at unit Omega^2) and
    ``lag_inertia`` divides them (the states are m_k / I_k, ``lag_qp_data``)."""
    if nl == 0:
        return {"lag_mix": np.zeros((1, 4)), "lag_inertia": np.ones(1)}
    columns = [np.array(spinning_moments_of(mixing, np.eye(4)[i])) for i in range(4)]
    return {"lag_mix": np.column_stack(columns)[:nl], "lag_inertia": np.asarray(c[2:2 + nl])}


def _check_exportable(scenario) -> None:
    names = exportable()
    if scenario.controller not in names:
        raise ConfigError(f"--controller: only {' and '.join(names)} can be exported, "
                          f"got {scenario.controller}")
    if scenario.mpc.solver != "compiled":
        raise ConfigError(f"mpc.solver: the export flies the compiled QP; got "
                          f"{scenario.mpc.solver!r}")
    of = scenario.offset_free
    source, est = of.disturbance_source, scenario.estimator
    if scenario.controller == "lpv-mpc-of" and (
            source == "estimator" or (source == "auto" and est.kind == "ekf"
                                      and est.disturbances)):
        raise ConfigError("offset_free.disturbance_source: the export has only its own "
                          "observer; set it to 'observer'")
    if scenario.controller == "lpv-mpc-of" and (of.preview or (of.large_angle_model
                                                         and of.motor_model)):
        raise ConfigError("offset_free.preview: the exported step holds its references and "
                          "predicts axis by axis; set offset_free.preview = false and "
                          "offset_free.large_angle_model = false")
    if scenario.controller == "lpv-mpc-of" and of.rotor_speeds != "measured":
        raise ConfigError("offset_free.rotor_speeds: the exported step takes the measured "
                          "rotor speeds; set it to 'measured'")


def _observer_arrays(scenario, cascade) -> tuple:
    """(l1, l2, scale, mix) of the cascade's observer; the paper's ``lpv-mpc`` estimates
    nothing: the observer's arrays with zero disturbance gains (its estimates stay zero)."""
    if isinstance(cascade, OffsetFreeCascade):
        observer = cascade.observer
    else:
        observer = DisturbanceObserver(scenario.model_params, OffsetFreeSettings(
            estimate_force=False, estimate_moment=False), cascade.sample_time)
    _, _, _, _, l1, l2, scale, mix, obs_period = observer.kernel_arguments()
    if obs_period != cascade.sample_time:
        raise ConfigError("export: the observer must run at the inner period")
    return l1, l2, scale, mix


def _cascade_arrays(scenario, cascade) -> dict:
    """The arrays around the MPC step: the outer loop's rates, gains and vehicle limits,
    the mixer and the offset-free observer."""
    l1, l2, scale, mix = _observer_arrays(scenario, cascade)
    (k1, k2), v = cascade._gains, cascade._vehicle
    return {"ratio": cascade._ratio, "ramp": int(cascade._ramp), "k1": k1, "k2": k2,
            "max_tilt": v[2], "thrust_min": v[3], "thrust_max": v[4], "outer_period": v[5],
            "max_closing_speed": v[6] if math.isfinite(v[6]) else 1e30,
            "mix": mix, "minv": np.asarray(inverse_mixing_matrix(scenario.model_params)),
            "spin": SPIN, "obs_l1": l1, "obs_l2": l2, "obs_scale": scale}


def controller_data(scenario, precision: str = "float64",
                    max_iterations: int | None = None) -> ExportData:
    """The sizes and arrays of ``scenario``'s lpv-mpc-of (or lpv-mpc) step, from the
    package's own objects; the QP cap is the scenario's ``mpc.qp_max_iterations`` unless
    ``max_iterations`` is given. The paper's ``lpv-mpc`` is the same sample without disturbance
    estimates: its observer runs with zero disturbance gains (its estimates stay zero).

    Raises
    ------
    ConfigError
        ``--controller`` is not lpv-mpc-of, or the controller is not one the C can express
        (another QP solver than the compiled one, the EKF's disturbances as its source,
        predicted rotor speeds).
    """
    _check_exportable(scenario)
    cascade = make_controller(scenario)
    _check_models_exportable(cascade)
    c, _, w_y, w_u, model_period, euler, horizon, minv_scaled, lower_sq, rows, mixing, tau, \
        own_cap = cascade.mpc.kernel_arguments()
    max_iterations = own_cap if max_iterations is None else max_iterations
    period = cascade.sample_time
    model = model_function(c, tau)
    A0, G0, sched, Ap, Gp = _affine_basis(model)
    nx, ng = A0.shape[0], G0.shape[1]
    nu = rows.shape[1] // horizon
    omega_max = 0.5 * float(np.sum(np.abs(SPIN))) * scenario.model_params.rotor_max
    zoh = zoh_tables(A0, G0, Ap, Gp, model_period, tau, nu)
    terms = check_block_zoh(model, zoh, (nx, nu, ng - nu), model_period,
                            _worst_points(omega_max))
    _check_weights(w_y, horizon)
    affine = _affine_entries(Ap if len(sched) else np.zeros((1, nx, nx)), sched)
    constraints = _constraint_data(rows, minv_scaled, lower_sq, horizon)
    nr = constraints["Eu"].shape[0]
    single = precision == "float32"
    arrays = {
        "mass": c[0], "gravity": c[1], "ixx": c[2], "iyy": c[3], "izz": c[4], "jtp": c[5],
        "A0": A0, "G0": G0, "sched": sched if len(sched) else np.zeros(1, int), **affine,
        "Cq": np.hstack([OUTPUT_MATRIX, np.zeros((OUTPUT_MATRIX.shape[0],
                                                   nx - OUTPUT_MATRIX.shape[1]))]),
        "period": period, "model_period": model_period,
        "stride": cascade.mpc_settings.stride, "euler": int(euler and tau <= 0.0),
        **zoh, **disc_pattern(zoh, (nx, nu, ng - nu), bool(euler and tau <= 0.0)),
        **_lag_start(mixing, c, nx - MODEL_STATES), "w_y": w_y, "w_u": w_u, **constraints,
        "qp_tolerance": SINGLE_QP_TOLERANCE if single else TOLERANCE,
        "qp_dependence": SINGLE_QP_TOLERANCE if single else DEPENDENCE,
        **_cascade_arrays(scenario, cascade),
    }
    sizes = {"NX": nx, "NU": nu, "ND": ng - nu, "NL": nx - MODEL_STATES,
             "NY": OUTPUT_MATRIX.shape[0], "NP": len(sched),
             "NAFF": len(affine["aff_v"]), "NB": zoh["zidx"].shape[0],
             "ZS": zoh["zc"].shape[1], "ZK": zoh["zc"].shape[0], "NPL": len(zoh["pl_row"]),
             "NDZ": 0, "N": horizon, "NR": nr, "NQ": OUTPUT_MATRIX.shape[0],
             "STATE_CONSTRAINTS": 0,
             "MAX_ITERATIONS": max_iterations, "SINGLE": int(single)}
    sizes["NDZ"] = len(arrays["dz_row"])
    figures = {"ZOH_TERMS": terms, "ZOH_PLACED": 18 * len(zoh["pl_row"]),
               "AFFINE_NNZ": int(np.count_nonzero(affine["aff_v"])),
               "EULER": arrays["euler"]}
    return ExportData(sizes=sizes, arrays=arrays, scenario=scenario.label,
                      controller=scenario.controller, figures=figures)
