"""The MPC condensing written literally as the paper prints it (eq 29-34).

Builds the 36x36 block matrices Q̄, T̄, the 36x12 C̄ and Â from powers of the
augmented 9x9 model. Slow and obvious on purpose: the tests check the fast
output-space condensing of :mod:`quadmpc.controllers.lpv_mpc.attitude_mpc` against it, and the
benchmark uses it as the "straightforward" reference point.
"""

from __future__ import annotations

import numpy as np


def paper_condensed_matrices(At: np.ndarray, Bt: np.ndarray, Ct: np.ndarray, q, r, s,
                             horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """H, F and Â of eq 32-34 for the augmented model (At, Bt, Ct) of eq 29-30.

    The cost is ``0.5 dU' H dU + [x̃_k; r_G]' F' dU`` with
    ``F' = [Âᵀ Q̄ C̄ ; -T̄ C̄]`` stacked as in eq 34.

    Returns
    -------
    H : (3N, 3N), F : (9 + 3N, 3N), A_hat : (9N, 9)
    """
    n, m = Bt.shape
    ny = Ct.shape[0]
    Q, R, S = np.diag(q), np.diag(r), np.diag(s)
    q_bar = np.zeros((n * horizon, n * horizon))
    t_bar = np.zeros((ny * horizon, n * horizon))
    r_bar = np.zeros((m * horizon, m * horizon))
    c_bar = np.zeros((n * horizon, m * horizon))
    a_hat = np.zeros((n * horizon, n))
    for i in range(horizon):
        w = S if i == horizon - 1 else Q
        q_bar[n * i:n * (i + 1), n * i:n * (i + 1)] = Ct.T @ w @ Ct
        t_bar[ny * i:ny * (i + 1), n * i:n * (i + 1)] = w @ Ct
        r_bar[m * i:m * (i + 1), m * i:m * (i + 1)] = R
        a_hat[n * i:n * (i + 1)] = np.linalg.matrix_power(At, i + 1)
        for j in range(i + 1):
            c_bar[n * i:n * (i + 1), m * j:m * (j + 1)] = np.linalg.matrix_power(At, i - j) @ Bt
    H = c_bar.T @ q_bar @ c_bar + r_bar
    F = np.vstack([a_hat.T @ q_bar @ c_bar, -t_bar @ c_bar])
    return H, F, a_hat


def paper_linear_term(F: np.ndarray, x_aug: np.ndarray, references: np.ndarray) -> np.ndarray:
    """f = F' [x̃_k; r_G] of eq 34, so that J = 0.5 dU'H dU + f'dU."""
    return F.T @ np.concatenate([x_aug, references.reshape(-1)])
