"""The fixed part of a layout problem: the edges set aside, the support tree, the anchor, the yaws and the
limits of every centre (steps 1 and 2 of :func:`sgbot.graph.solver.solve_layout`), as a :class:`Problem`.

Units and frames: metres and radians, world frame (z-up, +x right, +y away from the viewer). Sizes are
``(l, w, h)`` in the object's own frame; a centre is ``(x, y)`` on the table.  Row ``k`` of every
``(n, ...)`` array of a :class:`Problem` is the object node ``Problem.ids[k]`` (the graph's object nodes
in graph order).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.graph.core import SceneGraph
from sgbot.graph.elements import Edge
from sgbot.graph.relations import RelationTests
from sgbot.graph.solver.checks import check_size
from sgbot.graph.solver.result import Pose2D
from sgbot.graph.validation import validate
from sgbot.scene.boxes import world_aabb
from sgbot.scene.table import TableSpec

__all__ = [
    "Problem",
    "choose_anchor",
    "half_extents",
    "set_contradictions_aside",
    "support_tree",
    "resting_heights",
    "resolve_anchor",
    "draw_yaws",
    "place_anchor",
    "centre_limits",
    "frame_problem",
    "object_boxes",
]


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
    area = {i: float(np.prod(check_size(sizes[i], i)[:2])) for i in cands if i in sizes}
    if not area:
        return None
    return sorted(area, key=lambda i: (-area[i], i))[0]


def half_extents(size: np.ndarray, yaw: float) -> np.ndarray:
    """(2,) half extents along world x and y of a footprint ``size[:2]`` turned by ``yaw`` (metres)."""
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    return np.array([size[0] * c + size[1] * s, size[0] * s + size[1] * c]) / 2


# ---------------------------------------------------------------------------------------- step 1
def set_contradictions_aside(graph: SceneGraph) -> tuple[dict[Edge, str], list[Edge]]:
    """Step 1: ``(set aside, active edges)``.

    Of the edges of each contradiction :func:`~sgbot.graph.validation.validate` finds, the first in graph
    order stays and the others are set aside with the contradiction as the reason (all of them for a
    ``table_relation``).  The active edges are the others but ``none`` edges, in graph order.
    """
    set_aside: dict[Edge, str] = {}
    for issue in validate(graph).errors:
        es = list(issue.edges)
        if not es:
            continue
        drop = es if issue.kind == "table_relation" else es[1:]
        for e in drop:
            set_aside.setdefault(e, f"contradiction ({issue.kind}): {issue.message}")
    active = [e for e in graph.edges if e not in set_aside and e.relation != vocab.NONE_RELATION]
    return set_aside, active


# ---------------------------------------------------------------------------------------- step 2
def support_tree(
    graph: SceneGraph,
    active: Sequence[Edge],
    size: Mapping[int, np.ndarray],
    table_nodes: Sequence[int],
    tests: RelationTests,
) -> tuple[dict[int, tuple[int, str]], dict[Edge, str]]:
    """Step 2: ``(parent, static)`` from the support edges of ``active``.

    ``parent[s] = (support id, relation name)`` for each object resting on another one (the first
    support edge of each subject wins); ``static`` holds the support edges the solver cannot realise,
    each with its reason (a flat object standing, a tall one lying, lying in the table or in a
    shallow object, a second support, a table edge of a stacked object).
    """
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
    return parent, static


def resting_heights(
    objects: Sequence[int],
    parent: Mapping[int, tuple[int, str]],
    size: Mapping[int, np.ndarray],
    table_height: float,
) -> dict[int, float]:
    """``{object: z of its underside}`` (metres): the table top, or the top of its support (the
    support's underside for ``lying in``); a support chain deeper than the objects (a cycle) ends
    on the table."""
    bottom: dict[int, float] = {}

    def z_bottom(i: int, depth: int = 0) -> float:
        if i in bottom:
            return bottom[i]
        if i not in parent or depth > len(objects):
            bottom[i] = table_height
        else:
            p, rel = parent[i]
            zb = z_bottom(p, depth + 1)
            bottom[i] = zb if rel == "lying in" else zb + size[p][2]
        return bottom[i]

    for i in objects:
        z_bottom(i)
    return bottom


def resolve_anchor(
    graph: SceneGraph,
    anchor: int | str | None,
    objects: Sequence[int],
    parent: Mapping[int, tuple[int, str]],
    size: Mapping[int, np.ndarray],
    anchor_pose: Any,
) -> int | None:
    """The anchor's id (``"auto"``: :func:`choose_anchor`), or ``None``; an object resting on another
    one is no anchor.  ``ValueError`` for a bad ``anchor``, or an ``anchor_pose`` without an anchor."""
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
    return anchor_id


def draw_yaws(
    gen: np.random.Generator,
    objects: Sequence[int],
    yaw: Mapping[int, float],
    yaw_jitter: float,
    anchor_id: int | None,
) -> dict[int, float]:
    """``{object: yaw}`` radians: the base ``yaw`` (default 0) plus, for every object but the anchor, a
    normal jitter of standard deviation ``yaw_jitter`` clipped to 3 of them (one draw each, in order)."""
    yaws = {i: float(yaw.get(i, 0.0)) for i in objects}
    for i in objects:
        if i != anchor_id and yaw_jitter > 0:
            yaws[i] += float(np.clip(gen.normal(0.0, yaw_jitter), -3 * yaw_jitter, 3 * yaw_jitter))
    return yaws


def place_anchor(
    gen: np.random.Generator,
    anchor_id: int | None,
    anchor_pose: Pose2D | tuple[float, ...] | None,
    yaws: Mapping[int, float],
    table: TableSpec,
) -> Pose2D | None:
    """The anchor's pose: ``anchor_pose`` (its yaw kept from ``yaws`` when only ``(x, y)`` is given), or
    the table centre plus a seeded normal offset of 2 cm per axis (one draw of two); ``None`` without
    an anchor."""
    if anchor_id is None:
        return None
    if anchor_pose is None:
        off = gen.normal(0.0, 0.02, size=2)
        return Pose2D(table.cx + float(off[0]), table.cy + float(off[1]), yaws[anchor_id])
    apose = Pose2D.coerce(anchor_pose, "anchor_pose")
    if not isinstance(anchor_pose, Pose2D) and len(tuple(anchor_pose)) == 2:
        apose = Pose2D(apose.x, apose.y, yaws[anchor_id])
    return apose


def centre_limits(
    graph: SceneGraph,
    ids: Sequence[int],
    size: Mapping[int, np.ndarray],
    yaws: Mapping[int, float],
    table: TableSpec,
    anchor_id: int | None,
    apose: Pose2D | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(H, lo, hi)``, each (n, 2) metres: the footprints' world half extents and the box in which each
    centre keeps its footprint ``table.margin`` inside the table.  ``ValueError`` for an object larger
    than the table, or an anchor pose off it."""
    n = len(ids)
    H = np.array([half_extents(size[i], yaws[i]) for i in ids]).reshape(n, 2)
    lo = np.array([[table.xmin + table.margin, table.ymin + table.margin]]) + H
    hi = np.array([[table.xmax - table.margin, table.ymax - table.margin]]) - H
    for k, i in enumerate(ids):
        if np.any(lo[k] > hi[k] + 1e-12):
            raise ValueError(
                f"sizes[{i!r}]: footprint {2 * H[k, 0]:.3f} x {2 * H[k, 1]:.3f} m (yaw {yaws[i]:.2f}) does not fit on "
                f"the table {table.length:.3f} x {table.width:.3f} m with margin {table.margin:.3f} m"
            )
    if apose is not None:
        k = list(ids).index(anchor_id)
        if not (
            lo[k, 0] - 1e-9 <= apose.x <= hi[k, 0] + 1e-9 and lo[k, 1] - 1e-9 <= apose.y <= hi[k, 1] + 1e-9
        ):
            raise ValueError(
                f"anchor_pose: the anchor {graph.label(anchor_id)} at ({apose.x:.3f}, {apose.y:.3f}) does not lie on the "
                f"table x [{lo[k, 0]:.3f}, {hi[k, 0]:.3f}], y [{lo[k, 1]:.3f}, {hi[k, 1]:.3f}] (centre limits)"
            )
    return H, lo, hi


# ---------------------------------------------------------------------------------------- the problem
@dataclass
class Problem:
    """Everything about one layout that stays fixed while the optimiser searches.

    Attributes:
        graph, table, tests: the inputs.
        table_nodes: ids of the graph's ``support_table`` nodes.
        ids: the object nodes in graph order; ``idx`` maps an id to its row.
        size: ``{object: (3,) (l, w, h)}`` metres, object frame.
        parent: ``{object: (support id, relation)}`` for stacked objects (:func:`support_tree`).
        bottom: ``{object: z of its underside}`` metres.
        anchor_id, apose: the anchor and its pose (or ``None``).
        yaws: ``{object: yaw}`` radians (the anchor's is ``apose.yaw``).
        H, lo, hi: (n, 2) half extents and centre limits (:func:`centre_limits`).
        zc: (n,) centre heights, metres.
        level: ``{object: support id}``, -1 for the table; only objects on one level can overlap.
        var: (m,) int64 rows the optimiser moves (all but the anchor's).
        centre: (2,) where free objects are pulled: the anchor, else the table centre.
        gap: the seeded free space kept between neighbours, metres.
        gap_range, align_jitter, margin, max_iter: the options of the search.
        start: the warm start ``{node id: (2,) x, y}`` (empty for none).
    """

    graph: SceneGraph
    table: TableSpec
    tests: RelationTests
    table_nodes: list[int]
    ids: list[int]
    idx: dict[int, int]
    size: dict[int, np.ndarray]
    parent: dict[int, tuple[int, str]]
    bottom: dict[int, float]
    anchor_id: int | None
    apose: Pose2D | None
    yaws: dict[int, float]
    H: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    zc: np.ndarray
    level: dict[int, int]
    var: np.ndarray
    centre: np.ndarray
    gap: float
    gap_range: tuple[float, float]
    align_jitter: float
    margin: float
    max_iter: int
    start: dict[int, np.ndarray]

    @property
    def n(self) -> int:
        """Number of object nodes (rows)."""
        return len(self.ids)

    def boxes(self, P: np.ndarray) -> dict[int, np.ndarray]:
        """``{node: (7,) box}`` of the objects at centres ``P`` (n, 2), then the table nodes (the table top)."""
        out = object_boxes(self.ids, self.size, P, self.zc, self.yaws)
        for t in self.table_nodes:
            out[t] = self.table.box()
        return out

    def overlaps(self, boxes: Mapping[int, np.ndarray]) -> list[tuple[int, int]]:
        """Pairs of objects on the same level whose world footprints in ``boxes`` overlap by more than 1e-6 m."""
        aabb = {i: world_aabb(boxes[i]) for i in self.ids}
        out = []
        for x in range(len(self.ids)):
            for y in range(x + 1, len(self.ids)):
                a, b = self.ids[x], self.ids[y]
                if self.level[a] != self.level[b]:
                    continue
                A, B = aabb[a], aabb[b]
                if (
                    abs(A[3] - B[3]) < (A[0] + B[0]) / 2 - 1e-6
                    and abs(A[4] - B[4]) < (A[1] + B[1]) / 2 - 1e-6
                ):
                    out.append((a, b))
        return out


def object_boxes(
    ids: Sequence[int],
    size: Mapping[int, np.ndarray],
    P: np.ndarray,
    zc: np.ndarray,
    yaws: Mapping[int, float],
) -> dict[int, np.ndarray]:
    """``{id: [l, w, h, x, y, z, yaw]}`` for row ``k`` of ``P`` (n, 2) and ``zc`` (n,) as node ``ids[k]``."""
    return {
        i: np.array([size[i][0], size[i][1], size[i][2], P[k, 0], P[k, 1], zc[k], yaws[i]])
        for k, i in enumerate(ids)
    }


def frame_problem(
    graph: SceneGraph,
    table: TableSpec,
    tests: RelationTests,
    gen: np.random.Generator,
    *,
    objects: list[int],
    table_nodes: list[int],
    size: dict[int, np.ndarray],
    parent: dict[int, tuple[int, str]],
    bottom: dict[int, float],
    anchor_id: int | None,
    apose: Pose2D | None,
    yaws: dict[int, float],
    gap_range: tuple[float, float],
    align_jitter: float,
    margin: float,
    max_iter: int,
    start: dict[int, np.ndarray],
) -> Problem:
    """The :class:`Problem`: centre limits (:func:`centre_limits`), heights, levels, the moving rows,
    the pull centre, and the seeded gap (one uniform draw from ``gap_range``)."""
    ids = list(objects)
    idx = {i: k for k, i in enumerate(ids)}
    H, lo, hi = centre_limits(graph, ids, size, yaws, table, anchor_id, apose)
    zc = np.array([bottom[i] + size[i][2] / 2 for i in ids])
    level = {i: (parent[i][0] if i in parent else -1) for i in ids}
    var = np.array([k for k, i in enumerate(ids) if i != anchor_id], dtype=np.int64)
    centre = np.array([apose.x, apose.y]) if apose is not None else np.array([table.cx, table.cy])
    g_gap = float(gen.uniform(gap_range[0], gap_range[1]))
    return Problem(
        graph, table, tests, table_nodes, ids, idx, size, parent, bottom, anchor_id, apose, yaws,
        H, lo, hi, zc, level, var, centre, g_gap, gap_range, align_jitter, margin, max_iter, start,
    )  # fmt: skip
