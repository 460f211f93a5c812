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
   needed), then **filter** with statistical outlier removal (:func:`sgbot.remove_statistical_outliers`)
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
from sgbot.observe.segmenters import Segmenter
from sgbot.scene.table import DEFAULT_TABLE, TableSpec

__all__ = [
    "ObjectObservation",
    "Observation",
    "observe",
    "observed_objects",
    "box_from_points",
    "min_area_rectangle",
]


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
    """

    node: int
    cls: str
    points: np.ndarray
    box: np.ndarray
    pixels: tuple[int, ...] = ()
    on_table: bool = True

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


def _convex_hull_2d(xy: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain: (H, 2) hull vertices counter-clockwise (collinear points dropped)."""
    pts = np.unique(xy, axis=0)
    if len(pts) <= 2:
        return pts

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    lower: list[np.ndarray] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[np.ndarray] = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def min_area_rectangle(xy: np.ndarray) -> tuple[float, float, float, float, float]:
    """The minimum-area rectangle around 2-D points (rotating calipers over the hull edges).

    Args:
        xy: ``(N, 2)`` points, metres (N >= 1).

    Returns:
        ``(l, w, cx, cy, yaw)``: side lengths with ``l >= w``, the centre, and the heading of the
        ``l`` side in ``[-pi/2, pi/2)`` radians. For fewer than 3 distinct points (or collinear
        ones) the principal axis of the points gives the heading.
    """
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) == 0:
        raise ValueError(f"xy: expected an (N, 2) array with N >= 1, got shape {xy.shape}")
    hull = _convex_hull_2d(xy)
    if len(hull) >= 3:
        edges = np.roll(hull, -1, axis=0) - hull
        angles = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2))
        c, s = np.cos(angles), np.sin(angles)
        # hull points in each candidate frame: u along the edge, v across
        u = hull[:, 0][None, :] * c[:, None] + hull[:, 1][None, :] * s[:, None]
        v = -hull[:, 0][None, :] * s[:, None] + hull[:, 1][None, :] * c[:, None]
        area = (u.max(1) - u.min(1)) * (v.max(1) - v.min(1))
        k = int(np.argmin(area))
        a = float(angles[k])
    else:
        centred = xy - xy.mean(axis=0)
        if len(xy) >= 2 and np.abs(centred).max() > 0:
            _, _, vt = np.linalg.svd(centred, full_matrices=False)
            a = math.atan2(vt[0, 1], vt[0, 0])
        else:
            a = 0.0
    c, s = math.cos(a), math.sin(a)
    u = xy[:, 0] * c + xy[:, 1] * s
    v = -xy[:, 0] * s + xy[:, 1] * c
    du, dv = float(u.max() - u.min()), float(v.max() - v.min())
    mu, mv = (u.max() + u.min()) / 2, (v.max() + v.min()) / 2
    cx, cy = mu * c - mv * s, mu * s + mv * c
    if dv > du:  # make l the long side: its heading is a + pi/2
        du, dv = dv, du
        a += math.pi / 2
    yaw = (a + math.pi / 2) % math.pi - math.pi / 2
    return du, dv, float(cx), float(cy), float(yaw)


def box_from_points(
    points: np.ndarray, table: TableSpec | None = None, *, ground_tolerance: float = 0.06
) -> np.ndarray:
    """A box ``[l, w, h, cx, cy, cz, yaw]`` around an object's observed points.

    The footprint is the minimum-area rectangle of the points projected on the table plane
    (world xy; :func:`min_area_rectangle`), so ``yaw`` is the heading of the rectangle's long side,
    in ``[-pi/2, pi/2)``, and ``l >= w``. A partial view misses the object's bottom: when the lowest
    point is within ``ground_tolerance`` metres above the table top, the box is extended down to
    the top (the object stands on it). ``h`` and ``cz`` come from that z range.

    Args:
        points: ``(N, 3)`` world points, metres (N >= 1).
        table: the table (``None``: no extension to the top).
        ground_tolerance: metres.
    """
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) == 0:
        raise ValueError(f"points: expected an (N, 3) array with N >= 1, got shape {P.shape}")
    l, w, cx, cy, yaw = min_area_rectangle(P[:, :2])
    z0, z1 = float(P[:, 2].min()), float(P[:, 2].max())
    if table is not None and table.height <= z0 + 1e-3 and z0 - table.height <= ground_tolerance:
        z0 = float(table.height)
    elif table is not None and z0 < table.height < z1:
        z0 = float(table.height)  # noise below the top
    return np.array([l, w, z1 - z0, cx, cy, (z0 + z1) / 2, yaw])


def _labels_of(masks: Mapping[int, tuple[np.ndarray, str]], shape: tuple[int, int]) -> np.ndarray:
    labels = np.full(shape, -1, dtype=np.int32)
    for node in sorted(masks):
        mask = np.asarray(masks[node][0])
        if mask.shape != shape or mask.dtype != np.bool_:
            raise ValueError(
                f"segmenter: mask of node {node} must be an (H, W) = {shape} bool image, "
                f"got shape {mask.shape} dtype {mask.dtype}"
            )
        labels[mask] = node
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
        segmenter: anything with ``segment(frame) -> {node: (mask, cls)}``.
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
    t_seg = t_bp = 0.0
    clouds: dict[int, list[np.ndarray]] = {}
    classes: dict[int, str] = {}
    pixels: dict[int, list[int]] = {}
    for v, frame in enumerate(frames):
        t0 = time.perf_counter()
        masks = segmenter.segment(frame)
        t1 = time.perf_counter()
        t_seg += t1 - t0
        if not masks:
            continue
        depth = np.asarray(frame.depth)
        labels = _labels_of(masks, depth.shape[:2])
        seen = _view_clouds(
            frame, depth, labels, masks, depth_range, int(erode_pixels), keep_fraction, min_points
        )
        for node, pts in seen.items():
            clouds.setdefault(node, []).append(pts)
            classes.setdefault(node, masks[node][1])
            pixels.setdefault(node, [0] * len(frames))[v] = int(np.count_nonzero(labels == node))
        t_bp += time.perf_counter() - t1
    t2 = time.perf_counter()
    objects: dict[int, ObjectObservation] = {}
    dropped: list[int] = []
    for node in sorted(clouds):
        P = _fused(clouds[node], voxel_size, outlier_neighbours, outlier_std_ratio, num_threads)
        if len(P) < min_points:
            dropped.append(node)
            continue
        box = box_from_points(P, table)
        on = bool(
            table.xmin <= box[3] <= table.xmax
            and table.ymin <= box[4] <= table.ymax
            and abs((box[5] - box[2] / 2) - table.height) < 0.03
        )
        objects[node] = ObjectObservation(node, classes[node], P, box, tuple(pixels[node]), on)
    t3 = time.perf_counter()
    meta = {
        "seconds": {"segment": t_seg, "backproject": t_bp, "filter": t3 - t2},
        "dropped": dropped,
        "views": len(frames),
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
