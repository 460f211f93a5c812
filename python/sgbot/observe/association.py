"""Joining the views of one table state when a segmenter's ids are per frame, and naming the result.

A learned or geometric segmenter numbers its instances afresh in every frame, so the views cannot be
fused by id. :func:`associate_views` joins them in 3-D instead: the cameras are calibrated (every
view's points are in the world frame already), so two instances of different views are the same
physical object when their visible surfaces touch. The score of a pair is the larger of the two
shares "points of one within ``radius`` of the other" (two views see different sides of an object, so
only part of each surface is shared); pairs are matched by the Hungarian method on that score, view
by view, and a pair below ``min_overlap`` stays apart.

Classes are fused by vote: every view's instance adds ``confidence x pixels`` to its class, and the
object takes the class with the largest sum (its confidence is that class's share of the votes x the
mean confidence of the views that voted for it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from sgbot.native.kdtree import KDTree

__all__ = ["ViewInstance", "FusedInstance", "associate_views", "surface_overlap"]


@dataclass
class ViewInstance:
    """One instance of one view: its world points and what the segmenter said of it."""

    view: int
    label: int
    points: np.ndarray
    cls: str
    confidence: float
    pixels: int


@dataclass
class FusedInstance:
    """One physical object: the view instances that show it."""

    members: list[ViewInstance] = field(default_factory=list)

    @property
    def points(self) -> np.ndarray:
        return np.concatenate([m.points for m in self.members], axis=0)

    def vote(self) -> tuple[str, float]:
        """``(cls, confidence)`` by the confidence x pixels vote of the members."""
        votes: dict[str, float] = {}
        for m in self.members:
            votes[m.cls] = votes.get(m.cls, 0.0) + max(m.confidence, 1e-6) * max(m.pixels, 1)
        cls = max(sorted(votes), key=lambda c: votes[c])
        total = sum(votes.values())
        mean_conf = float(np.mean([m.confidence for m in self.members if m.cls == cls]))
        return cls, float(votes[cls] / total) * mean_conf


def surface_overlap(a: np.ndarray, b: np.ndarray, radius: float, tree_b: KDTree | None = None) -> float:
    """The share of ``a``'s points within ``radius`` metres of ``b``'s, and the same the other way
    round: the larger of the two (0 when either is empty)."""
    if len(a) == 0 or len(b) == 0:
        return 0.0
    tb = tree_b if tree_b is not None else KDTree(b)
    d_ab, _ = tb.query(a, 1, max_distance=radius)
    d_ba, _ = KDTree(a).query(b, 1, max_distance=radius)
    return float(max(np.isfinite(d_ab).mean(), np.isfinite(d_ba).mean()))


def _thin(points: np.ndarray, at_most: int) -> np.ndarray:
    if len(points) <= at_most:
        return points
    return points[:: int(np.ceil(len(points) / at_most))]


def associate_views(
    views: Sequence[Sequence[ViewInstance]],
    *,
    radius: float = 0.01,
    min_overlap: float = 0.2,
    max_points: int = 2000,
) -> list[FusedInstance]:
    """Join per-view instances into physical objects (see the module docstring).

    Args:
        views: per view, its instances (world-frame points, metres).
        radius: two surfaces touch where their points are closer than this, metres.
        min_overlap: the least score of a pair that is joined.
        max_points: each cloud is thinned to at most this many points for the scores (speed).

    Returns:
        The objects, in the order they were first seen (view by view, then by label).
    """
    if radius <= 0 or not np.isfinite(radius):
        raise ValueError(f"radius: expected metres > 0, got {radius!r}")
    if not 0.0 <= min_overlap <= 1.0:
        raise ValueError(f"min_overlap: expected a share in [0, 1], got {min_overlap!r}")
    fused: list[FusedInstance] = []
    for instances in views:
        instances = sorted(instances, key=lambda m: m.label)
        if not fused:
            fused = [FusedInstance([m]) for m in instances]
            continue
        thinned = [_thin(f.points, max_points) for f in fused]
        trees = [KDTree(p) for p in thinned]
        score = np.zeros((len(instances), len(fused)))
        for i, m in enumerate(instances):
            pi = _thin(m.points, max_points)
            for j in range(len(fused)):
                score[i, j] = surface_overlap(pi, thinned[j], radius, trees[j])
        joined: set[int] = set()
        if score.size:
            rows, cols = linear_sum_assignment(-score)
            for i, j in zip(rows.tolist(), cols.tolist()):
                if score[i, j] >= min_overlap:
                    fused[j].members.append(instances[i])
                    joined.add(i)
        fused.extend(FusedInstance([m]) for i, m in enumerate(instances) if i not in joined)
    return fused
