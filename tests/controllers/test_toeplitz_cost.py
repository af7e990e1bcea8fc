"""The actuator-aware step's O(N^2) condensed cost
(:func:`quadmpc.controllers.lpv_mpc._attitude_mpc_kernel.toeplitz_cost`) is eq 34's."""

from __future__ import annotations

import numpy as np
import pytest

from quadmpc.controllers.lpv_mpc._attitude_mpc_kernel import (cost_from_step_responses,
                                                              toeplitz_cost,
                                                              toeplitz_hessian)


def _problem(horizon):
    rng = np.random.default_rng(horizon)
    blocks, err = rng.normal(size=(horizon, 3, 3)), rng.normal(size=3 * horizon)
    w_y = np.concatenate([np.tile([3.0, 3.0, 0.3], horizon - 1), [60.0, 60.0, 6.0]])
    return blocks, err, w_y, rng.random(3 * horizon)


@pytest.mark.parametrize("horizon", [2, 3, 10, 18])
def test_the_recursion_is_the_direct_sum(horizon):
    """Q at every step and S at the last (eq 32's weights), random step responses: the
    recursion's H equals the direct O(N^3) sum's to rounding."""
    blocks, err, w_y, w_u = _problem(horizon)
    H0, _ = cost_from_step_responses(blocks, err, w_y, w_u, horizon)
    H = toeplitz_hessian(blocks, w_y, w_u, horizon)
    np.testing.assert_allclose(H, H0, rtol=0.0, atol=1e-13 * np.abs(H0).max())


@pytest.mark.parametrize("horizon", [1, 2, 18])
def test_the_cost_takes_the_recursion_where_it_holds_and_the_sum_elsewhere(horizon):
    """``toeplitz_cost``: H bit for bit the recursion's with eq 32's weights (horizon >= 2),
    the direct sum's with step 1 weighed apart or one step; f the direct sum's always."""
    blocks, err, w_y, w_u = _problem(horizon)
    H, f = toeplitz_cost(blocks, err, w_y, w_u, horizon)
    H0, f0 = cost_from_step_responses(blocks, err, w_y, w_u, horizon)
    np.testing.assert_array_equal(f, f0)
    np.testing.assert_array_equal(H, toeplitz_hessian(blocks, w_y, w_u, horizon)
                                  if horizon > 1 else H0)
    if horizon > 2:
        w_y[3] = 7.0  # step 1 weighed apart: not the structure the recursion assumes
        H, _ = toeplitz_cost(blocks, err, w_y, w_u, horizon)
        np.testing.assert_array_equal(H, cost_from_step_responses(blocks, err, w_y, w_u,
                                                                  horizon)[0])
        assert np.abs(toeplitz_hessian(blocks, w_y, w_u, horizon) - H).max() > 1e-6
