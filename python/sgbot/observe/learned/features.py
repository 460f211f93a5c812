"""What the network sees: a frame at the working scale, and its nine input channels.

Training and inference use these same functions, so that a frame is resized and turned into
features in exactly one way:

* :func:`working_size` / :func:`resize_frame`: a frame of any resolution is resized by
  ``focal_px / fy`` (objects at a given distance then cover the same pixels whatever the camera);
  depth is averaged over valid pixels only (0 / NaN = no depth);
* :func:`input_features`: RGB (3), depth validity (1), the metric size of a pixel (1: depth / f, in
  mm, what tells a teaspoon from a tablespoon), the local relief (1: depth minus its 31 x 31 box
  mean, in 5 cm units, which brings out objects standing on the table whatever the camera distance)
  and the surface normal from depth and K (3, camera frame).  Where there is no depth these
  depth channels are 0, and a frame without any depth still runs (on its colours).
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
import torch
import torch.nn.functional as F  # padding of the network's input

__all__ = [
    "FEATURES",
    "working_size",
    "resize_frame",
    "input_features",
    "scale_intrinsics",
    "frame_arrays",
    "pad_to",
]

#: Names of the input channels, in order.
FEATURES: tuple[str, ...] = ("r", "g", "b", "valid", "pixel_mm", "relief", "nx", "ny", "nz")

_RELIEF_WINDOW = 31
_RELIEF_UNIT_M = 0.05
_NORMAL_SMOOTHING = 5
_PIXEL_MM_CENTRE = 4.0


def working_size(height: int, width: int, fy: float, focal_px: float) -> tuple[int, int]:
    """(height, width) of a frame of ``height x width`` pixels and focal length ``fy`` at the
    network's focal length ``focal_px`` (at least 16 x 16)."""
    scale = float(focal_px) / float(fy)
    return max(16, int(round(height * scale))), max(16, int(round(width * scale)))


def scale_intrinsics(K: np.ndarray, sy: float, sx: float) -> np.ndarray:
    """K of an image resized by (sy, sx) with OpenCV's pixel-centre geometry
    (``u' + 0.5 = (u + 0.5) * sx``)."""
    out = np.array(K, dtype=np.float64, copy=True)
    out[0, 0] *= sx
    out[0, 2] = (out[0, 2] + 0.5) * sx - 0.5
    out[1, 1] *= sy
    out[1, 2] = (out[1, 2] + 0.5) * sy - 0.5
    return out


