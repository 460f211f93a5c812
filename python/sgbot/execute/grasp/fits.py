"""Shape fits that grasp strategies are built on: grasp frames, circles, a vessel's vertical axis and
its handle (the cloud's part off the body), a flat object's long axis.

All points are (N, 3) float64 world metres, z up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "BodyAxis",
    "Handle",
    "fit_body_axis",
    "fit_circle",
    "find_handle",
    "grasp_frame",
    "grasp_frames",
    "long_axis",
]

UP = np.array([0.0, 0.0, 1.0])


def grasp_frame(approach: np.ndarray, closing: np.ndarray, tcp: np.ndarray) -> np.ndarray:
    """(4, 4) ``T_world_tcp`` with z along ``approach`` and y along ``closing`` (made orthogonal to it)."""
    return grasp_frames(approach[None], closing[None], tcp[None])[0]


def grasp_frames(approach: np.ndarray, closing: np.ndarray, tcp: np.ndarray) -> np.ndarray:
    """(K, 4, 4) frames of :func:`grasp_frame` from (K, 3) approaches, closing lines and TCPs."""
    z = approach / np.linalg.norm(approach, axis=1, keepdims=True)
    y = closing - np.einsum("ij,ij->i", closing, z)[:, None] * z
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    T = np.zeros((len(z), 4, 4))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2], T[:, :3, 3], T[:, 3, 3] = np.cross(y, z), y, z, tcp, 1.0
    return T


def fit_circle(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares (Kasa) circle through (N, 2) points: (centre (2,), radius)."""
    A = np.column_stack([2 * xy, np.ones(len(xy))])
    b = (xy**2).sum(axis=1)
    (cx, cy, c), *_ = np.linalg.lstsq(A, b, rcond=None)
    return np.array([cx, cy]), float(np.sqrt(max(c + cx * cx + cy * cy, 0.0)))


@dataclass(frozen=True)
class BodyAxis:
    """A body of revolution about a vertical axis: its centre (2,) in xy, its radius per height.

    ``heights`` (H,) bin centres (metres) and ``radii`` (H,) the body's radius there; ``z_min``/``z_max`` the cloud's vertical extent."""

    centre: np.ndarray
    heights: np.ndarray
    radii: np.ndarray
    z_min: float
    z_max: float

    def radius_at(self, z: np.ndarray) -> np.ndarray:
        return np.interp(z, self.heights, self.radii)


def fit_body_axis(points: np.ndarray, *, bin_height: float = 0.01) -> BodyAxis:
    """The vertical axis of a vessel's body: circle fits that drop the points far from the circle
    (handle, spout) three times, then the body's radius per height bin (80th percentile of the
    points' distances from the axis)."""
    xy = points[:, :2]
    centre = np.median(xy, axis=0)
    keep = np.ones(len(points), dtype=bool)
    for _ in range(3):
        if keep.sum() < 8:
            break
        centre, radius = fit_circle(xy[keep])
        r = np.linalg.norm(xy - centre, axis=1)
        keep = np.abs(r - np.median(r[keep])) < max(0.01, 0.2 * radius)
    r = np.linalg.norm(xy - centre, axis=1)
    z = points[:, 2]
    z_min, z_max = float(z.min()), float(z.max())
    edges = np.arange(z_min, z_max + bin_height, bin_height)
    heights, radii = [], []
    for lo in edges[:-1] if len(edges) > 1 else edges:
        sel = (z >= lo) & (z < lo + bin_height)
        if sel.sum() >= 3:
            heights.append(lo + bin_height / 2)
            # a high percentile: a bin that also holds a bottom's or lid's disc has its median inside
            # the wall; a handle or spout is a small share of a bin's points
            radii.append(float(np.percentile(r[sel], 80)))
    if not heights:
        heights, radii = [0.5 * (z_min + z_max)], [float(np.median(r))]
    return BodyAxis(centre, np.asarray(heights), np.asarray(radii), z_min, z_max)


