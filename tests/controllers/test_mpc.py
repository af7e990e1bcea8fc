import numpy as np
import pytest
from scipy.linalg import expm

from quadmpc.model import mixer
from quadmpc.model.linearization import discretize
from quadmpc.controllers.lpv_mpc.attitude_mpc import (OUTPUT_MATRIX, AttitudeMpc, MpcSettings,
                                                      augmented_model, condensed_cost, lpv_matrices,
                                                      prediction_matrices, rotor_constraint_bounds,
                                                      rotor_constraint_rows, safe_moments,
                                                      weight_matrices)
from quadmpc.model.params import QuadrotorParams
from quadmpc.controllers.lpv_mpc.paper_condensing import paper_condensed_matrices, paper_linear_term

N = 4


def _model(params, phi_dot=0.4, theta_dot=-0.3, omega_net=120.0, method="zoh"):
    A, B = lpv_matrices(params, phi_dot, theta_dot, omega_net)
    return discretize(A, B, 0.1, method)


def test_lpv_matrices_entries(params):
    A, B = lpv_matrices(params, 0.4, -0.3, 120.0)
    assert A.shape == (6, 6) and B.shape == (6, 3)
    assert A[1, 3] == pytest.approx(-params.jtp * 120 / params.ixx)  # SPEC 5 (corrected)
    assert A[3, 1] == pytest.approx(params.jtp * 120 / params.iyy)
    assert A[1, 5] == pytest.approx((params.iyy - params.izz) / params.ixx * -0.3)
    assert A[3, 5] == pytest.approx((params.izz - params.ixx) / params.iyy * 0.4)
    assert B[5, 2] == pytest.approx(1 / params.izz)
    assert np.count_nonzero(A) == 3 + 6 - 2  # Ixx = Iyy zeroes row 5's two entries


def test_zoh_is_exact_against_a_fine_integration(params):
    A, B = lpv_matrices(params, 0.4, -0.3, 120.0)
    Ad, Bd = discretize(A, B, 0.1)
    assert np.allclose(Ad, expm(A * 0.1), atol=1e-14)
    steps = 2000
    Bd_f = np.zeros((6, 3))
    h = 0.1 / steps
    E = expm(A * h)
    for _ in range(steps):  # sum of exp(A s) B ds by midpoint rule
        Bd_f = E @ Bd_f + h * expm(A * h / 2) @ B
    assert np.allclose(Bd, Bd_f, rtol=1e-6)


def test_euler_makes_last_move_useless(params):
    Ad, Bd = _model(params, method="euler")
    assert np.allclose(OUTPUT_MATRIX @ Bd, 0.0)


@pytest.mark.parametrize("method", ["zoh", "euler"])
def test_condensed_prediction_equals_rollout(params, rng, method):
    Ad, Bd = _model(params, method=method)
    At, Bt, Ct = augmented_model(Ad, Bd)
    Px, Pu, G = prediction_matrices(Ad, Bd, N)
    x, u_prev = rng.normal(size=6) * 0.1, rng.normal(size=3) * 1e-3
    dU = rng.normal(size=3 * N) * 1e-3
    z = np.concatenate([x, u_prev])
    rollout = []
    for i in range(N):
        z = At @ z + Bt @ dU[3 * i:3 * i + 3]
        rollout.append(Ct @ z)
    predicted = Px @ x + Pu @ u_prev + G @ dU
    assert np.allclose(predicted, np.concatenate(rollout), rtol=0, atol=1e-9)


def test_output_space_cost_equals_the_papers_block_form(params, rng):
    s = MpcSettings()
    Ad, Bd = _model(params)
    At, Bt, Ct = augmented_model(Ad, Bd)
    Px, Pu, G = prediction_matrices(Ad, Bd, N)
    w_y, w_u = weight_matrices(s)
    x, u_prev, refs = rng.normal(size=6) * 0.1, rng.normal(size=3) * 1e-3, rng.normal(size=(N, 3))
    H, f = condensed_cost(G, Px @ x + Pu @ u_prev, refs.reshape(-1), w_y, w_u)
    H_paper, F, _ = paper_condensed_matrices(At, Bt, Ct, s.q, s.r, s.s, N)
    f_paper = paper_linear_term(F, np.concatenate([x, u_prev]), refs)
    assert np.allclose(H, H_paper, rtol=1e-12, atol=1e-9)
    assert np.allclose(f, f_paper, rtol=1e-12, atol=1e-9)


def _level_x(phi=0.0, theta=0.0, psi=0.0):
    return np.array([phi, 0.0, theta, 0.0, psi, 0.0])


def test_unconstrained_qp_equals_closed_form(params):
    mpc = AttitudeMpc(params)
    refs = np.tile([0.02, -0.01, 0.005], (N, 1))
    out = mpc.step(_level_x(), 0.0, params.weight, refs)
    assert not out.fallback
    Ad, Bd = _model(params, 0.0, 0.0, 0.0)
    Px, Pu, G = prediction_matrices(Ad, Bd, N)
    H, f = condensed_cost(G, Px @ _level_x(), refs.reshape(-1), *weight_matrices(MpcSettings()))
    closed = np.linalg.solve(H, -f)[:3]
    assert np.allclose(out.moments, closed, rtol=1e-7, atol=1e-12)
    speeds = mixer.rotor_speeds_from_inputs(params, [params.weight, *out.moments])
    assert params.rotor_min < speeds.min() and speeds.max() < params.rotor_max


