"""Step 3 of the layout solver: minimise the penalty from seeded starts (and a warm start), keep the best.

Centres ``P`` are ``(n, 2)`` arrays, metres, world frame, rows as in
:class:`~sgbot.graph.solver.problem.Problem`.  A *score* is ``(edges of the run that fail, overlaps,
all failing edges, penalty)``; lower is better (tuple order) and ``(0, 0, ...)`` is a layout that holds.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from sgbot.graph.elements import Edge
from sgbot.graph.relations import satisfied
from sgbot.graph.solver.problem import Problem
from sgbot.graph.solver.terms import W_PULL, WEIGHTS, Terms, build_terms, penalty
from sgbot.native.layout import LayoutProblem

__all__ = [
    "Score",
    "minimize_box",
    "ranked_start",
    "seeded_start",
    "warm_start_point",
    "push_overlaps_apart",
    "Runner",
    "optimise",
]

#: ``(failing edges in use, overlaps, all failing edges, penalty)``.
Score = tuple[int, int, int, float]


def minimize_box(
    fun: Callable[[np.ndarray], tuple[float, np.ndarray]],
    x0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    max_iter: int,
    *,
    memory: int = 8,
    max_step: float = 0.1,
    gtol: float = 1e-7,
    ftol: float = 1e-10,
) -> tuple[np.ndarray, float]:
    """Minimise ``fun(x) -> (f, grad)`` over the box ``lo <= x <= hi``: projected L-BFGS with a
    backtracking (Armijo) line search, at most ``max_iter`` iterations and 20 line-search steps
    each; steps are capped at ``max_step`` metres per coordinate.  Small and dependency-free
    (for these tiny problems a BLAS-threaded optimiser spends most of its time in thread
    start-up)."""
    x = np.clip(x0, lo, hi)
    f, g = fun(x)
    S: list[np.ndarray] = []
    Y: list[np.ndarray] = []
    stall = 0
    eps = 1e-12
    for _ in range(max_iter):
        pg = x - np.clip(x - g, lo, hi)
        if float(np.max(np.abs(pg), initial=0.0)) < gtol:
            break
        free = ~(((x <= lo + eps) & (g > 0)) | ((x >= hi - eps) & (g < 0)))
        q = g * free
        alphas = []
        for s_, y_ in zip(reversed(S), reversed(Y)):
            a = float(s_ @ q) / float(y_ @ s_)
            alphas.append(a)
            q = q - a * y_ * free
        if S:
            q = q * (float(S[-1] @ Y[-1]) / float(Y[-1] @ Y[-1]))
        for (s_, y_), a in zip(zip(S, Y), reversed(alphas)):
            b = float(y_ @ q) / float(y_ @ s_)
            q = q + (a - b) * s_ * free
        d = -q * free
        if float(d @ g) >= 0:
            d = -g * free
            S.clear()
            Y.clear()
        big = float(np.max(np.abs(d), initial=0.0))
        if big == 0.0:
            break
        if big > max_step:
            d = d * (max_step / big)
        t = 1.0
        for _ls in range(20):
            xn = np.clip(x + t * d, lo, hi)
            fn, gn = fun(xn)
            if fn <= f + 1e-4 * float(g @ (xn - x)):
                break
            t *= 0.5
        else:
            break
        s_, y_ = xn - x, gn - g
        if float(s_ @ y_) > 1e-14:
            S.append(s_)
            Y.append(y_)
            if len(S) > memory:
                S.pop(0)
                Y.pop(0)
        stall = stall + 1 if f - fn <= ftol * max(1.0, abs(f)) else 0
        x, f, g = xn, fn, gn
        if stall >= 3:
            break
    return x, float(f)


# ---------------------------------------------------------------------------------------- starts
def ranked_start(
    p: Problem, order: Sequence[tuple[int, int, int, int]], gen: np.random.Generator
) -> np.ndarray:
    """(n, 2) centres ordered by the order terms: per axis, each object's rank (longest chain of
    ``smaller -> larger`` arcs ending at it) times a step of a mean footprint plus the gap, about the
    pull centre (the anchor at rank 0 offset); then a normal jitter of 2 cm (one (n, 2) draw)."""
    n, H = p.n, p.H
    P = np.zeros((n, 2))
    for k in (0, 1):
        rank = np.zeros(n)
        arcs = [(a, b) if s > 0 else (b, a) for a, b, kk, s in order if kk == k]
        for _ in range(n):
            changed = False
            for u, v in arcs:
                if rank[v] < rank[u] + 1:
                    rank[v] = rank[u] + 1
                    changed = True
            if not changed:
                break
        step = (2 * float(np.mean(H[:, k])) + p.gap) if n else 0.1
        ref = rank[p.idx[p.anchor_id]] if p.anchor_id is not None else (float(np.mean(rank)) if n else 0.0)
        P[:, k] = p.centre[k] + (rank - ref) * step
    P += gen.normal(0.0, 0.02, size=P.shape)
    return P


def seeded_start(p: Problem, terms: Terms, attempt: int, gen: np.random.Generator) -> np.ndarray:
    """The ``attempt``-th seeded start (n, 2), clipped to the centre limits.

    Even attempts start ranked (:func:`ranked_start`), odd ones uniform in the limits (one (n, 2)
    draw); the anchor sits at its pose; stacked objects start over their support (supports first,
    a 2 mm normal jitter each); close-by subjects start beside their object, along x or y (one
    integer draw) on a random side (one uniform draw), where their footprints just clear.
    """
    H, idx, ids = p.H, p.idx, p.ids
    P0 = ranked_start(p, terms.order, gen) if attempt % 2 == 0 else gen.uniform(p.lo, p.hi)
    if p.apose is not None:
        P0[idx[p.anchor_id]] = [p.apose.x, p.apose.y]
    for i in sorted(p.parent, key=lambda t: p.bottom[t]):
        P0[idx[i]] = P0[idx[p.parent[i][0]]] + gen.normal(0.0, 0.002, size=2)
    var_set0 = set(p.var.tolist())
    for a, b, reach, slack in terms.close_init:
        if a in var_set0 and ids[a] not in p.parent:
            k = int(gen.integers(2))
            dist = H[a, k] + H[b, k] + max(min(p.gap, slack), 0.0) + 0.001
            if dist > reach:
                k = 1 - k
                dist = H[a, k] + H[b, k] + max(min(p.gap, slack), 0.0) + 0.001
            P0[a] = P0[b]
            P0[a, k] += dist * (1.0 if gen.random() < 0.5 else -1.0)
    return np.clip(P0, p.lo, p.hi)


def warm_start_point(p: Problem, terms: Terms, gen: np.random.Generator) -> np.ndarray:
    """The warm start (n, 2): a ranked start (:func:`ranked_start`, seeded) with the rows of ``p.start``
    replaced by the given centres and the anchor at its pose, clipped to the centre limits."""
    P0 = ranked_start(p, terms.order, gen)
    for i, xy in p.start.items():
        if i in p.idx:
            P0[p.idx[i]] = xy
    if p.apose is not None:
        P0[p.idx[p.anchor_id]] = [p.apose.x, p.apose.y]
    return np.clip(P0, p.lo, p.hi)


def push_overlaps_apart(p: Problem, P: np.ndarray) -> np.ndarray:
    """A copy of ``P`` in which, for each overlapping pair (at ``P``), the smaller movable box (not the
    anchor) jumps to the nearest side of the other where it fits within its limits (the gap plus 1 mm
    clear).  The gradient alone pushes along the axis of least penetration, which may end at the
    table's edge."""
    H, lo, hi = p.H, p.lo, p.hi
    P1 = P.copy()
    movable = set(p.var.tolist())
    for a, b in p.overlaps(p.boxes(P1)):
        ka, kb = p.idx[a], p.idx[b]
        pair = [k for k in (ka, kb) if k in movable]
        if not pair:
            continue
        m = min(pair, key=lambda k: (H[k, 0] * H[k, 1], k))
        o = kb if m == ka else ka
        moves = []
        for k in (0, 1):
            for side in (1.0, -1.0):
                target = P1[o, k] + side * (H[m, k] + H[o, k] + p.gap + 1e-3)
                if lo[m, k] <= target <= hi[m, k]:
                    moves.append((abs(target - P1[m, k]), k, target))
        if moves:
            _, k, target = min(moves)
            P1[m, k] = target
    return P1


