"""Depth back-projection and point-cloud filters (C++ kernels).

Frames: the camera frame is OpenCV's (x right, y down, z forward, metres); world is z-up. ``T_a_b`` is a
4x4 matrix mapping points from frame b into frame a. Points are (N, 3) float64 arrays.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from sgbot import _core
from sgbot.base.checks import as_int, as_matrix, as_points, as_positive, as_rigid, as_threads

__all__ = [
    "backproject",
    "voxel_downsample",
    "remove_statistical_outliers",
    "farthest_point_sample",
    "transform_points",
]


def _depth_arg(depth: Any) -> np.ndarray:
    array = np.asarray(depth)
    if array.ndim != 2 or 0 in array.shape:
        raise ValueError(f"depth must be a non-empty (H, W) image, got shape {array.shape}")
    if array.dtype == np.uint16:
        return np.ascontiguousarray(array)
    if array.dtype.kind == "f":
        return np.ascontiguousarray(array, dtype=np.float32)
    raise TypeError(f"depth must be float (metres) or uint16 (units of depth_scale), got dtype {array.dtype}")


def _K_arg(K: Any) -> np.ndarray:
    K = as_matrix(K, "K", (3, 3))
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise ValueError(
            f"K must have positive focal lengths K[0,0] and K[1,1], got fx={K[0, 0]}, fy={K[1, 1]}"
        )
    if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        raise ValueError(f"K must be upper triangular with last row [0, 0, 1], got {K.tolist()}")
    return K


def backproject(
    depth: np.ndarray,
    K: np.ndarray,
    *,
    T_world_camera: np.ndarray | None = None,
    depth_range: tuple[float, float] = (0.2, 1.8),
    depth_scale: float | None = None,
    labels: np.ndarray | None = None,
    erode_pixels: int = 0,
    ignore_labels: Iterable[int] = (),
) -> np.ndarray | dict[int, np.ndarray]:
    """Back-projects a depth image to 3-D points, optionally split per instance label in one pass.

    Args:
        depth: (H, W) depth along the camera's z axis: float (metres) or uint16 (units of
            ``depth_scale``, default 0.001 m, i.e. millimetres). NaN, inf and out-of-range pixels are
            dropped, so holes need no pre-processing; an all-zero image gives no points.
        K: (3, 3) intrinsics [[fx, s, cx], [0, fy, cy], [0, 0, 1]], pixels. Pixel (u, v) (column, row)
            has its centre at (u, v) (OpenCV); for a renderer that puts pixel centres at (u+0.5, v+0.5),
            such as PyBullet with cx = W/2, pass cx - 0.5 and cy - 0.5.
        T_world_camera: optional (4, 4) camera pose; points come back in the world frame when given,
            in the camera frame otherwise.
        depth_range: (min, max) metres; pixels outside are dropped (default 0.2-1.8 m, the authors').
        depth_scale: metres per depth unit; default 1.0 for float depth and 0.001 for uint16.
        labels: optional (H, W) integer instance image of the same size. Negative labels are
            background. With labels the result is ``{label: (N_i, 3)}`` sorted by label.
        erode_pixels: with labels, drop pixels whose (2r+1)^2 window touches another label or
            background: the flying pixels at mask borders (0 keeps all).
        ignore_labels: labels to treat as background (e.g. the table or the robot).

    Returns:
        (N, 3) float64 points in row-major pixel order, or a dict of them per label.
    """
    depth = _depth_arg(depth)
    K = _K_arg(K)
    T = None if T_world_camera is None else as_rigid(T_world_camera, "T_world_camera")
    if len(depth_range) != 2:
        raise ValueError(f"depth_range must be (min, max) in metres, got {depth_range!r}")
    lo, hi = float(depth_range[0]), float(depth_range[1])
    if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo < hi):
        raise ValueError(f"depth_range must be finite with 0 <= min < max (metres), got {depth_range!r}")
    scale = (
        (0.001 if depth.dtype == np.uint16 else 1.0)
        if depth_scale is None
        else as_positive(depth_scale, "depth_scale")
    )
    if labels is None:
        if erode_pixels:
            raise ValueError("erode_pixels needs labels: erosion works on instance mask borders")
        return _core._backproject(depth, K, T, lo, hi, scale)
    labels_array = np.asarray(labels)
    if labels_array.dtype.kind not in "iu":
        raise TypeError(f"labels must be an integer image, got dtype {labels_array.dtype}")
    if labels_array.shape != depth.shape:
        raise ValueError(f"labels must have the depth's shape {depth.shape}, got {labels_array.shape}")
    if labels_array.dtype != np.int32:
        info = np.iinfo(np.int32)
        if labels_array.size and (labels_array.max() > info.max or labels_array.min() < info.min):
            raise ValueError("labels must fit in int32")
    labels_array = np.ascontiguousarray(labels_array, dtype=np.int32)
    erode = as_int(erode_pixels, "erode_pixels", minimum=0)
    ignore = [int(label) for label in ignore_labels]
    points, found, offsets = _core._backproject_instances(
        depth, labels_array, K, T, lo, hi, scale, erode, ignore
    )
    # Views into one buffer: no copy per instance.
    return {int(label): points[offsets[k] : offsets[k + 1]] for k, label in enumerate(found.tolist())}


def voxel_downsample(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """Centroid of the points in each occupied voxel.

    Args:
        points: (N, 3) points, metres, any frame.
        voxel_size: voxel edge in metres (> 0); voxels are the cubes [i, i+1) * voxel_size.

    Returns:
        (M, 3) float64 centroids, M <= N, ordered by each voxel's first point in the input:
        deterministic for a given input.
    """
    size = as_positive(voxel_size, "voxel_size")
    return _core._voxel_downsample(as_points(points, "points"), size)


def remove_statistical_outliers(
    points: np.ndarray, k: int = 20, std_ratio: float = 2.0, *, num_threads: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Drops points far from their neighbours (PCL's StatisticalOutlierRemoval rule).

    A point is kept when the mean distance to its ``k`` nearest neighbours is at most
    mean + std_ratio * std of that statistic over the cloud. Clouds of k points or fewer are kept whole.

    Returns:
        (kept points (M, 3), their indices into ``points`` (M,) int64), both in input order.
    """
    kept, index, _ = _core._remove_statistical_outliers(
        as_points(points, "points"),
        as_int(k, "k", minimum=1),
        as_positive(std_ratio, "std_ratio", allow_zero=True),
        as_threads(num_threads),
    )
    return kept, index


def farthest_point_sample(points: np.ndarray, count: int, *, start_index: int = 0) -> np.ndarray:
    """Indices of ``count`` points by farthest-point sampling, starting at ``start_index``.

    Deterministic (ties go to the lower index). When ``count`` > N the result still has ``count``
    entries: the full FPS order of all N points, then repeated from its start, so a model input of a
    fixed size can always be filled.

    Returns:
        (count,) int64 indices into ``points``.
    """
    pts = as_points(points, "points")
    count = as_int(count, "count", minimum=0)
    if count and pts.shape[0] == 0:
        raise ValueError("points must hold at least one point to sample from, got an empty (0, 3) array")
    start = as_int(start_index, "start_index", minimum=0)
    if count and start >= pts.shape[0]:
        raise ValueError(f"start_index must be < N = {pts.shape[0]}, got {start}")
    return _core._farthest_point_sampling(pts, count, start)


def transform_points(T_a_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Maps (N, 3) points from frame b into frame a with the 4x4 transform ``T_a_b``."""
    T = as_matrix(T_a_b, "T_a_b", (4, 4))
    pts = as_points(points_b, "points_b")
    return pts @ T[:3, :3].T + T[:3, 3]
