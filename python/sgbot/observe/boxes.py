"""Boxes fitted to observed clouds: the minimum-area footprint rectangle and its z range.

:func:`box_from_points` gives ``[l, w, h, cx, cy, cz, yaw]`` (world frame, metres, radians) with
``l >= w``; :func:`min_area_rectangle` is its 2-D part (rotating calipers over the convex hull).
"""

from __future__ import annotations

import math

import numpy as np

from sgbot.scene.table import TableSpec

__all__ = ["box_from_points", "min_area_rectangle"]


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
