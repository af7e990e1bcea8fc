"""The DAQP warm start keeps which bound each active constraint was at, and moves the active
set on with a plan that moves on by one step between solves."""

import numpy as np
import pytest

pytest.importorskip("daqp")

from quadmpc.controllers.lpv_mpc.qp import ACTIVE, LOWER, DaqpSolver, active_set  # noqa: E402


def box_qp(seed=0, n=8):
    rng = np.random.default_rng(seed)
    m = rng.standard_normal((n, n))
    return m @ m.T + n * np.eye(n), 30.0 * rng.standard_normal(n), -np.ones(n), np.ones(n)


def test_the_flags_say_which_bound():
    """Negative multipliers (DAQP's lower bounds) get ACTIVE | LOWER, positive ACTIVE."""
    assert list(active_set(np.array([-2.0, 0.0, 3.0]))) == [ACTIVE | LOWER, 0, ACTIVE]


def test_the_same_box_qp_warm_solves_in_one_iteration():
    """Re-solved from the active set it ended with, DAQP only checks it (one iteration);
    with every active bound flagged as an upper one (the bug) it took 9 against 6 cold."""
    H, f, low, high = box_qp()
    no_rows = np.zeros((0, f.size))
    cold = DaqpSolver(f.size, warm_start=False)
    x_cold, ok = cold(H, f, no_rows, low, high)
    assert ok and np.sum(np.isclose(np.abs(x_cold), 1.0)) >= 3  # bounds bind, both sides
    assert (x_cold < -0.999).any() and (x_cold > 0.999).any()
    warm = DaqpSolver(f.size)
    warm(H, f, no_rows, low, high)
    x_warm, ok = warm(H, f, no_rows, low, high)
    assert ok and np.allclose(x_warm, x_cold, atol=1e-12)
    assert warm.iterations == 1 < cold.iterations


def test_the_active_set_moves_on_with_the_plan():
    """A plan of 6 steps of 4 bounded inputs whose problem moves on by one step between solves
    (decoupled costs): shifted with the plan, the warm start changes only the new last step;
    left in place, it undoes and redoes most of the set."""
    rng = np.random.default_rng(1)
    nu, steps = 4, 6
    pull = 3.0 * rng.standard_normal((steps + 8, nu))
    H, no_rows = np.eye(nu * steps), np.zeros((0, nu * steps))
    low, high = -np.ones(nu * steps), np.ones(nu * steps)
    counts = {}
    for shift in (0, nu):
        solver, total = DaqpSolver(nu * steps, shift=shift), 0
        for k in range(8):
            x, ok = solver(H, -pull[k:k + steps].ravel(), no_rows, low, high)
            assert ok and np.allclose(x, np.clip(pull[k:k + steps].ravel(), -1, 1))
            total += solver.iterations if k > 0 else 0
        counts[shift] = total
    assert counts[nu] <= 7 * nu and counts[nu] < counts[0] / 2
