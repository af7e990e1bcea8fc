"""The compiled dual active-set QP against DAQP on >= 100,000 QPs, and an infeasible step
(flights with either solver: tests/test_twins.py)."""

import daqp
import numpy as np
import pytest

from quadmpc.controllers.lpv_mpc.attitude_mpc import MpcSettings
from quadmpc.model.params import QuadrotorParams
from quadmpc.controllers.lpv_mpc._qp_kernel import TOLERANCE, solve_qp
from quadmpc.scenarios import builtin, simulate


def _flight_qps(count: int) -> list:
    """QPs of real flights: the paper's four, and take-offs and gusts with narrowed rotor
    limits so that the rotor constraints bind."""
    import quadmpc.controllers.lpv_mpc.qp as qp

    captured = []
    original = qp.DaqpSolver.__call__

    def recording(self, H, f, A, lower, upper):
        captured.append((H.copy(), f.copy(), A, lower.copy(), upper.copy()))
        return original(self, H, f, A, lower, upper)

    qp.DaqpSolver.__call__ = recording
    try:
        rng = np.random.default_rng(7)
        names = ["circle", "circle-disturbed", "helix", "helix-disturbed"]
        i = 0
        while len(captured) < count:
            name = names[i % 4] if i < 4 else "helix-takeoff"
            narrow = QuadrotorParams(rotor_min_rpm=float(rng.uniform(3000, 4500)),
                                     rotor_max_rpm=float(rng.uniform(5000, 6500)))
            scenario = builtin(name).with_(params=narrow if i >= 4 else QuadrotorParams(),
                                           controller=["lpv-mpc", "lpv-mpc-of"][i % 2],
                                           mpc=MpcSettings(solver="daqp"))
            simulate(scenario, seed=i)
            i += 1
    finally:
        qp.DaqpSolver.__call__ = original
    return captured[:count]


def _random_qps(count: int, rng) -> list:
    out = []
    for _ in range(count):
        M = rng.normal(size=(12, 12))
        H = M @ M.T + 12 * np.eye(12)
        A = rng.normal(size=(32, 12)) * 0.3
        c = rng.normal(size=32) * 0.2
        out.append((H, rng.normal(size=12) * 5, A, c - rng.uniform(0.01, 1, 32),
                    c + rng.uniform(0.01, 1, 32)))
    return out


def _compare(problems, relative: float, absolute: float) -> tuple[int, int]:
    """Same verdict and active set as DAQP, solutions within ``relative`` (or ``absolute``
    for solutions near zero), and our own KKT conditions met to rounding."""
    binding = infeasible = 0
    for H, f, A, lower, upper in problems:
        x, status, _, active = solve_qp(H, f, A, lower, upper)
        xd, _, flag, info = daqp.solve(H, f, A, upper, lower, np.zeros(len(lower), np.int32))
        assert (status == 1) == (flag == 1)  # the same infeasibility verdict
        if status != 1:
            infeasible += 1
            continue
        differ = np.nonzero((active != 0) != (np.abs(info["lam"]) > 0))[0]
        if differ.size:  # only where DAQP stopped inside its 1e-6 tolerance of that row
            assert relative > 1e-9, "flight QPs: the same active set, no exception"
            axd = A @ xd
            assert np.all(active[differ] != 0)
            assert np.all((axd[differ] > lower[differ] - 1e-6)
                          & (axd[differ] < upper[differ] + 1e-6))
        assert np.linalg.norm(x - xd) <= max(relative * np.linalg.norm(xd), absolute)
        ax = A @ x
        assert np.all(ax >= lower - TOLERANCE) and np.all(ax <= upper + TOLERANCE)
        binding += bool(np.any(active))
    return binding, infeasible


@pytest.mark.slow
def test_compiled_qp_equals_daqp_on_100k_qps():
    """60,000 QPs of flights (rotor limits narrowed so that they bind) and 40,000 random
    well-posed ones (some infeasible). Flights: within 1e-9 relative, or 1e-10 N m absolute
    for solutions near zero (1e-7 of a typical moment: where the optimum is ~0, f is the
    rounding of nearly equal terms and both solvers return noise of 1e-15..1e-11; one
    such pair, norms 7e-12, differed by 1.03e-11). Random
    draws: within 1e-6 relative, DAQP's own feasibility tolerance (its solutions violate
    constraints by up to 3e-7 there; ours meet them to our 1e-10, checked), and the same
    active set except where DAQP stopped within that tolerance of a row we hold active
    (1 of the 40,000 here)."""
    flight_qps = _flight_qps(60_000)
    flights = _compare(flight_qps, 1e-9, 1e-10)
    beyond = _compare([_beyond_reach(qp) for qp in flight_qps[::300]], 1e-9, 1e-10)
    draws = _compare(_random_qps(40_000, np.random.default_rng(3)), 1e-6, 1e-11)
    assert flights[0] > 100 and draws[0] > 1000 and draws[1] > 100
    assert beyond == (0, 200)  # every one infeasible, for both solvers


def _beyond_reach(qp) -> tuple:
    """The flight QP ``qp`` at a thrust U1 10 % beyond what the four rotors can give at
    full speed, where it has no solution: U1 moves every rotor row's bounds alike (by
    ``M^-1[i, 0] dU1 / Omega_max^2``, the same for each rotor), and the rows' moment parts
    cancel over the four rotors of a horizon step, so once the four upper bounds of a step
    average below zero no move meets them. The bounds are shifted so that the mean squared
    rotor speed the thrust needs is 1.1 Omega_max^2."""
    H, f, A, lower, upper = qp
    shift = 0.1 + upper[:4].mean()  # the mean of 1 - base over the rotors is 1 - U1 part
    return H, f, A, lower - shift, upper - shift


def test_an_infeasible_step_falls_back_alike_with_the_compiled_solver_and_daqp(params):
    """A step whose QP has no solution (U1 beyond the rotors' reach): DAQP reports it
    infeasible; the compiled solver does too, and the compiled step and the DAQP step both
    fall back to the same scaled unconstrained move, then return to the QP."""
    from quadmpc.controllers.lpv_mpc.attitude_mpc import AttitudeMpc
    from quadmpc.model.mixer import thrust_range

    compiled = AttitudeMpc(params, MpcSettings())
    reference = AttitudeMpc(params, MpcSettings(solver="daqp"))
    x = np.array([0.05, 0.2, -0.04, -0.1, 0.3, 0.05])
    refs = np.zeros((compiled.settings.horizon, 3))
    omega_net = 0.0
    too_much = 1.1 * thrust_range(params)[1]
    a = compiled.step(x, omega_net, too_much, refs)
    b = reference.step(x, omega_net, too_much, refs)
    assert a.fallback and b.fallback and compiled.fallbacks == reference.fallbacks == 1
    assert np.abs(a.moments - b.moments).max() <= 1e-12 * np.abs(b.moments).max()
    assert not a.plan.any() and not b.plan.any()
    a, b = (m.step(x, omega_net, params.weight, refs) for m in (compiled, reference))
    assert not a.fallback and not b.fallback
    assert np.abs(a.moments - b.moments).max() <= 1e-9 * np.abs(b.moments).max()


