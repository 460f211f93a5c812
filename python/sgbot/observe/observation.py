"""From RGB-D frames to per-object point clouds in the world frame: the observation stage.

:func:`observe` runs, for the views of one table state:

1. **segment** every frame with a :class:`~sgbot.observe.segmenters.Segmenter`
   (``{node: (mask, cls)}``);
2. **back-project** the masked depth into the world frame in one pass per frame
   (:func:`sgbot.backproject` with ``T_world_camera`` and an instance label image), dropping the
   flying pixels at mask borders (``erode_pixels``; an object that would keep less than
   ``keep_fraction`` of its points after erosion, e.g. a fork 3 pixels wide in a small image, is
   taken without erosion in that view: a thin flat object has no depth jump at its border);
3. **fuse** the views by node id (concatenation: the cameras are calibrated, so no alignment is
   needed) -- or, for a segmenter whose ids are per frame (``stable_ids = False``), by 3-D
   association of the views' instances (:mod:`sgbot.observe.association`) -- then **filter** with statistical outlier removal (:func:`sgbot.remove_statistical_outliers`)
   and **voxel-downsample** (:func:`sgbot.voxel_downsample`);
4. fit a **box** ``[l, w, h, cx, cy, cz, yaw]`` to each cloud (:func:`box_from_points`).

Objects with fewer than ``min_points`` points left are not reported (their node ids are listed in
``Observation.meta["dropped"]``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sgbot.base.checks import as_int
from sgbot.native import geometry
from sgbot.observe.association import FusedInstance, ViewInstance, associate_views, merge_fragments
from sgbot.observe.boxes import box_from_points, min_area_rectangle
from sgbot.observe.segmenters import Segmenter
from sgbot.scene.table import DEFAULT_TABLE, TableSpec

__all__ = [
    "MaskCrop",
    "ObjectObservation",
    "Observation",
    "observe",
    "observed_objects",
    "box_from_points",
    "min_area_rectangle",
]


@dataclass(frozen=True)
class MaskCrop:
    """An object's mask in one view, kept as its bounding crop: ``crop`` (h, w) bool whose top-left
    pixel is ``(row, col)`` of a ``shape`` (H, W) image."""

    row: int
    col: int
    crop: np.ndarray
    shape: tuple[int, int]

    @classmethod
    def of(cls, mask: np.ndarray) -> MaskCrop:
        rows, cols = np.nonzero(mask)
        if len(rows) == 0:
            return cls(0, 0, np.zeros((0, 0), dtype=bool), tuple(mask.shape))  # type: ignore[arg-type]
        r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
        return cls(int(r0), int(c0), mask[r0:r1, c0:c1].copy(), tuple(mask.shape))  # type: ignore[arg-type]

    def full(self) -> np.ndarray:
        """The (H, W) bool mask."""
        out = np.zeros(self.shape, dtype=bool)
        h, w = self.crop.shape
        out[self.row : self.row + h, self.col : self.col + w] = self.crop
        return out


@dataclass
class ObjectObservation:
    """One observed object.

    Attributes:
        node: node id (the segmenter's; the same id as in the scene graph and the goal scene).
        cls: class name from :mod:`sgbot.base.vocab`.
        points: ``(N, 3)`` float64 points on the visible surface, world frame, metres (views fused,
            outliers removed, voxel-downsampled).
        box: ``(7,)`` ``[l, w, h, cx, cy, cz, yaw]`` fitted to ``points`` (:func:`box_from_points`).
        pixels: mask pixels per view (0 where the object was not seen).
        on_table: whether the box centre lies over the table top and its bottom near the top.
        confidence: the segmenter's confidence in the class, in ``[0, 1]`` (1 for ground truth;
            the vote of the views for per-frame segmenters, :mod:`sgbot.observe.association`).
        masks: ``{view: MaskCrop}``, the object's pixels in each view that saw it.
    """

    node: int
    cls: str
    points: np.ndarray
    box: np.ndarray
    pixels: tuple[int, ...] = ()
    on_table: bool = True
    confidence: float = 1.0
    masks: dict[int, MaskCrop] = field(default_factory=dict, repr=False)

    @property
    def centroid(self) -> np.ndarray:
        """(3,) mean of the points, metres."""
        return self.points.mean(axis=0)


@dataclass
class Observation:
    """What the robot sees of one table state.

    Attributes:
        objects: ``{node: ObjectObservation}``.
        frames: the frames it was made from.
        table: the table top.
        meta: timings (``seconds`` per stage), ``dropped`` node ids, and the settings used.
    """

    objects: dict[int, ObjectObservation]
    frames: list[Any]
    table: TableSpec
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def classes(self) -> dict[int, str]:
        """``{node: cls}`` of the observed objects."""
        return {n: o.cls for n, o in self.objects.items()}

    def boxes(self) -> dict[int, np.ndarray]:
        """``{node: box (7,)}``."""
        return {n: o.box for n, o in self.objects.items()}

    def __len__(self) -> int:
        return len(self.objects)


def segmenter_output(masks: Any, shape: tuple[int, int]) -> dict[int, tuple[np.ndarray, str, float]]:
    """A segmenter's answer checked and made uniform: ``{id: (mask (H, W) bool, cls, confidence)}``
    (a ``(mask, cls)`` pair has confidence 1)."""
    if not isinstance(masks, Mapping):
        raise ValueError(
            f"segmenter: segment(frame) must return a mapping {{id: (mask, cls)}}, got {type(masks).__name__}"
        )
    out: dict[int, tuple[np.ndarray, str, float]] = {}
    for node, value in masks.items():
        if not isinstance(value, (tuple, list)) or len(value) not in (2, 3):
            raise ValueError(
                f"segmenter: the value of id {node} must be (mask, cls) or (mask, cls, confidence)"
            )
        mask = np.asarray(value[0])
        if mask.shape != shape or mask.dtype != np.bool_:
            raise ValueError(
                f"segmenter: mask of node {node} must be an (H, W) = {shape} bool image, "
                f"got shape {mask.shape} dtype {mask.dtype}"
            )
        confidence = float(value[2]) if len(value) == 3 else 1.0
        if not 0.0 <= confidence <= 1.0:
            raise ValueError(f"segmenter: confidence of id {node} must be in [0, 1], got {confidence!r}")
        out[int(node)] = (mask, str(value[1]), confidence)
    return out


def _labels_of(masks: Mapping[int, tuple[np.ndarray, str, float]], shape: tuple[int, int]) -> np.ndarray:
    labels = np.full(shape, -1, dtype=np.int32)
    for node in sorted(masks):
        labels[masks[node][0]] = node
    return labels


def observe(
    frames: Sequence[Any] | Any,
    segmenter: Segmenter,
    *,
    table: TableSpec | None = None,
    erode_pixels: int = 1,
    keep_fraction: float = 0.5,
    depth_range: tuple[float, float] = (0.2, 1.8),
    voxel_size: float = 0.003,
    outlier_neighbours: int = 16,
    outlier_std_ratio: float = 2.0,
    min_points: int = 10,
    num_threads: int = 1,
) -> Observation:
    """Observe one table state from its views (see the module docstring).

    Args:
        frames: one :class:`~sgbot.sim.camera.Frame` or a sequence of them (the views of one
            state; each with ``depth``, ``K`` and ``T_world_camera``).
        segmenter: anything with ``segment(frame) -> {id: (mask, cls)}`` or ``{id: (mask, cls,
            confidence)}``. Its ids are node ids stable across the views unless it says
            ``stable_ids = False`` (a learned or geometric segmenter numbers every frame afresh):
            then the views are joined in 3-D (:func:`sgbot.observe.association.associate_views`)
            and the objects are numbered 1..N from left to right (world x).
        table: the table top (default :data:`sgbot.scene.table.DEFAULT_TABLE`).
        erode_pixels: mask border erosion radius, pixels (0 keeps every pixel).
        keep_fraction: an object whose erosion would keep less than this share of its points in a
            view (a thin object, e.g. a spoon handle 2 pixels wide) is taken without erosion there.
        depth_range: ``(min, max)`` metres kept (the authors' 0.2-1.8 m).
        voxel_size: voxel edge of the downsampling, metres (0 disables it).
        outlier_neighbours, outlier_std_ratio: statistical outlier removal (``outlier_neighbours``
            0 disables it).
        min_points: objects with fewer points at the end are left out.
        num_threads: threads of the outlier filter.

    Returns:
        An :class:`Observation`; ``meta["seconds"]`` holds the time of each stage.
    """
    if not isinstance(frames, (list, tuple)):
        frames = [frames]
    frames = list(frames)
    if not frames:
        raise ValueError("frames: expected at least one frame")
    if not hasattr(segmenter, "segment"):
        raise ValueError(f"segmenter: expected an object with segment(frame), got {type(segmenter).__name__}")
    as_int(erode_pixels, "erode_pixels", minimum=0)
    if not (0.0 <= keep_fraction <= 1.0):
        raise ValueError(f"keep_fraction: expected a share in [0, 1], got {keep_fraction!r}")
    if not (voxel_size >= 0 and math.isfinite(voxel_size)):
        raise ValueError(f"voxel_size: expected metres >= 0, got {voxel_size!r}")
    as_int(min_points, "min_points", minimum=1)
    table = DEFAULT_TABLE if table is None else table
    stable = bool(getattr(segmenter, "stable_ids", True))
    per_view, view_masks, t_seg, t_bp = _segment_views(
        frames, segmenter, depth_range, int(erode_pixels), keep_fraction, min_points
    )
    t2 = time.perf_counter()
    groups = _by_node(per_view) if stable else _by_association(per_view)
    t3 = time.perf_counter()
    objects: dict[int, ObjectObservation] = {}
    dropped: list[int] = []
    for node in sorted(groups):
        group = groups[node]
        P = _fused(
            [m.points for m in group.members], voxel_size, outlier_neighbours, outlier_std_ratio, num_threads
        )
        if len(P) < min_points:
            dropped.append(node)
            continue
        box = box_from_points(P, table)
        on = bool(
            table.xmin <= box[3] <= table.xmax
            and table.ymin <= box[4] <= table.ymax
            and abs((box[5] - box[2] / 2) - table.height) < 0.03
        )
        cls, confidence = group.vote()
        pixels = [0] * len(frames)
        crops = {}
        for m in group.members:
            pixels[m.view] += m.pixels
            crops[m.view] = MaskCrop.of(view_masks[m.view][m.label])
        objects[node] = ObjectObservation(node, cls, P, box, tuple(pixels), on, confidence, crops)
    t4 = time.perf_counter()
    meta = {
        "seconds": {"segment": t_seg, "backproject": t_bp, "associate": t3 - t2, "filter": t4 - t3},
        "dropped": dropped,
        "views": len(frames),
        "stable_ids": stable,
        "settings": {
            "erode_pixels": int(erode_pixels),
            "keep_fraction": float(keep_fraction),
            "depth_range": list(depth_range),
            "voxel_size": float(voxel_size),
            "outlier_neighbours": int(outlier_neighbours),
            "outlier_std_ratio": float(outlier_std_ratio),
            "min_points": int(min_points),
        },
    }
    return Observation(objects, frames, table, meta)


def _segment_views(
    frames: Sequence[Any],
    segmenter: Segmenter,
    depth_range: tuple[float, float],
    erode_pixels: int,
    keep_fraction: float,
    min_points: int,
) -> tuple[list[list[ViewInstance]], list[dict[int, np.ndarray]], float, float]:
    """Steps 1-2 for every view: its instances with world points, its masks, and the seconds spent
    segmenting and back-projecting."""
    t_seg = t_bp = 0.0
    per_view: list[list[ViewInstance]] = []
    view_masks: list[dict[int, np.ndarray]] = []
    for v, frame in enumerate(frames):
        t0 = time.perf_counter()
        depth = np.asarray(frame.depth)
        masks = segmenter_output(segmenter.segment(frame), depth.shape[:2])
        t1 = time.perf_counter()
        t_seg += t1 - t0
        view_masks.append({n: m[0] for n, m in masks.items()})
        if not masks:
            per_view.append([])
            continue
        labels = _labels_of(masks, depth.shape[:2])
        seen = _view_clouds(frame, depth, labels, masks, depth_range, erode_pixels, keep_fraction, min_points)
        per_view.append(
            [
                ViewInstance(v, n, pts, masks[n][1], masks[n][2], int(np.count_nonzero(labels == n)))
                for n, pts in seen.items()
            ]
        )
        t_bp += time.perf_counter() - t1
    return per_view, view_masks, t_seg, t_bp


def _by_node(per_view: Sequence[Sequence[ViewInstance]]) -> dict[int, FusedInstance]:
    """Views joined by the segmenter's node ids (stable across views)."""
    groups: dict[int, FusedInstance] = {}
    for instances in per_view:
        for m in instances:
            groups.setdefault(m.label, FusedInstance()).members.append(m)
    return groups


def _by_association(per_view: Sequence[Sequence[ViewInstance]]) -> dict[int, FusedInstance]:
    """Views joined in 3-D; objects numbered 1..N by world x (then y), so that a table gives the
    same ids whatever order the segmenter listed its instances in."""
    fused = merge_fragments(associate_views(per_view), views=len(per_view))
    order = sorted(fused, key=lambda f: tuple(np.round(f.points.mean(axis=0)[:2], 4)))
    return {i + 1: f for i, f in enumerate(order)}


def _view_clouds(
    frame: Any,
    depth: np.ndarray,
    labels: np.ndarray,
    masks: Mapping[int, Any],
    depth_range: tuple[float, float],
    erode_pixels: int,
    keep_fraction: float,
    min_points: int,
) -> dict[int, np.ndarray]:
    """Step 2 for one view: ``{node: (N, 3) world points}`` of the segmented objects it sees,
    eroded where that keeps enough of the object (see :func:`observe`)."""
    T = frame.T_world_camera
    eroded = (
        geometry.backproject(
            depth,
            frame.K,
            T_world_camera=T,
            depth_range=depth_range,
            labels=labels,
            erode_pixels=erode_pixels,
        )
        if erode_pixels
        else {}
    )
    full = geometry.backproject(depth, frame.K, T_world_camera=T, depth_range=depth_range, labels=labels)
    out = {}
    for node in masks:
        pts = full.get(node)
        if erode_pixels:
            kept = eroded.get(node)
            if (
                kept is not None
                and pts is not None
                and len(kept) >= max(min_points, keep_fraction * len(pts))
            ):
                pts = kept
        if pts is None or len(pts) == 0:
            continue
        out[node] = np.array(pts)
    return out


def _fused(
    views: Sequence[np.ndarray],
    voxel_size: float,
    outlier_neighbours: int,
    outlier_std_ratio: float,
    num_threads: int,
) -> np.ndarray:
    """Step 3 for one object: its views' points joined, outliers removed, voxel-downsampled."""
    P = np.concatenate(views, axis=0)
    if outlier_neighbours and len(P) > outlier_neighbours:
        P, _ = geometry.remove_statistical_outliers(
            P, k=int(outlier_neighbours), std_ratio=outlier_std_ratio, num_threads=num_threads
        )
    if voxel_size > 0 and len(P):
        P = geometry.voxel_downsample(P, voxel_size)
    return P


def observed_objects(observation: Any) -> dict[int, Any]:
    """``{node: object}`` of an observation-like object, checked: ``.objects`` maps int node ids
    to objects with ``cls``, ``points`` and ``box``, and ``.table`` is set (the contract the
    imagination and the baselines read)."""
    objs = getattr(observation, "objects", None)
    if not isinstance(objs, Mapping):
        raise ValueError(
            "observation: expected an object with .objects {node: ObjectObservation} and .table, "
            f"got {type(observation).__name__}"
        )
    if getattr(observation, "table", None) is None:
        raise ValueError("observation: .table (a TableSpec) is missing")
    out = {}
    for n, o in objs.items():
        as_int(n, "observation.objects: a key (node id)")
        for attr in ("cls", "points", "box"):
            if not hasattr(o, attr):
                raise ValueError(f"observation.objects[{n}]: has no .{attr}")
        out[int(n)] = o
    return out
