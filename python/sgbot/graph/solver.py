"""Graph-only placement: a layout solver that realises a scene graph on a table.

Given a graph, object sizes and a :class:`~sgbot.scene.table.TableSpec`, :func:`solve_layout`
places every object (centre ``x, y`` and ``yaw`` on the table, ``z`` from what it rests on) so
that the relations hold *as judged by the labelling tests* of :mod:`sgbot.graph.relations`, with
no two objects overlapping and every footprint inside the table (``table.margin`` from the edge).
It is used by the dataset generator to make goal scenes and is the non-learned "graph-only
placement" baseline of the evaluation.

How it works (all bounded, all seeded):

1. Contradictions found by :func:`~sgbot.graph.validate.validate` are resolved up front: of the
   edges of each contradiction the first in graph order is kept and the others are set aside
   (they are reported, with the contradiction, if they do not happen to hold).
2. Support edges (standing on / lying on / lying in another object) stack the subject on its
   support: ``z`` follows, ``x, y`` stay over the support's footprint.  Edges to a
   ``support_table`` node hold for objects resting on the table.
3. The ``x, y`` of the free objects minimise a penalty: squared hinge violations of the
   relation tests (with ``margin`` to spare), of non-overlap (with a seeded ``gap``) and of the
   table bounds (as box bounds), plus weak springs for a tidy look (objects ordered along one
   axis are aligned on the other with a seeded offset and spaced by about the gap; everything is
   pulled gently towards the anchor).  A projected L-BFGS runs from ``restarts`` seeded starts (ordered
   by the relations, or uniform), with at most ``max_iter`` iterations each; the best result
   by (unsatisfied edges, overlaps, penalty) wins, and a perfect one stops the search.  A warm start
   (``start=``, the repair of a given layout) minimises the same penalty natively
   (``cpp/src/layout.cpp``; an 8-object repair 55.7 -> 8.7 ms, benchmarks/README.md); the seeded
   starts keep the NumPy optimiser, whose arithmetic the dataset's layouts depend on bit for bit.
4. ``symmetrical to`` edges are snapped to equal centres; the layout is judged with
   :func:`~sgbot.graph.relations.satisfied`, and every edge that does not hold is reported with a
   reason (contradiction, an impossible support or proximity, no room on an axis, or the closest
   miss of the optimiser).

The anchor (``anchor="auto"``: the first plate, else the largest footprint) keeps
``anchor_pose`` (where it stood in the initial scene) or sits near the table centre.  Objects
that have sizes but are not in the graph (obstacles the commonsense rules removed) leave the
table: they get parking poses in a row beyond the table's +x edge and are listed in
:attr:`Layout.off_table`.

Sizes are ``(l, w, h)`` in metres in the object's own frame (``l`` along its x axis); boxes in the
result are ``[l, w, h, cx, cy, cz, yaw]`` in the world frame (z-up, +x right, +y away from the
viewer), ``yaw`` in radians about +z.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.graph.core import Edge, SceneGraph
from sgbot.graph.relations import DEFAULT_TESTS, RelationTests, SatisfactionReport, satisfied
from sgbot.graph.validate import validate
from sgbot.scene.boxes import world_aabb
from sgbot.scene.table import TableSpec

__all__ = ["Pose2D", "UnsatisfiedEdge", "Layout", "solve_layout", "choose_anchor"]

_W_HARD = 1000.0
_W_SPACE = 1.0
_W_ALIGN = 1.0
_W_CENTRE = 1.0
_W_PULL = 0.05
_W_HOME = 1.0  # warm start: pull towards the start (weak against _W_HARD, whose margin absorbs the rest)


@dataclass(frozen=True)
class Pose2D:
    """A pose on the table: centre ``x, y`` (metres, world) and ``yaw`` (radians about +z)."""

    x: float
    y: float
    yaw: float = 0.0

    @classmethod
    def coerce(cls, value: Any, argument: str = "pose") -> Pose2D:
        if isinstance(value, Pose2D):
            return value
        try:
            v = [float(t) for t in value]
        except (TypeError, ValueError):
            raise ValueError(f"{argument}: expected a Pose2D or (x, y[, yaw]), got {value!r}") from None
        if len(v) not in (2, 3) or not all(math.isfinite(t) for t in v):
            raise ValueError(f"{argument}: expected finite (x, y[, yaw]), got {value!r}")
        return cls(*v)


@dataclass(frozen=True)
class UnsatisfiedEdge:
    """An edge the layout does not satisfy and why."""

    edge: Edge
    reason: str


@dataclass
class Layout:
    """The result of :func:`solve_layout`.

    Attributes:
        poses: ``{node id: Pose2D}`` for every placed node (graph objects and off-table ones;
            a ``support_table`` node gets the table centre).
        boxes: ``{node id: (7,) array [l, w, h, cx, cy, cz, yaw]}`` (metres, radians, world).
        unsatisfied: every graph edge that does not hold on ``boxes`` by the labelling tests,
            each with a reason; empty when the layout realises the graph.
        overlaps: pairs of objects on the same support whose footprints overlap (normally none).
        off_table: ids of the objects that left the table (not in the graph).
        anchor: the anchor's id, or ``None``.
        table: the table used.
        attempts: optimiser starts used.
    """

    poses: dict[int, Pose2D]
    boxes: dict[int, np.ndarray]
    unsatisfied: list[UnsatisfiedEdge]
    overlaps: list[tuple[int, int]]
    off_table: list[int]
    anchor: int | None
    table: TableSpec
    attempts: int

    @property
    def ok(self) -> bool:
        """True when every edge holds and nothing overlaps."""
        return not self.unsatisfied and not self.overlaps

    def satisfaction(self, graph: SceneGraph, tests: RelationTests = DEFAULT_TESTS) -> SatisfactionReport:
        """:func:`~sgbot.graph.relations.satisfied` of ``graph`` on this layout."""
        return satisfied(
            graph, {k: v for k, v in self.boxes.items() if k in graph}, table=self.table, tests=tests
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable summary (boxes as lists)."""
        return {
            "table": self.table.to_dict(),
            "anchor": self.anchor,
            "boxes": {str(k): [float(x) for x in v] for k, v in self.boxes.items()},
            "off_table": list(self.off_table),
            "unsatisfied": [
                {"edge": [u.edge.subject, u.edge.object, u.edge.relation, u.edge.name], "reason": u.reason}
                for u in self.unsatisfied
            ],
            "overlaps": [list(p) for p in self.overlaps],
            "attempts": self.attempts,
        }


