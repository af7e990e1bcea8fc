"""Flight metrics (SPEC section 7): tracking RMSE, peaks, rotor margins, timing."""

from __future__ import annotations

import math

import numpy as np

from ..model.params import RPM_TO_RAD_S


def rmse(error: np.ndarray) -> float:
    """Root mean square of ``error`` (NaN for an empty array)."""
    error = np.asarray(error, float)
    return float(np.sqrt(np.mean(error * error))) if error.size else math.nan


def tracking_rmse(log, t_from: float = 0.0, t_to: float = math.inf) -> dict[str, float]:
    """RMSE of x, y, z (m) and yaw (deg) against the reference for ``t_from`` <= t <
    ``t_to`` (s)."""
    keep = (log.t >= t_from - 1e-9) & (log.t < t_to - 1e-9)
    err = log.state[keep, 6:9] - log.ref_position[keep]
    yaw_err = log.state[keep, 11] - log.ref_yaw[keep]
    return {"x": rmse(err[:, 0]), "y": rmse(err[:, 1]), "z": rmse(err[:, 2]),
            "yaw_deg": math.degrees(rmse(yaw_err))}


def max_position_error(log) -> float:
    """Largest Euclidean distance from the reference (m)."""
    if not log.t.size:
        return math.nan
    return float(np.max(np.linalg.norm(log.state[:, 6:9] - log.ref_position, axis=1)))


def rotor_margin_rpm(log, params) -> float:
    """Smallest distance (rpm) of any commanded rotor speed to its nearer limit.

    Negative when a commanded speed lies outside [min, max].
    """
    rpm = log.rotor_speeds / RPM_TO_RAD_S
    if not rpm.size:
        return math.nan
    return float(min(np.min(rpm - params.rotor_min_rpm), np.min(params.rotor_max_rpm - rpm)))


def saturated_fraction(log, params, tol_rpm: float = 0.5) -> float:
    """Fraction of samples in which some commanded rotor is beyond a limit by > ``tol_rpm``."""
    rpm = log.rotor_speeds / RPM_TO_RAD_S
    if not rpm.size:
        return math.nan
    out = (rpm < params.rotor_min_rpm - tol_rpm) | (rpm > params.rotor_max_rpm + tol_rpm)
    return float(np.mean(out.any(axis=1)))


def timing_stats(solve_us: np.ndarray) -> dict[str, float]:
    """Median, 99th percentile and max of per-step solve times (us)."""
    if not solve_us.size:
        return {"median": math.nan, "p99": math.nan, "max": math.nan}
    return {"median": float(np.median(solve_us)), "p99": float(np.percentile(solve_us, 99)),
            "max": float(np.max(solve_us))}


NO_RMSE = {"x": math.nan, "y": math.nan, "z": math.nan, "yaw_deg": math.nan}
"""The tracking RMSE of a failed flight: not a number, never one that reads as perfect."""


def flight_metrics(result, steady_from: float = 20.0) -> dict:
    """Every metric of one flight as a JSON-ready dict.

    A flight that failed (``status != "ok"``) gets NaN tracking RMSE: it did not
    fly the scenario, so no number may compare it with one that did.
    """
    log, p = result.log, result.params
    rpm = log.rotor_speeds / RPM_TO_RAD_S
    saturated = saturated_fraction(log, p)
    ok = result.status == "ok"
    return {
        "status": result.status,
        "reason": result.reason,
        "failed_at": None if math.isnan(result.failed_at) else result.failed_at,
        "rmse": tracking_rmse(log) if ok else dict(NO_RMSE),
        "rmse_steady": tracking_rmse(log, steady_from) if ok else dict(NO_RMSE),
        "max_position_error": max_position_error(log),
        "rotor_rpm_min": float(np.min(rpm)) if rpm.size else math.nan,
        "rotor_rpm_max": float(np.max(rpm)) if rpm.size else math.nan,
        "rotor_margin_rpm": rotor_margin_rpm(log, p),
        "saturated_fraction": saturated,
        "u1_limited_steps": int(np.sum(log.u1_limited)),
        "qp_fallbacks": int(np.sum(log.fallback)),
        "saturation_time_s": saturated * float(log.t.size) * _sample_time(log),
        "mpc_solve_us": timing_stats(log.solve_us),
        "controller_step_us": timing_stats(log.step_us),
        "estimation": estimation_metrics(log),
    }


def estimation_metrics(log) -> dict | None:
    """RMSE of the estimate per group and the mean NEES / NIS; None without an estimator.

    Groups: position (m), velocity (m/s, earth frame), attitude (deg: roll, pitch and
    yaw, yaw on its nearest branch), body rates (rad/s), gyro bias (rad/s) and
    accelerometer bias (m/s^2, when the estimator has them).
    """
    from ..model.dynamics import earth_velocity

    if not log.t.size or np.isnan(log.estimate).all():
        return None
    est, true = log.estimate, log.state
    v_est = np.array([earth_velocity(s) for s in est])
    attitude = est[:, 9:12] - true[:, 9:12]
    attitude = (attitude + np.pi) % (2.0 * np.pi) - np.pi
    out = {"position": rmse(est[:, 6:9] - true[:, 6:9]),
           "velocity": rmse(v_est - log.velocity),
           "attitude_deg": math.degrees(rmse(attitude)),
           "rates": rmse(est[:, 3:6] - true[:, 3:6]),
           "gyro_bias": rmse(log.bias_estimate[:, :3] - log.bias_true[:, :3]),
           "accel_bias": rmse(log.bias_estimate[:, 3:] - log.bias_true[:, 3:]),
           "nees_mean": float(np.nanmean(log.nees)) if not np.isnan(log.nees).all()
           else math.nan,
           "nis_mean": float(np.nanmean(log.nis)) if not np.isnan(log.nis).all() else math.nan}
    return out


def _sample_time(log) -> float:
    return float(log.t[1] - log.t[0]) if log.t.size > 1 else 0.0


def flat_metrics(m: dict) -> dict:
    """The metrics of :func:`flight_metrics` as one flat row (comparison and campaign tables)."""
    r, s = m["rmse"], m["rmse_steady"]
    return {"status": m["status"], "reason": m["reason"],
            "failed_at": math.nan if m["failed_at"] is None else m["failed_at"],
            "rmse_x": r["x"], "rmse_y": r["y"], "rmse_z": r["z"], "rmse_yaw_deg": r["yaw_deg"],
            "rmse_3d": math.sqrt(r["x"] ** 2 + r["y"] ** 2 + r["z"] ** 2),
            "steady_x": s["x"], "steady_y": s["y"], "steady_z": s["z"],
            "steady_yaw_deg": s["yaw_deg"],
            "steady_3d": math.sqrt(s["x"] ** 2 + s["y"] ** 2 + s["z"] ** 2),
            "max_position_error": m["max_position_error"],
            "rotor_margin_rpm": m["rotor_margin_rpm"],
            "saturation_time_s": m["saturation_time_s"], "qp_fallbacks": m["qp_fallbacks"],
            "step_us_median": m["controller_step_us"]["median"],
            "step_us_p99": m["controller_step_us"]["p99"],
            **{f"est_{k}": v for k, v in (m["estimation"] or dict.fromkeys(
                ("position", "attitude_deg", "nees_mean"), math.nan)).items()
               if k in ("position", "attitude_deg", "nees_mean")}}
