"""TinyMPC's step timed beside the exported one (``quadmpc sil``), when ``tinympc`` is installed.

Not the same controller: TinyMPC (ADMM, cached Riccati factors) is time-invariant, so it gets
the attitude model linearized at hover (the package's own ``lpv_model`` at rest, discretized
by its ``discretize``), the same horizon and weights (Q on the angles, R on the inputs), and
box limits on the moments each rotor pair can add at hover thrust. It solves the same-size
problem on every sample's measured attitude; only its time per call is reported.

Its weights are ``[offset_free]``'s raw ``attitude_q`` and ``attitude_r`` on ``[mpc]``'s
period and horizon, not what ``lpv-mpc-of`` flies (R per unit of angular acceleration, /I^2,
scaled per sample and by the applied-change factor, on its own inner period and horizon):
taking those would change the peer's problem (its size too), and so the timing it reports.
"""

from __future__ import annotations

import os
import time

import numpy as np

from quadmpc.controllers.lpv_mpc._cascade_kernel import mpc_state
from quadmpc.controllers.lpv_mpc._attitude_mpc_kernel import lpv_model
from quadmpc.controllers.lpv_mpc.attitude_mpc import OUTPUT_MATRIX
from quadmpc.model.linearization import discretize
from quadmpc.model.mixer import mixing_matrix


class TinyMpcPeer:
    """TinyMPC on the hover-linearized attitude model; :meth:`time_step` returns us."""

    def __init__(self, scenario, constants: np.ndarray):
        import tinympc

        s, p = scenario, scenario.model_params
        nx = OUTPUT_MATRIX.shape[1]
        A, B = lpv_model(constants, np.zeros(nx), 0.0)
        Ad, Bd = discretize(np.array(A), np.array(B), s.mpc.period)
        q = np.zeros(nx)
        q[OUTPUT_MATRIX.argmax(axis=1)] = s.offset_free.attitude_q
        q += 1e-6  # the rates: not weighted by the package, TinyMPC needs Q > 0
        hover = p.hover_rotor_speed**2
        span = (p.rotor_max**2 - hover)
        u_max = np.abs(mixing_matrix(p)[1:, :]).max(axis=1) * span
        self._solver = tinympc.TinyMPC()
        self._solver.setup(Ad, Bd, np.diag(q), np.diag(s.offset_free.attitude_r),
                           s.mpc.horizon, rho=1.0, u_min=-u_max, u_max=u_max)
        self._ref = np.zeros((nx, s.mpc.horizon))
        self._quiet = os.open(os.devnull, os.O_WRONLY)

    def time_step(self, state: np.ndarray, attitude_ref: np.ndarray) -> float:
        """Solve on ``state`` (12,) towards ``attitude_ref`` (3,); the wall time (us)."""
        x = mpc_state(np.asarray(state, float))
        self._ref[OUTPUT_MATRIX.argmax(axis=1), :] = np.asarray(attitude_ref)[:, None]
        saved = os.dup(1)  # its C++ core prints every solve: silenced, outside the timing
        os.dup2(self._quiet, 1)
        try:
            started = time.perf_counter()
            self._solver.set_x0(x)
            self._solver.set_x_ref(self._ref)
            self._solver.solve()
            elapsed = time.perf_counter() - started
        finally:
            os.dup2(saved, 1)
            os.close(saved)
        return elapsed * 1e6


def make_peer(scenario, constants: np.ndarray):
    """A :class:`TinyMpcPeer`, or None when tinympc is not installed or refuses the setup."""
    try:
        return TinyMpcPeer(scenario, constants)
    except Exception:  # noqa: BLE001 (optional peer: any failure just leaves it out)
        return None
