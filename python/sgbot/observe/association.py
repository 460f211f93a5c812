"""Joining the views of one table state when a segmenter's ids are per frame, and naming the result.

A learned or geometric segmenter numbers its instances afresh in every frame, so the views cannot be
fused by id. :func:`associate_views` joins them in 3-D instead: the cameras are calibrated (every
view's points are in the world frame already), so two instances of different views are the same
physical object when their visible surfaces touch. The score of a pair is the larger of the two
shares "points of one within ``radius`` of the other" (two views see different sides of an object, so
only part of each surface is shared); pairs are matched by the Hungarian method on that score, view
by view, and a pair below ``min_overlap`` stays apart.

Segmenters also cut objects into pieces that no single view reveals as pieces: a cup's rim apart
from its body in one view, a pitcher's handle or a teapot's knob as a cluster of its own, specks of
depth noise at occlusion edges. :func:`merge_fragments` runs after the association, on the table
plane (z up): a piece seen by only some of the views whose footprint lies mostly inside another
object's joins that object; an appendage (slender, at least ``min_appendage_height`` tall, with a
small share of a neighbour's points, its footprint mostly within ``appendage_reach`` of the
neighbour's, or held in the air right beside it) joins it; a speck seen by one view of several, with fewer than ``min_single_view_points`` points and no
object to join, is dropped. Measured on 30 test scenes (both states, geometric segmenter): before,
16 specks and 24 duplicated objects; the numbers after are in docs/architecture.md.

Classes are fused by vote: every view's instance adds ``confidence x pixels`` to its class, and the
object takes the class with the largest sum (its confidence is that class's share of the votes x the
mean confidence of the views that voted for it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from sgbot.native.kdtree import KDTree

__all__ = ["ViewInstance", "FusedInstance", "associate_views", "merge_fragments", "surface_overlap"]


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

    @property
    def views(self) -> set[int]:
        """The views that saw the object."""
        return {m.view for m in self.members}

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


#: Cell of the table-plane grids the footprints are drawn on, metres.
_FOOTPRINT_CELL = 0.0025


def _footprint_share(a: np.ndarray, b: np.ndarray, reach: float) -> float:
    """The share of ``a``'s points whose (x, y) lies inside the convex hull of ``b``'s (x, y), grown
    by ``reach`` metres (both clouds (N, 3), z up)."""
    if len(a) == 0 or len(b) < 3:
        return 0.0
    lo = np.minimum(a[:, :2].min(axis=0), b[:, :2].min(axis=0)) - reach - 2 * _FOOTPRINT_CELL
    hi = np.maximum(a[:, :2].max(axis=0), b[:, :2].max(axis=0)) + reach + 2 * _FOOTPRINT_CELL
    shape = np.ceil((hi - lo) / _FOOTPRINT_CELL).astype(int) + 1
    grid = np.zeros((shape[1], shape[0]), np.uint8)
    cells_b = np.round((b[:, :2] - lo) / _FOOTPRINT_CELL).astype(np.int32)
    cv2.fillConvexPoly(grid, cv2.convexHull(cells_b), 1)
    grow = int(round(reach / _FOOTPRINT_CELL))
    if grow > 0:
        grid = cv2.dilate(grid, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow + 1, 2 * grow + 1)))
    cells_a = np.round((a[:, :2] - lo) / _FOOTPRINT_CELL).astype(np.int64)
    return float(grid[cells_a[:, 1], cells_a[:, 0]].mean())


def merge_fragments(
    fused: Sequence[FusedInstance],
    views: int,
    *,
    min_inside: float = 0.5,
    min_appendage_height: float = 0.03,
    max_appendage_share: float = 0.3,
    max_appendage_width: float = 0.025,
    appendage_reach: float = 0.035,
    min_single_view_points: int = 80,
    max_points: int = 1500,
) -> list[FusedInstance]:
    """Join the pieces of objects and drop specks (see the module docstring), smallest first.

    Args:
        fused: the associated objects (world points, metres, z up).
        views: how many views were segmented (pieces and specks are told by the views that saw them).
        min_inside: the least share of a piece's footprint inside its object's.
        min_appendage_height: an appendage is at least this tall, metres (flat cutlery beside a
            plate is no appendage).
        max_appendage_share: an appendage has at most this share of its neighbour's points.
        max_appendage_width: an appendage is slender: its footprint's narrow side is at most this,
            metres (a handle, a spout, a knob; a cup beside a teapot is no appendage).
        appendage_reach: how far outside the neighbour's footprint an appendage may lie, metres.
        min_single_view_points: a speck seen by one view of several has fewer points than this.
        max_points: clouds are thinned to this many points for the footprints (speed).

    Returns:
        The objects left, pieces joined into their objects, in the order of ``fused``.
    """
    objects = [FusedInstance(list(f.members)) for f in fused]
    alive = [True] * len(objects)
    order = sorted(range(len(objects)), key=lambda i: len(objects[i].points))
    for i in order:
        a = objects[i]
        pa = _thin(a.points, max_points)
        partial = len(a.views) < views
        height = float(pa[:, 2].max() - pa[:, 2].min())
        narrow = min(cv2.minAreaRect(pa[:, :2].astype(np.float32))[1]) if len(pa) >= 3 else 0.0
        appendage = height >= min_appendage_height and narrow <= max_appendage_width
        best, best_share = None, 0.0
        for j, b in enumerate(objects):
            if j == i or not alive[j] or len(b.points) <= len(a.points):
                continue
            pb = _thin(b.points, max_points)
            gap = np.maximum(
                pb[:, :2].min(axis=0) - pa[:, :2].max(axis=0), pa[:, :2].min(axis=0) - pb[:, :2].max(axis=0)
            )
            if gap.max() > appendage_reach:  # footprints apart: neither a piece nor an appendage
                continue
            share = _footprint_share(pa, pb, 0.0)
            # the same place: a piece of a view's split (some views saw it apart), or two halves
            # that the association paired with the other view's crumbs (each fills the other's
            # footprint); a spoon standing in a cup fills the cup's footprint only one way
            if share >= min_inside and not (partial or len(b.views) < views):
                if _footprint_share(pb, pa, 0.0) < min_inside:
                    share = 0.0
            if share < min_inside and appendage and len(a.points) <= max_appendage_share * len(b.points):
                share = max(share, _footprint_share(pa, pb, appendage_reach))
                # a spout or handle held up in the air beside its body: nothing else supports it
                # (the nearest such neighbour wins: the tie-break adds what is left of the reach)
                if pa[:, 2].min() >= pb[:, 2].min() + 0.02:
                    share = max(share, min_inside + (appendage_reach - float(gap.max())))
            if share >= min_inside and share > best_share:
                best, best_share = j, share
        if best is not None:
            objects[best].members.extend(a.members)
            alive[i] = False
        elif views > 1 and len(a.views) == 1 and len(a.points) < min_single_view_points:
            alive[i] = False
    return [f for f, keep in zip(objects, alive) if keep]
