"""The field's MPCs as peers: TinyMPC and the CasADi nonlinear MPC (issue 20).

They need the ``peers`` extra (tinympc, casadi); CI installs it, so these run there.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from quadmpc.controllers import registry
from quadmpc.controllers.baselines.nmpc import NmpcSettings
from quadmpc.controllers.baselines.tinympc_peer import (TinyMpcSettings, rotor_thrust_box,
                                            rotor_thrust_model, tinympc_weights)
from quadmpc.model.params import QuadrotorParams, RPM_TO_RAD_S
from quadmpc.model.dynamics import model_derivative, plant_constants, state_derivative
from quadmpc.scenarios import builtin, simulate
from quadmpc.validation import ConfigError

pytestmark = pytest.mark.slow  # flights, C builds, casadi: the quick loop leaves them out

PEERS = ("tinympc", "nmpc")


def position_rmse(result) -> float:
    """Root mean square distance (m) from the reference over the whole flight."""
    log = result.log
    return float(np.sqrt(np.mean(np.sum((log.state[:, 6:9] - log.ref_position) ** 2, 1))))


TRACKING_BOUND = {"tinympc": 0.03, "nmpc": 0.014}
"""m RMS over the 10 s circle: 1.5 x the measured 2.02 cm (tinympc) and 0.93 cm (nmpc)."""


@pytest.mark.parametrize("controller", PEERS)
def test_peer_tracks_the_circle(controller):
    """Undisturbed circle, 10 s from rest at the reference, within 1.5 x the measured RMS
    (:data:`TRACKING_BOUND`) and no fallback; with the hover model's roll sign flipped
    (tinympc) or the NMPC's model without gravity both leave the envelope (tilt > 80 deg,
    tried)."""
    s = builtin("circle").with_(controller=controller, duration=10.0)
    result = simulate(s)
    assert result.status == "ok", result.reason
    assert position_rmse(result) < TRACKING_BOUND[controller]
    assert not result.log.fallback.any()


@pytest.mark.parametrize("controller", PEERS)
def test_rotor_limits_bind_and_hold(controller):
    """Top speed narrowed to 4 % over hover: the circle's tilted thrust needs more, so the
    commanded speeds reach the limit, and never ask past it (the limits are the peers'
    own constraints, not the plant's saturation)."""
    p = QuadrotorParams()
    top = 1.04 * p.hover_rotor_speed / RPM_TO_RAD_S
    s = builtin("circle").with_(controller=controller, duration=6.0,
                                params=replace(p, rotor_max_rpm=top))
    result = simulate(s)
    commanded = result.log.rotor_speeds / RPM_TO_RAD_S
    assert commanded.max() <= top * (1 + 1e-6)
    assert commanded.max() >= top * (1 - 1e-3)  # reached: the constraint binds
    assert commanded.min() >= p.rotor_min_rpm * (1 - 1e-6)


def test_tinympc_unconstrained_long_horizon_is_the_discrete_lqr():
    """With no binding limit and a long horizon, TinyMPC's first input is the infinite-
    horizon LQR's, -K x0, K from scipy's discrete Riccati solution on the same model.

    At a small ADMM penalty: TinyMPC's converged input departs from the optimum in
    proportion to rho (measured: 0.3 relative at its example's rho = 5, 1e-3 at 0.01,
    2e-5 at 1e-4, the same for N = 50 and 200; docs/controllers.md)."""
    import tinympc

    p, s = QuadrotorParams(), TinyMpcSettings()
    A, B = rotor_thrust_model(p, s.sample_time)
    Q, R = tinympc_weights(s)
    solver = tinympc.TinyMPC()
    solver.setup(A, B, Q, R, 200, rho=1e-4, max_iter=5000, abs_pri_tol=1e-9,
                 abs_dua_tol=1e-9)
    x0 = np.zeros(12)
    x0[6:9], x0[0], x0[11] = [0.1, -0.05, 0.08], 0.05, 0.1
    solver.set_x0(x0)
    solver.set_x_ref(np.zeros((12, 200)))
    solver.set_u_ref(np.zeros((4, 199)))
    first = np.array(solver.solve()["controls"])
    P = solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    expected = -K @ x0
    low, high = rotor_thrust_box(p)
    assert np.all((expected > low) & (expected < high))  # the limits would not bind
    assert np.abs(first - expected).max() <= 1e-3 * np.abs(expected).max()


def test_nmpc_model_is_the_plant():
    """The NMPC's model is the plant's own source: casadi evaluates it to the same bits."""
    import casadi as ca

    p = QuadrotorParams()
    rng = np.random.default_rng(3)
    s, u, net = 0.3 * rng.standard_normal(12), np.array([7.0, 0.01, -0.02, 3e-3]), 15.0
    S, Uu, Om = ca.SX.sym("s", 12), ca.SX.sym("u", 4), ca.SX.sym("o")
    f = ca.Function("f", [S, Uu, Om], [ca.vertcat(*model_derivative(
        plant_constants(p), S, Uu, Om, ca.cos, ca.sin))])
    np.testing.assert_array_equal(np.asarray(f(s, u, net)).ravel(),
                                  state_derivative(p, s, u, net, np.zeros(3), np.zeros(6)))


def test_unconverged_solves_are_recorded_fallbacks():
    """One ADMM iteration to an unreachable tolerance: every sample is a recorded fallback,
    and the flight goes on (the iterate stays inside the rotor box)."""
    s = builtin("circle").with_(controller="tinympc", duration=2.0,
                                tinympc=TinyMpcSettings(max_iterations=1, tolerance=1e-12))
    result = simulate(s)
    assert result.log.fallback.mean() > 0.5
    assert np.all(np.isfinite(result.log.inputs))


def test_ipopt_nmpc_flies():
    """The NMPC solved by Ipopt from the shifted warm start also tracks (3 s)."""
    s = builtin("circle").with_(controller="nmpc", duration=3.0,
                                nmpc=NmpcSettings(solver="ipopt"))
    result = simulate(s)
    assert result.status == "ok" and position_rmse(result) < 0.05


@pytest.mark.parametrize("controller, package", [("tinympc", "tinympc"), ("nmpc", "casadi")])
def test_missing_extra_is_refused_in_one_line(monkeypatch, controller, package):
    real = registry.importlib.util.find_spec
    monkeypatch.setattr(registry.importlib.util, "find_spec",
                        lambda name, *a: None if name == package else real(name, *a))
    with pytest.raises(ConfigError) as caught:
        builtin("circle").with_(controller=controller)
    message = str(caught.value)
    assert message.startswith(f"controller: {controller} needs the 'peers' extra and the "
                              f"{package} package: pip install \"quadmpc[peers]\"")
    assert "\n" not in message


def test_settings_are_validated():
    with pytest.raises(ConfigError, match="nmpc.horizon"):
        NmpcSettings(horizon=0.01, sample_time=0.05)
    with pytest.raises(ConfigError, match="nmpc.solver"):
        NmpcSettings(solver="snopt")
    with pytest.raises(ConfigError, match="tinympc.horizon"):
        TinyMpcSettings(horizon=1)
    assert math.isclose(NmpcSettings().intervals * NmpcSettings().sample_time, 1.0)


@pytest.mark.parametrize("controller", PEERS)
def test_reset_starts_every_flight_alike(controller):
    """One controller object flies the same flight twice to the same bits (its warm start,
    TinyMPC's iterates or the NMPC's plan and active set, is cleared by reset)."""
    from quadmpc.controllers.registry import make_controller

    s = builtin("circle-disturbed").with_(controller=controller, duration=2.0)
    ctrl = make_controller(s)
    first, second = simulate(s, controller=ctrl), simulate(s, controller=ctrl)
    np.testing.assert_array_equal(first.log.state, second.log.state)
