"""Issue 9: the offset-free cascade (discrete outer loop, disturbance observer), the yaw
branch, and the physical control delay."""

import math
from dataclasses import replace

import numpy as np
import pytest

from quadmpc.controllers.lpv_mpc.attitude_mpc import OUTPUT_MATRIX, MpcSettings, lpv_matrices
from quadmpc.controllers.lpv_mpc.cascade import OffsetFreeCascade
from quadmpc.controllers.interface import ControlCommand
from quadmpc.environment.paper_disturbance import DisturbanceSettings
from quadmpc.environment.faults import FaultSettings, delay_steps
from quadmpc.environment.wind import WindSettings
from quadmpc.plants.rigid_body import RigidBodyPlant
from quadmpc.controllers.lpv_mpc.disturbance_observer import (OffsetFreeSettings,
                                                              augmented_detectable, error_matrix)
from quadmpc.model.disturbance_estimate import observer_gains
from quadmpc.model.linearization import discretize
from quadmpc.model.params import QuadrotorParams
from quadmpc.controllers.lpv_mpc.position import (closing_limited_error, discrete_error_gains,
                                                  error_gains, sampled_eigenvalues)
from quadmpc.controllers.registry import CONTROLLERS, make_controller
from quadmpc.scenarios import builtin, simulate
from quadmpc.model.state import PSI
from quadmpc.simulation.envelope import Envelope


TENTH_SECOND = OffsetFreeSettings(
    inner_period=None, horizon_time=None, motor_model=False, outer_period=0.1,
    poles_xy=(-4.0, -6.0), poles_z=(-12.0, -18.0), attitude_q=(100.0, 100.0, 10.0),
    attitude_r=(1.156e-5, 1.156e-5, 3.6e-5), attitude_s=(200.0, 200.0, 20.0))
"""lpv-mpc-of's defaults before the actuator-aware ones (0.1 s, no lag model; R = I in N m)."""


@pytest.mark.parametrize("poles,expected", [((-1.0, -2.0), [0.697, -0.057]),
                                            ((-2.0, -3.0), [-1.000, 0.0]),
                                            ((-3.0, -4.0), [-2.15, 0.0])])
def test_the_papers_continuous_gains_sampled_at_0_4_s(poles, expected):
    """SPEC 11: the paper's gains held for 0.4 s ring, then go marginal, then unstable."""
    eig = sampled_eigenvalues(*error_gains(poles), 0.4)
    dominant = eig[np.argmax(np.abs(eig))]
    assert abs(dominant) == pytest.approx(abs(expected[0]), abs=2e-3)
    if poles == (-1.0, -2.0):
        assert sorted(eig.real) == pytest.approx(sorted(expected), abs=2e-3)


@pytest.mark.parametrize("period", np.linspace(0.1, 0.4, 7))
@pytest.mark.parametrize("poles", [(-1.0, -2.0), (-2.0, -3.0), (-4.0, -6.0), (-12.0, -18.0)])
def test_discrete_design_puts_the_sampled_eigenvalues_at_exp_pT(period, poles):
    eig = np.sort(sampled_eigenvalues(*discrete_error_gains(poles, period), period).real)
    assert eig == pytest.approx(np.sort(np.exp(np.array(poles) * period)), abs=1e-9)
    assert np.all(np.abs(eig) < 1.0)


def test_observer_gains_place_the_error_eigenvalues():
    for b in (0.1, 0.1 / 0.0034):
        l1, l2 = observer_gains(0.3, 0.8, b)
        eig = np.sort(np.linalg.eigvals(error_matrix(l1, l2, b)).real)
        assert eig == pytest.approx([0.3, 0.8], abs=1e-12)


def test_the_augmented_models_are_detectable(params):
    """Pannocchia & Rawlings' rank condition, for the observer's per-axis models and for
    the MPC's 6-state attitude model with the moment disturbance entering like the input."""
    T = 0.1
    A = np.array([[1.0, T], [0.0, 1.0]])                      # position, velocity
    assert augmented_detectable(A, np.array([[T**2 / 2], [T]]), np.eye(2), np.zeros((2, 1)))
    Ad, Bd = discretize(*lpv_matrices(params, 0.1, -0.2, 300.0), T)
    assert augmented_detectable(Ad, Bd, np.eye(6), np.zeros((6, 3)))
    # measuring only the angles still detects all three moments ...
    assert augmented_detectable(Ad, Bd, OUTPUT_MATRIX, np.zeros((3, 3)))
    # ... but a disturbance that looks like a state offset (B_d = I) with C_d = 0 is not
    assert not augmented_detectable(Ad, np.eye(6)[:, :3], OUTPUT_MATRIX, np.zeros((3, 3)))


