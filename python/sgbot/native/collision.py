"""Convex hulls and collision checks with FCL (C++).

A :class:`ConvexHull` is built once from points (or a mesh's vertices) in the object's own frame and
then placed anywhere with a 4x4 pose ``T_world_object``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sgbot import _core
from sgbot.base.checks import as_points, as_rigid


def _pose(T: np.ndarray, name: str) -> np.ndarray:
    # Hot path: a float64 (4, 4) array goes straight to C++, which checks that it is rigid and finite.
    if isinstance(T, np.ndarray) and T.dtype == np.float64 and T.shape == (4, 4):
        return T
    return as_rigid(T, name)


__all__ = ["ConvexHull"]


class ConvexHull:
    """The convex hull of a point set, ready for collision and distance queries.

    Args:
        points: (N, 3) points in the object's frame, metres; N >= 4 and not all coplanar.

    Raises:
        ValueError: fewer than 4 points, or points spanning no volume (coplanar or collinear).
    """

    def __init__(self, points: np.ndarray) -> None:
        self._hull = _core._ConvexHull(as_points(points, "points", min_points=4))

    @classmethod
    def from_mesh(cls, vertices: np.ndarray, faces: np.ndarray | None = None) -> ConvexHull:
        """The hull of a mesh: only its (V, 3) vertices matter; ``faces`` is accepted and ignored."""
        del faces
        return cls(vertices)

    def __repr__(self) -> str:
        return f"ConvexHull(vertices={len(self.vertices)}, volume={self.volume:.3g} m^3)"

    @property
    def vertices(self) -> np.ndarray:
        """(V, 3) hull vertices, object frame, metres."""
        return self._hull.vertices

    @property
    def triangles(self) -> np.ndarray:
        """(F, 3) int32 vertex indices per triangle, counter-clockwise seen from outside."""
        return self._hull.triangles

    @property
    def volume(self) -> float:
        """Enclosed volume, m^3."""
        return float(self._hull.volume)

    def collide(self, T_world_self: np.ndarray, other: ConvexHull, T_world_other: np.ndarray) -> bool:
        """Whether the two hulls intersect at these poses."""
        return self._hull.collide(
            _pose(T_world_self, "T_world_self"), other._hull, _pose(T_world_other, "T_world_other")
        )

    def distance(self, T_world_self: np.ndarray, other: ConvexHull, T_world_other: np.ndarray) -> float:
        """Separation distance in metres at these poses; 0.0 when they intersect."""
        return self._hull.distance(
            _pose(T_world_self, "T_world_self"), other._hull, _pose(T_world_other, "T_world_other")
        )

    def collide_many(
        self, T_world_self: np.ndarray, others: Sequence[ConvexHull], T_world_others: np.ndarray
    ) -> np.ndarray:
        """(K,) bool: whether this hull at ``T_world_self`` hits each of ``others`` at (K, 4, 4) poses."""
        poses = np.ascontiguousarray(np.asarray(T_world_others, dtype=np.float64))
        if poses.shape != (len(others), 4, 4):
            raise ValueError(f"T_world_others must have shape ({len(others)}, 4, 4), got {poses.shape}")
        for k, pose in enumerate(poses):
            as_rigid(pose, f"T_world_others[{k}]")
        return self._hull.collide_many(
            as_rigid(T_world_self, "T_world_self"), [o._hull for o in others], poses
        )
