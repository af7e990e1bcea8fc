"""Complexity certification of the compiled dual active-set QP (Arnström & Axehill, IEEE TAC
2022), replicating :func:`quadmpc.controllers.lpv_mpc._qp_kernel.solve_qp` parametrically.

With H and A fixed and f, the bounds affine in theta (scaled here to u in [-1, 1]^d), the
solver's start ``x = -H^-1 f`` is affine in u, and so, on a polytope where every decision is
the same, is every later iterate (the step directions r, z depend on the working set only).
Each decision of the solver splits a region into the polytopes where each outcome holds:

* the violation scan: which inactive (row, side) is most violated (its violation ``>= TOL``
  and ``>=`` every other's), or none above ``TOL`` (the solve stops: a leaf);
* with p chosen, a pass of the inner loop: the partial step's argmin over the multipliers
  ``lambda_j / r_j`` (r_j > TOL, constants) against the full step ``t2`` (affine): p joins,
  or constraint k leaves and p is tried again; no step possible: infeasible (a leaf).

Every region is a closed polytope (ties belong to both sides, so the solver's own choice at a
tie is always one of the branches followed); a region is kept when the largest ball inside it
has radius above :data:`RADIUS` (an LP, scipy's HiGHS). The bound is the largest iteration
count (the solver's ``iterations``: constraints added before the stopping scan) over leaves.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from quadmpc.controllers.lpv_mpc._qp_kernel import DEPENDENCE, TOLERANCE
from quadmpc.export.certify_lp import LPFailure, bounding_box, chebyshev

RADIUS = 1e-7
"""Inscribed-ball radius (in the box scaled to [-1, 1]^d) below which a region is empty:
thinner slivers are below the LP solver's own feasibility tolerance."""


@dataclass
class Node:
    """One region and the solver's state on it (affine maps as (., d + 1) arrays: the
    coefficients of u, then the constant)."""

    G: np.ndarray                 # region: G u <= h
    h: np.ndarray
    x: np.ndarray                 # (n, d + 1)
    rows: list
    signs: list
    lam: list                     # affine multipliers (d + 1,) of the active constraints
    iteration: int
    box: tuple                    # (low, high): a box around the region (u)
    points: np.ndarray            # sample points (k, d) in the region: witnesses
    p: int = -1                   # the constraint being added (inner loop), -1: scan next
    sp: float = 0.0
    lam_p: np.ndarray | None = None
    dropped: int = 0              # constraints dropped on the way here


@dataclass
class Result:
    """What a certification found."""

    bound: int = -1
    leaves: int = 0
    lps: int = 0
    drops: int = 0                       # branches where an active constraint leaves
    statuses: dict = field(default_factory=dict)
    worst: np.ndarray | None = None      # a point (u) of a worst leaf
    complete: bool = True
    lp_failure: str = ""                 # the LP failure that stopped it ('' none)
    seconds: float = 0.0
    regions: list = field(default_factory=list)   # (G, h, iterations, status, drops)


def _range(v: np.ndarray, box: tuple) -> tuple[float, float]:
    """(min, max) of the affine v (d + 1,) over the box."""
    lo, hi = box
    g, c = v[:-1], v[-1]
    return (float(np.minimum(g * lo, g * hi).sum() + c),
            float(np.maximum(g * lo, g * hi).sum() + c))