# ---------------------------------------------------------------------------------------- runs
class Runner:
    """Optimiser runs over one term set: ``run(P0, soft, pull, home) -> (score, P)``.

    ``use`` are the edges the terms were built from and ``static`` the edges no placement can realise
    (they do not count in the first score entry).  Warm-started runs (``home`` given) run natively
    (:class:`sgbot.native.layout.LayoutProblem`, built on first use); the others run
    :func:`minimize_box` over :func:`~sgbot.graph.solver.terms.penalty`, whose arithmetic the dataset's
    layouts depend on bit for bit.
    """

    def __init__(self, p: Problem, terms: Terms, use: Sequence[Edge], static: dict[Edge, str]) -> None:
        self.p, self.terms, self.static = p, terms, static
        self.use_set = set(use)
        self._native: LayoutProblem | None = None

    def native(self) -> LayoutProblem:
        """The native twin of the term set (built once)."""
        if self._native is None:
            self._native = LayoutProblem(self.p.n, WEIGHTS, self.terms.arrays)
        return self._native

    def _cost(
        self, xv: np.ndarray, P0: np.ndarray, soft: float, pull: float, home: np.ndarray | None
    ) -> tuple[float, np.ndarray]:
        P = P0.copy()
        P[self.p.var] = xv.reshape(-1, 2)
        c, G = penalty(self.terms.arrays, self.p.var, P, soft, pull, home)
        return c, G[self.p.var].ravel()

    def minimise(
        self, P0: np.ndarray, soft: float, pull: float, home: np.ndarray | None
    ) -> tuple[np.ndarray, float]:
        """``(P, penalty)`` after minimising from ``P0`` over the moving rows (the others stay)."""
        p = self.p
        var = p.var
        if var.size and home is not None:
            # warm starts (repairs of a given layout) run natively: same cost, same algorithm,
            # without NumPy's per-call overhead, which dominated the imagination time
            P, pen, _, _ = self.native().minimize(P0, var, p.lo, p.hi, soft, pull, home, p.max_iter)
            return P, pen
        if var.size:
            xr, pen = minimize_box(
                lambda xv: self._cost(xv, P0, soft, pull, home),
                P0[var].ravel(),
                p.lo[var].ravel(),
                p.hi[var].ravel(),
                p.max_iter,
            )
            P = P0.copy()
            P[var] = xr.reshape(-1, 2)
            return P, pen
        return P0.copy(), 0.0

    def snap_symmetry(self, P: np.ndarray) -> None:
        """In place: each ``symmetrical to`` subject (when it moves) takes its object's coordinate along
        the axis where they are closer, within its limits."""
        p = self.p
        var_set = set(p.var.tolist())
        for a, b in zip(self.terms.arrays["sym_a"].tolist(), self.terms.arrays["sym_b"].tolist()):
            if a in var_set:
                D = P[a] - P[b]
                k = int(np.argmin(np.abs(D)))
                P[a, k] = np.clip(P[b, k], p.lo[a, k], p.hi[a, k])

    def score(self, P: np.ndarray, pen: float) -> Score:
        """The score of centres ``P`` with penalty ``pen``."""
        p = self.p
        boxes = p.boxes(P)
        sat = satisfied(p.graph, boxes, tests=p.tests)
        n_bad = sum(
            1
            for c_ in sat.checks
            if c_.holds is False and c_.edge in self.use_set and c_.edge not in self.static
        )
        n_all = sum(1 for c_ in sat.checks if c_.holds is False)
        n_ov = len(p.overlaps(boxes))
        return (n_bad, n_ov, n_all, pen)

    def run(
        self, P0: np.ndarray, soft: float, pull: float = W_PULL, home: np.ndarray | None = None
    ) -> tuple[Score, np.ndarray]:
        """Minimise from ``P0``, snap the symmetry edges, score: ``(score, P)``."""
        P, pen = self.minimise(P0, soft, pull, home)
        self.snap_symmetry(P)
        return self.score(P, pen), P


