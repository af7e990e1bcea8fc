"""The compiled kernels give the plain path's numbers (speed changes no result): compiled
against the same source as plain Python, the ZOH series against scipy, a pinned flight (each
kernel against its readable twin: tests/test_twins.py)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from quadmpc._numba import jit as _jit
from quadmpc.controllers.lpv_mpc import _attitude_mpc_kernel as K
from quadmpc.controllers.lpv_mpc._qp_kernel import MAX_ITERATIONS
from quadmpc.model.linearization import discretize
from quadmpc.controllers.lpv_mpc.attitude_mpc import (lpv_matrices,
                                                      rotor_constraint_rows)
from quadmpc.model.dynamics import _rk4, plant_constants
from quadmpc.model.mixer import mixing_matrix
from quadmpc.scenarios import builtin, simulate
from flight_checks import HORIZON, attitude_kernel_args, random_attitude_case

def test_zoh_series_matches_expm_for_fast_rates(params):
    A, B = lpv_matrices(params, 8.0, -6.0, 900.0)  # far beyond any flight
    Ad_ref, Bd_ref = discretize(A, B, 0.1, "zoh")
    Ad, Bd = K.discretize_attitude(A, B, 0.1, False)
    assert np.allclose(Ad, Ad_ref, rtol=1e-13, atol=1e-14)
    assert np.allclose(Bd, Bd_ref, rtol=1e-13, atol=1e-13)


def test_compiled_kernels_equal_plain_python(params, rng):
    if not hasattr(K.qp_data, "py_func") or K.qp_data.py_func is K.qp_data:
        pytest.skip("numba not active: the plain path is the only path")
    for _ in range(5):
        x, u_prev, refs, omega, u1 = random_attitude_case(rng)
        args = attitude_kernel_args(params, x, u_prev, omega, u1, refs)
        for got, want in zip(K.qp_data(*args), K.qp_data.py_func(*args)):
            assert np.allclose(got, want, rtol=1e-14, atol=1e-16)
        rows = np.ascontiguousarray(rotor_constraint_rows(params, HORIZON))
        for thrust in (u1, 1.2 * 4 * params.thrust_factor * params.rotor_max**2):  # ok, fallback
            args = attitude_kernel_args(params, x, u_prev, omega, thrust, refs)
            # the package's own mixer (read-only), as the MPC passes it: its signature
            step_args = (*args[:7], K.MpcArrays(*args[7:], rows, mixing_matrix(params), 0.0,
                                                MAX_ITERATIONS))
            for got, want in zip(K.mpc_step(*step_args), K.mpc_step.py_func(*step_args)):
                assert np.allclose(got, want, rtol=1e-14, atol=1e-16)
    state = rng.normal(size=12) * 0.1
    args = (plant_constants(params), state, np.array([params.weight, 1e-3, -1e-3, 1e-4]), 30.0,
            np.array([0.1, 0.1, 0.0]), np.zeros(6), 0.02, 5, rng.normal(size=(5, 3)),
            np.array([0.02, 0.02, 0.07]))
    assert np.allclose(_rk4(*args), _rk4.py_func(*args), rtol=1e-14, atol=1e-16)


PINNED_RMSE = {"x": 0.07493324963217393, "y": 0.07234236968949367,
               "z": 0.03227027545212971, "yaw_deg": 0.08372787943754897}
PINNED_FINAL_POSITION = [-1.9475991930917358, 0.08553844180917541, 4.99664570632443]
# Re-pinned once, for the corrected gyroscopic sign (SPEC 2, 2026-12-14): the RMSE moved
# by < 1e-7 m (x 0.0749333161 -> 0.0749332496), as expected from Jtp = 1.3e-6.


def test_full_flight_is_pinned():
    # circle-disturbed, seed 0, as flown by the plain numpy implementation; any change
    # to the numbers (an optimisation that is not exact) shows here
    result = simulate(builtin("circle-disturbed"), seed=0)
    for key, value in PINNED_RMSE.items():
        assert result.rmse()[key] == pytest.approx(value, abs=1e-9)
    assert np.allclose(result.log.state[-1, 6:9], PINNED_FINAL_POSITION, atol=1e-9)


def test_plain_path_flight_equals_compiled_flight():
    code = ("import json; from quadmpc.scenarios import builtin, simulate; "
            "r = simulate(builtin('helix-disturbed').with_(duration=8.0), seed=2); "
            "print(json.dumps(r.log.state.tolist()))")
    env = {**os.environ, "QUADMPC_JIT": "0"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout
    plain = np.array(json.loads(out))
    compiled = simulate(builtin("helix-disturbed").with_(duration=8.0), seed=2).log.state
    assert plain.shape == compiled.shape
    assert np.allclose(plain, compiled, rtol=0, atol=1e-9)


@pytest.mark.skipif(not _jit.HAS_CLOCK, reason="the compiled clock needs numba on 64-bit POSIX")
def test_the_compiled_clock_counts_microseconds():
    """Timed against time.perf_counter over a sleep: the same clock, in microseconds."""
    import time

    buffer = np.zeros(2, np.int64)
    _jit.clock_us(buffer)  # compile (or load) first
    c0, p0 = _jit.clock_us(buffer), time.perf_counter()
    time.sleep(0.05)
    c1, p1 = _jit.clock_us(buffer), time.perf_counter()
    assert c1 > c0 and (c1 - c0) == pytest.approx((p1 - p0) * 1e6, rel=0.05, abs=200.0)
