"""The contract between the imagination and execution stages: a concrete goal scene.

A :class:`GoalScene` is what the fine stage produces (Graph-to-3D + AtlasNet, or any other source
of goal poses: the layout solver baseline, the dataset's true goal) and what execution consumes:
for every object that stays on the table, its goal box and a dense cloud of its surface in the
goal pose, in the world frame. Execution matches each observed partial cloud to ``points`` of
the same node (``sgbot.match``) to get ``T_goal_initial``.

Boxes are ``[l, w, h, cx, cy, cz, yaw]``: extents along the object's own x, y, z (metres), the box
centre in the world frame (metres) and the rotation about world +z (radians), as in the dataset.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "GoalObject",
    "GoalScene",
]


@dataclass
class GoalObject:
    """One imagined object.

    Attributes:
        node: the node id in the scene graph (the same id as the observed object).
        cls: class name from :mod:`sgbot.base.vocab`.
        box: ``(7,)`` float64 ``[l, w, h, cx, cy, cz, yaw]`` (metres, radians, world frame).
        points: ``(N, 3)`` float64 dense surface points in the goal pose, world frame, metres.
    """

    node: int
    cls: str
    box: np.ndarray
    points: np.ndarray

    def __post_init__(self) -> None:
        self.box = np.ascontiguousarray(self.box, dtype=np.float64).reshape(-1)
        if self.box.shape != (7,) or not np.all(np.isfinite(self.box)):
            raise ValueError(f"box: expected 7 finite values [l, w, h, cx, cy, cz, yaw], got {self.box!r}")
        self.points = np.ascontiguousarray(self.points, dtype=np.float64)
        if self.points.ndim != 2 or self.points.shape[1] != 3:
            raise ValueError(f"points: expected an (N, 3) array, got shape {self.points.shape}")


@dataclass
class GoalScene:
    """A concrete goal scene.

    Attributes:
        objects: ``{node: GoalObject}`` for the objects that stay on the table.
        removed: node ids that leave the table (obstacles; not in the goal graph).
        graph: the goal :class:`sgbot.graph.SceneGraph` the scene realises (or ``None``).
        source: who made it (``"sgbot"``, ``"sgbot-dummy"``, ``"graph-placement"``, ``"oracle-goal"``…).
        meta: free-form provenance (seed, model version, fix-ups applied).
    """

    objects: dict[int, GoalObject]
    removed: tuple[int, ...] = ()
    graph: Any = None
    source: str = ""
    meta: Mapping[str, Any] = field(default_factory=dict)

    def boxes(self) -> dict[int, np.ndarray]:
        """``{node: box (7,)}`` of every goal object."""
        return {n: o.box for n, o in self.objects.items()}