CONSTANT = DisturbanceSettings(enabled=True, force_earth=(0.1, -0.08, 0.05),
                               moment_body=(1e-3, -1e-3, 5e-4), noise_sigma=(0.0, 0.0, 0.0, 0.0))


def test_constant_force_and_moment_leave_no_steady_offset():
    result = simulate(builtin("hover").with_(controller="lpv-mpc-of", disturbance=CONSTANT,
                                             duration=40.0))
    log = result.log
    late = log.t >= 30.0
    position_error = np.linalg.norm(log.state[late, 6:9] - log.ref_position[late], axis=1)
    attitude_error = np.abs(log.state[late, 9:12] - log.attitude_ref[late])
    assert position_error.max() < 1e-4
    assert attitude_error.max() < 1e-4
    paper = simulate(builtin("hover").with_(disturbance=CONSTANT, duration=40.0)).log
    assert np.linalg.norm(paper.state[-1, 6:9] - paper.ref_position[-1]) > 0.05  # it can fail


def test_the_observer_finds_the_true_disturbance():
    clean = simulate(builtin("circle").with_(controller="lpv-mpc-of", disturbance=CONSTANT,
                                             duration=20.0)).log
    after = clean.t >= 10.0
    force = clean.disturbance_estimate[after, :3]
    assert np.all(np.abs(force - CONSTANT.force_earth) <= 0.05 * 0.1)
    moment = clean.disturbance_estimate[after, 3:]
    assert np.all(np.abs(moment - CONSTANT.moment_body) <= 0.05 * 1e-3)
    # with the paper's noise (SNR 30 dB on every channel), the 1 s means from t = 10 s
    noisy = simulate(builtin("circle-disturbed").with_(controller="lpv-mpc-of"), seed=0).log
    fx = noisy.disturbance_estimate[:, 0]
    means = [fx[(noisy.t >= t) & (noisy.t < t + 1.0)].mean() for t in range(10, 100)]
    assert np.all(np.abs(np.array(means) - 0.1) <= 0.005)


def test_offset_free_beats_the_paper_on_its_own_disturbance():
    paper = simulate(builtin("circle-disturbed"), seed=0).rmse()
    of = simulate(builtin("circle-disturbed").with_(controller="lpv-mpc-of"), seed=0)
    steady = of.rmse(20.0)
    assert of.status == "ok"
    assert steady["x"] < 1e-3 and steady["y"] < 1e-3 and steady["z"] < 5e-3
    assert of.rmse()["x"] < paper["x"] / 20


class WrappedYaw:
    """Feeds the controller the measured yaw wrapped to (-pi, pi], as an estimator would."""

    def __init__(self, inner):
        self.inner, self.name, self.sample_time = inner, inner.name, inner.sample_time

    def reset(self, state, rotor_speeds):
        self.inner.reset(state, rotor_speeds)

    def step(self, t, state, rotor_speeds, trajectory) -> ControlCommand:
        wrapped = state.copy()
        wrapped[PSI] = math.remainder(state[PSI], 2.0 * math.pi)
        return self.inner.step(t, wrapped, rotor_speeds, trajectory)


@pytest.mark.parametrize("controller", sorted(CONTROLLERS))
def test_every_controller_accepts_any_yaw_branch(controller):
    # the yaw reference leaves (-pi, pi] at 10 s (and again at 50 s): 20 s fly over the wrap
    scenario = builtin("circle").with_(controller=controller, duration=20.0)
    plain = simulate(scenario)
    wrapped = simulate(scenario, controller=WrappedYaw(make_controller(scenario)))
    assert plain.status == wrapped.status == "ok"
    for axis, value in plain.rmse().items():
        assert wrapped.rmse()[axis] == pytest.approx(value, abs=1e-6)