def _resize(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    h, w = size
    shrink = h < image.shape[0] or w < image.shape[1]
    return cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


def resize_frame(
    rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, size: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``rgb`` (H, W, 3) uint8, ``depth`` (H, W) metres (0 / NaN / inf = none) and ``K`` resized to
    ``size`` = (h, w): (h, w, 3) uint8, (h, w) float32 metres (0 where no input pixel had depth),
    the (3, 3) K of the resized image."""
    H, W = depth.shape
    valid = (np.isfinite(depth) & (depth > 0)).astype(np.float32)
    filled = np.where(valid > 0, depth, 0.0).astype(np.float32)
    if (H, W) == tuple(size):
        small_rgb, small_depth = rgb.copy(), filled
    else:
        small_rgb = _resize(rgb, size)
        weight = _resize(valid, size)
        total = _resize(filled, size)
        small_depth = np.where(weight > 0.25, total / np.maximum(weight, 1e-6), 0.0).astype(np.float32)
    h, w = size
    return small_rgb, small_depth, scale_intrinsics(K, h / H, w / W)


def _box_mean(x: np.ndarray, weight: np.ndarray, k: int) -> np.ndarray:
    """Mean of ``x`` over a k x k window, counting only pixels where ``weight`` is 1."""
    num = cv2.boxFilter(x * weight, -1, (k, k), borderType=cv2.BORDER_REPLICATE)
    den = cv2.boxFilter(weight, -1, (k, k), borderType=cv2.BORDER_REPLICATE)
    return num / np.maximum(den, 1e-6)


def _normals(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(3, h, w) unit normals (camera frame, facing the camera) of the depth surface."""
    h, w = depth.shape
    u = (np.arange(w, dtype=np.float32) - np.float32(K[0, 2])) / np.float32(K[0, 0])
    v = (np.arange(h, dtype=np.float32) - np.float32(K[1, 2])) / np.float32(K[1, 1])
    points = np.stack([u[None, :] * depth, v[:, None] * depth, depth])
    padded = np.pad(points, ((0, 0), (1, 1), (1, 1)), mode="edge")
    du = padded[:, 1:-1, 2:] - padded[:, 1:-1, :-2]
    dv = padded[:, 2:, 1:-1] - padded[:, :-2, 1:-1]
    n = np.cross(du, dv, axis=0)
    n /= np.maximum(np.linalg.norm(n, axis=0, keepdims=True), 1e-12)
    facing = (n * points).sum(0, keepdims=True) > 0
    return np.where(facing, -n, n)


def input_features(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """The network's input (9, h, w) float32 (:data:`FEATURES`).

    Args:
        rgb: (h, w, 3) uint8, or float in 0..255.
        depth: (h, w) metres, 0 where there is no depth.
        K: (3, 3) intrinsics of these images.
    """
    depth = np.asarray(depth, dtype=np.float32)
    valid = (depth > 0).astype(np.float32)
    median = float(np.median(depth[valid > 0])) if valid.any() else 1.0
    filled = np.where(valid > 0, depth, np.float32(median))
    pixel_mm = (filled / np.float32(K[1, 1]) * 1000.0 / _PIXEL_MM_CENTRE - 1.0) * float(valid.any())
    relief = np.clip((filled - _box_mean(filled, valid, _RELIEF_WINDOW)) / _RELIEF_UNIT_M * valid, -3.0, 3.0)
    normals = _normals(_box_mean(filled, valid, _NORMAL_SMOOTHING), K) * valid
    colour = (np.asarray(rgb, dtype=np.float32).transpose(2, 0, 1) / 255.0 - 0.45) / 0.25
    out = np.concatenate([colour, (valid * 2.0 - 1.0)[None], pixel_mm[None], relief[None], normals])
    return out.astype(np.float32, copy=False)


def frame_arrays(frame: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rgb, depth, K)`` of a frame-like object, checked: (H, W, 3) uint8, (H, W) float32 metres,
    (3, 3) float64 with positive focal lengths.

    Raises:
        ValueError: naming ``frame.rgb``, ``frame.depth`` or ``frame.K``.
    """
    for name in ("rgb", "depth", "K"):
        if getattr(frame, name, None) is None:
            raise ValueError(f"frame.{name}: missing (a frame needs rgb, depth and K)")
    rgb = np.asarray(frame.rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8 or min(rgb.shape[:2]) < 8:
        raise ValueError(
            f"frame.rgb: expected an (H, W, 3) uint8 image, got shape {rgb.shape} dtype {rgb.dtype}"
        )
    depth = np.asarray(frame.depth)
    if depth.ndim != 2 or depth.dtype.kind != "f":
        raise ValueError(
            f"frame.depth: expected an (H, W) float image in metres, got {depth.shape} {depth.dtype}"
        )
    if depth.shape != rgb.shape[:2]:
        raise ValueError(f"frame.depth: its size {depth.shape} differs from frame.rgb's {rgb.shape[:2]}")
    K = np.asarray(frame.K, dtype=np.float64)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise ValueError(f"frame.K: expected a finite (3, 3) matrix, got shape {K.shape}")
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise ValueError(f"frame.K: focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}")
    return rgb, depth.astype(np.float32, copy=False), K


def pad_to(x: torch.Tensor, stride: int) -> torch.Tensor:
    """``x`` (B, C, h, w) padded at the bottom and right (replicating the edge) to multiples of ``stride``."""
    h, w = x.shape[-2:]
    ph, pw = math.ceil(h / stride) * stride - h, math.ceil(w / stride) * stride - w
    return F.pad(x, (0, pw, 0, ph), mode="replicate") if ph or pw else x
