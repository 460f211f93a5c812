"""Geometric segmentation (C++ kernels): a RANSAC plane fit and the table-top segmentation of an RGB-D
frame into the table and the objects standing on it.

Frames and units: the camera frame is OpenCV's (x right, y down, z forward), metres; depth is metres
along the optical axis; RGB is uint8. A plane ``(a, b, c, d)`` (or ``normal``, ``offset``) holds the
points ``p`` with ``n . p + d = 0``, ``n`` a unit vector; ``n . p + d`` is then the signed distance of
``p`` from it, positive on the side of the viewpoint (for ``segment_tabletop``: the camera, so a height
above the table).

The plane fit is PCL's sample-consensus segmentation (``SACMODEL_PLANE``, or
``SACMODEL_PERPENDICULAR_PLANE`` with an ``axis``), run on one thread with PCL's constant seed and then
refit by least squares on its inliers: the same input and ``seed`` give the same plane, every time.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgbot import _core
from sgbot.base.checks import ArgumentTypeError, as_int, as_matrix, as_positive, as_threads

__all__ = ["PlaneFit", "fit_plane", "TabletopSegmentation", "segment_tabletop"]

MAX_SEED = 2**64 - 1  # the native seed is a uint64


@dataclass(frozen=True)
class PlaneFit:
    """A plane ``normal . p + offset = 0`` and the indices of the points within the fit's distance."""

    normal: np.ndarray  # (3,) float64, unit, towards the viewpoint
    offset: float  # metres
    inliers: np.ndarray  # (M,) int64, ascending

    @property
    def coefficients(self) -> np.ndarray:
        """(4,) float64 ``(a, b, c, d)``."""
        return np.append(self.normal, self.offset)


@dataclass(frozen=True)
class TabletopSegmentation:
    """The result of :func:`segment_tabletop` for one (H, W) frame.

    Attributes:
        labels: (H, W) int32: -1 for pixels that are not an object (table, background, no depth),
            0..count-1 for the clusters, the largest first.
        heights: (H, W) float32 metres above the table plane (negative below it), NaN where no depth.
        plane: (4,) float64 ``(a, b, c, d)`` of the table in the camera frame, unit normal pointing up
            (towards the camera, so d > 0).
        table_mask: (H, W) bool: pixels within ``plane_distance`` of the plane that are not an object.
        count: the number of clusters.
        table_colour: (3,) float64 median RGB of the table pixels, or None without ``rgb``.
        seconds: wall time of the native call (back-projection included).
    """

    labels: np.ndarray
    heights: np.ndarray
    plane: np.ndarray
    table_mask: np.ndarray
    count: int
    table_colour: np.ndarray | None
    seconds: float

    def masks(self) -> list[np.ndarray]:
        """One (H, W) bool mask per cluster, in label order."""
        return [self.labels == k for k in range(self.count)]


def _vector(value: Any, name: str, length: int) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ArgumentTypeError(f"{name} must be {length} numbers, got {value!r}") from None
    return as_matrix(array, name, (length,))


def _vector_or_none(value: Any, name: str, length: int) -> np.ndarray | None:
    if value is None:
        return None
    vector = _vector(value, name, length)
    if not np.linalg.norm(vector[:3]) > 0:
        raise ValueError(f"{name} must have a non-zero {'normal (a, b, c)' if length == 4 else 'direction'}")
    return vector


def fit_plane(
    points: np.ndarray,
    *,
    distance: float = 0.01,
    iterations: int = 200,
    axis: Sequence[float] | None = None,
    max_angle_deg: float = 15.0,
    viewpoint: Sequence[float] = (0.0, 0.0, 0.0),
    seed: int = 0,
    refine_iterations: int = 2,
) -> PlaneFit:
    """The dominant plane of a cloud by RANSAC (PCL), refit by least squares on its inliers.

    Args:
        points: (N, 3) points, metres, any frame; rows with NaN or inf are ignored.
        distance: metres: a point within this of the plane is an inlier (RANSAC and the refits). The
            default suits a depth camera's few millimetres of noise.
        iterations: RANSAC iterations at most (PCL stops earlier once it is 99 % sure).
        axis: optional direction: the plane's normal must lie within ``max_angle_deg`` of it (either
            sign), e.g. "up" to find a table rather than a wall.
        max_angle_deg: the cone around ``axis``, degrees in (0, 90].
        viewpoint: (3,) point the normal points towards (the camera's origin by default).
        seed: reorders the candidates that PCL's fixed-seed sampler draws from: another seed, another
            (equally valid) RANSAC run.
        refine_iterations: least-squares refits, each on the inliers of the previous plane (0 keeps
            RANSAC's plane).

    Returns:
        :class:`PlaneFit`: the unit normal, the offset and the ascending inlier indices
        (``|normal . p + offset| <= distance``).

    Raises:
        ValueError: for bad arguments, or "no plane found" when fewer than 3 finite points are given
            or RANSAC finds no plane (none within ``max_angle_deg`` of ``axis``).
    """
    pts = np.asarray(points)
    if pts.dtype.kind not in "fiu":
        raise ArgumentTypeError(f"points must hold real numbers, got dtype {pts.dtype}")
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    view = _vector(viewpoint, "viewpoint", 3)
    normal, offset, inliers = _core._fit_plane(
        pts,
        as_positive(distance, "distance"),
        as_int(iterations, "iterations", minimum=1),
        _vector_or_none(axis, "axis", 3),
        _angle_arg(max_angle_deg),
        view,
        as_int(seed, "seed", minimum=0, maximum=MAX_SEED),
        as_int(refine_iterations, "refine_iterations", minimum=0),
    )
    return PlaneFit(normal=normal, offset=float(offset), inliers=inliers)


