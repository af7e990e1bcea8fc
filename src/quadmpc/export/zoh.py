"""The exported step's zero-order hold, on the attitude model's blocks.

The package discretizes the 9-state lag model by ``zoh_block`` (a dense scaled Taylor series of
[[A, G], [0, 0]] T, then squarings) and the paper's model by ``discretize_attitude`` (three
3 x 3 series). Both models have the same block structure, with states in blocks of three
(angles theta, rates w, and with the lag the spinning moments m, per unit inertia)::

    theta' = w,   w' = W w + m + D_d d,   m' = -m / tau + D_u u     (lag model)
    theta' = w,   w' = W w + D_u u                                   (eq 25-26)

Every block of A is a scalar times I except the rate block W (3 x 3, the scheduled part),
so all blocks of e^(A T) and of its input integral are power series in W T with scalar
coefficients that depend on T and tau only::

    Phi_ww = sum_k P_k,  Phi_thw = T sum_k P_k / (k+1),  Phi_wm = T sum_k k! phi_(k+1)(-T/tau) P_k
    ...                   with P_k = (W T)^k / k!

(phi_j the exponential integrals of exponential integrators, computed here as positive
series). The C sums the series in W T until its term falls below the package's own series
tolerance (``_SERIES_TOLERANCE`` of ``discretize_attitude``): 15 terms of 180 operations on
the Crazyflie at the rates the worst case assumes, where the dense series took 14 terms of
1,000 and a squaring. The exporter
checks the structure and compares the result with ``scipy.linalg.expm`` at random and at
worst-case scheduling points; a model without this structure is refused.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from quadmpc.controllers.lpv_mpc._attitude_mpc_kernel import _MAX_TERMS, _SERIES_TOLERANCE
from quadmpc.validation import ConfigError

ZOH_CHECK = 1e-12
"""Largest difference (relative to the largest entry) allowed between the block series and
``scipy.linalg.expm`` at the export's check points."""


def _phi(j: int, alpha: float) -> float:
    """phi_j(-alpha) = int_0^1 e^(-alpha (1-s)) s^(j-1) / (j-1)! ds, alpha >= 0: the
    positive series e^-alpha / (j-1)! sum_i alpha^i / (i! (i + j))."""
    total, term, i = 0.0, 1.0, 0
    while True:
        add = term / (i + j)
        total += add
        if add < 1e-20 * total:
            break
        i += 1
        term *= alpha / i
    return math.exp(-alpha) * total / math.factorial(j - 1)


def block_index(nx: int) -> np.ndarray:
    """(NB, 3): the state index of block b's axis i (theta_i = 2i, w_i = 2i+1, m_i = 6+i)."""
    rows = [[2 * i for i in range(3)], [2 * i + 1 for i in range(3)]]
    if nx == 9:
        rows.append([6 + i for i in range(3)])
    return np.array(rows, dtype=int)


def _sequences(nb: int, period: float, tau: float, terms: int) -> tuple[np.ndarray, list]:
    """(coefficients (terms, NS), placements [(row block, column kind, sum or -1, scale)])
    of the block series; a column kind below NB is a state block, NB the inputs, NB + 1 the
    disturbance columns."""
    T, k = period, np.arange(terms, dtype=float)
    over = 1.0 / (k + 1.0)
    seqs = [T * over, np.ones(terms), T * T * over / (k + 2.0)]
    if nb == 2:   # eq 25-26: inputs on the rates
        return np.array(seqs).T, [(0, 0, -1, 1.0), (0, 1, 0, 1.0), (1, 1, 1, 1.0),
                                  (1, 2, 0, 1.0), (0, 2, 2, 1.0)]
    alpha = T / tau
    kphi = [[math.factorial(int(kk)) * _phi(int(kk) + j, alpha) for kk in k] for j in (1, 2, 3)]
    seqs += [T * np.array(kphi[0]), T * T * np.array(kphi[1]), T ** 3 * np.array(kphi[2])]
    placements = [(0, 0, -1, 1.0), (0, 1, 0, 1.0), (0, 2, 4, 1.0), (1, 1, 1, 1.0),
                  (1, 2, 3, 1.0), (2, 2, -1, math.exp(-alpha)),
                  (2, 3, -1, T * _phi(1, alpha)), (1, 3, 4, 1.0), (0, 3, 5, 1.0),
                  (1, 4, 0, 1.0), (0, 4, 2, 1.0)]
    return np.array(seqs).T, placements


def _check_structure(A0, G0, Ap, Gp, idx, nu: int) -> tuple[np.ndarray, np.ndarray]:
    """(du, dd): the input and disturbance columns' scales, after checking the model has the
    block structure of the module docstring (else ConfigError)."""
    nb = idx.shape[0]
    expect = np.zeros((nb, nb))
    expect[0, 1] = 1.0
    if nb == 3:
        expect[1, 2] = 1.0
        expect[2, 2] = A0[idx[2, 0], idx[2, 0]]
    perm = idx.reshape(-1)
    A0p = A0[np.ix_(perm, perm)].copy()
    A0p[3:6, 3:6] = 0.0                         # the rate block W: anything
    scheduled_off_w = [a[np.ix_(perm, perm)] for a in Ap]
    for a in scheduled_off_w:
        a[3:6, 3:6] = 0.0
    G0p = G0[perm]
    du = np.diag(G0p[3 * (nb - 1):, :nu]).copy()
    target = np.zeros_like(G0p)
    target[3 * (nb - 1):, :nu] = np.diag(du)
    dd = np.ones(1)
    if G0.shape[1] > nu:
        dd = np.diag(G0p[3:6, nu:]).copy()
        target[3:6, nu:] = np.diag(dd)
    ok = (np.array_equal(A0p, np.kron(expect, np.eye(3))) and not np.any(Gp)
          and not any(np.any(a) for a in scheduled_off_w) and np.array_equal(G0p, target))
    if not ok:
        raise ConfigError("export: the attitude model does not have the block structure the "
                          "exported zero-order hold expects")
    return du, dd


