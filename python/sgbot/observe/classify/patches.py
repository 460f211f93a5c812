"""Step 1 from a frame and an instance mask to the classifier's input: the patch around the mask.

Training and inference go through the same two steps, so that an instance becomes an input in
exactly one way: :func:`extract_patch` here, then :func:`~sgbot.observe.classify.views.render`.

:func:`extract_patch` cuts the frame's pixels around the mask (RGB, depth, the mask), enough of
them for the canonical window of the view (the mask's extents along its own axes,
:func:`mask_frame`, plus a margin), and shrinks them (area averaging, ``reduction`` frame pixels a
patch pixel; the depth of the object and of its surroundings averaged apart) to the scale of the
view where that is coarser than the frame (a plate; most cutlery keeps two thirds of its pixels).

The mask's frame (:func:`mask_frame`): the centre of its extents, the major axis from its second
moments, each axis turned so that the third moment along it is positive (a spoon's bowl and a
fork's head come on the same side every time), and its half extents.

Conventions: pixel (x, y) = (column, row) with OpenCV's centre convention; depth in metres along
the optical axis, 0 (or NaN) where there is none.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import cv2
import numpy as np

from sgbot.observe.classify.config import PatchConfig

__all__ = [
    "GEOMETRY_CHANNELS",
    "MaskFrame",
    "Patch",
    "mask_frame",
    "window_margin",
    "view_scale",
    "extract_patch",
    "opencv_threads",
]

#: The channels of a :class:`Patch`'s ``geometry``, in order.
GEOMETRY_CHANNELS: tuple[str, ...] = ("depth", "valid", "mask")


@contextmanager
def opencv_threads(n: int) -> Iterator[None]:
    """OpenCV's thread count set to ``n`` for the block and restored after (its parallel loops on
    small patches cost more than they save, most of all on a busy machine)."""
    before = cv2.getNumThreads()
    cv2.setNumThreads(int(n))
    try:
        yield
    finally:
        cv2.setNumThreads(before)


@dataclass(frozen=True)
class MaskFrame:
    """A mask's own frame, in the pixels of the image it was measured in.

    Attributes:
        centre: (2,) (x, y) the middle of its extents.
        axes: (2, 2) rows: the unit major axis u and the minor axis v (a mirror where the third
            moment along v asks for one).
        half: (2,) half extents (a, b) along u and v, pixels (at least 0.5).
        pixels: how many pixels the mask has.
    """

    centre: np.ndarray
    axes: np.ndarray
    half: np.ndarray
    pixels: int


def mask_frame(mask: np.ndarray) -> MaskFrame | None:
    """The frame of a (h, w) bool mask (``None`` when it is empty); see the module docstring.

    The axes come from the central moments (OpenCV), the extents from the outer contours' points
    (the extreme pixels along any direction lie on them)."""
    image = np.ascontiguousarray(mask, dtype=bool).view(np.uint8)
    m = cv2.moments(image, binaryImage=True)
    if m["m00"] <= 0:
        return None
    mx, my = m["m10"] / m["m00"], m["m01"] / m["m00"]
    theta = 0.5 * math.atan2(2.0 * m["mu11"], m["mu20"] - m["mu02"])
    c, s = math.cos(theta), math.sin(theta)
    # third moments along u = (c, s) and v = (-s, c): the heavier end of each axis goes first
    u3 = c**3 * m["mu30"] + 3 * c * c * s * m["mu21"] + 3 * c * s * s * m["mu12"] + s**3 * m["mu03"]
    v3 = -(s**3) * m["mu30"] + 3 * s * s * c * m["mu21"] - 3 * s * c * c * m["mu12"] + c**3 * m["mu03"]
    u_axis = np.array([c, s]) * (1.0 if u3 >= 0 else -1.0)
    v_axis = np.array([-s, c]) * (1.0 if v3 >= 0 else -1.0)
    contours, _ = cv2.findContours(image, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    points = np.concatenate([q.reshape(-1, 2) for q in contours]).astype(np.float64) - (mx, my)
    u, v = points @ u_axis, points @ v_axis
    lo = np.array([u.min(), v.min()]) - 0.5
    hi = np.array([u.max(), v.max()]) + 0.5
    mid = (lo + hi) / 2
    centre = np.array([mx, my]) + mid[0] * u_axis + mid[1] * v_axis
    return MaskFrame(centre, np.stack([u_axis, v_axis]), np.maximum((hi - lo) / 2, 0.5), int(m["m00"]))


def window_margin(frame: MaskFrame, config: PatchConfig, reduction: float = 1.0) -> float:
    """Context kept around the mask, in pixels of the image ``frame`` was measured in (``reduction``
    frame pixels each)."""
    return config.margin * 2.0 * float(frame.half[0]) + config.margin_px / reduction


def view_scale(frame: MaskFrame, config: PatchConfig, margin: float) -> float:
    """View pixels per image pixel: both extents plus the margin fit, the aspect kept."""
    a, b = frame.half + margin
    return min(config.width / (2 * a), config.height / (2 * b))


@dataclass
class Patch:
    """An instance's pixels at (nearly) full resolution: what
    :func:`~sgbot.observe.classify.views.render` samples.

    Attributes:
        rgb: (h, w, 3) float32 in 0..255.
        geometry: (h, w, 3) float32 channels :data:`GEOMETRY_CHANNELS`: the depth in metres (0 =
            none), its validity (0 or 1) and the mask (a share of each pixel where ``reduction`` > 1).
        K: (3, 3) intrinsics of this pixel grid.
        reduction: frame pixels per patch pixel (>= 1: a patch is not finer than the input it makes).
        inside: (y0, y1, x0, x1) the rows and columns of the patch that lie inside the frame.
        at_border: whether the mask touches the frame's border (a cut object).
    """

    rgb: np.ndarray
    geometry: np.ndarray
    K: np.ndarray
    reduction: float
    inside: tuple[int, int, int, int]
    at_border: bool

    @property
    def mask(self) -> np.ndarray:
        return self.geometry[..., 2]

    @property
    def depth(self) -> np.ndarray:
        return self.geometry[..., 0]


def _window(
    img: np.ndarray, y0: int, x0: int, h: int, w: int
) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """``img[y0:y0+h, x0:x0+w]`` with zeros outside the image, and the part that was inside."""
    H, W = img.shape[:2]
    out = np.zeros((h, w) + img.shape[2:], dtype=img.dtype)
    ya, yb, xa, xb = max(0, y0), min(H, y0 + h), max(0, x0), min(W, x0 + w)
    if ya < yb and xa < xb:
        out[ya - y0 : yb - y0, xa - x0 : xb - x0] = img[ya:yb, xa:xb]
    return out, (max(0, ya - y0), max(0, yb - y0), max(0, xa - x0), max(0, xb - x0))


def _shrink(
    colour: np.ndarray, depth: np.ndarray, valid: np.ndarray, mask: np.ndarray, size: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Colour, depth, validity and mask area-averaged to ``size`` (w, h).  A pixel's depth is the
    mean seen depth of its object part where the mask holds it, else of the rest: no depth mixed
    across the object's border, where it jumps."""
    look = np.concatenate([colour, mask[..., None]], axis=2)
    on = valid * mask
    off = valid - on
    seen_depth = np.stack([depth * on, on, depth * off, off], axis=2)
    look = cv2.resize(look, size, interpolation=cv2.INTER_AREA)
    seen_depth = cv2.resize(seen_depth, size, interpolation=cv2.INTER_AREA)
    share = look[..., 3]
    inside = share >= 0.5
    weight = np.where(inside, seen_depth[..., 1], seen_depth[..., 3])
    total = np.where(inside, seen_depth[..., 0], seen_depth[..., 2])
    seen = weight > 0.25 * np.where(inside, share, 1 - share)
    shrunk = np.where(seen, total / np.maximum(weight, 1e-6), 0.0)
    return np.ascontiguousarray(look[..., :3]), shrunk, seen, share