def _as_rng(rng: Any) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    raise ValueError(f"rng: expected a seed (int) or a numpy Generator, got {rng!r}")


def _check_size(v: Any, key: Any) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"sizes[{key!r}]: expected (l, w, h) in metres, got {v!r}") from None
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"sizes[{key!r}]: expected three finite extents > 0 (l, w, h metres), got {v!r}")
    return a


def choose_anchor(graph: SceneGraph, sizes: Mapping[int, Any]) -> int | None:
    """The default anchor: the first plate (lowest id) not resting on another object, else the
    object with the largest footprint ``l * w`` (ties: lowest id); ``None`` for no objects."""
    stacked = {
        e.subject
        for e in graph.edges
        if e.name in vocab.SUPPORT_RELATIONS and graph.node(e.object).cls != vocab.SUPPORT_CLASS
    }
    cands = [n.id for n in graph.nodes if n.cls != vocab.SUPPORT_CLASS and n.id not in stacked]
    plates = sorted(i for i in cands if graph.node(i).cls == "plate")
    if plates:
        return plates[0]
    if not cands:
        return None
    area = {i: float(np.prod(_check_size(sizes[i], i)[:2])) for i in cands if i in sizes}
    if not area:
        return None
    return sorted(area, key=lambda i: (-area[i], i))[0]


def _half_extents(size: np.ndarray, yaw: float) -> np.ndarray:
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    return np.array([size[0] * c + size[1] * s, size[0] * s + size[1] * c]) / 2