def test_rotor_limits_hold_when_full_compensation_is_impossible(monkeypatch):
    """A moment the narrowed rotors cannot cancel: commands stay inside the limits, the QP
    rarely falls back, tracking degrades without failing; without the constraint rows the
    same flight commands speeds outside the limits (the constraint binds)."""
    params = QuadrotorParams(rotor_min_rpm=4200.0, rotor_max_rpm=5300.0)
    strong = DisturbanceSettings(enabled=True, force_earth=(0.3, 0.0, 0.0),
                                 moment_body=(0.03, -0.03, 0.01),
                                 noise_sigma=(0.0, 0.0, 0.0, 0.0))
    scenario = builtin("circle").with_(controller="lpv-mpc-of", params=params,
                                       disturbance=strong, duration=40.0)
    result = simulate(scenario)
    rpm = result.log.rotor_speeds * 60.0 / (2.0 * math.pi)
    assert result.status == "ok"
    assert rpm.max() <= 5300.0 * (1 + 1e-6) and rpm.min() >= 4200.0 * (1 - 1e-6)
    assert result.log.fallback.mean() <= 0.01
    assert np.max(np.abs(rpm - 5300.0) < 1.0) or np.max(np.abs(rpm - 4200.0) < 1.0)  # binds
    assert result.metrics()["max_position_error"] < 1.0

    import quadmpc.controllers.lpv_mpc.attitude_mpc as mpc_module

    real = mpc_module.qp_data

    def unconstrained(*args):
        H, f, lower, upper = real(*args)
        return H, f, lower - 1e6, upper + 1e6

    real_lag = mpc_module.lag_qp_data

    def unconstrained_lag(*args):
        H, f, lower, upper = real_lag(*args)
        return H, f, lower - 1e6, upper + 1e6

    monkeypatch.setattr(mpc_module, "qp_data", unconstrained)  # the path with a Python QP call
    monkeypatch.setattr(mpc_module, "lag_qp_data", unconstrained_lag)
    dropped = simulate(scenario.with_(mpc=MpcSettings(solver="daqp")))
    rpm = dropped.log.rotor_speeds * 60.0 / (2.0 * math.pi)
    assert rpm.max() > 5300.0 * 1.01 or rpm.min() < 4200.0 * 0.99


def test_outer_period_must_divide_into_inner_samples():
    from quadmpc.validation import ConfigError

    with pytest.raises(ConfigError, match="offset_free.outer_period"):
        builtin("circle").with_(controller="lpv-mpc-of",
                                offset_free=OffsetFreeSettings(outer_period=0.25))
    cascade = OffsetFreeCascade(QuadrotorParams(), settings=OffsetFreeSettings(outer_period=0.4))
    assert cascade.position.period == 0.4
    assert cascade._ratio == round(0.4 / OffsetFreeSettings().inner_period)


def test_control_delay_is_the_same_time_for_every_controller():
    assert delay_steps(0.1, 0.1) == 1 and delay_steps(0.1, 0.01) == 10
    assert delay_steps(0.05, 0.1) == 1 and delay_steps(0.0, 0.1) == 0
    assert delay_steps(0.25, 0.1) == 3  # rounded up to whole samples


@pytest.mark.parametrize("scale", [0.01, 0.5, 3.0, 40.0])
def test_the_closing_speed_limit_shrinks_only_large_errors(scale):
    rng = np.random.default_rng(7)
    k1, k2 = -rng.uniform(5.0, 60.0, 3), -rng.uniform(3.0, 15.0, 3)
    error = rng.normal(size=3) * scale
    limited = closing_limited_error(k1, k2, error, 2.0)
    asked = np.linalg.norm(k1 / k2 * error)
    assert np.linalg.norm(k1 / k2 * limited) <= 2.0 + 1e-12
    if asked <= 2.0:
        assert np.array_equal(limited, error)
    else:  # the same direction, closed at the limit
        assert np.isclose(np.linalg.norm(k1 / k2 * limited), 2.0)
        assert np.allclose(limited / np.linalg.norm(limited), error / np.linalg.norm(error))