def zoh_tables(A0, G0, Ap, Gp, period: float, tau: float, nu: int) -> dict:
    """The arrays of qmpc_params the block series needs (``zidx``, ``zc``, the placements,
    ``du``, ``dd``) and its loop's limits, from the model's affine basis."""
    idx = block_index(A0.shape[0])
    du, dd = _check_structure(A0, G0, Ap, Gp, idx, nu)
    coefficients, placements = _sequences(idx.shape[0], period, tau, _MAX_TERMS)
    rb, cb, sums, scales = (np.array(v) for v in zip(*placements))
    return {"zidx": idx, "zc": coefficients, "pl_row": rb.astype(int), "pl_col": cb.astype(int),
            "pl_sum": sums.astype(int), "pl_scale": scales.astype(float), "du": du, "dd": dd,
            "zoh_terms": _MAX_TERMS, "zoh_tolerance": _SERIES_TOLERANCE}


def block_zoh(A: np.ndarray, nx_g: tuple, arrays: dict, period: float) -> tuple:
    """(Phi, Gamma, terms): the C's ``discretize``, loop for loop (the terms are the series
    loop's passes); ``nx_g`` = (NX, NU, ND)."""
    nx, nu, nd = nx_g
    idx, zc = arrays["zidx"], arrays["zc"]
    wt = A[np.ix_(idx[1], idx[1])] * period
    sums = np.array([c * np.eye(3) for c in zc[0]])
    term, passes = np.eye(3), 0
    for k in range(1, arrays["zoh_terms"]):
        term = term @ wt / k
        passes += 1
        sums += zc[k][:, None, None] * term
        if np.abs(term).max() < arrays["zoh_tolerance"]:
            break
    out = np.zeros((nx, nx + nu + nd))
    for rb, cb, s, scale in zip(arrays["pl_row"], arrays["pl_col"], arrays["pl_sum"],
                                arrays["pl_scale"]):
        block = scale * (np.eye(3) if s < 0 else sums[s])
        nb = idx.shape[0]
        if cb < nb:
            out[np.ix_(idx[rb], idx[cb])] = block
        elif cb == nb:
            out[np.ix_(idx[rb], nx + np.arange(nu))] = block * arrays["du"]
        else:
            out[np.ix_(idx[rb], nx + nu + np.arange(nd))] = block * arrays["dd"]
    return out[:, :nx], out[:, nx:], passes


def check_block_zoh(model, arrays: dict, sizes: tuple, period: float, points) -> int:
    """Compare :func:`block_zoh` with ``scipy.linalg.expm`` at the scheduling ``points``
    ((x6, Omega) pairs); ConfigError past :data:`ZOH_CHECK`. The most series passes taken."""
    nx, nu, nd = sizes
    most = 0
    for x, omega in points:
        A, G = model(x, omega)
        Phi, Gamma, passes = block_zoh(A, sizes, arrays, period)
        most = max(most, passes)
        Z = np.zeros((nx + nu + nd, nx + nu + nd))
        Z[:nx, :nx], Z[:nx, nx:] = A, G
        E = expm(Z * period)[:nx]
        scale = max(np.abs(E).max(), 1.0)
        if np.abs(E - np.hstack([Phi, Gamma])).max() > ZOH_CHECK * scale:
            raise ConfigError("export: the block zero-order hold does not match the model's "
                              "matrix exponential; the exporter cannot express this model")
    return most


def disc_pattern(arrays: dict, sizes: tuple, euler: bool) -> dict:
    """``dz_start`` (NW + 1), ``dz_row``: the entries of [Phi, Gamma] that can be nonzero,
    column by column, rows ascending (the placements' blocks: a series block full, a
    constant one diagonal; every entry under forward Euler)."""
    nx, nu, nd = sizes
    idx, nb = arrays["zidx"], arrays["zidx"].shape[0]
    mask = np.ones((nx, nx + nu + nd), bool) if euler else np.zeros((nx, nx + nu + nd), bool)
    for rb, cb, s in zip(arrays["pl_row"], arrays["pl_col"], arrays["pl_sum"]):
        cols = idx[cb] if cb < nb else nx + (0 if cb == nb else nu) + np.arange(3)
        block = np.ones((3, 3), bool) if s >= 0 else np.eye(3, dtype=bool)
        mask[np.ix_(idx[rb], cols)] |= block
    rows = [np.flatnonzero(mask[:, c]) for c in range(mask.shape[1])]
    start = np.concatenate([[0], np.cumsum([len(r) for r in rows])])
    return {"dz_start": start.astype(int), "dz_row": np.concatenate(rows).astype(int)}
