"""Step 2 from a frame and an instance mask to the classifier's input: the canonical view and size.

:func:`render` resamples a :class:`~sgbot.observe.classify.patches.Patch` into a ``width x height``
view in the mask's own frame (:func:`~sgbot.observe.classify.patches.mask_frame`): the major axis
along the width, both extents plus a margin fitting, the aspect kept (one scale for both axes).
Pixels beyond the margin, or beyond the frame, are blanked, so what the network sees of the
neighbours does not depend on how much a caller cropped.  The channels (:data:`CHANNELS`): RGB,
the mask, depth validity, the depth relative to the mask's median and the relief (the height above
the plane fitted to the surroundings: the table), both in units of the view's half height, a
true-slope relief that is the same for a near and a far cup.

Resizing loses the object's size, so :func:`render` also gives :data:`SCALARS`, size features from
the depth and K: the 3-D extents of the back-projected mask pixels (principal axes, 5-95 %
percentiles), the mask's extents in the image and its area in metres, the share of its pixels with
depth, its pixel count and whether it touches the frame's border.  :func:`net_input` stacks the
channels as the network reads them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from sgbot.observe.classify.config import PatchConfig
from sgbot.observe.classify.patches import MaskFrame, Patch, mask_frame, view_scale, window_margin

__all__ = ["CHANNELS", "SCALARS", "Rendered", "render", "net_input"]

#: The network's input channels, in order.
CHANNELS: tuple[str, ...] = ("r", "g", "b", "mask", "valid", "depth", "relief")
#: The scalar size features, in order (lengths as log(metres / 0.1), areas as log(m^2 / 0.01)).
SCALARS: tuple[str, ...] = (
    "log_length_3d",
    "log_width_3d",
    "log_thickness_3d",
    "log_length_image",
    "log_width_image",
    "log_area",
    "depth_share",
    "log_pixels",
    "at_border",
)

_LENGTH_UNIT_M = 0.1
_AREA_UNIT_M2 = 0.01
_BACKGROUND_DEPTH_M = 0.25  # mask pixels this far behind (or before) the median are background
_MAX_SIZE_POINTS = 500  # pixels the size features and the plane fit use at most (a regular subsample)
_MIN_PLANE_SHARE = 0.08  # the window's pixels off the mask needed for the relief's plane
_RGB_MEAN, _RGB_STD = 0.45 * 255.0, 0.25 * 255.0
_AT = {name: i for i, name in enumerate(SCALARS)}


@dataclass
class Rendered:
    """One instance in its canonical view (``height x width``) and its size features.

    Attributes:
        rgb: (h, w, 3) float32 in 0..255, 0 outside the window (colour augmentation works on this).
        mask, valid, window: (h, w) float32: the mask, depth validity and the kept context (1
            inside the margin and the frame).
        depth, relief: (h, w) float32: the depth relative to the mask's median and the height above
            the plane fitted to the window's pixels off the mask (the table around the object), both
            towards the camera positive, in units of the view's half height, clipped.
        scalars: (len(SCALARS),) float32.
    """

    rgb: np.ndarray
    mask: np.ndarray
    valid: np.ndarray
    depth: np.ndarray
    relief: np.ndarray
    window: np.ndarray
    scalars: np.ndarray


def _size_features(patch: Patch, mask: np.ndarray, frame: MaskFrame) -> tuple[np.ndarray, float]:
    """:data:`SCALARS` of a mask in a patch, and the mask's median depth (0 when it has none)."""
    ys, xs = np.nonzero(mask)
    step = max(1, len(xs) // _MAX_SIZE_POINTS)  # a regular subsample: the statistics barely move
    ys, xs = ys[::step], xs[::step]
    z = patch.geometry[ys, xs, 0]
    has = z > 0
    count = int(has.sum())
    k = patch.reduction
    out = np.zeros(len(SCALARS), dtype=np.float32)
    out[_AT["depth_share"]] = count / max(len(z), 1)
    out[_AT["log_pixels"]] = math.log(max(frame.pixels, 1) * k * k / 1000.0)  # in frame pixels
    out[_AT["at_border"]] = float(patch.at_border)
    if count < 3:
        return out, 0.0
    seen_z = z[has]
    median = float(np.partition(seen_z, len(seen_z) // 2)[len(seen_z) // 2])  # the upper median
    near = has & (np.abs(z - median) < _BACKGROUND_DEPTH_M)
    fx, fy, cx, cy = patch.K[0, 0], patch.K[1, 1], patch.K[0, 2], patch.K[1, 2]
    zn = z[near].astype(np.float64)
    points = np.column_stack([(xs[near] - cx) * (zn / fx), (ys[near] - cy) * (zn / fy), zn])
    centred = points - points.mean(axis=0)
    _, vectors = np.linalg.eigh(centred.T @ centred)
    along = np.sort(centred @ vectors[:, ::-1], axis=0)  # largest spread first
    n = len(along) - 1
    extents = (along[int(0.95 * n)] - along[int(0.05 * n)]) / 0.9  # 5-95 % of the spread, scaled to all
    out[_AT["log_length_3d"] : _AT["log_thickness_3d"] + 1] = np.log(
        np.maximum(extents, 1e-5) / _LENGTH_UNIT_M
    )
    metres_per_pixel = median / math.sqrt(fx * fy)
    image_extents = np.maximum(2 * frame.half * metres_per_pixel, 1e-5)
    out[_AT["log_length_image"] : _AT["log_width_image"] + 1] = np.log(image_extents / _LENGTH_UNIT_M)
    # each mask pixel covers (z / fx) x (z / fy) m^2; pixels without depth count as the seen ones do
    area = float(np.mean(zn * zn)) / (fx * fy) * frame.pixels
    out[_AT["log_area"]] = math.log(max(area, 1e-8) / _AREA_UNIT_M2)
    return out, median


def _plane(depth: np.ndarray, seen: np.ndarray, mask: np.ndarray) -> np.ndarray | None:
    """(h, w) depth of the plane fitted (least squares, refitted once without outliers) to the
    seen pixels off the mask, or ``None`` when too few of them are seen."""
    h, w = depth.shape
    off = seen & (mask < 0.05)
    gy, gx = np.nonzero(off)
    if len(gx) < _MIN_PLANE_SHARE * h * w:
        return None
    step = max(1, len(gx) // _MAX_SIZE_POINTS)
    gy, gx = gy[::step], gx[::step]
    design = np.column_stack([gx, gy, np.ones(len(gx))])
    z = depth[gy, gx].astype(np.float64)
    coef = np.linalg.solve(design.T @ design + 1e-9 * np.eye(3), design.T @ z)
    residual = np.abs(design @ coef - z)
    keep = residual <= max(3.0 * float(np.median(residual)), 1e-4)
    if keep.sum() >= 3:
        d = design[keep]
        coef = np.linalg.solve(d.T @ d + 1e-9 * np.eye(3), d.T @ z[keep])
    columns, rows = np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32)[:, None]
    c0, c1, c2 = (np.float32(c) for c in coef)
    return c0 * columns + c1 * rows + c2


def _polygon(corners: np.ndarray, affine: np.ndarray, width: int, height: int) -> np.ndarray:
    """(height, width) bool: the output pixels inside the convex polygon ``corners`` (k, 2) of
    the patch, mapped by ``affine`` (2, 3) patch -> output."""
    points = corners @ affine[:, :2].T + affine[:, 2]
    image = np.zeros((height, width), np.uint8)
    cv2.fillConvexPoly(image, np.round(points * 16).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4)
    return image.view(bool)


def render(
    patch: Patch,
    config: PatchConfig,
    *,
    mask: np.ndarray | None = None,
    turn: float = 0.0,
    zoom: float = 1.0,
    shift: tuple[float, float] = (0.0, 0.0),
) -> Rendered | None:
    """The canonical view of ``patch`` (module docstring); ``None`` for an empty mask.

    Args:
        patch: from :func:`~sgbot.observe.classify.patches.extract_patch`.
        config: the patch geometry (the same as the extraction's).
        mask: (h, w) bool mask to use instead of ``patch.mask >= 0.5`` (augmentation).
        turn, zoom, shift: a rotation (radians), scale factor and shift (frame pixels, along the
            mask's axes) of the view (augmentation; 0, 1, (0, 0) at inference).
    """
    binary = patch.geometry[..., 2] >= 0.5 if mask is None else np.asarray(mask, dtype=bool)
    geometry = patch.geometry.copy()
    geometry[..., 2] = binary  # the view sees the mask it was framed by, augmented or not
    frame = mask_frame(binary)
    if frame is None:
        return None
    margin = window_margin(frame, config, patch.reduction)
    scale = view_scale(frame, config, margin) * zoom
    W, H = config.width, config.height
    c, s = math.cos(turn), math.sin(turn)
    axes = np.array([[c, s], [-s, c]]) @ frame.axes  # rows: the view's x and y directions in the patch
    centre = frame.centre + (np.asarray(shift, dtype=np.float64) / patch.reduction) @ frame.axes
    # the patch point of output pixel (X, Y): centre + axes.T @ ((X, Y) - ((W - 1) / 2, (H - 1) / 2)) / scale
    A = axes.T / scale
    M = np.column_stack([A, centre - A @ np.array([(W - 1) / 2, (H - 1) / 2])])
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    out = cv2.warpAffine(geometry, M, (W, H), flags=flags, borderValue=0)
    rgb = cv2.warpAffine(patch.rgb, M, (W, H), flags=flags, borderValue=0)
    # the window: output pixels whose patch point lies within the margin and inside the frame
    to_output = cv2.invertAffineTransform(M)
    a, b = frame.half + margin
    kept = frame.centre + np.array([[a, b], [a, -b], [-a, -b], [-a, b]]) @ frame.axes
    y0, y1, x0, x1 = patch.inside
    seen_part = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64) - 0.5
    window = _polygon(kept, to_output, W, H) & _polygon(seen_part, to_output, W, H)
    scalars, median = _size_features(patch, binary, frame)
    seen = (out[..., 1] > 0.5) & window
    soft_mask = out[..., 2] * window
    depth_rel = np.zeros((H, W), dtype=np.float32)
    relief = np.zeros((H, W), dtype=np.float32)
    if median > 0:
        unit = median / math.sqrt(patch.K[0, 0] * patch.K[1, 1]) / scale * (H / 2)  # metres
        d = out[..., 0] / np.maximum(out[..., 1], 1e-6)
        clip = config.depth_clip
        depth_rel = np.where(seen, np.clip((median - d) / unit, -clip, clip), 0.0).astype(np.float32)
        plane = _plane(d, seen, soft_mask)
        if plane is not None:
            relief = np.where(seen, np.clip((plane - d) / unit, -clip, clip), 0.0).astype(np.float32)
    window_f = window.astype(np.float32)
    return Rendered(
        rgb * window_f[..., None], soft_mask, seen.astype(np.float32), depth_rel, relief, window_f, scalars
    )


def net_input(view: Rendered) -> np.ndarray:
    """The network's (len(CHANNELS), h, w) float32 input of a rendered view: normalised RGB (0
    outside the window), the mask, depth validity (+-1 inside the window, 0 outside), the relative
    depth and the relief."""
    H, W = view.mask.shape
    x = np.empty((len(CHANNELS), H, W), dtype=np.float32)
    x[:3] = ((view.rgb - _RGB_MEAN) * (1.0 / _RGB_STD)).transpose(2, 0, 1) * view.window
    x[3] = view.mask
    x[4] = (view.valid * 2.0 - 1.0) * view.window
    x[5] = view.depth
    x[6] = view.relief
    return x
