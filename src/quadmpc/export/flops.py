"""Floating-point operations of one exported step: the worst case, from the loop bounds.

Each term is the count the engine's ``FLOPS(...)`` marks add up (templates/qmpc_*.c, a
``-DQMPC_COUNT_FLOPS`` build counts them as it runs): an addition, multiplication, division
or comparison of reals is one operation, a trigonometric call or square root ten. The QP's
worst case takes every one of its iterations (the cap), each with the largest active set
(q = NV), one drop per add (so twice as many passes through the small systems as
iterations), and then the fallback; the zero-order hold squares as often as it would at
Euler rates of ``data.WORST_RATE`` and the largest net rotor speed (``ZOH_SQUARINGS``).
``tests/test_export.py`` checks every step a counting build flies stays below this bound.
"""

from __future__ import annotations

def _lu(n: int) -> int:
    elimination = sum((n - 1 - c) * (2 * (n - c) + 3) for c in range(n))
    return elimination + sum(2 * (n - 1 - i) + 1 for i in range(n))


def _cholesky(n: int) -> int:
    return sum(2 * j + 1 for i in range(n) for j in range(i + 1))


def fixed_flops(s: dict) -> int:
    """Everything but the QP's iterations and the fallback, at its worst (outer sample,
    the squarings assumed, yaw moved); ``s``: the sizes with the data's ``figures``."""
    nx, nu, ny, nq, n, nr, np_ = (s[k] for k in ("NX", "NU", "NY", "NQ", "N", "NR", "NP"))
    nv = nu * n
    rotate = 48
    known = 63 + rotate
    observer = 52 + 2 * known + rotate + 66
    outer = rotate + 16 + 6 + 18 + 80 + 24
    ng, nw = nu + s["ND"], nx + nu + s["ND"]
    model = np_ * 2 * nx * (nx + ng)
    terms, squarings = s["ZOH_TERMS"], s["ZOH_SQUARINGS"]
    zoh = (nx * (2 * nx + 2) + 3 * squarings + 1 + nx * nw
           + terms * (3 * nx * nw + 2 * s["NNZ"] * nw) + squarings * 2 * nx * nx * nw)
    condense = n * nq * (2 * ng * nx + 2 * nx * nx + 2 * nx + 2 * ng + 1)
    lag_start = s["NL"] * 13
    hessian = sum(ny * nu * (3 + 2 * nu * (a + 1)) for a in range(n) for _ in range(a, n)) + nv
    constraints = nr * (1 + 2 * nu) + nr * n * (2 + s["STATE_CONSTRAINTS"])
    qp_start = _cholesky(nv) + 2 * nv * nv
    last_scan = nr * n * (2 * nv + 2)   # the violation scan that finds none and stops
    commands = 4 * 18 + 3
    return (4 + observer + 8 + outer + 9 * n + 50 + lag_start + nu + model + zoh + condense
            + hessian
            + constraints + qp_start + last_scan + nu + commands)


def iteration_flops(s: dict) -> int:
    """The most one QP iteration costs: the violation scan, a new row's H^-1 a, the active
    set's products with it, and two passes through the small systems (one drop, one add)
    at the largest active set."""
    nv, nc = s["NU"] * s["N"], s["NR"] * s["N"]
    q = min(nv, nc)
    scan = nc * (2 * nv + 2)
    new_row = 2 * nv * nv + 2 * nv + q * (2 * nv + 1) + 2 * nv
    one_pass = _lu(q) + 3 * q * nv + q + 2 * nv + 1 + 2 * nv + 2 + 2 * nv + 2 * q + 1
    join = (q + 1) * (4 * nv + 4)
    return scan + new_row + 2 * one_pass + join


def fallback_flops(s: dict) -> int:
    nv = s["NU"] * s["N"]
    return _lu(nv) + s["NU"] + s["NR"] * (3 + 2 * s["NU"]) + s["NU"]


def worst_case_flops(s: dict, max_iterations: int | None = None) -> int:
    """The bound of the module docstring for sizes ``s`` (the header's) and a QP cap."""
    cap = s["MAX_ITERATIONS"] if max_iterations is None else max_iterations
    return fixed_flops(s) + cap * iteration_flops(s) + fallback_flops(s)


CYCLES_PER_FLOP = 3.0
"""An ESTIMATE for compiled loops on a Cortex-M4F: its FPU adds and multiplies in 1 cycle
(divisions and square roots 14), the loads around them cost 1-2 more."""


def budget_cap(s: dict, clock_hz: float = 168e6, rate_hz: float = 500.0,
               share: float = 0.5) -> int:
    """The largest QP iteration cap whose worst case fits ``share`` of the cycle budget at
    ``rate_hz`` (an estimate through :data:`CYCLES_PER_FLOP`); -1 when not even 0 fits."""
    budget = share * clock_hz / rate_hz / CYCLES_PER_FLOP
    spare = budget - fixed_flops(s) - fallback_flops(s)
    return int(spare // iteration_flops(s)) if spare >= 0 else -1