def extract_patch(
    rgb: np.ndarray,
    depth: np.ndarray,
    K: np.ndarray,
    mask: np.ndarray,
    config: PatchConfig,
    *,
    room: float = 0.0,
) -> Patch | None:
    """The patch of one instance (module docstring); ``None`` for an empty mask.

    Args:
        rgb: (H, W, 3) uint8.  depth: (H, W) float32 metres (0 / NaN = none).  K: (3, 3).
        mask: (H, W) bool.
        config: the patch geometry.
        room: extra context, as a share of the window's half sizes (training patches keep room
            for the shifts, turns and dilations of augmentation).
    """
    mask = np.ascontiguousarray(mask, dtype=bool)
    x0, y0, bw, bh = cv2.boundingRect(mask.view(np.uint8))
    if bw == 0 or bh == 0:
        return None
    frame = mask_frame(mask[y0 : y0 + bh, x0 : x0 + bw])
    assert frame is not None
    margin = window_margin(frame, config)
    # the patch at the view's scale, at most the frame's
    reduction = max(1.0, 1.0 / view_scale(frame, config, margin))
    a, b = (frame.half + margin) * (1.0 + room) + 2.0 * reduction
    c, s = abs(frame.axes[0, 0]), abs(frame.axes[0, 1])
    hx, hy = a * c + b * s, a * s + b * c
    cx, cy = frame.centre[0] + x0, frame.centre[1] + y0
    w, h = int(math.ceil(2 * hx)), int(math.ceil(2 * hy))
    px, py = int(math.floor(cx - w / 2)), int(math.floor(cy - h / 2))
    H, W = mask.shape
    at_border = x0 == 0 or y0 == 0 or x0 + bw == W or y0 + bh == H
    colour, inside = _window(rgb, py, px, h, w)
    colour = colour.astype(np.float32)
    d, _ = _window(np.asarray(depth, dtype=np.float32), py, px, h, w)
    valid = (d > 0).astype(np.float32)  # NaN > 0 is False: no depth
    d = np.where(valid > 0, d, 0.0).astype(np.float32)
    patch_mask = _window(mask, py, px, h, w)[0].astype(np.float32)
    sx = sy = 1.0
    if reduction > 1.0:
        w_out, h_out = max(1, int(round(w / reduction))), max(1, int(round(h / reduction)))
        sx, sy = w_out / w, h_out / h
        r0, r1, c0, c1 = inside  # patch pixels wholly inside the frame
        inside = (math.ceil(r0 * sy), int(r1 * sy), math.ceil(c0 * sx), int(c1 * sx))
        colour, d, valid, patch_mask = _shrink(colour, d, valid, patch_mask, (w_out, h_out))
    geometry = np.empty(d.shape + (3,), dtype=np.float32)
    geometry[..., 0] = d
    geometry[..., 1] = valid
    geometry[..., 2] = patch_mask
    K_p = np.array(K, dtype=np.float64, copy=True)
    K_p[0, 2] = (K_p[0, 2] - px + 0.5) * sx - 0.5
    K_p[1, 2] = (K_p[1, 2] - py + 0.5) * sy - 0.5
    K_p[0, 0] *= sx
    K_p[1, 1] *= sy
    return Patch(colour, geometry, K_p, 1.0 / math.sqrt(sx * sy), inside, bool(at_border))  # type: ignore[arg-type]
