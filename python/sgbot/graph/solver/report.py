"""Step 4 of the layout solver: judge the layout, give every edge that fails its reason, park the objects
that leave the table, and assemble the :class:`~sgbot.graph.solver.result.Layout`.

Units and frames: metres and radians, world frame (z-up, +x right, +y away from the viewer).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from sgbot.base import vocab
from sgbot.graph.elements import Edge
from sgbot.graph.relations import satisfied
from sgbot.graph.solver.problem import Problem, half_extents
from sgbot.graph.solver.result import Layout, Pose2D, UnsatisfiedEdge
from sgbot.graph.solver.rounds import Search
from sgbot.scene.table import TableSpec

__all__ = ["order_room", "room_reason", "unsatisfied_edges", "park_off_table", "make_layout"]


def order_room(p: Problem, active: Sequence[Edge]) -> dict[int, list[tuple[float, float]]]:
    """Per axis (0 = x, 1 = y) and row, the interval ``(low, high)`` (metres) the centre can take given
    the centre limits, the anchor and the order relations of ``active`` alone (longest-path
    propagation, at most n + 1 rounds): ``A left B`` needs ``x(A) <= x(B) - (B's half extent + margin)``.
    """
    arcs_by_axis: dict[int, list[tuple[int, int, float]]] = {0: [], 1: []}
    for e in active:
        if e.name in vocab.RELATION_AXIS and e.subject in p.idx and e.object in p.idx:
            k, s = vocab.RELATION_AXIS[e.name]
            a, b = p.idx[e.subject], p.idx[e.object]
            w = p.H[b, k] + p.margin  # the edge's object extent is the separation
            arcs_by_axis[k].append((a, b, w) if s > 0 else (b, a, w))
    n = p.n
    out: dict[int, list[tuple[float, float]]] = {}
    for k in (0, 1):
        L = p.lo[:, k].copy() if n else np.zeros(0)
        U = p.hi[:, k].copy() if n else np.zeros(0)
        if p.apose is not None and p.anchor_id is not None:
            a = p.idx[p.anchor_id]
            L[a] = U[a] = p.apose.x if k == 0 else p.apose.y
        for _ in range(n + 1):
            changed = False
            for u, v, w in arcs_by_axis[k]:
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


def room_reason(p: Problem, e: Edge, room: Mapping[int, list[tuple[float, float]]]) -> str:
    """``"not enough room along ..."`` when the order chain through one of the edge's nodes leaves its
    centre no interval (:func:`order_room`), else ``""``."""
    if not (e.name in vocab.RELATION_AXIS and e.subject in p.idx and e.object in p.idx):
        return ""
    graph, table, apose = p.graph, p.table, p.apose
    k = vocab.RELATION_AXIS[e.name][0]
    for node in (e.subject, e.object):
        lo_k, hi_k = room[k][p.idx[node]]
        if lo_k > hi_k + 1e-9:
            axis = "x (left/right)" if k == 0 else "y (front/behind)"
            fixed = (
                f"; the anchor {graph.label(p.anchor_id)} is fixed at ({apose.x:.3f}, {apose.y:.3f})"
                if apose is not None
                else ""
            )
            return (
                f"not enough room along {axis}: the chain of order relations through "
                f"{graph.label(node)} needs its centre at >= {lo_k:.3f} m and <= {hi_k:.3f} m "
                f"on a table spanning {table.xmin if k == 0 else table.ymin:.3f}.."
                f"{table.xmax if k == 0 else table.ymax:.3f} m{fixed}"
            )
    return ""


def unsatisfied_edges(
    p: Problem,
    boxes: Mapping[int, np.ndarray],
    active: Sequence[Edge],
    set_aside: Mapping[Edge, str],
    static: Mapping[Edge, str],
    found: Search,
) -> list[UnsatisfiedEdge]:
    """Every graph edge that does not hold on ``boxes``, in graph order, with its reason: the
    contradiction it was set aside for, why no placement can realise it, the drop round that set it
    aside, no room on an axis (:func:`room_reason`), or the optimiser's closest miss."""
    room = order_room(p, active)
    unsat: list[UnsatisfiedEdge] = []
    for c_ in satisfied(p.graph, boxes, tests=p.tests).checks:
        if c_.holds is not False:
            continue
        e = c_.edge
        if e in set_aside:
            reason = set_aside[e]
        elif e in static:
            reason = static[e]
        elif e in found.dropped:
            reason = found.dropped[e]
        else:
            reason = room_reason(p, e, room) or (
                f"no placement found that satisfies it together with the other edges, non-overlap "
                f"(gap {p.gap:.3f} m) and the table bounds in {found.attempts} attempt(s)"
            )
        unsat.append(UnsatisfiedEdge(e, reason))
    return unsat


def park_off_table(
    table: TableSpec, off_sizes: Mapping[int, np.ndarray], yaw: Mapping[int, float]
) -> tuple[dict[int, np.ndarray], dict[int, Pose2D]]:
    """``(boxes, poses)`` of the objects that leave the table: a row beyond its +x edge (10 cm out),
    from its -y edge along +y with 5 cm between footprints, each at its ``yaw`` (default 0), resting at
    table height."""
    boxes: dict[int, np.ndarray] = {}
    poses: dict[int, Pose2D] = {}
    y = table.ymin
    for k, s in off_sizes.items():
        yw = float(yaw.get(k, 0.0))
        h2 = half_extents(s, yw)
        x = table.xmax + 0.1 + h2[0]
        cy = y + h2[1]
        y = cy + h2[1] + 0.05
        boxes[k] = np.array([s[0], s[1], s[2], x, cy, table.height + s[2] / 2, yw])
        poses[k] = Pose2D(float(x), float(cy), yw)
    return boxes, poses


def make_layout(
    p: Problem,
    found: Search,
    active: Sequence[Edge],
    set_aside: Mapping[Edge, str],
    static: Mapping[Edge, str],
    off_sizes: Mapping[int, np.ndarray],
    yaw: Mapping[int, float],
) -> Layout:
    """The :class:`~sgbot.graph.solver.result.Layout` of the centres ``found.P``: boxes and poses of the
    objects, then the table nodes (the table top, at its centre), then the off-table objects."""
    P = found.P
    boxes = p.boxes(P)
    poses = {i: Pose2D(float(P[k, 0]), float(P[k, 1]), p.yaws[i]) for k, i in enumerate(p.ids)}
    for t in p.table_nodes:
        poses[t] = Pose2D(p.table.cx, p.table.cy, 0.0)
    overlaps = p.overlaps(boxes)
    unsat = unsatisfied_edges(p, boxes, active, set_aside, static, found)
    off_boxes, off_poses = park_off_table(p.table, off_sizes, yaw)
    boxes.update(off_boxes)
    poses.update(off_poses)
    return Layout(poses, boxes, unsat, overlaps, list(off_sizes), p.anchor_id, p.table, found.attempts)