@dataclass(frozen=True)
class Handle:
    """A handle off a body: its points (H, 3), its direction from the axis (unit, horizontal) and the
    axis it hangs on."""

    points: np.ndarray
    direction: np.ndarray
    axis: BodyAxis


def find_handle(points: np.ndarray, *, min_reach: float = 0.008, min_points: int = 8) -> Handle | None:
    """The handle of a cup, teapot or pitcher: the points more than ``min_reach`` beyond the body's
    radius at their height, grouped by direction around the axis, the largest group that looks like a
    handle. Not a handle: a spout (it rises as it reaches out, farthest out at its tip high on the
    body; a handle is farthest out in its middle) or a pitcher's lip (a short group at the top).
    None when nothing fits."""
    axis = fit_body_axis(points)
    d = points[:, :2] - axis.centre
    r = np.linalg.norm(d, axis=1)
    off = r > axis.radius_at(points[:, 2]) + min_reach
    if off.sum() < min_points:
        return None
    angle = np.arctan2(d[off, 1], d[off, 0])
    bins = 36
    bin_of = ((angle + np.pi) / (2 * np.pi) * bins).astype(int) % bins
    occupied = np.bincount(bin_of, minlength=bins) >= 2  # a stray point does not join two groups
    best: Handle | None = None
    for group in _circular_groups(occupied):
        member = np.isin(bin_of, group)
        if member.sum() < min_points or (best is not None and member.sum() <= len(best.points)):
            continue
        P = points[off][member]
        beyond = r[off][member] - axis.radius_at(P[:, 2])
        if not _handle_like(P[:, 2], beyond, axis):
            continue
        # the handle's outer part (its farthest points) gives its direction; the ends near the body
        # spread round the axis with the body fit's errors
        outer = beyond >= 0.7 * beyond.max()
        a = angle[member][outer]
        direction = np.array([np.mean(np.cos(a)), np.mean(np.sin(a)), 0.0])
        best = Handle(P, direction / np.linalg.norm(direction), axis)
    return best


def _handle_like(z: np.ndarray, beyond: np.ndarray, axis: BodyAxis) -> bool:
    """Whether a group of off-body points (heights ``z``, reach ``beyond`` the body) is a handle."""
    height = axis.z_max - axis.z_min
    if beyond.max() < 0.012:
        return False  # the body fit's fringe: a handle reaches 1.2 cm or more out (an espresso cup's)
    core = beyond >= 0.4 * beyond.max()  # the group's body, without the body fit's fringe (lid, foot)
    zc, bc = z[core], beyond[core]
    if np.ptp(zc) < 0.2 * height:
        return False  # a lip or a knob: a handle spans much of the body's height
    if len(zc) > 2 and np.corrcoef(zc, bc)[0, 1] > 0.5:
        return False  # a spout: it rises as it reaches out
    return (zc[np.argmax(bc)] - axis.z_min) / height <= 0.75  # a spout's tip is high on the body


def _circular_groups(occupied: np.ndarray) -> list[list[int]]:
    """Runs of consecutive occupied bins on a circle (the last bin neighbours the first)."""
    n = len(occupied)
    if occupied.all():
        return [list(range(n))]
    start = int(np.argmin(occupied))  # an empty bin: runs cannot wrap past it
    groups: list[list[int]] = []
    run: list[int] = []
    for k in range(1, n + 1):
        b = (start + k) % n
        if occupied[b]:
            run.append(b)
        elif run:
            groups.append(run)
            run = []
    if run:
        groups.append(run)
    return groups


def long_axis(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A flat object's footprint: (centre (2,), long axis (2,) unit, short axis (2,) unit) from the
    PCA of its xy."""
    xy = points[:, :2]
    centre = xy.mean(axis=0)
    _, vecs = np.linalg.eigh(np.cov((xy - centre).T))
    u = vecs[:, 1]
    return centre, u, np.array([-u[1], u[0]])
