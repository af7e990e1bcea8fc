"""The EKF's disturbance channel: the force and moment acting on the vehicle, from its IMU.

With this channel the offset-free cascade takes its disturbances from the
estimator (one estimator, not two): the EKF already holds what is needed, the
attitude and the IMU biases, and sees the IMU at its own rate (500 Hz by default)
instead of the 10 Hz estimated state the cascade's observer differences.

Per IMU sample k (period h), with the bias-corrected readings ``w_k = gyro_k - b_g``
and ``f_k = accel_k - b_a`` and the inputs U the flight computer commanded:

- **force** (earth frame, as an acceleration, m/s^2): the accelerometer measures
  everything but gravity, so ``a_k = R_k (f_k - U1 e3 / m)`` *is* a measurement of
  the disturbance (with the drag the model leaves out, as the observer's does);
  ``d_f += alpha (a_k - d_f)``, ``alpha = 1 - exp(-h / tau_f)``: the steady-state
  Kalman filter of a random-walk disturbance measured directly. ``R_k`` is the
  attitude at mid-sample, propagated from the filter's attitude at the start of the
  controller sample with the corrected gyro.
- **moment** (body frame, N m), per axis the observer's own two-state model
  (:mod:`quadmpc.controllers.lpv_mpc.disturbance_observer`) at the IMU rate, the gyro measuring the
  rate::

      w+ = w + (h / I) (known(w) + d_m),  d_m+ = d_m,   measured: w_k

  ``known`` is eq 11's Euler equations (:func:`quadmpc.model.dynamics.euler_equations`) with the
  commanded moments and the gyroscopic term of the commanded rotor speeds; the gains place the error
  eigenvalues at exp(-h / tau_w), exp(-h / tau_m)
  (:func:`quadmpc.model.disturbance_estimate.observer_gains`).

The channel reads the filter's state but never writes it, so the 15-state EKF and
its consistency are as without it. Its cost: one pass over the sample's IMU readings.
"""

from __future__ import annotations

import math

import numpy as np

from .._numba.jit import jit
from ..model.mixer import SPIN, mixing_matrix, rotor_inputs
from ..model.disturbance_estimate import DisturbanceEstimate, observer_gains
from ..model.params import QuadrotorParams
from ..model.dynamics import euler_equations, plant_constants
from ..model.rotations import quat_exp, quat_matrix, quat_multiply


@jit
def disturbance_interval(q_start, imu, h, gyro_bias, accel_bias, constants, mix, rotor_speeds,
                         gains, rates, estimate):
    """Fold one controller sample's ``imu`` (n, 6) into ``estimate`` (6,) and ``rates`` (3,).

    ``q_start`` (4,) is the attitude at the sample's start; ``constants`` are
    :func:`quadmpc.model.dynamics.plant_constants`; the rotors spun at ``rotor_speeds`` (rad/s) over
    the sample, giving the inputs ``mix @ rotor_speeds^2`` (eq 13-14); ``gains`` = [alpha,
    L1 (3), L2 (3)]. ``estimate`` = [force as an acceleration (3, earth), moment (3, body)].
    """
    q, dq, qm, R = q_start.copy(), np.empty(4), np.empty(4), np.empty((3, 3))
    inputs = np.empty(4)
    omega_net = rotor_inputs(mix, SPIN, rotor_speeds, inputs)  # eq 12-14
    alpha = gains[0]
    thrust = inputs[0] / constants[0]
    for k in range(imu.shape[0]):
        wx, wy, wz = imu[k, 0] - gyro_bias[0], imu[k, 1] - gyro_bias[1], imu[k, 2] - gyro_bias[2]
        fx, fy = imu[k, 3] - accel_bias[0], imu[k, 4] - accel_bias[1]
        fz = imu[k, 5] - accel_bias[2] - thrust
        quat_exp(0.5 * h * wx, 0.5 * h * wy, 0.5 * h * wz, dq)
        quat_multiply(q, dq, qm)
        quat_matrix(qm, R)
        for i in range(3):
            a = R[i, 0] * fx + R[i, 1] * fy + R[i, 2] * fz
            estimate[i] += alpha * (a - estimate[i])
        quat_exp(h * wx, h * wy, h * wz, dq)
        quat_multiply(q, dq, qm)
        for i in range(4):
            q[i] = qm[i]
        rate_change = euler_equations(constants, rates[0], rates[1], rates[2], inputs,
                                      omega_net, estimate[3], estimate[4], estimate[5])
        measured = (wx, wy, wz)
        for i in range(3):
            predicted = rates[i] + h * rate_change[i]
            err = measured[i] - predicted
            rates[i] = predicted + gains[1 + i] * err
            estimate[3 + i] += gains[4 + i] * err


class DisturbanceChannel:
    """The force and moment disturbance estimates of one flight (module docstring).

    Parameters
    ----------
    imu_dt : float
        IMU period h (s).
    force_time_constant, moment_time_constant, rate_time_constant : float
        Time constants (s) of the force filter, the moment estimate's error and the
        rate estimate's error.
    """

    def __init__(self, imu_dt: float, force_time_constant: float,
                 moment_time_constant: float, rate_time_constant: float):
        self.h = imu_dt
        self._taus = (force_time_constant, moment_time_constant, rate_time_constant)
        self._vehicle = None
        self.reset(np.zeros(3))

    def reset(self, rates: np.ndarray) -> None:
        """Start a flight at body ``rates`` (rad/s) with no disturbance believed."""
        self._rates = np.array(rates, float)
        self._estimate = np.zeros(6)
        self._rotor_speeds = None

    @property
    def estimate(self) -> DisturbanceEstimate:
        """The force (as an earth-frame acceleration) and moment believed now."""
        return DisturbanceEstimate(self._estimate[:3].copy(), self._estimate[3:].copy())

    def observe_inputs(self, params: QuadrotorParams, rotor_speeds: np.ndarray) -> None:
        """The vehicle (nominal parameters) and the rotor speeds flown over the next IMU block."""
        if self._vehicle is not params:
            self._set_vehicle(params)
        self._rotor_speeds = np.asarray(rotor_speeds, float)

    def _set_vehicle(self, params: QuadrotorParams) -> None:
        tau_f, tau_m, tau_w = self._taus
        h = self.h
        z_w, z_m = math.exp(-h / tau_w), math.exp(-h / tau_m)
        gains = [observer_gains(z_w, z_m, h / i) for i in params.inertia]
        self._gains = np.array([1.0 - math.exp(-h / tau_f), *[g[0] for g in gains],
                                *[g[1] for g in gains]])
        self._constants = plant_constants(params)
        self._mix = np.ascontiguousarray(mixing_matrix(params))
        self._vehicle = params

    def update(self, q_start: np.ndarray, imu: np.ndarray, gyro_bias: np.ndarray,
               accel_bias: np.ndarray) -> None:
        """Fold in one controller sample's IMU readings, starting from attitude ``q_start``.

        Without inputs (an estimator used outside the simulator) nothing is estimated.
        """
        if self._rotor_speeds is None or imu.shape[0] == 0:
            return
        disturbance_interval(q_start, imu, self.h, gyro_bias, accel_bias, self._constants,
                             self._mix, self._rotor_speeds, self._gains, self._rates,
                             self._estimate)