@pytest.mark.parametrize("solver", ["daqp", "quadprog"])
def test_rotor_limits_hold_over_the_horizon_when_active(solver):
    # narrow rotor limits around hover (4740 rpm) so that a 0.6 rad roll step binds
    params = QuadrotorParams(rotor_min_rpm=4200.0, rotor_max_rpm=5300.0)
    mpc = AttitudeMpc(params, MpcSettings(solver=solver))
    refs = np.tile([0.6, 0.0, 0.0], (N, 1))
    out = mpc.step(_level_x(), 0.0, params.weight, refs)
    assert not out.fallback
    unconstrained = np.linalg.solve(*_hf(params, refs))[:3]
    assert abs(unconstrained[0]) > 1.02 * abs(out.moments[0])  # the constraint did bind
    u = np.zeros(3)
    margins = []
    for j in range(N):  # every step of the planned horizon, not only the applied one
        u = u + out.plan[3 * j:3 * j + 3]
        speeds = mixer.rotor_speeds_from_inputs(params, [params.weight, *u])
        assert speeds.min() >= params.rotor_min - 1e-3
        assert speeds.max() <= params.rotor_max + 1e-3
        margins.append(min(speeds.min() - params.rotor_min, params.rotor_max - speeds.max()))
    assert min(margins) < 1.0  # some rotor sits on its limit


def _hf(params, refs):
    Ad, Bd = _model(params, 0.0, 0.0, 0.0)
    Px, Pu, G = prediction_matrices(Ad, Bd, N)
    H, f = condensed_cost(G, Px @ _level_x(), refs.reshape(-1), *weight_matrices(MpcSettings()))
    return H, -f


def test_constraint_rows_give_rotor_speeds_at_every_step(params, rng):
    rows = rotor_constraint_rows(params, N)
    u_prev, dU, u1 = rng.normal(size=3) * 1e-3, rng.normal(size=3 * N) * 1e-3, params.weight
    lower, _ = rotor_constraint_bounds(params, u1, u_prev, N)
    got = (rows @ dU - lower) * params.rotor_max**2 + params.rotor_min**2
    u = u_prev.copy()
    for j in range(N):
        u = u + dU[3 * j:3 * j + 3]
        expected = mixer.rotor_speeds_squared(params, [u1, *u])
        assert np.allclose(got[4 * j:4 * j + 4], expected, rtol=1e-10)


def test_safe_moments_stay_inside_limits(params):
    big = np.array([0.5, -0.5, 0.1])
    safe = safe_moments(params, params.weight, big)
    speeds = mixer.rotor_speeds_from_inputs(params, [params.weight, *safe])
    assert speeds.min() >= params.rotor_min * (1 - 1e-9)
    assert speeds.max() <= params.rotor_max * (1 + 1e-9)
    assert np.allclose(safe / np.linalg.norm(safe), big / np.linalg.norm(big))


def test_failed_qp_falls_back_and_is_counted(params):
    mpc = AttitudeMpc(params, MpcSettings(solver="daqp"))  # a back-end called from Python

    def failing(H, f, A, lower, upper):
        return np.zeros_like(f), False

    mpc.solver = failing
    out = mpc.step(_level_x(), 0.0, params.weight, np.tile([0.6, 0, 0], (N, 1)))
    assert out.fallback and mpc.fallbacks == 1
    speeds = mixer.rotor_speeds_from_inputs(params, [params.weight, *out.moments])
    assert params.rotor_min * 0.999 <= speeds.min() and speeds.max() <= params.rotor_max * 1.001
    assert out.moments[0] > 0


def test_the_compiled_step_falls_back_like_the_python_path(params):
    """A thrust above what the rotors can give makes every QP infeasible: the one-call
    compiled step and the DAQP path both fall back to the same safe moments."""
    u1 = 1.1 * mixer.thrust_range(params)[1]
    x, refs = _level_x(0.05, -0.02), np.tile([0.3, -0.2, 0.0], (N, 1))
    steps = {}
    for solver in ("compiled", "daqp"):
        mpc = AttitudeMpc(params, MpcSettings(solver=solver))
        mpc.reset(np.array([0.01, -0.01, 0.002]))
        steps[solver] = mpc.step(x, 0.0, u1, refs)
        assert steps[solver].fallback and mpc.fallbacks == 1
        assert np.all(steps[solver].plan == 0.0)
    assert steps["compiled"].moments == pytest.approx(steps["daqp"].moments, rel=1e-12, abs=1e-15)
    # and where the QP is feasible and rotor limits bind (4 rows active), the same optimum
    narrow = QuadrotorParams(rotor_min_rpm=4000.0, rotor_max_rpm=5200.0)
    for solver in ("compiled", "daqp"):
        mpc = AttitudeMpc(narrow, MpcSettings(solver=solver))
        steps[solver] = mpc.step(x, 0.0, narrow.weight, np.tile([0.9, 0.0, 0.0], (N, 1)))
    assert not steps["compiled"].fallback
    assert steps["compiled"].plan == pytest.approx(steps["daqp"].plan, rel=1e-8, abs=1e-12)
    speeds = mixer.rotor_speeds_from_inputs(narrow, [narrow.weight, *steps["compiled"].moments])
    assert speeds.max() == pytest.approx(narrow.rotor_max, rel=1e-9) or \
        speeds.min() == pytest.approx(narrow.rotor_min, rel=1e-9)
