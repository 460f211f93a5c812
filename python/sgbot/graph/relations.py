"""Relations from geometry: the authors' box tests, labelling, and constraint satisfaction.

Boxes are in the world frame (z-up, metres; +x right, +y away from the viewer) as
``[l, w, h, cx, cy, cz]`` (the authors' *param6*: axis-aligned extents and centre) or
``[l, w, h, cx, cy, cz, yaw]`` where ``l`` and ``w`` are the object's own extents along its
x and y axes and ``yaw`` (radians, about +z) turns it.  Every test is applied to the world
axis-aligned box (:func:`world_aabb`), i.e. exactly the authors' param6 tests on rotated objects.

Tests (``A REL B``; ``xmin(B) = cx(B) - L(B)/2`` with ``L`` the world x extent, etc.):

=============== =====================================================================
left            ``cx(A) < xmin(B)``                                   (authors)
right           ``cx(A) > xmax(B)``                                   (authors)
front           ``cy(A) < ymin(B)``  (nearer the viewer)              (authors)
behind          ``cy(A) > ymax(B)``                                   (authors)
close by        3-D centre distance ``<= r_xy(B) + 0.05`` with ``r_xy(B) = hypot(L, W)/2``
                the circumradius of B's xy footprint                  (authors)
symmetrical to  ``round(cx(A), 1) == round(cx(B), 1)`` or the same for ``cy``   (authors)
standing on     A's xy centre inside B's footprint, ``|zmin(A) - zmax(B)| <= 0.01`` and A
                not flat (``h(A) >= 0.25 * max(l(A), w(A))``)          (ours)
lying on        as standing on, but A flat                            (ours)
lying in        A's xy centre inside B's footprint and
                ``zmin(B) - 0.01 <= zmin(A) < zmax(B) - 0.01``         (ours)
none            never tested (it constrains nothing)
=============== =====================================================================

The thresholds live in :class:`RelationTests`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.graph.core import SceneGraph
from sgbot.graph.elements import Edge
from sgbot.scene.boxes import as_box, world_aabb
from sgbot.scene.table import TableSpec

__all__ = [
    "RelationTests",
    "relation_holds",
    "holding_relations",
    "label_relations",
    "label_graph",
    "EdgeCheck",
    "SatisfactionReport",
    "satisfied",
    "GEOMETRIC_RELATIONS",
]

#: Relations :func:`label_relations` tests by default (all but ``none``).
GEOMETRIC_RELATIONS: tuple[str, ...] = vocab.RELATIONS[1:]


@dataclass(frozen=True)
class RelationTests:
    """Thresholds of the relation tests (metres unless noted).

    Attributes:
        close_by_margin: added to B's xy circumradius for ``close by`` (authors: 0.05).
        symmetry_decimals: decimals the centres are rounded to for ``symmetrical to`` (authors: 1).
        support_tol: contact tolerance between A's bottom and B's top for the support tests.
        flat_ratio: A is flat ("lying") when ``h < flat_ratio * max(l, w)`` (dimensionless).
    """

    close_by_margin: float = 0.05
    symmetry_decimals: int = 1
    support_tol: float = 0.01
    flat_ratio: float = 0.25


DEFAULT_TESTS = RelationTests()


def _inside_xy(a: np.ndarray, b: np.ndarray) -> bool:
    return abs(a[3] - b[3]) <= b[0] / 2 and abs(a[4] - b[4]) <= b[1] / 2


def _holds(rel: str, A: np.ndarray, B: np.ndarray, own_a: np.ndarray, t: RelationTests) -> bool:
    return bool(_holds_raw(rel, A, B, own_a, t))


def _holds_raw(rel: str, A: np.ndarray, B: np.ndarray, own_a: np.ndarray, t: RelationTests) -> bool:
    if rel == "left":
        return bool(A[3] < B[3] - B[0] / 2)
    if rel == "right":
        return bool(A[3] > B[3] + B[0] / 2)
    if rel == "front":
        return bool(A[4] < B[4] - B[1] / 2)
    if rel == "behind":
        return bool(A[4] > B[4] + B[1] / 2)
    if rel == "close by":
        d = math.dist(A[3:6], B[3:6])
        return d <= math.hypot(B[0], B[1]) / 2 + t.close_by_margin
    if rel == "symmetrical to":
        k = t.symmetry_decimals
        return bool(round(A[3], k) == round(B[3], k) or round(A[4], k) == round(B[4], k))
    if rel in ("standing on", "lying on"):
        if not _inside_xy(A, B):
            return False
        if abs((A[5] - A[2] / 2) - (B[5] + B[2] / 2)) > t.support_tol:
            return False
        flat = own_a[2] < t.flat_ratio * max(own_a[0], own_a[1])
        return flat if rel == "lying on" else not flat
    if rel == "lying in":
        if not _inside_xy(A, B):
            return False
        za, zb0, zb1 = A[5] - A[2] / 2, B[5] - B[2] / 2, B[5] + B[2] / 2
        return bool(zb0 - t.support_tol <= za < zb1 - t.support_tol)
    if rel == "none":
        return False
    raise ValueError(f"relation: unknown relation {rel!r}")  # pragma: no cover


def relation_holds(
    relation: str | int, box_a: Any, box_b: Any, *, tests: RelationTests = DEFAULT_TESTS
) -> bool:
    """Whether ``A REL B`` holds for two boxes (see the module table).  ``none`` is never
    tested and returns False."""
    rel = vocab.normalise_relation(relation)
    a, b = as_box(box_a, argument="box_a"), as_box(box_b, argument="box_b")
    return _holds(rel, world_aabb(a), world_aabb(b), a, tests)


def holding_relations(
    box_a: Any,
    box_b: Any,
    *,
    relations: Iterable[str] = GEOMETRIC_RELATIONS,
    tests: RelationTests = DEFAULT_TESTS,
) -> list[str]:
    """Names of the relations that hold for ``A REL B``, in vocabulary order."""
    a, b = as_box(box_a, argument="box_a"), as_box(box_b, argument="box_b")
    A, B = world_aabb(a), world_aabb(b)
    wanted = {vocab.normalise_relation(r) for r in relations} - {"none"}
    return [r for r in vocab.RELATIONS if r in wanted and _holds(r, A, B, a, tests)]


def _boxes(boxes: Mapping[int, Any], argument: str = "boxes") -> dict[int, np.ndarray]:
    if not isinstance(boxes, Mapping):
        raise ValueError(f"{argument}: expected a mapping {{node id: box}}, got {type(boxes).__name__}")
    return {k: as_box(v, argument=f"{argument}[{k!r}]") for k, v in boxes.items()}


def label_relations(
    boxes: Mapping[int, Any],
    *,
    relations: Iterable[str] = GEOMETRIC_RELATIONS,
    tests: RelationTests = DEFAULT_TESTS,
    exclude_subjects: Iterable[int] = (),
) -> list[Edge]:
    """Every edge ``(a, rel, b)`` whose test holds, over ordered pairs of ``boxes`` (in the
    mapping's order, then vocabulary order of relations).  ``exclude_subjects`` (e.g. the
    support table) are never subjects."""
    bx = _boxes(boxes)
    rels = [r for r in vocab.RELATIONS if r in {vocab.normalise_relation(x) for x in relations}]
    rels = [r for r in rels if r != "none"]
    aabb = {k: world_aabb(v) for k, v in bx.items()}
    skip = set(exclude_subjects)
    out: list[Edge] = []
    for i in bx:
        if i in skip:
            continue
        for j in bx:
            if i == j:
                continue
            for r in rels:
                if _holds(r, aabb[i], aabb[j], bx[i], tests):
                    out.append(Edge(i, r, j))
    return out


def label_graph(
    boxes: Mapping[int, Any],
    classes: Mapping[int, str],
    *,
    relations: Iterable[str] = GEOMETRIC_RELATIONS,
    table: TableSpec | None = None,
    tests: RelationTests = DEFAULT_TESTS,
    scene_id: str | None = None,
) -> SceneGraph:
    """The observed scene graph: nodes from ``classes`` (in its order) and every relation that
    holds between their boxes.  A ``support_table`` node without a box takes ``table.box()``;
    the table is never a subject, and only support relations point at it."""
    if not isinstance(classes, Mapping):
        raise ValueError(f"classes: expected a mapping {{node id: class}}, got {type(classes).__name__}")
    bx = dict(boxes)
    missing = [i for i in classes if i not in bx]
    tables = [i for i in missing if vocab.normalise_class(classes[i]) == vocab.SUPPORT_CLASS]
    if tables and table is not None:
        for i in tables:
            bx[i] = table.box()
        missing = [i for i in missing if i not in tables]
    if missing:
        raise ValueError(f"boxes: no box for node(s) {missing} (pass table= for a support_table node)")
    extra = [i for i in bx if i not in classes]
    if extra:
        raise ValueError(f"boxes: node(s) {extra} have boxes but no class in 'classes'")
    table_ids = [i for i, c in classes.items() if vocab.normalise_class(c) == vocab.SUPPORT_CLASS]
    edges = label_relations(
        {i: bx[i] for i in classes}, relations=relations, tests=tests, exclude_subjects=table_ids
    )
    edges = [e for e in edges if e.object not in table_ids or e.name in vocab.SUPPORT_RELATIONS]
    return SceneGraph(dict(classes), edges, scene_id=scene_id, meta={"source": "geometry"})


@dataclass(frozen=True)
class EdgeCheck:
    """One edge of a graph judged against boxes; ``holds`` is ``None`` for ``none`` edges."""

    edge: Edge
    holds: bool | None


@dataclass
class SatisfactionReport:
    """Per-edge truth of a graph on boxes, and the constraint accuracy.

    Attributes:
        checks: one :class:`EdgeCheck` per graph edge, in graph order.
        accuracy: satisfied / evaluated edges (``none`` edges are not evaluated); 1.0 when no
            edge is evaluated (check ``evaluated``).
        evaluated: number of evaluated edges.
        by_relation: ``{relation: (satisfied, evaluated)}`` for the relations present.
    """

    checks: list[EdgeCheck] = field(default_factory=list)

    @property
    def evaluated(self) -> int:
        return sum(c.holds is not None for c in self.checks)

    @property
    def n_satisfied(self) -> int:
        return sum(c.holds is True for c in self.checks)

    @property
    def accuracy(self) -> float:
        n = self.evaluated
        return 1.0 if n == 0 else self.n_satisfied / n

    @property
    def all_satisfied(self) -> bool:
        return all(c.holds is not False for c in self.checks)

    @property
    def unsatisfied(self) -> list[Edge]:
        return [c.edge for c in self.checks if c.holds is False]

    @property
    def by_relation(self) -> dict[str, tuple[int, int]]:
        out: dict[str, list[int]] = {}
        for c in self.checks:
            if c.holds is None:
                continue
            s = out.setdefault(c.edge.name, [0, 0])
            s[0] += int(c.holds)
            s[1] += 1
        return {k: (v[0], v[1]) for k, v in out.items()}

    def __iter__(self):
        return iter(self.checks)


def satisfied(
    graph: SceneGraph,
    boxes: Mapping[int, Any],
    *,
    table: TableSpec | None = None,
    tests: RelationTests = DEFAULT_TESTS,
) -> SatisfactionReport:
    """Judge each edge of ``graph`` on ``boxes`` (``{node id: box}``) with the relation tests.

    A ``support_table`` node without a box uses ``table.box()``.  Raises ``ValueError`` naming
    the nodes that an edge needs and that have no box.
    """
    bx = _boxes(boxes)
    cls = graph.classes
    for nid, c in cls.items():
        if nid not in bx and c == vocab.SUPPORT_CLASS and table is not None:
            bx[nid] = as_box(table.box())
    need = sorted(
        {i for e in graph.edges if e.relation != vocab.NONE_RELATION for i in (e.subject, e.object)} - set(bx)
    )
    if need:
        raise ValueError(
            f"boxes: no box for node(s) {need} used by edges of the graph"
            + (
                " (pass table= for the support_table node)"
                if any(cls[i] == vocab.SUPPORT_CLASS for i in need)
                else ""
            )
        )
    aabb = {k: world_aabb(v) for k, v in bx.items()}
    checks = []
    for e in graph.edges:
        if e.relation == vocab.NONE_RELATION:
            checks.append(EdgeCheck(e, None))
        else:
            checks.append(EdgeCheck(e, _holds(e.name, aabb[e.subject], aabb[e.object], bx[e.subject], tests)))
    return SatisfactionReport(checks)
