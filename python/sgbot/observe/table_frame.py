"""The table frame from the depth alone, for frames whose camera pose is unknown.

The dominant plane of the depth (RANSAC, :func:`sgbot.native.segment.segment_tabletop`, PCL's
sample consensus) is the table top. Its frame follows the project's convention
(docs/architecture.md, "Frames and units"):

* **z** up along the plane's normal (towards the camera);
* **x** to the viewer's right: the camera's x axis projected on the plane, then turned by less than
  45 degrees onto the table's edges where the view shows them (the edge pixels of the plane's region
  whose outer neighbours have no depth or lie below the plane, their directions averaged modulo 90
  degrees); **y** = z x x, away from the viewer;
* **origin** at the centre of the table top's visible extent (the plane's inliers, 0.05-99.95
  percentiles along x and y), on the plane. Where the image border cuts the table, the centre is that
  of the part in view: ``TableFrame.sides_seen`` says which edges were seen.

With known poses (``T_world_camera`` given), :func:`table_of_frames` keeps the user's world frame and
only reads the table's height and extent from the plane (its normal must be the world's z within
``max_tilt_deg``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sgbot.native.segment import segment_tabletop
from sgbot.observe.files import CameraFrame
from sgbot.scene.table import TableSpec

__all__ = ["TableFrame", "find_table_frame", "table_of_frames", "SIDES"]

SIDES: tuple[str, ...] = ("left", "right", "front", "back")


@dataclass
class TableFrame:
    """The table found in one frame.

    Attributes:
        T_table_camera: (4, 4) the camera's pose in the table frame (OpenCV camera axes).
        table: the table top in that frame (centred on the origin, height 0).
        plane: (4,) ``[a, b, c, d]`` of the plane in the camera frame (unit normal towards the camera).
        inliers: (H, W) bool, the plane's pixels.
        edge_pixels: how many table-edge pixels set the heading (0: the camera's x axis did).
        sides_seen: the table edges in view (of :data:`SIDES`).
    """

    T_table_camera: np.ndarray
    table: TableSpec
    plane: np.ndarray
    inliers: np.ndarray = field(repr=False)
    edge_pixels: int = 0
    sides_seen: tuple[str, ...] = ()


def _rays(K: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    x = (cols - K[0, 2]) / K[0, 0]
    y = (rows - K[1, 2]) / K[1, 1]
    return np.stack([x, y, np.ones_like(x)], axis=1)


def _on_plane(K: np.ndarray, plane: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Camera-frame points where the pixels' rays meet the plane (less noisy than their depth)."""
    r = _rays(K, rows.astype(np.float64), cols.astype(np.float64))
    denom = r @ plane[:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -plane[3] / denom
    return r * t[:, None]


def _largest_region(mask: np.ndarray) -> np.ndarray:
    import cv2  # deferred: OpenCV loads only where images are processed

    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return mask
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return labels == k


def _edge_pixels(region: np.ndarray, heights: np.ndarray, border: int = 3) -> np.ndarray:
    """(M, 2) row/col of the region's outer boundary pixels that are the table's edge: away from
    the image border, and their outer neighbours have no depth or lie well below the plane."""
    import cv2  # deferred: OpenCV loads only where images are processed

    contours, _ = cv2.findContours(region.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2), dtype=np.int64)
    pts = np.concatenate([c[:, 0, ::-1] for c in contours], axis=0)  # (row, col)
    h, w = region.shape
    keep = (pts[:, 0] >= border) & (pts[:, 0] < h - border) & (pts[:, 1] >= border) & (pts[:, 1] < w - border)
    pts = pts[keep]
    below = ~np.isfinite(heights) | (heights < -0.02)
    ring = cv2.dilate(region.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool) & ~region
    off_table = ring & below
    near = np.zeros(len(pts), dtype=bool)
    for dr in (-3, -2, 2, 3):
        for dc in (-3, -2, 2, 3):
            r = np.clip(pts[:, 0] + dr, 0, h - 1)
            c = np.clip(pts[:, 1] + dc, 0, w - 1)
            near |= off_table[r, c]
    blocked = ring & ~below  # an object in front of the edge, not the edge
    occluded = np.zeros(len(pts), dtype=bool)
    for dr in (-2, 2):
        for dc in (-2, 2):
            r = np.clip(pts[:, 0] + dr, 0, h - 1)
            c = np.clip(pts[:, 1] + dc, 0, w - 1)
            occluded |= blocked[r, c]
    return pts[near & ~occluded]


def _edge_heading(xy: np.ndarray, order_step: int = 6) -> tuple[float, int]:
    """The edges' heading modulo 90 degrees in [-45, 45) degrees (radians) from contour-ordered
    points in the plane, and how many points agreed with it."""
    if len(xy) < 2 * order_step + 10:
        return 0.0, 0
    d = xy[order_step:] - xy[:-order_step]
    length = np.linalg.norm(d, axis=1)
    ok = (length > 1e-3) & (length < 0.1)  # a jump between contour pieces is not a direction
    d, length = d[ok], length[ok]
    if len(d) < 10:
        return 0.0, 0
    theta = np.arctan2(d[:, 1], d[:, 0])
    phi = float(np.angle(np.sum(np.exp(4j * theta)))) / 4
    for _ in range(3):  # refine on the directions that agree (corners and noise drop out)
        diff = np.angle(np.exp(4j * (theta - phi))) / 4
        agree = np.abs(diff) < math.radians(8)
        if agree.sum() < 10:
            return 0.0, 0
        phi += float(np.mean(diff[agree]))
    phi = (phi + math.pi / 4) % (math.pi / 2) - math.pi / 4
    return phi, int(agree.sum())


def _refined_heading(
    ex: np.ndarray, ey: np.ndarray, px: np.ndarray, py: np.ndarray, phi: float, band: float = 0.03
) -> float:
    """The heading refined by straight lines: the edge points near each side of the extent (in the
    frame turned by ``phi``) get a principal direction each; their deviations from ``phi``, weighted
    by points x span (a long straight edge knows its direction best), correct it. Twice."""
    for _ in range(2):
        c, s = math.cos(phi), math.sin(phi)
        eu, ev = c * ex + s * ey, -s * ex + c * ey
        pu, pv = c * px + s * py, -s * px + c * py
        (u0, u1), (v0, v1) = np.percentile(pu, [0.05, 99.95]), np.percentile(pv, [0.05, 99.95])
        deviations, weights = [], []
        for along_u, near in (
            (False, np.abs(eu - u0) < band),
            (False, np.abs(eu - u1) < band),
            (True, np.abs(ev - v0) < band),
            (True, np.abs(ev - v1) < band),
        ):
            if near.sum() < 30:
                continue
            pts = np.stack([eu[near], ev[near]], axis=1)
            pts = pts - pts.mean(axis=0)
            _, _, vt = np.linalg.svd(pts, full_matrices=False)
            d = vt[0] if along_u else np.array([vt[0, 1], -vt[0, 0]])  # a u-direction for both kinds
            dev = math.atan2(d[1], d[0])
            dev = (dev + math.pi / 2) % math.pi - math.pi / 2
            if abs(dev) > math.radians(5):
                continue  # not a straight edge along the side (an object's outline, a corner)
            span = float(np.ptp(pts @ vt[0]))
            deviations.append(dev)
            weights.append(near.sum() * span)
        if not deviations:
            return phi
        phi += float(np.average(deviations, weights=weights))
    return phi


def find_table_frame(
    frame: Any,
    *,
    margin: float = 0.02,
    min_edge_pixels: int = 40,
    min_table_share: float = 0.1,
    depth_range: tuple[float, float] = (0.2, 1.8),
    seed: int = 0,
    segmentation: Any = None,
) -> TableFrame:
    """The table frame of one frame whose pose is unknown (see the module docstring).

    Args:
        frame: ``depth`` (H, W) metres and ``K`` (3, 3) (``rgb`` helps the plane fit ignore nothing;
            it is not needed).
        margin: the table's ``margin`` (objects keep this far inside its edges), metres.
        min_edge_pixels: fewer agreeing edge pixels than this leave the heading to the camera's x.
        min_table_share: the least share of the valid depth pixels the table must cover.
        depth_range: ``(min, max)`` metres of depth taken (the table must lie within it; farther
            surfaces, such as a floor, count as off the table).
        seed: RANSAC seed.
        segmentation: a :func:`~sgbot.native.segment.segment_tabletop` result of this frame to reuse.

    Raises:
        ValueError: no plane in the depth (``no table plane found``), or a plane seen edge-on.
    """
    seg = (
        segmentation
        if segmentation is not None
        else segment_tabletop(frame.depth, frame.K, depth_range=depth_range, seed=seed)
    )
    plane = np.asarray(seg.plane, dtype=np.float64)
    n = plane[:3] / np.linalg.norm(plane[:3])
    K = np.asarray(frame.K, dtype=np.float64)
    x0 = np.array([1.0, 0.0, 0.0]) - n[0] * n
    if np.linalg.norm(x0) < 0.2:
        raise ValueError("depth: the table plane is seen edge-on (its normal is the camera's x axis)")
    x0 /= np.linalg.norm(x0)
    y0 = np.cross(n, x0)
    region = _largest_region(np.asarray(seg.table_mask, dtype=bool))
    rows, cols = np.nonzero(region)
    P = _on_plane(K, plane, rows, cols)
    finite = np.all(np.isfinite(P), axis=1) & (P[:, 2] > 0)
    P = P[finite]
    valid = np.isfinite(np.asarray(seg.heights)).sum()
    if len(P) < max(100, min_table_share * valid):
        raise ValueError(
            f"depth: no table plane found (the dominant plane holds {len(P)} of {valid} valid pixels, "
            f"at least {min_table_share:.0%} needed)"
        )
    edges = _edge_pixels(region, np.asarray(seg.heights, dtype=np.float64))
    E = _on_plane(K, plane, edges[:, 0], edges[:, 1]) if len(edges) else np.zeros((0, 3))
    E = E[np.all(np.isfinite(E), axis=1)]
    phi, agreeing = _edge_heading(np.stack([E @ x0, E @ y0], axis=1)) if len(E) else (0.0, 0)
    if agreeing < min_edge_pixels:
        phi, agreeing = 0.0, 0
    else:
        phi = _refined_heading(E @ x0, E @ y0, P @ x0, P @ y0, phi)
    X = math.cos(phi) * x0 + math.sin(phi) * y0
    Y = np.cross(n, X)
    u, v = P @ X, P @ Y
    (u0, u1), (v0, v1) = np.percentile(u, [0.05, 99.95]), np.percentile(v, [0.05, 99.95])
    centre_uv = np.array([(u0 + u1) / 2, (v0 + v1) / 2])
    origin = centre_uv[0] * X + centre_uv[1] * Y - plane[3] * n  # a point on the plane
    origin = origin - (origin @ n + plane[3]) * n
    R = np.stack([X, Y, n], axis=1)  # table axes in the camera frame
    T = np.eye(4)
    T[:3, :3] = R.T
    T[:3, 3] = -R.T @ origin
    length, width = float(u1 - u0), float(v1 - v0)
    sides = _sides_seen(E, X, Y, (u0, u1, v0, v1)) if agreeing else ()
    table = TableSpec(
        length=length, width=width, height=0.0, cx=0.0, cy=0.0, margin=min(margin, min(length, width) / 4)
    )
    return TableFrame(T, table, plane, region, agreeing, sides)


def _sides_seen(
    E: np.ndarray, X: np.ndarray, Y: np.ndarray, extent: tuple[float, ...], tol: float = 0.015
) -> tuple[str, ...]:
    u, v = E @ X, E @ Y
    u0, u1, v0, v1 = extent
    counts = {
        "left": np.sum(np.abs(u - u0) < tol),
        "right": np.sum(np.abs(u - u1) < tol),
        "front": np.sum(np.abs(v - v0) < tol),
        "back": np.sum(np.abs(v - v1) < tol),
    }
    return tuple(s for s in SIDES if counts[s] >= 20)


def table_of_frames(
    frames: Sequence[Any],
    *,
    max_tilt_deg: float = 5.0,
    margin: float = 0.02,
    seed: int = 0,
) -> tuple[list[Any], TableSpec, dict[str, Any]]:
    """The frames in a frame where the table is known, and the table.

    * Every frame without ``T_world_camera``: allowed only alone; its table frame becomes the world
      (:func:`find_table_frame`) and the frame is returned with ``T_world_camera`` set.
    * Frames with ``T_world_camera``: the world stays the user's; the plane of each view gives the
      table's height (median) and the inliers' world x/y the extent (the union of the views).

    Returns:
        ``(frames, table, info)``; ``info`` says ``frame`` (``table`` or ``given``), the heading's
        ``edge_pixels`` and ``sides_seen`` (found frame) or the plane's tilt per view (given).
    """
    frames = list(frames)
    if not frames:
        raise ValueError("frames: expected at least one frame")
    unknown = [f for f in frames if getattr(f, "T_world_camera", None) is None]
    if unknown and len(frames) > 1:
        raise ValueError(
            f"extrinsics: {len(unknown)} of {len(frames)} views have no camera pose; several views of one table "
            "need a T.json each (one view alone can find its table frame from the depth)"
        )
    if unknown:
        tf = find_table_frame(frames[0], margin=margin, seed=seed)
        g = frames[0]
        f = CameraFrame(
            g.rgb, g.depth, g.K, tf.T_table_camera, getattr(g, "name", "frame"), getattr(g, "seg", None)
        )
        info = {
            "frame": "table",
            "edge_pixels": tf.edge_pixels,
            "sides_seen": list(tf.sides_seen),
            "plane": tf.plane.tolist(),
        }
        return [f], tf.table, info
    heights, tilts, xs, ys = [], [], [], []
    for f in frames:
        seg = segment_tabletop(
            f.depth, f.K, seed=seed, axis=np.asarray(f.T_world_camera)[:3, :3].T @ [0.0, 0.0, 1.0]
        )
        T = np.asarray(f.T_world_camera, dtype=np.float64)
        n_w = T[:3, :3] @ (seg.plane[:3] / np.linalg.norm(seg.plane[:3]))
        tilt = math.degrees(math.acos(min(1.0, abs(float(n_w[2])))))
        if tilt > max_tilt_deg:
            raise ValueError(
                f"extrinsics ({getattr(f, 'name', 'frame')}): the table plane is {tilt:.1f} degrees off the world's z axis "
                f"(at most {max_tilt_deg}); T_world_camera must have z up"
            )
        rows, cols = np.nonzero(_largest_region(np.asarray(seg.table_mask, dtype=bool)))
        P = _on_plane(np.asarray(f.K, dtype=np.float64), seg.plane, rows, cols)
        P = P[np.all(np.isfinite(P), axis=1)] @ T[:3, :3].T + T[:3, 3]
        heights.append(float(np.median(P[:, 2])))
        tilts.append(tilt)
        xs.append(np.percentile(P[:, 0], [0.05, 99.95]))
        ys.append(np.percentile(P[:, 1], [0.05, 99.95]))
    x0, x1 = min(x[0] for x in xs), max(x[1] for x in xs)
    y0, y1 = min(y[0] for y in ys), max(y[1] for y in ys)
    table = TableSpec(
        length=float(x1 - x0),
        width=float(y1 - y0),
        height=float(np.median(heights)),
        cx=float((x0 + x1) / 2),
        cy=float((y0 + y1) / 2),
        margin=min(margin, float(min(x1 - x0, y1 - y0)) / 4),
    )
    return frames, table, {"frame": "given", "tilt_deg": tilts, "heights": heights}