def _angle_arg(max_angle_deg: float) -> float:
    angle = as_positive(max_angle_deg, "max_angle_deg")
    if angle > 90.0:
        raise ValueError(f"max_angle_deg must be in (0, 90] degrees, got {max_angle_deg!r}")
    return angle


def _depth_arg(depth: Any) -> np.ndarray:
    array = np.asarray(depth)
    if array.dtype.kind != "f":
        raise ArgumentTypeError(
            f"depth must be a float image in metres (0 or NaN = no depth), got dtype {array.dtype}"
        )
    if array.ndim != 2 or 0 in array.shape:
        raise ValueError(f"depth must be a non-empty (H, W) image, got shape {array.shape}")
    return np.ascontiguousarray(array, dtype=np.float32)


def _pinhole_arg(K: Any) -> np.ndarray:
    K = as_matrix(K, "K", (3, 3))
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise ValueError(
            f"K must be a pinhole matrix with fx = K[0,0] > 0 and fy = K[1,1] > 0, got {K.tolist()}"
        )
    if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        raise ValueError(
            f"K must be a pinhole matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]], got {K.tolist()}"
        )
    return K


def _rgb_arg(rgb: Any, shape: tuple[int, int]) -> np.ndarray | None:
    if rgb is None:
        return None
    array = np.asarray(rgb)
    if array.dtype != np.uint8:
        raise ArgumentTypeError(f"rgb must be a uint8 (H, W, 3) image, got dtype {array.dtype}")
    if array.ndim != 3 or array.shape[2] != 3:
        raise ValueError(f"rgb must have shape (H, W, 3), got {array.shape}")
    if array.shape[:2] != shape:
        raise ValueError(f"rgb has size {array.shape[:2]} but depth has {shape}: they must be the same size")
    return np.ascontiguousarray(array)


def _range_arg(depth_range: Sequence[float]) -> tuple[float, float]:
    if len(depth_range) != 2:
        raise ValueError(f"depth_range must be (min, max) in metres, got {depth_range!r}")
    lo, hi = float(depth_range[0]), float(depth_range[1])
    if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo < hi):
        raise ValueError(f"depth_range must be finite with 0 <= min < max (metres), got {depth_range!r}")
    return lo, hi


