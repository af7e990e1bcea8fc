"""Floating-point operations of one exported step: the worst case, from the loop bounds.

Each term is the count the engine's ``FLOPS(...)`` marks add up (templates/qmpc_*.c, a
``-DQMPC_COUNT_FLOPS`` build counts them as it runs): an addition, multiplication, division
or comparison of reals is one operation, a trigonometric call or square root ten. The QP's
worst case takes every one of its iterations (the cap), iteration k with at most k active
constraints (each iteration adds one; q = min(k, NV)), a new row's H^-1 a in each, one drop
per add (so twice as many passes through the small systems as iterations: a solve cannot
drop more constraints than it added), and then the fallback; the zero-order hold's series
takes as many terms as it would at Euler rates of ``data.WORST_RATE`` and the largest net
rotor speed (``ZOH_TERMS``). ``tests/export/test_export.py`` checks every step a counting build
flies stays below this bound, and that the Crazyflie export's worst case at its cap fits
:func:`budget_flops`.
"""

from __future__ import annotations


def _lu(n: int) -> int:
    elimination = sum((n - 1 - c) * (2 * (n - c) + 3) + (n - c) for c in range(n))
    return elimination + sum(2 * (n - 1 - i) + 1 for i in range(n))


def _cholesky(n: int) -> int:
    return sum(2 * j + 1 for i in range(n) for j in range(i + 1)) + 10 * n  # n square roots


def _row_products(s: dict) -> tuple[int, int]:
    """(once per vector, per row) operations of the constraint rows' products a_i'v: the
    cumulative sums of v's moves and 2 NU - 1 a row, or a dense dot product (2 NV) when
    the rows see the predicted state (``prepare``, ``row_value`` in qmpc_qp.c)."""
    if s["STATE_CONSTRAINTS"]:
        return 0, 2 * s["NU"] * s["N"]
    return s["NU"] * (s["N"] - 1), 2 * s["NU"] - 1


def _scan(s: dict) -> int:
    once, row = _row_products(s)
    return once + s["NR"] * s["N"] * (row + 4)


def fixed_parts(s: dict) -> dict:
    """The fixed part's pieces at their worst (outer sample, the series' terms assumed, yaw
    moved); ``s``: the sizes with the data's ``figures``."""
    nx, nu, ny, nq, n, nr = (s[k] for k in ("NX", "NU", "NY", "NQ", "N", "NR"))
    nv = nu * n
    rotate = 48
    known = 63 + rotate
    observer = 52 + 2 * known + rotate + 66
    outer = rotate + 16 + 6 + 18 + 80 + 24
    ng = nu + s["ND"]
    model = 2 * s["AFFINE_NNZ"]
    condense = n * nq * (2 * s["NDZ"] + 2 * nx + 2 * ng + 1)
    lag_start = s["NL"] * 13
    pairs = n * (n + 1) // 2
    hessian = (2 * n * ny * nu + (2 * pairs - n) * 2 * ny * nu * nu + pairs * 2 * ny * nu
               + nv)
    constraints = nr * (1 + 2 * nu) + nr * n * (2 + s["STATE_CONSTRAINTS"])
    commands = 4 * 18 + 3
    rest = 4 + observer + 8 + outer + 9 * n + 50 + lag_start + nu + constraints + nu + commands
    return {"zoh": zoh_flops(s), "hessian": hessian, "cholesky": _cholesky(nv) + 2 * nv * nv,
            "condensing": condense, "last scan": _scan(s), "model": model, "rest": rest}


def zoh_flops(s: dict) -> int:
    """The zero-order hold at its worst: the series in the rate block W T to the terms it
    takes at the rates assumed (``ZOH_TERMS``), its sums and the blocks placed."""
    if s.get("EULER"):
        nx = s["NX"]
        return nx * (2 * nx + s["NU"] + s["ND"])
    per_term = 2 * 27 + 9 + 9 + 18 * s["ZS"] + 1
    return 9 + s["ZOH_TERMS"] * per_term + s["ZOH_PLACED"]


def fixed_flops(s: dict) -> int:
    """Everything but the QP's iterations and the fallback, at its worst."""
    return sum(fixed_parts(s).values())


def _pass(s: dict, q: int) -> int:
    """One pass through the small systems with q active constraints (``directions``, the
    step lengths, the primal and dual steps)."""
    nv = s["NU"] * s["N"]
    once, row = _row_products(s)
    directions = (_lu(q) if q > 0 else 0) + q + 2 * q * nv
    return directions + 4 * q + 2 * (once + row + 3) + 2 * nv + 2 * q + 1 + 2


def iteration_flops(s: dict, k: int) -> int:
    """The most the QP's iteration k (from 0) costs: the violation scan, the new row's
    H^-1 a and its products with the active rows, and two passes through the small systems
    (one drop, one add). An iteration adds one constraint, so at most k are active then."""
    nv = s["NU"] * s["N"]
    q = min(k, nv)
    once, row = _row_products(s)
    new_row = 2 * nv * nv + nv + once + (q + 1) * row + q + 1
    return _scan(s) + new_row + 2 * _pass(s, q)


def qp_iterations_flops(s: dict, iterations: int) -> int:
    """The most ``iterations`` QP iterations cost together (their sum: the passes of a
    solve are at most two per iteration, at most k constraints active in iteration k)."""
    return sum(iteration_flops(s, k) for k in range(iterations))


def fallback_flops(s: dict) -> int:
    """The fallback flies the unconstrained first move the QP started from, scaled."""
    return s["NU"] + s["NR"] * (6 + 2 * s["NU"]) + s["NU"] + 1


def worst_case_flops(s: dict, max_iterations: int | None = None) -> int:
    """The bound of the module docstring for sizes ``s`` (the header's) and a QP cap."""
    cap = s["MAX_ITERATIONS"] if max_iterations is None else max_iterations
    return fixed_flops(s) + qp_iterations_flops(s, cap) + fallback_flops(s)


def step_bound(s: dict, iterations: int, optimal: bool) -> int:
    """The most a step whose QP reported ``iterations`` costs: a QP that stopped without an
    optimum (infeasible, or at the cap) may have spent a further partial iteration, and the
    fallback flew."""
    return fixed_flops(s) + qp_iterations_flops(s, iterations + (not optimal)) + \
        (0 if optimal else fallback_flops(s))


CYCLES_PER_FLOP = 3.0
"""An ESTIMATE for compiled loops on a Cortex-M4F: its FPU adds and multiplies in 1 cycle
(divisions and square roots 14), the loads around them cost 1-2 more."""


def budget_cap(s: dict, clock_hz: float = 168e6, rate_hz: float = 500.0,
               share: float = 0.5) -> int:
    """The largest QP iteration cap whose worst case fits ``share`` of the cycle budget at
    ``rate_hz`` (an estimate through :data:`CYCLES_PER_FLOP`); -1 when not even 0 fits."""
    budget = budget_flops(clock_hz, rate_hz, share)
    cap = -1
    while cap < s["NU"] * s["N"] * s["NR"] * 4 and worst_case_flops(s, cap + 1) <= budget:
        cap += 1
    return cap


def budget_flops(clock_hz: float = 168e6, rate_hz: float = 500.0, share: float = 0.5) -> float:
    """Operations a step may take in ``share`` of the cycles at ``rate_hz`` (an ESTIMATE
    through :data:`CYCLES_PER_FLOP`): 56,000 at the defaults."""
    return share * clock_hz / rate_hz / CYCLES_PER_FLOP
