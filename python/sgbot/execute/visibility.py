"""Free space: would the cameras have seen through an object placed where a match puts it?

A match is a hypothesis of where the whole object stands: its goal cloud brought back by ``T^-1``.
A camera that saw the table (or anything farther) at a pixel where that hypothesis puts a surface,
outside the object's own mask, rules it out: a cup whose handle would stick into the free space the
views saw cannot stand that way. A partial view that fits every heading of a cup whose handle it
misses still excludes the headings that would put the handle in sight (measured on the test split:
docs/evaluation.md, "Precise matching").

Frames and units: world frame, metres; a frame has ``depth`` (H, W) metres along the optical axis (0
or NaN: no depth), ``K`` (3, 3) and ``T_world_camera`` (4, 4, OpenCV camera axes) or ``None``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["FreeSpace", "seen_through"]


def _dilated(crop: np.ndarray, pixels: int) -> np.ndarray:
    """A bool crop grown by ``pixels`` on every side (a square neighbourhood), padded to match."""
    h, w = crop.shape
    out = np.zeros((h + 2 * pixels, w + 2 * pixels), dtype=bool)
    for dr in range(2 * pixels + 1):
        for dc in range(2 * pixels + 1):
            out[dr : dr + h, dc : dc + w] |= crop
    return out


class FreeSpace:
    """What the views of one object saw, ready to test hypotheses against (:meth:`share`).

    Args:
        frames: the observation's frames (those without a pose are skipped).
        masks: ``{view: MaskCrop}`` of the object (:class:`~sgbot.observe.observation.MaskCrop`).
        margin: metres of depth within which a surface counts as the one seen.
        grow: pixels the masks are grown by (their outline's mixed pixels do not count).
    """

    def __init__(
        self, frames: Sequence[Any], masks: Mapping[int, Any], *, margin: float = 0.015, grow: int = 3
    ) -> None:
        self.margin, self.grow = float(margin), int(grow)
        self.views = []
        for view, frame in enumerate(frames):
            T = getattr(frame, "T_world_camera", None)
            if T is None:
                continue
            crop = masks.get(view)
            grown = _dilated(crop.crop, self.grow) if crop is not None and crop.crop.size else None
            origin = (crop.row - self.grow, crop.col - self.grow) if grown is not None else (0, 0)
            T = np.asarray(T, dtype=np.float64)
            self.views.append(
                (T, np.asarray(frame.K, dtype=np.float64), np.asarray(frame.depth), grown, origin)
            )

    def share(self, points: np.ndarray) -> float:
        """The share of the hypothesised surface ``points`` (N, 3, world) that the cameras looked
        through (:func:`seen_through`)."""
        P = np.asarray(points, dtype=np.float64)
        if P.ndim != 2 or P.shape[1] != 3:
            raise ValueError(f"points: expected an (N, 3) array, got shape {P.shape}")
        in_view = through = 0
        for T, K, depth, grown, origin in self.views:
            X = (P - T[:3, 3]) @ T[:3, :3]  # camera coordinates
            z = X[:, 2]
            front = z > 1e-3
            u = np.full(len(P), -1, dtype=np.int64)
            v = np.full(len(P), -1, dtype=np.int64)
            u[front] = np.floor(K[0, 0] * X[front, 0] / z[front] + K[0, 2]).astype(np.int64)
            v[front] = np.floor(K[1, 1] * X[front, 1] / z[front] + K[1, 2]).astype(np.int64)
            ok = front & (u >= 0) & (u < depth.shape[1]) & (v >= 0) & (v < depth.shape[0])
            seen = np.zeros(len(P))
            seen[ok] = depth[v[ok], u[ok]]
            ok &= np.isfinite(seen) & (seen > 0)
            visible = ok & (z <= seen + self.margin)
            beyond = visible & (seen > z + self.margin)
            if grown is not None and beyond.any():
                idx = np.flatnonzero(beyond)
                r, c = v[idx] - origin[0], u[idx] - origin[1]
                inside = (r >= 0) & (r < grown.shape[0]) & (c >= 0) & (c < grown.shape[1])
                own = np.zeros(len(idx), dtype=bool)
                own[inside] = grown[r[inside], c[inside]]
                beyond[idx[own]] = False
            in_view += int(visible.sum())
            through += int(beyond.sum())
        return through / in_view if in_view else 0.0


def seen_through(
    points: np.ndarray,
    frames: Sequence[Any],
    masks: Mapping[int, Any],
    *,
    margin: float = 0.015,
    grow: int = 3,
) -> float:
    """The share of the hypothesised surface ``points`` (N, 3) that the cameras looked through.

    In each frame a point that projects into the image with valid depth is *in view* unless it lies
    more than ``margin`` metres behind what the camera saw there (then something hides it); it is
    *seen through* when the camera saw more than ``margin`` metres beyond it, at a pixel outside the
    object's own mask (``masks[view]``, a :class:`~sgbot.observe.observation.MaskCrop`, grown by
    ``grow`` pixels so that its outline's mixed pixels do not count). Returns seen-through over
    in-view points summed over the frames (0 when no point is in view). :class:`FreeSpace` keeps
    the views for many hypotheses.
    """
    return FreeSpace(frames, masks, margin=margin, grow=grow).share(points)
