"""The layout penalty: its terms built from the edges (seeded), and its NumPy reference.

A term set is a dict of arrays named as in ``cpp/include/sgbot/layout.hpp`` (the native twin,
:class:`sgbot.native.layout.LayoutProblem`, takes the same dict).  Indices are rows of the problem's
``(n, 2)`` centres ``P`` (:class:`~sgbot.graph.solver.problem.Problem`); distances are metres in the
world frame.  The kinds:

* ``order_*``: ``A left/right/front/behind B`` on axis ``order_axis`` with sign ``order_sign``
  (``+1``: A's coordinate is the smaller): a hard hinge keeps ``order_clear`` (B's half extent plus
  the margin) and a soft spring pulls the separation towards ``order_space`` (a seeded gap).
* ``align_*``: neighbours ordered on one axis are aligned on the other, with a seeded offset.
* ``close_*``: ``close by`` keeps the 3-D centre distance (with the height difference
  ``close_dz``) within ``close_limit``.
* ``sym_*``: ``symmetrical to`` pulls the closer coordinate of two centres together.
* ``support_*``: a stacked object keeps its centre within ``support_limit`` of its support's.
* ``pair_*``: objects on one level keep apart by ``pair_gap_x`` or ``pair_gap_y`` (non-overlap).
* ``pull_nodes`` / ``centre``: free objects on the table are pulled weakly towards the centre.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.graph.elements import Edge
from sgbot.graph.solver.problem import Problem

__all__ = [
    "W_HARD",
    "W_SPACE",
    "W_ALIGN",
    "W_CENTRE",
    "W_PULL",
    "W_HOME",
    "WEIGHTS",
    "Terms",
    "free_edges",
    "order_terms",
    "close_terms",
    "support_terms",
    "pair_terms",
    "build_terms",
    "penalty",
]

W_HARD = 1000.0
W_SPACE = 1.0
W_ALIGN = 1.0
W_CENTRE = 1.0
W_PULL = 0.05
W_HOME = 1.0  # warm start: pull towards the start (weak against W_HARD, whose margin absorbs the rest)
#: ``(hard, space, align, centre, home)``, the order :class:`sgbot.native.layout.LayoutProblem` takes.
WEIGHTS = (W_HARD, W_SPACE, W_ALIGN, W_CENTRE, W_HOME)


@dataclass
class Terms:
    """One term set over the edges in use.

    Attributes:
        arrays: the term arrays (see the module docstring).
        order: ``(a, b, axis, sign)`` rows of the order terms, Python numbers (the seeded starts rank by them).
        close_init: ``(a, b, reach, slack)`` per close-by term: the planar centre distance the edge allows
            and how much of it is left once the footprints touch (metres); the seeded starts use them.
        impossible: close-by edges found impossible while building (height difference beyond the limit, or
            footprints too large), each with its reason; the caller adds them to the static edges.
    """

    arrays: dict[str, Any]
    order: list[tuple[int, int, int, int]]
    close_init: list[tuple[int, int, float, float]]
    impossible: dict[Edge, str]


def free_edges(p: Problem, use: Sequence[Edge], static: Mapping[Edge, str]) -> list[Edge]:
    """The edges of ``use`` between two objects (no table node) that are not static, in order."""
    return [e for e in use if not (e in static or e.subject in p.table_nodes or e.object in p.table_nodes)]


def order_terms(p: Problem, edges: Sequence[Edge], gen: np.random.Generator) -> dict[str, list[Any]]:
    """Order and alignment terms of the order edges among ``edges``.

    Draws, per order edge in turn: one uniform gap from ``p.gap_range`` (the spring's rest separation),
    then, when both objects share a level and ``p.align_jitter > 0``, one normal alignment offset.
    """
    t: dict[str, list[Any]] = {
        k: [] for k in ("oa", "ob", "ok", "os", "oc", "spt", "ala", "alb", "alk", "aloff")
    }
    H = p.H
    for e in edges:
        if e.name not in vocab.RELATION_AXIS:
            continue
        a, b = p.idx[e.subject], p.idx[e.object]
        k, s = vocab.RELATION_AXIS[e.name]
        t["oa"].append(a)
        t["ob"].append(b)
        t["ok"].append(k)
        t["os"].append(s)
        t["oc"].append(H[b, k] + p.margin)
        t["spt"].append(H[a, k] + H[b, k] + float(gen.uniform(p.gap_range[0], p.gap_range[1])))
        if p.level[e.subject] == p.level[e.object]:
            t["ala"].append(a)
            t["alb"].append(b)
            t["alk"].append(1 - k)
            t["aloff"].append(float(gen.normal(0.0, p.align_jitter)) if p.align_jitter > 0 else 0.0)
    return t


def close_terms(p: Problem, edges: Sequence[Edge]) -> tuple[dict[str, list[Any]], dict[Edge, str]]:
    """Close-by terms ``(ca, cb, cT, cdz)`` and the close-by edges whose centres differ in height by more
    than the limit (impossible, with reasons).  The limit ``cT`` is the object's half diagonal plus
    ``tests.close_by_margin``, less the margin."""
    t: dict[str, list[Any]] = {"ca": [], "cb": [], "cT": [], "cdz": []}
    impossible: dict[Edge, str] = {}
    H, zc = p.H, p.zc
    for e in edges:
        if e.name != "close by":
            continue
        a, b = p.idx[e.subject], p.idx[e.object]
        T = math.hypot(2 * H[b, 0], 2 * H[b, 1]) / 2 + p.tests.close_by_margin - p.margin
        dz = zc[a] - zc[b]
        if T <= abs(dz):
            impossible[e] = (
                f"the centres of {p.graph.label(e.subject)} and {p.graph.label(e.object)} differ by "
                f"{abs(dz):.3f} m in height, more than the close-by limit {T + p.margin:.3f} m"
            )
            continue
        t["ca"].append(a)
        t["cb"].append(b)
        t["cT"].append(T)
        t["cdz"].append(dz)
    return t, impossible


def support_terms(p: Problem) -> tuple[list[int], list[int], np.ndarray]:
    """``(rows, support rows, (K, 2) limits)``: each stacked object's centre stays within its support's
    half extent less the margin (at most half of it) of the support's centre."""
    H, margin = p.H, p.margin
    pa = [p.idx[i] for i in p.ids if i in p.parent]
    pb = [p.idx[p.parent[i][0]] for i in p.ids if i in p.parent]
    plim = np.array([[max(H[b, k] - min(margin, H[b, k] / 2), 0.0) for k in (0, 1)] for b in pb]).reshape(
        -1, 2
    )
    return pa, pb, plim


def pair_terms(
    p: Problem, close: Mapping[str, list[Any]], use: Sequence[Edge], static: Mapping[Edge, str]
) -> tuple[dict[str, list[Any]], list[tuple[int, int, float, float]], dict[Edge, str]]:
    """Non-overlap terms of every pair on one level, ``close_init`` rows, and the close-by edges that
    cannot hold without an overlap (impossible, with reasons).

    The pair gap is ``p.gap``, smaller for a close-by pair that needs it (down to 0); ``static`` must
    already hold the impossible edges of :func:`close_terms`.
    """
    H, zc, graph = p.H, p.zc, p.graph
    close_pairs: dict[frozenset[int], float] = {}
    close_init: list[tuple[int, int, float, float]] = []
    for a, b, T, dz in zip(close["ca"], close["cb"], close["cT"], close["cdz"]):
        reach = math.sqrt(max(T * T - dz * dz, 0.0))
        need = min(H[a, 0] + H[b, 0], H[a, 1] + H[b, 1])
        slack = reach - need - 0.002
        key = frozenset((a, b))
        close_pairs[key] = min(close_pairs.get(key, p.gap), max(slack, 0.0))
        close_init.append((a, b, reach, slack))
    impossible: dict[Edge, str] = {}
    for e in free_edges(p, use, static):
        if e.name == "close by" and p.level[e.subject] == p.level[e.object]:
            a, b = p.idx[e.subject], p.idx[e.object]
            T = math.hypot(2 * H[b, 0], 2 * H[b, 1]) / 2 + p.tests.close_by_margin
            dz = zc[a] - zc[b]
            touch = math.sqrt(min(H[a, 0] + H[b, 0], H[a, 1] + H[b, 1]) ** 2 + dz * dz)
            if touch > T:
                impossible[e] = (
                    f"{graph.label(e.subject)} and {graph.label(e.object)} are too large to be close by "
                    f"without overlapping: touching centres are {touch:.3f} m apart, the limit is {T:.3f} m"
                )
    t: dict[str, list[Any]] = {"qa": [], "qb": [], "qgx": [], "qgy": []}
    ids = p.ids
    for x in range(p.n):
        for y in range(x + 1, p.n):
            if p.level[ids[x]] != p.level[ids[y]]:
                continue
            gp = close_pairs.get(frozenset((x, y)), p.gap)
            t["qa"].append(x)
            t["qb"].append(y)
            t["qgx"].append(H[x, 0] + H[y, 0] + gp)
            t["qgy"].append(H[x, 1] + H[y, 1] + gp)
    return t, close_init, impossible


def build_terms(p: Problem, use: Sequence[Edge], static: dict[Edge, str], gen: np.random.Generator) -> Terms:
    """The term set of the edges ``use`` (seeded: :func:`order_terms` draws).

    Adds the close-by edges it finds impossible to ``static`` (and lists them in ``Terms.impossible``),
    the first kind before the non-overlap terms are built, as they depend on it.
    """
    edges = free_edges(p, use, static)
    o = order_terms(p, edges, gen)
    close, impossible = close_terms(p, edges)
    static.update(impossible)
    sym = [(p.idx[e.subject], p.idx[e.object]) for e in edges if e.name == "symmetrical to"]
    pa, pb, plim = support_terms(p)
    q, close_init, too_large = pair_terms(p, close, use, static)
    static.update(too_large)

    def A(v: Sequence[Any], dt: Any = np.float64) -> np.ndarray:
        return np.asarray(v, dtype=dt)

    i64 = np.int64
    arrays: dict[str, Any] = {
        "order_a": A(o["oa"], i64),
        "order_b": A(o["ob"], i64),
        "order_axis": A(o["ok"], i64),
        "order_sign": A(o["os"]),
        "order_clear": A(o["oc"]),
        "order_space": A(o["spt"]),
        "align_a": A(o["ala"], i64),
        "align_b": A(o["alb"], i64),
        "align_axis": A(o["alk"], i64),
        "align_offset": A(o["aloff"]),
        "close_a": A(close["ca"], i64),
        "close_b": A(close["cb"], i64),
        "close_limit": A(close["cT"]),
        "close_dz": A(close["cdz"]),
        "sym_a": A([a for a, _ in sym], i64),
        "sym_b": A([b for _, b in sym], i64),
        "support_a": A(pa, i64),
        "support_b": A(pb, i64),
        "support_limit": plim,
        "pair_a": A(q["qa"], i64),
        "pair_b": A(q["qb"], i64),
        "pair_gap_x": A(q["qgx"]),
        "pair_gap_y": A(q["qgy"]),
        "pull_nodes": np.array([k for k in p.var if p.ids[k] not in p.parent], dtype=np.int64),
        "centre": p.centre,
    }
    order = list(zip(o["oa"], o["ob"], o["ok"], o["os"]))
    return Terms(arrays, order, close_init, {**impossible, **too_large})


def penalty(
    t: Mapping[str, Any], var: np.ndarray, P: np.ndarray, soft: float, pull: float, home: np.ndarray | None
) -> tuple[float, np.ndarray]:
    """The layout penalty at centres ``P`` (n, 2) and its gradient (n, 2): the NumPy reference.

    ``t`` holds the term arrays (names as in ``cpp/include/sgbot/layout.hpp``, whose native twin
    :class:`sgbot.native.layout.LayoutProblem` serves the warm start); ``soft`` scales the tidiness
    springs, ``pull`` the spring to the centre; ``home`` (n, 2) or ``None`` is the warm start, whose
    spring acts on the rows ``var``. This is the path that builds the dataset's layouts: its arithmetic
    is kept as it was so that a regenerated dataset matches bit for bit.
    """
    # One block per term kind, each adding its cost and gradient in turn (the order is part of the
    # arithmetic the dataset depends on), hence its length.
    oa_, ob_, ok2, os2, oc2, spt2 = (
        t["order_a"],
        t["order_b"],
        t["order_axis"],
        t["order_sign"],
        t["order_clear"],
        t["order_space"],
    )
    ala, alb, alk, aloff = t["align_a"], t["align_b"], t["align_axis"], t["align_offset"]
    ca_, cb_, cT_, cdz_ = t["close_a"], t["close_b"], t["close_limit"], t["close_dz"]
    sa_, sb_ = t["sym_a"], t["sym_b"]
    pa_, pb_, plim = t["support_a"], t["support_b"], t["support_limit"]
    qa_, qb_, qgx_, qgy_ = t["pair_a"], t["pair_b"], t["pair_gap_x"], t["pair_gap_y"]
    free_top, centre = t["pull_nodes"], t["centre"]
    G = np.zeros_like(P)
    c = 0.0
    if home is not None:
        D = P[var] - home[var]
        c += W_HOME * float(np.sum(D**2))
        G[var] += 2 * W_HOME * D
    if oa_.size:
        v = os2 * (P[oa_, ok2] - P[ob_, ok2]) + oc2
        m = v > 0
        c += W_HARD * float(np.sum(v[m] ** 2))
        g = 2 * W_HARD * v * m * os2
        np.add.at(G, (oa_, ok2), g)
        np.add.at(G, (ob_, ok2), -g)
        v = os2 * (P[ob_, ok2] - P[oa_, ok2]) - spt2
        c += soft * W_SPACE * float(np.sum(v**2))
        g = 2 * soft * W_SPACE * v * os2
        np.add.at(G, (ob_, ok2), g)
        np.add.at(G, (oa_, ok2), -g)
    if ala.size:
        v = P[ala, alk] - P[alb, alk] - aloff
        c += soft * W_ALIGN * float(np.sum(v**2))
        np.add.at(G, (ala, alk), 2 * soft * W_ALIGN * v)
        np.add.at(G, (alb, alk), -2 * soft * W_ALIGN * v)
    if ca_.size:
        D = P[ca_] - P[cb_]
        d = np.sqrt(np.sum(D**2, axis=1) + cdz_**2 + 1e-12)
        v = d - cT_
        m = v > 0
        c += W_HARD * float(np.sum(v[m] ** 2))
        g = (2 * W_HARD * v * m / d)[:, None] * D
        np.add.at(G, ca_, g)
        np.add.at(G, cb_, -g)
    if sa_.size:
        D = P[sa_] - P[sb_]
        j = np.argmin(np.abs(D), axis=1)
        r = np.arange(len(j))
        v = D[r, j]
        c += W_HARD * float(np.sum(v**2))
        np.add.at(G, (sa_, j), 2 * W_HARD * v)
        np.add.at(G, (sb_, j), -2 * W_HARD * v)
    if pa_.size:
        D = P[pa_] - P[pb_]
        v = np.abs(D) - plim
        m = v > 0
        c += W_HARD * float(np.sum(v[m] ** 2)) + soft * W_CENTRE * float(np.sum(D**2))
        g = 2 * W_HARD * v * m * np.where(D >= 0, 1.0, -1.0) + 2 * soft * W_CENTRE * D
        np.add.at(G, pa_, g)
        np.add.at(G, pb_, -g)
    if qa_.size:
        D = P[qa_] - P[qb_]
        px = qgx_ - np.abs(D[:, 0])
        py = qgy_ - np.abs(D[:, 1])
        m = (px > 0) & (py > 0)
        if np.any(m):
            use_x = px <= py
            v = np.where(use_x, px, py) * m
            c += W_HARD * float(np.sum(v**2))
            sgn = np.where(D >= 0, 1.0, -1.0)
            axis = np.where(use_x, 0, 1)
            g = -2 * W_HARD * v * sgn[np.arange(len(v)), axis]
            np.add.at(G, (qa_, axis), g)
            np.add.at(G, (qb_, axis), -g)
    if free_top.size:
        D = P[free_top] - centre
        c += pull * float(np.sum(D**2))
        np.add.at(G, free_top, 2 * pull * D)
    return c, G