def test_the_closing_limit_lets_it_take_off_and_leaves_tracking_alone():
    # From rest 5 m below and 2 m beside its reference the unlimited law climbs at full
    # thrust to 11 m/s, then cuts thrust to stop with the rotors at their floor and tilts
    # over; closing at 2 m/s it flies. On a tracking flight the limit never acts.
    # The limit was needed at the earlier 0.1 s defaults (no lag model, stiff poles); at the
    # 50 Hz actuator-aware defaults the unlimited law flies the take-off too.
    takeoff = builtin("helix-takeoff").with_(controller="lpv-mpc-of", duration=30.0)
    unlimited = OffsetFreeSettings(max_closing_speed=100.0)
    at_0_1_s = replace(TENTH_SECOND, max_closing_speed=100.0)
    assert "tilt" in simulate(takeoff.with_(offset_free=at_0_1_s)).reason
    assert simulate(takeoff.with_(offset_free=TENTH_SECOND)).status == "ok"
    flown = simulate(takeoff)
    assert flown.status == "ok" and max(flown.rmse(20.0)[a] for a in "xyz") < 1e-3
    tracking = builtin("helix-disturbed").with_(controller="lpv-mpc-of", duration=30.0)
    limited, free = simulate(tracking), simulate(tracking.with_(offset_free=unlimited))
    assert np.array_equal(limited.log.state, free.log.state)


MISMATCH = dict(faults=FaultSettings(mass_error_pct=10.0, rotor_efficiency=(0.8, 1.0, 1.0, 1.0)),
                wind=WindSettings(enabled=True, mean_speed=4.0, turbulence="none"),
                duration=60.0,
                # the paper's lpv-mpc settles metres off here: measured, not called lost
                envelope=Envelope(max_tracking_error=10.0))


@pytest.mark.parametrize("name", ["hover", "circle"])
def test_offset_free_rejects_model_error_and_steady_wind(name):
    """The plant 10 % heavier than the model, rotor 1 at 80 % of its thrust and drag torque,
    in a steady 4 m/s wind: lpv-mpc-of leaves no offset over the last 20 s (the mean
    position error < 1 mm; on hover also the largest), the paper's lpv-mpc one > 0.1 m."""
    offsets = {}
    for controller in ("lpv-mpc-of", "lpv-mpc"):
        result = simulate(builtin(name).with_(controller=controller, **MISMATCH))
        assert result.status == "ok", (controller, result.reason)
        log = result.log
        late = log.t >= log.t[-1] - 20.0
        error = log.state[late, 6:9] - log.ref_position[late]
        offsets[controller] = np.linalg.norm(error.mean(axis=0))
        if name == "hover" and controller == "lpv-mpc-of":
            assert np.linalg.norm(error, axis=1).max() < 1e-3
    assert offsets["lpv-mpc-of"] < 1e-3 and offsets["lpv-mpc"] > 0.1, offsets


class _ForceStep:
    """quadmpc's plant with an earth-frame force (N) switched on at ``start`` s."""

    name = "force-step"

    def __init__(self, params, force, start: float):
        self.inner, self.force, self.start, self.t = RigidBodyPlant(params), force, start, 0.0

    def reset(self, state, rotor_speeds):
        self.inner.reset(state, rotor_speeds)
        self.t = 0.0

    def advance(self, commanded_speeds, duration, wind, force_earth, wrench_body):
        extra = self.force if self.t >= self.start - 1e-9 else np.zeros(3)
        self.t += duration
        return self.inner.advance(commanded_speeds, duration, wind, force_earth + extra,
                                  wrench_body)


def test_offset_free_rejects_a_force_step_mid_flight():
    """A 0.3 N side force (4 % of the weight) switched on at 20 s of a hover: the error it
    makes (> 1 cm) is gone within 10 s (< 1 mm from 30 s on) with lpv-mpc-of, not with
    lpv-mpc (> 5 cm to the end)."""
    scenario = builtin("hover").with_(duration=40.0)
    force = np.array([0.3, -0.1, 0.0])
    errors = {}
    for controller in ("lpv-mpc-of", "lpv-mpc"):
        plant = _ForceStep(scenario.params, force, 20.0)
        log = simulate(scenario.with_(controller=controller), plant=plant).log
        errors[controller] = (log.t, np.linalg.norm(log.state[:, 6:9] - log.ref_position,
                                                    axis=1))
    t, e = errors["lpv-mpc-of"]
    assert e[t < 20.0].max() < 1e-6 and e[(t >= 20.0) & (t < 30.0)].max() > 0.01
    assert e[t >= 30.0].max() < 1e-3
    t, e = errors["lpv-mpc"]
    assert e[t >= 30.0].min() > 0.05