def solve_layout(
    graph: SceneGraph,
    sizes: Mapping[int, Any],
    table: TableSpec,
    rng: int | np.random.Generator,
    *,
    anchor: int | str | None = "auto",
    anchor_pose: Pose2D | tuple[float, ...] | None = None,
    yaw: Mapping[int, float] | None = None,
    yaw_jitter: float = 0.05,
    gap: tuple[float, float] = (0.015, 0.04),
    align_jitter: float = 0.01,
    margin: float = 0.01,
    restarts: int = 6,
    max_iter: int = 200,
    tests: RelationTests = DEFAULT_TESTS,
    start: Mapping[int, Any] | None = None,
    drop_rounds: int = 8,
) -> Layout:
    """Place the objects of ``graph`` on ``table`` so that its relations hold.

    Args:
        graph: the goal graph.
        sizes: ``{node id: (l, w, h)}`` metres, object frame, for every object node
            (``support_table`` nodes need none: they are the table).  Ids not in the graph leave
            the table (see :attr:`Layout.off_table`).
        table: the table top.
        rng: seed or ``numpy.random.Generator``; the same seed gives the same layout.
        anchor: ``"auto"`` (:func:`choose_anchor`), a node id, or ``None`` for no fixed object.
        anchor_pose: where the anchor stands (``Pose2D`` or ``(x, y[, yaw])``); ``None``: the table
            centre plus a seeded offset of about 2 cm.
        yaw: base yaw per node in radians (default 0); a seeded jitter of ``yaw_jitter`` (standard
            deviation, radians) is added to every object but the anchor.
        gap: the free space between neighbours is drawn uniformly from this range, metres.
        align_jitter: standard deviation of the offsets between aligned neighbours, metres.
        margin: slack kept beyond each relation test, metres (so small disturbances, such as
            physics settling, do not flip a relation).
        restarts: optimiser starts at most (>= 1; 0 with ``start``: the warm start only).
        max_iter: optimiser iterations per start at most (>= 1).
        tests: relation thresholds used to judge the layout.
        start: ``{node id: (x, y)}`` world metres, a warm start (e.g. an imagined layout to
            repair): the first optimiser start of every round begins here and keeps only the hard
            terms (relations, non-overlap, table bounds; no tidiness springs, no pull to the
            centre) and a weak spring to the start, so a layout that nearly holds moves only as
            far as its violations need.
            Nodes it lacks start where the usual starts put them. ``None``: seeded starts only.
        drop_rounds: when edges stay unsatisfied, up to this many rounds each set aside one of
            them and solve again (kept if fewer edges fail); 0 keeps every edge.

    Returns:
        A :class:`Layout`; ``layout.unsatisfied`` lists every edge that does not hold and why.

    Raises:
        ValueError: naming the argument, for missing or bad sizes, an object larger than the
            table, a bad anchor or anchor pose, or bad numeric options.
    """
    if not isinstance(graph, SceneGraph):
        raise ValueError(f"graph: expected a SceneGraph, got {type(graph).__name__}")
    if not isinstance(table, TableSpec):
        raise ValueError(f"table: expected a TableSpec, got {type(table).__name__}")
    if not isinstance(sizes, Mapping):
        raise ValueError(f"sizes: expected a mapping {{node id: (l, w, h)}}, got {type(sizes).__name__}")
    gen = _as_rng(rng)
    if isinstance(restarts, bool) or not isinstance(restarts, int) or restarts < (0 if start else 1):
        raise ValueError(f"restarts: expected an int >= 1 (>= 0 with a start), got {restarts!r}")
    if isinstance(drop_rounds, bool) or not isinstance(drop_rounds, int) or drop_rounds < 0:
        raise ValueError(f"drop_rounds: expected an int >= 0, got {drop_rounds!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
        raise ValueError(f"max_iter: expected an int >= 1, got {max_iter!r}")
    if len(gap) != 2 or not (0 <= gap[0] <= gap[1]) or not all(math.isfinite(g) for g in gap):
        raise ValueError(f"gap: expected (low, high) metres with 0 <= low <= high, got {gap!r}")
    for name, val in (("yaw_jitter", yaw_jitter), ("align_jitter", align_jitter), ("margin", margin)):
        if not (isinstance(val, (int, float)) and math.isfinite(val) and val >= 0):
            raise ValueError(f"{name}: expected a finite number >= 0, got {val!r}")
    yaw = dict(yaw or {})
    if start is not None and not isinstance(start, Mapping):
        raise ValueError(f"start: expected a mapping {{node id: (x, y)}}, got {type(start).__name__}")
    start_xy: dict[int, np.ndarray] = {}
    for k, v in (start or {}).items():
        xy = np.asarray(v, dtype=np.float64).reshape(-1)
        if xy.shape != (2,) or not np.all(np.isfinite(xy)):
            raise ValueError(f"start[{k!r}]: expected finite (x, y) metres, got {v!r}")
        start_xy[k] = xy

    classes = graph.classes
    table_nodes = [i for i, c in classes.items() if c == vocab.SUPPORT_CLASS]
    objects = [i for i, c in classes.items() if c != vocab.SUPPORT_CLASS]
    missing = [i for i in objects if i not in sizes]
    if missing:
        raise ValueError(f"sizes: no (l, w, h) for node(s) {missing} of the graph")
    size = {i: _check_size(sizes[i], i) for i in objects}
    off_ids = [k for k in sizes if k not in classes]
    off_sizes = {k: _check_size(sizes[k], k) for k in off_ids}
    for k, v in yaw.items():
        if not math.isfinite(float(v)):
            raise ValueError(f"yaw[{k!r}]: expected a finite angle in radians, got {v!r}")

    # ---- 1. contradictions: keep the first edge of each, set the others aside
    report = validate(graph)
    set_aside: dict[Edge, str] = {}
    for issue in report.errors:
        es = list(issue.edges)
        if not es:
            continue
        drop = es if issue.kind == "table_relation" else es[1:]
        for e in drop:
            set_aside.setdefault(e, f"contradiction ({issue.kind}): {issue.message}")
    active = [e for e in graph.edges if e not in set_aside and e.relation != vocab.NONE_RELATION]

    # ---- 2. supports
    static: dict[Edge, str] = {}
    parent: dict[int, tuple[int, str]] = {}
    for e in active:
        if e.name not in vocab.SUPPORT_RELATIONS:
            continue
        s, o = e.subject, e.object
        flat = size[s][2] < tests.flat_ratio * max(size[s][0], size[s][1])
        if e.name == "standing on" and flat:
            static[e] = (
                f"{graph.label(s)} is flat (h {size[s][2]:.3f} m < {tests.flat_ratio} x its longest side): "
                "it lies, it cannot stand"
            )
        elif e.name == "lying on" and not flat:
            static[e] = (
                f"{graph.label(s)} is not flat (h {size[s][2]:.3f} m >= {tests.flat_ratio} x its longest side): "
                "it stands, it cannot lie"
            )
        if o in table_nodes:
            if e.name == "lying in":
                static[e] = f"objects rest on the table top; {graph.label(s)} cannot lie in the table"
            continue
        if s in parent:
            p = parent[s][0]
            static[e] = (
                f"{graph.label(s)} already rests on {graph.label(p)}; the solver gives each object one support"
            )
            continue
        if e.name == "lying in" and size[o][2] <= tests.support_tol:
            static[e] = f"{graph.label(o)} is too shallow (h {size[o][2]:.3f} m) for anything to lie in it"
        parent[s] = (o, e.name)
    for e in active:
        if e.name in vocab.SUPPORT_RELATIONS and e.object in table_nodes and e.subject in parent:
            static.setdefault(
                e, f"{graph.label(e.subject)} rests on {graph.label(parent[e.subject][0])}, not on the table"
            )

    bottom: dict[int, float] = {}

    def z_bottom(i: int, depth: int = 0) -> float:
        if i in bottom:
            return bottom[i]
        if i not in parent or depth > len(objects):
            bottom[i] = table.height
        else:
            p, rel = parent[i]
            zb = z_bottom(p, depth + 1)
            bottom[i] = zb if rel == "lying in" else zb + size[p][2]
        return bottom[i]

    for i in objects:
        z_bottom(i)

    # ---- anchor
    if anchor == "auto":
        anchor_id = choose_anchor(graph, size)
    elif anchor is None:
        anchor_id = None
    else:
        if (
            isinstance(anchor, bool)
            or not isinstance(anchor, (int, np.integer))
            or int(anchor) not in objects
        ):
            raise ValueError(
                f"anchor: expected 'auto', None or an object node id of the graph {objects}, got {anchor!r}"
            )
        anchor_id = int(anchor)
        if anchor_id in parent:
            raise ValueError(
                f"anchor: node {anchor_id} rests on another object; anchor an object on the table"
            )
    if anchor_id is not None and anchor_id in parent:
        anchor_id = None
    if anchor_pose is not None and anchor_id is None:
        raise ValueError("anchor_pose: given, but there is no anchor (anchor=None or no object)")
    yaws = {i: float(yaw.get(i, 0.0)) for i in objects}
    for i in objects:
        if i != anchor_id and yaw_jitter > 0:
            yaws[i] += float(np.clip(gen.normal(0.0, yaw_jitter), -3 * yaw_jitter, 3 * yaw_jitter))
    apose: Pose2D | None = None
    if anchor_id is not None:
        if anchor_pose is None:
            off = gen.normal(0.0, 0.02, size=2)
            apose = Pose2D(table.cx + float(off[0]), table.cy + float(off[1]), yaws[anchor_id])
        else:
            apose = Pose2D.coerce(anchor_pose, "anchor_pose")
            if not isinstance(anchor_pose, Pose2D) and len(tuple(anchor_pose)) == 2:
                apose = Pose2D(apose.x, apose.y, yaws[anchor_id])
        yaws[anchor_id] = apose.yaw

    ids = list(objects)
    idx = {i: k for k, i in enumerate(ids)}
    n = len(ids)
    H = np.array([_half_extents(size[i], yaws[i]) for i in ids]).reshape(n, 2)
    lo = np.array([[table.xmin + table.margin, table.ymin + table.margin]]) + H
    hi = np.array([[table.xmax - table.margin, table.ymax - table.margin]]) - H
    for k, i in enumerate(ids):
        if np.any(lo[k] > hi[k] + 1e-12):
            raise ValueError(
                f"sizes[{i!r}]: footprint {2 * H[k, 0]:.3f} x {2 * H[k, 1]:.3f} m (yaw {yaws[i]:.2f}) does not fit on "
                f"the table {table.length:.3f} x {table.width:.3f} m with margin {table.margin:.3f} m"
            )
    if apose is not None:
        k = idx[anchor_id]
        if not (
            lo[k, 0] - 1e-9 <= apose.x <= hi[k, 0] + 1e-9 and lo[k, 1] - 1e-9 <= apose.y <= hi[k, 1] + 1e-9
        ):
            raise ValueError(
                f"anchor_pose: the anchor {graph.label(anchor_id)} at ({apose.x:.3f}, {apose.y:.3f}) does not lie on the "
                f"table x [{lo[k, 0]:.3f}, {hi[k, 0]:.3f}], y [{lo[k, 1]:.3f}, {hi[k, 1]:.3f}] (centre limits)"
            )
    zc = np.array([bottom[i] + size[i][2] / 2 for i in ids])
    level = {i: (parent[i][0] if i in parent else -1) for i in ids}
    var = np.array([k for k, i in enumerate(ids) if i != anchor_id], dtype=np.int64)
    centre = np.array([apose.x, apose.y]) if apose is not None else np.array([table.cx, table.cy])
    g_gap = float(gen.uniform(gap[0], gap[1]))

    def optimise(use: list[Edge], n_starts: int) -> tuple[tuple[int, int, int, float], np.ndarray, int]:
        """Best of ``n_starts`` optimiser runs over the edges ``use``: (score, positions, starts)."""
        # ---- penalty terms
        oa, ob, ok_, os_, oc, spt, al_a, al_b, al_k, al_off = [], [], [], [], [], [], [], [], [], []
        ca, cb, cT, cdz = [], [], [], []
        sa, sb = [], []
        for e in use:
            if e in static or e.subject in table_nodes or e.object in table_nodes:
                continue
            a, b = idx[e.subject], idx[e.object]
            r = e.name
            if r in vocab.RELATION_AXIS:
                k, s = vocab.RELATION_AXIS[r]
                oa.append(a)
                ob.append(b)
                ok_.append(k)
                os_.append(s)
                oc.append(H[b, k] + margin)
                spt.append(H[a, k] + H[b, k] + float(gen.uniform(gap[0], gap[1])))
                if level[e.subject] == level[e.object]:
                    al_a.append(a)
                    al_b.append(b)
                    al_k.append(1 - k)
                    al_off.append(float(gen.normal(0.0, align_jitter)) if align_jitter > 0 else 0.0)
            elif r == "close by":
                T = math.hypot(2 * H[b, 0], 2 * H[b, 1]) / 2 + tests.close_by_margin - margin
                dz = zc[a] - zc[b]
                if T <= abs(dz):
                    static[e] = (
                        f"the centres of {graph.label(e.subject)} and {graph.label(e.object)} differ by "
                        f"{abs(dz):.3f} m in height, more than the close-by limit {T + margin:.3f} m"
                    )
                    continue
                ca.append(a)
                cb.append(b)
                cT.append(T)
                cdz.append(dz)
            elif r == "symmetrical to":
                sa.append(a)
                sb.append(b)
        pa = [idx[i] for i in ids if i in parent]
        pb = [idx[parent[i][0]] for i in ids if i in parent]
        plim = np.array([[max(H[b, k] - min(margin, H[b, k] / 2), 0.0) for k in (0, 1)] for b in pb]).reshape(
            -1, 2
        )

        # Overlap pairs (same support level), with a smaller gap where close-by needs it.
        close_pairs: dict[frozenset[int], float] = {}
        close_init: list[tuple[int, int, float, float]] = []
        for a, b, T, dz in zip(ca, cb, cT, cdz):
            reach = math.sqrt(max(T * T - dz * dz, 0.0))
            need = min(H[a, 0] + H[b, 0], H[a, 1] + H[b, 1])
            slack = reach - need - 0.002
            key = frozenset((a, b))
            close_pairs[key] = min(close_pairs.get(key, g_gap), max(slack, 0.0))
            close_init.append((a, b, reach, slack))
        for e in use:
            if (
                e.name == "close by"
                and e not in static
                and e.subject not in table_nodes
                and e.object not in table_nodes
            ):
                a, b = idx[e.subject], idx[e.object]
                if level[e.subject] == level[e.object]:
                    T = math.hypot(2 * H[b, 0], 2 * H[b, 1]) / 2 + tests.close_by_margin
                    dz = zc[a] - zc[b]
                    touch = math.sqrt(min(H[a, 0] + H[b, 0], H[a, 1] + H[b, 1]) ** 2 + dz * dz)
                    if touch > T:
                        static[e] = (
                            f"{graph.label(e.subject)} and {graph.label(e.object)} are too large to be close by "
                            f"without overlapping: touching centres are {touch:.3f} m apart, the limit is {T:.3f} m"
                        )
        qa, qb, qgx, qgy = [], [], [], []
        for x in range(n):
            for y in range(x + 1, n):
                if level[ids[x]] != level[ids[y]]:
                    continue
                gp = close_pairs.get(frozenset((x, y)), g_gap)
                qa.append(x)
                qb.append(y)
                qgx.append(H[x, 0] + H[y, 0] + gp)
                qgy.append(H[x, 1] + H[y, 1] + gp)

        A = lambda v, dt=np.float64: np.asarray(v, dtype=dt)  # noqa: E731
        oa_, ob_, ok2, os2, oc2, spt2 = (
            A(oa, np.int64),
            A(ob, np.int64),
            A(ok_, np.int64),
            A(os_),
            A(oc),
            A(spt),
        )
        ala, alb, alk, aloff = A(al_a, np.int64), A(al_b, np.int64), A(al_k, np.int64), A(al_off)
        ca_, cb_, cT_, cdz_ = A(ca, np.int64), A(cb, np.int64), A(cT), A(cdz)
        sa_, sb_ = A(sa, np.int64), A(sb, np.int64)
        pa_, pb_ = A(pa, np.int64), A(pb, np.int64)
        qa_, qb_, qgx_, qgy_ = A(qa, np.int64), A(qb, np.int64), A(qgx), A(qgy)
        free_top = np.array([k for k in var if ids[k] not in parent], dtype=np.int64)

        terms: dict[str, Any] = {
            "order_a": oa_,
            "order_b": ob_,
            "order_axis": ok2,
            "order_sign": os2,
            "order_clear": oc2,
            "order_space": spt2,
            "align_a": ala,
            "align_b": alb,
            "align_axis": alk,
            "align_offset": aloff,
            "close_a": ca_,
            "close_b": cb_,
            "close_limit": cT_,
            "close_dz": cdz_,
            "sym_a": sa_,
            "sym_b": sb_,
            "support_a": pa_,
            "support_b": pb_,
            "support_limit": plim,
            "pair_a": qa_,
            "pair_b": qb_,
            "pair_gap_x": qgx_,
            "pair_gap_y": qgy_,
            "pull_nodes": free_top,
            "centre": centre,
        }
        native: list[Any] = []  # the native problem, built on first use (warm starts only)

        def native_problem() -> Any:
            if not native:
                native.append(_native_problem(n, terms))
            return native[0]

        def cost(
            xv: np.ndarray, P0: np.ndarray, soft: float, pull: float, home: np.ndarray | None
        ) -> tuple[float, np.ndarray]:
            P = P0.copy()
            P[var] = xv.reshape(-1, 2)
            c, G = _penalty(terms, var, P, soft, pull, home)
            return c, G[var].ravel()

        # ---- starts
        def ranked_start() -> np.ndarray:
            P = np.zeros((n, 2))
            for k in (0, 1):
                rank = np.zeros(n)
                arcs = [(a, b) if s > 0 else (b, a) for a, b, kk, s in zip(oa, ob, ok_, os_) if kk == k]
                for _ in range(n):
                    changed = False
                    for u, v in arcs:
                        if rank[v] < rank[u] + 1:
                            rank[v] = rank[u] + 1
                            changed = True
                    if not changed:
                        break
                step = (2 * float(np.mean(H[:, k])) + g_gap) if n else 0.1
                ref = rank[idx[anchor_id]] if anchor_id is not None else (float(np.mean(rank)) if n else 0.0)
                P[:, k] = centre[k] + (rank - ref) * step
            P += gen.normal(0.0, 0.02, size=P.shape)
            return P

        def uniform_start() -> np.ndarray:
            return gen.uniform(lo, hi)

        bounds_lo, bounds_hi = lo[var], hi[var]

        best: tuple[tuple[int, int, int, float], np.ndarray] | None = None
        attempts = 0

        def run(
            P0: np.ndarray, soft: float, pull: float = _W_PULL, home: np.ndarray | None = None
        ) -> tuple[tuple[int, int, int, float], np.ndarray]:
            if var.size and home is not None:
                # warm starts (repairs of a given layout) run natively: same cost, same algorithm,
                # without NumPy's per-call overhead, which dominated the imagination time
                P, pen, _, _ = native_problem().minimize(P0, var, lo, hi, soft, pull, home, max_iter)
            elif var.size:
                xr, pen = _minimize_box(
                    lambda xv: cost(xv, P0, soft, pull, home),
                    P0[var].ravel(),
                    bounds_lo.ravel(),
                    bounds_hi.ravel(),
                    max_iter,
                )
                P = P0.copy()
                P[var] = xr.reshape(-1, 2)
            else:
                P, pen = P0.copy(), 0.0
            # snap symmetry edges to equal centres along the closer axis
            var_set = set(var.tolist())
            for a, b in zip(sa, sb):
                if a in var_set:
                    D = P[a] - P[b]
                    k = int(np.argmin(np.abs(D)))
                    P[a, k] = np.clip(P[b, k], lo[a, k], hi[a, k])
            boxes = _boxes(ids, size, P, zc, yaws)
            for t in table_nodes:
                boxes[t] = table.box()
            sat = satisfied(graph, boxes, tests=tests)
            use_set = set(use)
            n_bad = sum(
                1 for c_ in sat.checks if c_.holds is False and c_.edge in use_set and c_.edge not in static
            )
            n_all = sum(1 for c_ in sat.checks if c_.holds is False)
            n_ov = len(_overlaps(ids, level, boxes))
            return (n_bad, n_ov, n_all, pen), P

        if start_xy:
            # the warm start: hard terms only, so the layout moves only as far as it must
            attempts += 1
            P0 = ranked_start()
            for i, xy in start_xy.items():
                if i in idx:
                    P0[idx[i]] = xy
            if apose is not None:
                P0[idx[anchor_id]] = [apose.x, apose.y]
            P0 = np.clip(P0, lo, hi)
            score, P = run(P0, 0.0, 0.0, P0)
            best = (score, P.copy())
            if score[:2] == (0, 0):
                return best[0], best[1], attempts
            if score[1] > 0:
                # An overlap the gradient cannot clear: it pushes along the axis of least
                # penetration, which may end at the table's edge. Move one box of each pair (not
                # the anchor; the smaller one) to the nearest side of the other where it fits,
                # then settle again with the spring to the warm start.
                P1 = P.copy()
                movable = set(var.tolist())
                for a, b in _overlaps(ids, level, _boxes(ids, size, P1, zc, yaws)):
                    ka, kb = idx[a], idx[b]
                    pair = [k for k in (ka, kb) if k in movable]
                    if not pair:
                        continue
                    m = min(pair, key=lambda k: (H[k, 0] * H[k, 1], k))
                    o = kb if m == ka else ka
                    moves = []
                    for k in (0, 1):
                        for side in (1.0, -1.0):
                            target = P1[o, k] + side * (H[m, k] + H[o, k] + g_gap + 1e-3)
                            if lo[m, k] <= target <= hi[m, k]:
                                moves.append((abs(target - P1[m, k]), k, target))
                    if moves:
                        _, k, target = min(moves)
                        P1[m, k] = target
                attempts += 1
                s1, Q = run(P1, 0.0, 0.0, P0)
                if s1 < best[0]:
                    best = (s1, Q.copy())
                if s1[:2] == (0, 0):
                    return best[0], best[1], attempts

        for attempt in range(n_starts):
            attempts += 1
            P0 = ranked_start() if attempt % 2 == 0 else uniform_start()
            if apose is not None:
                P0[idx[anchor_id]] = [apose.x, apose.y]
            # stacked objects start over their support (supports first: depth order)
            for i in sorted(parent, key=lambda t: bottom[t]):
                P0[idx[i]] = P0[idx[parent[i][0]]] + gen.normal(0.0, 0.002, size=2)
            # close-by subjects start beside their object: along x or y (the side picked at random),
            # at the distance where their footprints just clear each other
            var_set0 = set(var.tolist())
            for a, b, reach, slack in close_init:
                if a in var_set0 and ids[a] not in parent:
                    k = int(gen.integers(2))
                    dist = H[a, k] + H[b, k] + max(min(g_gap, slack), 0.0) + 0.001
                    if dist > reach:
                        k = 1 - k
                        dist = H[a, k] + H[b, k] + max(min(g_gap, slack), 0.0) + 0.001
                    P0[a] = P0[b]
                    P0[a, k] += dist * (1.0 if gen.random() < 0.5 else -1.0)
            P0 = np.clip(P0, lo, hi)
            # every third start drops the tidiness springs, which can trap a start
            score, P = run(P0, 0.0 if attempt % 3 == 2 else 1.0)
            if score[:2] != (0, 0):
                # polish: hard terms only, from where this start ended
                s2, P2 = run(P, 0.0)
                attempts += 1
                if s2[:3] < score[:3]:
                    score, P = s2, P2
            if best is None or score < best[0]:
                best = (score, P.copy())
            if score[0] == 0 and score[1] == 0:
                break

        assert best is not None
        return best[0], best[1], attempts

    def failing(P: np.ndarray) -> list[Edge]:
        bx = _boxes(ids, size, P, zc, yaws)
        for t in table_nodes:
            bx[t] = table.box()
        return [
            c_.edge
            for c_ in satisfied(graph, bx, tests=tests).checks
            if c_.holds is False and c_.edge not in set_aside and c_.edge not in static
        ]

    use = list(active)
    score, P, attempts = optimise(use, restarts)
    dropped: dict[Edge, str] = {}
    bad_now = failing(P)
    rounds = 0
    while bad_now and rounds < min(len(active), drop_rounds):
        rounds += 1
        cand = [e for e in bad_now if e in use]
        if not cand:
            break
        e_drop = cand[-1]
        trial = [e for e in use if e != e_drop]
        s2, P2, a2 = optimise(trial, max(2, restarts // 2) if restarts else 0)
        attempts += a2
        bad2 = failing(P2)
        if (len(bad2), s2[2]) < (len(bad_now), score[2]):
            use, P, score, bad_now = trial, P2, s2, bad2
            dropped[e_drop] = (
                "it conflicts with the other edges: no placement found satisfies it together with "
                "them, non-overlap and the table bounds, so it was set aside to satisfy the rest"
            )
        else:
            break

    boxes = _boxes(ids, size, P, zc, yaws)
    poses = {i: Pose2D(float(P[k, 0]), float(P[k, 1]), yaws[i]) for k, i in enumerate(ids)}
    for t in table_nodes:
        boxes[t] = table.box()
        poses[t] = Pose2D(table.cx, table.cy, 0.0)
    overlaps = _overlaps(ids, level, boxes)
    sat = satisfied(graph, boxes, tests=tests)

    # ---- reasons
    r_a, r_b, r_k, r_s = [], [], [], []
    for e in active:
        if e.name in vocab.RELATION_AXIS and e.subject in idx and e.object in idx:
            k, sg = vocab.RELATION_AXIS[e.name]
            r_a.append(idx[e.subject])
            r_b.append(idx[e.object])
            r_k.append(k)
            r_s.append(sg)
    room = _room(graph, ids, idx, r_a, r_b, r_k, r_s, H, lo, hi, margin, anchor_id, apose)
    unsat: list[UnsatisfiedEdge] = []
    for c_ in sat.checks:
        if c_.holds is not False:
            continue
        e = c_.edge
        if e in set_aside:
            reason = set_aside[e]
        elif e in static:
            reason = static[e]
        elif e in dropped:
            reason = dropped[e]
        else:
            reason = ""
            if e.name in vocab.RELATION_AXIS and e.subject in idx and e.object in idx:
                k = vocab.RELATION_AXIS[e.name][0]
                for node in (e.subject, e.object):
                    lo_k, hi_k = room[k][idx[node]]
                    if lo_k > hi_k + 1e-9:
                        axis = "x (left/right)" if k == 0 else "y (front/behind)"
                        fixed = (
                            f"; the anchor {graph.label(anchor_id)} is fixed at "
                            f"({apose.x:.3f}, {apose.y:.3f})"
                            if apose is not None
                            else ""
                        )
                        reason = (
                            f"not enough room along {axis}: the chain of order relations through "
                            f"{graph.label(node)} needs its centre at >= {lo_k:.3f} m and <= {hi_k:.3f} m "
                            f"on a table spanning {table.xmin if k == 0 else table.ymin:.3f}.."
                            f"{table.xmax if k == 0 else table.ymax:.3f} m{fixed}"
                        )
                        break
            if not reason:
                reason = (
                    f"no placement found that satisfies it together with the other edges, non-overlap "
                    f"(gap {g_gap:.3f} m) and the table bounds in {attempts} attempt(s)"
                )
        unsat.append(UnsatisfiedEdge(e, reason))

    # ---- off-table objects: parked in a row beyond the +x edge of the table
    y = table.ymin
    for k in off_ids:
        s = off_sizes[k]
        yw = float(yaw.get(k, 0.0))
        h2 = _half_extents(s, yw)
        x = table.xmax + 0.1 + h2[0]
        cy = y + h2[1]
        y = cy + h2[1] + 0.05
        boxes[k] = np.array([s[0], s[1], s[2], x, cy, table.height + s[2] / 2, yw])
        poses[k] = Pose2D(float(x), float(cy), yw)
    return Layout(poses, boxes, unsat, overlaps, list(off_ids), anchor_id, table, attempts)


def _penalty(
    t: Mapping[str, Any], var: np.ndarray, P: np.ndarray, soft: float, pull: float, home: np.ndarray | None
) -> tuple[float, np.ndarray]:
    """The layout penalty at centres ``P`` (n, 2) and its gradient (n, 2): the NumPy reference.

    ``t`` holds the term arrays (names as in ``cpp/include/sgbot/layout.hpp``, whose native twin
    :class:`sgbot._core._LayoutProblem` serves the warm start); ``home`` (n, 2) or ``None`` is the
    warm start, whose spring acts on the rows ``var``. This is the path that builds the dataset's
    layouts: its arithmetic is kept as it was so that a regenerated dataset matches bit for bit.
    """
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
        c += _W_HOME * float(np.sum(D**2))
        G[var] += 2 * _W_HOME * D
    if oa_.size:
        v = os2 * (P[oa_, ok2] - P[ob_, ok2]) + oc2
        m = v > 0
        c += _W_HARD * float(np.sum(v[m] ** 2))
        g = 2 * _W_HARD * v * m * os2
        np.add.at(G, (oa_, ok2), g)
        np.add.at(G, (ob_, ok2), -g)
        v = os2 * (P[ob_, ok2] - P[oa_, ok2]) - spt2
        c += soft * _W_SPACE * float(np.sum(v**2))
        g = 2 * soft * _W_SPACE * v * os2
        np.add.at(G, (ob_, ok2), g)
        np.add.at(G, (oa_, ok2), -g)
    if ala.size:
        v = P[ala, alk] - P[alb, alk] - aloff
        c += soft * _W_ALIGN * float(np.sum(v**2))
        np.add.at(G, (ala, alk), 2 * soft * _W_ALIGN * v)
        np.add.at(G, (alb, alk), -2 * soft * _W_ALIGN * v)
    if ca_.size:
        D = P[ca_] - P[cb_]
        d = np.sqrt(np.sum(D**2, axis=1) + cdz_**2 + 1e-12)
        v = d - cT_
        m = v > 0
        c += _W_HARD * float(np.sum(v[m] ** 2))
        g = (2 * _W_HARD * v * m / d)[:, None] * D
        np.add.at(G, ca_, g)
        np.add.at(G, cb_, -g)
    if sa_.size:
        D = P[sa_] - P[sb_]
        j = np.argmin(np.abs(D), axis=1)
        r = np.arange(len(j))
        v = D[r, j]
        c += _W_HARD * float(np.sum(v**2))
        np.add.at(G, (sa_, j), 2 * _W_HARD * v)
        np.add.at(G, (sb_, j), -2 * _W_HARD * v)
    if pa_.size:
        D = P[pa_] - P[pb_]
        v = np.abs(D) - plim
        m = v > 0
        c += _W_HARD * float(np.sum(v[m] ** 2)) + soft * _W_CENTRE * float(np.sum(D**2))
        g = 2 * _W_HARD * v * m * np.where(D >= 0, 1.0, -1.0) + 2 * soft * _W_CENTRE * D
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
            c += _W_HARD * float(np.sum(v**2))
            sgn = np.where(D >= 0, 1.0, -1.0)
            axis = np.where(use_x, 0, 1)
            g = -2 * _W_HARD * v * sgn[np.arange(len(v)), axis]
            np.add.at(G, (qa_, axis), g)
            np.add.at(G, (qb_, axis), -g)
    if free_top.size:
        D = P[free_top] - centre
        c += pull * float(np.sum(D**2))
        np.add.at(G, free_top, 2 * pull * D)
    return c, G


def _native_problem(n: int, t: Mapping[str, Any]) -> Any:
    """The native twin (:class:`sgbot._core._LayoutProblem`) of the term arrays ``t`` of ``n`` nodes."""
    from sgbot import _core

    kw = {k: v for k, v in t.items() if k not in ("support_limit", "centre")}
    lim = np.asarray(t["support_limit"], dtype=np.float64).reshape(-1, 2)
    kw["support_limit_x"], kw["support_limit_y"] = lim[:, 0].copy(), lim[:, 1].copy()
    kw["centre"] = (float(t["centre"][0]), float(t["centre"][1]))
    return _core._LayoutProblem(n, (_W_HARD, _W_SPACE, _W_ALIGN, _W_CENTRE, _W_HOME), kw)


def _minimize_box(
    fun: Any,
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


def _boxes(
    ids: list[int], size: Mapping[int, np.ndarray], P: np.ndarray, zc: np.ndarray, yaws: Mapping[int, float]
) -> dict[int, np.ndarray]:
    return {
        i: np.array([size[i][0], size[i][1], size[i][2], P[k, 0], P[k, 1], zc[k], yaws[i]])
        for k, i in enumerate(ids)
    }


def _overlaps(
    ids: list[int], level: Mapping[int, int], boxes: Mapping[int, np.ndarray]
) -> list[tuple[int, int]]:
    """Pairs on the same support whose world footprints overlap by more than 1e-6 m."""
    aabb = {i: world_aabb(boxes[i]) for i in ids}
    out = []
    for x in range(len(ids)):
        for y in range(x + 1, len(ids)):
            a, b = ids[x], ids[y]
            if level[a] != level[b]:
                continue
            A, B = aabb[a], aabb[b]
            if abs(A[3] - B[3]) < (A[0] + B[0]) / 2 - 1e-6 and abs(A[4] - B[4]) < (A[1] + B[1]) / 2 - 1e-6:
                out.append((a, b))
    return out


def _room(
    graph: SceneGraph,
    ids: list[int],
    idx: Mapping[int, int],
    oa: list[int],
    ob: list[int],
    ok_: list[int],
    os_: list[int],
    H: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    margin: float,
    anchor_id: int | None,
    apose: Pose2D | None,
) -> dict[int, list[tuple[float, float]]]:
    """Per axis and node, the interval its centre can take given the table bounds, the anchor and
    the order relations alone (longest-path propagation, bounded to n rounds)."""
    n = len(ids)
    out: dict[int, list[tuple[float, float]]] = {}
    for k in (0, 1):
        L = lo[:, k].copy() if n else np.zeros(0)
        U = hi[:, k].copy() if n else np.zeros(0)
        if apose is not None and anchor_id is not None:
            a = idx[anchor_id]
            L[a] = U[a] = apose.x if k == 0 else apose.y
        arcs = []
        for a, b, kk, s in zip(oa, ob, ok_, os_):
            if kk != k:
                continue
            w = H[b, k] + margin  # the edge's object extent is the separation
            arcs.append((a, b, w) if s > 0 else (b, a, w))
        for _ in range(n + 1):
            changed = False
            for u, v, w in arcs:
                if L[v] < L[u] + w - 1e-12:
                    L[v] = L[u] + w
                    changed = True
                if U[u] > U[v] - w + 1e-12:
                    U[u] = U[v] - w
                    changed = True
            if not changed:
                break
        out[k] = list(zip(L.tolist(), U.tolist()))
    return out