def _warm_runs(runner: Runner, gen: np.random.Generator) -> tuple[tuple[Score, np.ndarray], int, bool]:
    """The warm start: hard terms only, so the layout moves only as far as it must; an overlap left
    over is pushed apart (:func:`push_overlaps_apart`) and settled again.  ``(best, starts, done)``."""
    p = runner.p
    attempts = 1
    P0 = warm_start_point(p, runner.terms, gen)
    score, P = runner.run(P0, 0.0, 0.0, P0)
    best = (score, P.copy())
    if score[:2] == (0, 0):
        return best, attempts, True
    if score[1] > 0:
        attempts += 1
        s1, Q = runner.run(push_overlaps_apart(p, P), 0.0, 0.0, P0)
        if s1 < best[0]:
            best = (s1, Q.copy())
        if s1[:2] == (0, 0):
            return best, attempts, True
    return best, attempts, False


def optimise(
    p: Problem, use: Sequence[Edge], static: dict[Edge, str], n_starts: int, gen: np.random.Generator
) -> tuple[Score, np.ndarray, int]:
    """Best of the warm start (when ``p.start``) and ``n_starts`` seeded starts over the edges ``use``:
    ``(score, P, starts used)``.

    Builds the terms first (:func:`~sgbot.graph.solver.terms.build_terms`, which adds impossible
    close-by edges to ``static``).  Every third seeded start drops the tidiness springs (they can trap
    a start); a start that does not hold is polished with the hard terms only; a start that holds
    ends the search.
    """
    terms = build_terms(p, use, static, gen)
    runner = Runner(p, terms, use, static)
    best: tuple[Score, np.ndarray] | None = None
    attempts = 0
    if p.start:
        best, attempts, done = _warm_runs(runner, gen)
        if done:
            return best[0], best[1], attempts
    for attempt in range(n_starts):
        attempts += 1
        P0 = seeded_start(p, terms, attempt, gen)
        score, P = runner.run(P0, 0.0 if attempt % 3 == 2 else 1.0)
        if score[:2] != (0, 0):
            # polish: hard terms only, from where this start ended
            s2, P2 = runner.run(P, 0.0)
            attempts += 1
            if s2[:3] < score[:3]:
                score, P = s2, P2
        if best is None or score < best[0]:
            best = (score, P.copy())
        if score[0] == 0 and score[1] == 0:
            break
    assert best is not None
    return best[0], best[1], attempts