def _value(v: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ v[:-1] + v[-1]


def _pruned(G: np.ndarray, h: np.ndarray, box: tuple) -> tuple[np.ndarray, np.ndarray]:
    """{G u <= h} without the rows every point of ``box`` meets (the same region within the
    box, smaller LPs: a child inherits every row of its parent)."""
    lo, hi = box
    keep = np.maximum(G * lo, G * hi).sum(axis=1) > h
    return G[keep], h[keep]


class Certifier:
    """Certify one parametric QP over the box u in [-1, 1]^d (theta = centre + half u).

    ``points`` (k, d), sample points in u: a region holding one is non-empty without an LP
    (they follow the solver's decisions, ties as the kernel breaks them).
    """

    def __init__(self, pqp, lower: np.ndarray, upper: np.ndarray, max_iterations: int = 200,
                 max_regions: int = 200_000, keep_regions: bool = False,
                 points: np.ndarray | None = None, tolerance: float = TOLERANCE,
                 dependence: float = DEPENDENCE):
        centre, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
        free = half > 0.0           # a parameter with lower == upper is fixed: not in u
        self.free = free
        self.H, self.A = pqp.H, pqp.A
        self.n, self.m, self.d = pqp.H.shape[0], pqp.A.shape[0], int(free.sum())

        def scaled(M, v):   # theta = centre + half u: affine in u as (., d + 1)
            return np.column_stack([M[:, free] * half[free], M @ centre + v])
        self.f, self.lo, self.up = scaled(pqp.F, pqp.f0), scaled(pqp.L, pqp.l0), \
            scaled(pqp.U, pqp.u0)
        self.hinv_rows = np.linalg.solve(self.H, self.A.T).T
        self.max_iterations, self.max_regions = max_iterations, max_regions
        self.keep, self.tol, self.dep = keep_regions, tolerance, dependence
        self.points = np.zeros((0, self.d)) if points is None else points
        self.result = Result()

    def _feasible(self, G, h) -> bool:
        return self._witness(G, h) is not None

    def _witness(self, G, h) -> np.ndarray | None:
        """The centre of the largest ball in the region (None: empty); it is a witness the
        region's children test before an LP (one of them holds it)."""
        self.result.lps += 1
        radius, centre = chebyshev(G, h)
        return centre[None] if radius > RADIUS else None

    def _leaf(self, node: Node, status: int, G=None, h=None) -> None:
        r = self.result
        G, h = (node.G, node.h) if G is None else (G, h)
        r.leaves += 1
        r.statuses[status] = r.statuses.get(status, 0) + 1
        if node.iteration > r.bound:
            r.bound = node.iteration
            r.worst = chebyshev(G, h)[1]
        if self.keep:
            r.regions.append((G, h, node.iteration, status, node.dropped))

    def run(self) -> Result:
        start = time.perf_counter()
        x0 = -np.linalg.solve(self.H, self.f)
        box = (-np.ones(self.d), np.ones(self.d))
        stack = [Node(np.zeros((0, self.d)), np.zeros(0), x0, [], [], [], 0, box,
                      self.points)]
        while stack:
            if self.result.leaves + len(stack) > self.max_regions:
                self.result.complete = False
                break
            node = stack.pop()
            try:
                stack.extend(self._scan(node) if node.p < 0 else self._inner(node))
            except LPFailure as failure:   # neither keep nor drop the region: no bound
                self.result.complete, self.result.lp_failure = False, str(failure)
                break
        self.result.seconds = time.perf_counter() - start
        return self.result

    def _violations(self, node: Node) -> list:
        """(row, side, affine violation) of the inactive sides that can exceed TOL on the
        node's box, in the kernel's scan order (row by row, the lower side first)."""
        out = []
        ax = self.A @ node.x
        for i in range(self.m):
            if i in node.rows:
                continue
            for side, v in ((1.0, self.lo[i] - ax[i]), (-1.0, ax[i] - self.up[i])):
                if _range(v, node.box)[1] >= self.tol:
                    out.append((i, side, v))
        return out

    def _candidates(self, node: Node) -> list:
        """The scan's candidates, pruned on a box around the region: one whose largest
        value is below another's smallest is never the most violated."""
        cands = self._violations(node)
        if len(cands) > 2 * self.d and len(node.h):
            node.box = bounding_box(node.G, node.h, node.box)
            self.result.lps += 2 * self.d
            cands = [c for c in cands if _range(c[2], node.box)[1] >= self.tol]
        if cands:
            floor = max(_range(v, node.box)[0] for _, _, v in cands)
            cands = [c for c in cands if _range(c[2], node.box)[1] >= floor]
        return cands

    def _choices(self, points: np.ndarray, values: list, first_wins_below: float | None):
        """Per point, the index the kernel picks among ``values`` (affine): the largest
        (``first_wins_below`` None: the smallest) with the first of equals; -1 when the
        largest is not above ``first_wins_below``."""
        if not len(points) or not values:
            return np.full(len(points), -1)
        V = np.column_stack([_value(v, points) for v in values])
        if first_wins_below is None:
            return np.argmin(V, axis=1)
        pick = np.argmax(V, axis=1)
        pick[V[np.arange(len(points)), pick] <= first_wins_below] = -1
        return pick

    def _scan(self, node: Node) -> list:
        """Children of the violation scan: a leaf where nothing is violated, and per
        candidate the region where it is the most violated."""
        if node.iteration >= self.max_iterations:
            self._leaf(node, -2)
            return []
        cands = self._candidates(node)
        V = np.array([v for _, _, v in cands]).reshape(len(cands), self.d + 1)
        pick = self._choices(node.points, list(V), self.tol)
        # stop: every violation <= TOL
        G, h = np.vstack([node.G, V[:, :-1]]), np.concatenate([node.h, self.tol - V[:, -1]])
        if not cands or np.any(pick < 0) or self._feasible(G, h):
            self._leaf(node, 1, G, h)
        children = []
        for k, (i, side, v) in enumerate(cands):
            others = np.delete(V, k, axis=0) - v       # v_j - v_k <= 0
            Gk = np.vstack([node.G, -v[None, :-1], others[:, :-1]])
            hk = np.concatenate([node.h, [v[-1] - self.tol], -others[:, -1]])
            Gk, hk = _pruned(Gk, hk, node.box)
            pts = node.points[pick == k]
            if not len(pts):
                pts = self._witness(Gk, hk)
            if pts is not None:
                children.append(Node(Gk, hk, node.x, node.rows, node.signs, node.lam,
                                     node.iteration, node.box, pts, i, side,
                                     np.zeros(self.d + 1), node.dropped))
        return children

    def _directions(self, node: Node, hinv_np: np.ndarray):
        """r and z of the kernel's ``_directions`` (constants on the region)."""
        q = len(node.rows)
        if q == 0:
            return np.zeros(0), hinv_np.copy()
        S = np.array([[sa * sb * self.A[ra] @ self.hinv_rows[rb]
                       for rb, sb in zip(node.rows, node.signs)]
                      for ra, sa in zip(node.rows, node.signs)])
        rhs = np.array([sa * self.A[ra] @ hinv_np for ra, sa in zip(node.rows, node.signs)])
        r = np.linalg.solve(S, rhs)
        z = hinv_np - sum(s * self.hinv_rows[row] * rj
                          for row, s, rj in zip(node.rows, node.signs, r))
        return r, z

    def _inner(self, node: Node) -> list:
        """Children of one pass of the inner loop for the constraint p being added: the
        step t is the first smallest lambda_j / r_j (r_j > TOL), or t2 where t2 <= it."""
        p, sp = node.p, node.sp
        n_p, hinv_np = sp * self.A[p], sp * self.hinv_rows[p]
        b_p = self.lo[p] if sp > 0 else -self.up[p]
        r, z = self._directions(node, hinv_np)
        drops = [j for j in range(len(r)) if r[j] > self.tol]
        zn = z @ n_p
        primal = len(node.rows) < self.n and zn > self.dep * (hinv_np @ n_p)
        if not drops and not primal:
            self._leaf(node, -1)
            return []
        # "add" first: at a tie t1 == t2 the kernel adds; among drops the first j wins
        steps = ({"add": (b_p - n_p @ node.x) / zn} if primal else {})
        steps.update({j: node.lam[j] / r[j] for j in drops})
        keys = list(steps)
        pick = self._choices(node.points, list(steps.values()), None)
        ranges = {k: _range(t, node.box) for k, t in steps.items()}
        ceiling = min(hi for _, hi in ranges.values())
        children = []
        for index, key in enumerate(keys):
            if ranges[key][0] > ceiling:
                continue                       # always above another step: never the min
            t = steps[key]
            others = [steps[o] - t for o in keys if o != key]   # t <= each other
            G, h, pts = node.G, node.h, node.points[pick == index]
            if others:
                diff = np.array(others)
                G, h = _pruned(np.vstack([node.G, -diff[:, :-1]]),
                               np.concatenate([node.h, diff[:, -1]]), node.box)
                if not len(pts):
                    pts = self._witness(G, h)
                    if pts is None:
                        continue
            children.append(self._step(node, G, h, key, t, r, z, primal, pts))
        return children

    def _step(self, node, G, h, key, t, r, z, primal, pts) -> Node:
        """The node after the step of length t (affine): p joins or constraint key leaves."""
        x = node.x + np.outer(z, t) if primal else node.x
        lam = [lj - rj * t for lj, rj in zip(node.lam, r)]
        lam_p = node.lam_p + t
        if key == "add":
            return Node(G, h, x, node.rows + [node.p], node.signs + [node.sp], lam + [lam_p],
                        node.iteration + 1, node.box, pts, dropped=node.dropped)
        self.result.drops += 1
        keep = [j for j in range(len(node.rows)) if j != key]
        return Node(G, h, x, [node.rows[j] for j in keep], [node.signs[j] for j in keep],
                    [lam[j] for j in keep], node.iteration, node.box, pts, node.p, node.sp,
                    lam_p, node.dropped + 1)