def segment_tabletop(
    depth: np.ndarray,
    K: np.ndarray,
    *,
    rgb: np.ndarray | None = None,
    plane: Sequence[float] | None = None,
    axis: Sequence[float] | None = None,
    max_angle_deg: float = 15.0,
    depth_range: tuple[float, float] = (0.2, 1.8),
    plane_distance: float = 0.01,
    plane_iterations: int = 200,
    sample_stride: int = 8,
    min_table_share: float = 0.05,
    max_height: float = 0.5,
    certain_height: float = 0.012,
    min_height: float = 0.0015,
    colour_min_height: float = 0.0005,
    colour_distance: float | None = 40.0,
    smooth_pixels: int = 2,
    neighbour_distance: float = 0.02,
    edge_chroma: float | None = 0.06,
    min_pixels: int = 50,
    seed: int = 0,
    num_threads: int = 1,
) -> TabletopSegmentation:
    """Segments an RGB-D frame of a table top into the table plane and clusters of what stands on it.

    Steps (all in C++, the GIL released): back-project the valid depth; fit the dominant plane by RANSAC
    on every ``sample_stride``-th pixel of every such row and refit it by least squares on all its
    inlier pixels (or take ``plane``); heights above it; the object pixels; connected components on the
    pixel grid whose 4-neighbours join when closer than ``neighbour_distance`` in 3-D (and, with
    ``rgb``, of similar chromaticity); clusters below ``min_pixels`` dropped.

    A pixel is an object pixel when its height is in [-plane_distance, max_height) and

    * its height exceeds ``certain_height``, or
    * its 5x5 median height (``smooth_pixels`` 2; 3x3 for 1) exceeds ``min_height``, or
    * (with ``rgb``) its colour is more than ``colour_distance`` from the table's median colour and its
      median height exceeds ``colour_min_height``.

    The median tests find flat things: cutlery 3-5 mm high survives 3 mm of depth noise per pixel,
    which a per-pixel threshold cannot tell from the table; the colour test keeps their thin parts.

    Args:
        depth: (H, W) float depth in metres along the optical axis; 0, NaN and values outside
            ``depth_range`` mean no depth.
        K: (3, 3) pinhole intrinsics [[fx, s, cx], [0, fy, cy], [0, 0, 1]], pixels, OpenCV pixel
            centres (pixel (u, v) at (u, v)).
        rgb: optional (H, W, 3) uint8 image of the same size: enables the colour cues.
        plane: optional (4,) ``(a, b, c, d)`` of the table in the camera frame: skips RANSAC (normalised
            and turned towards the camera, used as given otherwise).
        axis: optional (3,) "up" direction in the camera frame: the table's normal must lie within
            ``max_angle_deg`` of it. Exclusive with ``plane``.
        max_angle_deg: the cone around ``axis``, degrees in (0, 90].
        depth_range: (min, max) metres of valid depth.
        plane_distance: metres: the table's inlier band (RANSAC, the refit and ``table_mask``); pixels
            further below the plane are never objects.
        plane_iterations: RANSAC iterations at most.
        sample_stride: the RANSAC sample's pixel step (8: 1/64 of the pixels; the refit uses them all).
        min_table_share: the plane must hold this share of the sampled valid pixels, else "no table
            plane found".
        max_height: metres: pixels this high above the table or higher are not objects.
        certain_height, min_height, colour_min_height: metres, the object test above.
        colour_distance: RGB levels (Euclidean) of the colour test; None turns it off.
        smooth_pixels: median window radius: 0 (no smoothing), 1 (3x3) or 2 (5x5).
        neighbour_distance: metres between 4-neighbours of one cluster.
        edge_chroma: neighbours whose chromaticities ``c / (R + G + B + 30)`` differ by this much in
            some channel are not joined, so touching objects of different hues split while the
            differently shaded faces of one object do not; None turns it off.
        min_pixels: smaller clusters are dropped.
        seed: the RANSAC seed (see :func:`fit_plane`).
        num_threads: threads for the per-pixel stages (0: all hardware threads); the result is the
            same for any count.

    Returns:
        :class:`TabletopSegmentation` (labels, heights, plane, table_mask, count, table_colour, seconds).

    Raises:
        ValueError: for bad arguments (naming them), "depth: no valid pixels ..." when no pixel has a
            depth in range, and "no table plane found ..." when RANSAC finds none that holds
            ``min_table_share`` of the sample.
    """
    depth = _depth_arg(depth)
    if plane is not None and axis is not None:
        raise ValueError("plane and axis are exclusive: a given plane skips the fit that axis constrains")
    options = _core._TabletopOptions()
    options.depth_min, options.depth_max = _range_arg(depth_range)
    options.plane = _vector_or_none(plane, "plane", 4)
    options.axis = _vector_or_none(axis, "axis", 3)
    options.max_angle_deg = _angle_arg(max_angle_deg)
    options.plane_distance = as_positive(plane_distance, "plane_distance")
    options.plane_iterations = as_int(plane_iterations, "plane_iterations", minimum=1)
    options.sample_stride = as_int(sample_stride, "sample_stride", minimum=1, maximum=64)
    share = as_positive(min_table_share, "min_table_share", allow_zero=True)
    if share > 1.0:
        raise ValueError(f"min_table_share must be in [0, 1], got {min_table_share!r}")
    options.min_table_share = share
    options.max_height = as_positive(max_height, "max_height")
    options.certain_height = as_positive(certain_height, "certain_height")
    options.min_height = as_positive(min_height, "min_height")
    options.colour_min_height = as_positive(colour_min_height, "colour_min_height")
    options.colour_distance = (
        np.inf if colour_distance is None else as_positive(colour_distance, "colour_distance")
    )
    options.smooth_pixels = as_int(smooth_pixels, "smooth_pixels", minimum=0, maximum=2)
    options.neighbour_distance = as_positive(neighbour_distance, "neighbour_distance")
    options.edge_chroma = np.inf if edge_chroma is None else as_positive(edge_chroma, "edge_chroma")
    options.min_pixels = as_int(min_pixels, "min_pixels", minimum=1)
    options.seed = as_int(seed, "seed", minimum=0, maximum=MAX_SEED)
    options.num_threads = as_threads(num_threads)
    result = _core._segment_tabletop(depth, _pinhole_arg(K), _rgb_arg(rgb, depth.shape), options)
    return TabletopSegmentation(
        labels=result["labels"],
        heights=result["heights"],
        plane=result["plane"],
        table_mask=result["table_mask"].view(np.bool_),
        count=int(result["count"]),
        table_colour=None if rgb is None else result["table_colour"],
        seconds=float(result["seconds"]),
    )
