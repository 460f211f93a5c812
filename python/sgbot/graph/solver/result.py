"""What the layout solver returns: poses on the table, unsatisfied edges with reasons, the layout.

Units and frames: metres and radians, world frame (z-up, +x right, +y away from the viewer); a
box is ``[l, w, h, cx, cy, cz, yaw]`` with ``(l, w, h)`` in the object's own frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgbot.graph.core import SceneGraph
from sgbot.graph.elements import Edge
from sgbot.graph.relations import DEFAULT_TESTS, RelationTests, SatisfactionReport, satisfied
from sgbot.scene.table import TableSpec

__all__ = ["Pose2D", "UnsatisfiedEdge", "Layout"]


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
    """The result of :func:`~sgbot.graph.solver.solve_layout`.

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
