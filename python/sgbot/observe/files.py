"""RGB-D frames from arrays or files: what a user with a real camera hands to sgbot.

    from sgbot.observe.files import load_frame
    frame = load_frame("rgb.png", "depth.png", "K.json")              # pose unknown: table frame
    frame = load_frame("rgb.png", "depth.npy", "K.json", "T.json")   # pose known

* ``K.json``: ``{"K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]}`` or ``{"fx": .., "fy": .., "cx": ..,
  "cy": ..}`` (pixels, OpenCV convention: the centre of the top-left pixel is (0, 0)).
* ``T.json``: ``{"T_world_camera": 4x4}``, the camera's pose (OpenCV camera frame: x right, y down,
  z forward) in the world frame, metres. Without it, :mod:`sgbot.observe.table_frame` finds the
  table and makes it the world frame.
* RGB: any image OpenCV reads (PNG, JPEG, ...), 8-bit, grey or colour (alpha dropped).
* Depth: a 16-bit PNG (``value x depth_scale`` metres, default 0.001: millimetres), a ``.npy``
  array (integers x ``depth_scale``; floats are metres unless ``depth_scale`` is given), or an
  OpenEXR file (float metres; its ``Z``, ``Y``, ``R`` or only channel). 0, NaN and inf mean no
  depth.

Every bad input raises one ``ValueError`` that names the file or argument.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.data.exr import read_exr

__all__ = [
    "CameraFrame",
    "make_frame",
    "load_frame",
    "read_intrinsics",
    "read_extrinsics",
    "read_depth",
    "read_rgb",
]


@dataclass
class CameraFrame:
    """One RGB-D view, from a user's camera (the fields of :class:`sgbot.sim.camera.Frame`).

    Attributes:
        rgb: (H, W, 3) uint8.
        depth: (H, W) float32 metres along the optical axis, 0 where there is no depth.
        K: (3, 3) pinhole intrinsics, pixels.
        T_world_camera: (4, 4) camera pose in the world, or ``None`` when unknown.
        name: where it came from (file name), for messages.
    """

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    T_world_camera: np.ndarray | None = None
    name: str = "frame"
    seg: np.ndarray | None = None


def _intrinsics_matrix(K: Any, where: str) -> np.ndarray:
    try:
        K = np.asarray(K, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where}: K must be a 3x3 matrix of numbers ({e})") from None
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise ValueError(f"{where}: K must be a finite 3x3 matrix, got shape {K.shape}")
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    pinhole = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]])
    if fx <= 0 or fy <= 0 or not np.allclose(K, pinhole, atol=1e-9):
        raise ValueError(
            f"{where}: K must be a pinhole matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, got "
            f"{K.tolist()}"
        )
    return K


def _rigid(T: Any, where: str) -> np.ndarray:
    try:
        T = np.asarray(T, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where}: T_world_camera must be a 4x4 matrix of numbers ({e})") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"{where}: T_world_camera must be a finite 4x4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-6) or not np.allclose(R.T @ R, np.eye(3), atol=1e-4):
        raise ValueError(f"{where}: T_world_camera must be a rigid transform (rotation + translation)")
    if np.linalg.det(R) < 0:
        raise ValueError(f"{where}: T_world_camera has a reflection (det R < 0)")
    return T


def _json(path: Any, what: str) -> Any:
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{what}: {p} is not a file")
    try:
        return json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{what}: {p} is not valid JSON ({e})") from None


def read_intrinsics(path: str | os.PathLike[str]) -> np.ndarray:
    """(3, 3) K from a ``K.json`` (see the module docstring)."""
    doc = _json(path, "intrinsics")
    where = f"intrinsics: {path}"
    if isinstance(doc, dict) and "K" in doc:
        return _intrinsics_matrix(doc["K"], where)
    if isinstance(doc, dict) and all(k in doc for k in ("fx", "fy", "cx", "cy")):
        try:
            fx, fy, cx, cy = (float(doc[k]) for k in ("fx", "fy", "cx", "cy"))
        except (TypeError, ValueError):
            raise ValueError(f"{where}: fx, fy, cx, cy must be numbers") from None
        return _intrinsics_matrix([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], where)
    raise ValueError(f'{where}: expected {{"K": 3x3}} or {{"fx", "fy", "cx", "cy"}}')


def read_extrinsics(path: str | os.PathLike[str]) -> np.ndarray:
    """(4, 4) ``T_world_camera`` from a ``T.json`` (see the module docstring)."""
    doc = _json(path, "extrinsics")
    if not isinstance(doc, dict) or "T_world_camera" not in doc:
        raise ValueError(f'extrinsics: {path}: expected {{"T_world_camera": 4x4}}')
    return _rigid(doc["T_world_camera"], f"extrinsics: {path}")


def read_rgb(path: str | os.PathLike[str]) -> np.ndarray:
    """(H, W, 3) uint8 RGB of an image file (OpenCV)."""
    import cv2  # deferred: OpenCV loads only where files are read

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"rgb: {p} is not a file")
    image = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ValueError(f"rgb: {p} is not an image OpenCV can read")
    if image.dtype != np.uint8:
        raise ValueError(f"rgb: {p} must be an 8-bit image, got {image.dtype}")
    if image.ndim == 2:
        return np.repeat(image[:, :, None], 3, axis=2)
    if image.shape[2] == 4:
        image = image[:, :, :3]
    return np.ascontiguousarray(image[:, :, ::-1])  # OpenCV reads BGR


def read_depth(path: str | os.PathLike[str], depth_scale: float | None = None) -> np.ndarray:
    """(H, W) float32 metres of a depth file (see the module docstring); 0 where no depth."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"depth: {p} is not a file")
    if depth_scale is not None and not (math.isfinite(depth_scale) and depth_scale > 0):
        raise ValueError(f"depth_scale: expected metres per unit > 0, got {depth_scale!r}")
    suffix = p.suffix.lower()
    if suffix == ".npy":
        try:
            raw = np.load(p, allow_pickle=False)
        except (ValueError, OSError) as e:
            raise ValueError(f"depth: {p} is not a readable .npy array ({e})") from None
    elif suffix == ".exr":
        try:
            channels = read_exr(p)
        except (ValueError, OSError, KeyError) as e:
            raise ValueError(f"depth: {p} is not an OpenEXR file sgbot can read ({e})") from None
        name = next((c for c in ("Z", "Y", "R") if c in channels), None)
        if name is None and len(channels) == 1:
            name = next(iter(channels))
        if name is None:
            raise ValueError(f"depth: {p} has channels {sorted(channels)}; expected Z, Y, R or a single one")
        raw = channels[name].astype(np.float32)
    else:
        import cv2  # deferred: OpenCV loads only where files are read

        raw = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise ValueError(f"depth: {p} is not an image OpenCV can read")
        if raw.ndim == 3:
            raise ValueError(
                f"depth: {p} must be a one-channel image (16-bit grey), got {raw.shape[2]} channels"
            )
    if raw.ndim != 2:
        raise ValueError(f"depth: {p} must be an (H, W) image, got shape {raw.shape}")
    if raw.dtype.kind in "iu":
        depth = raw.astype(np.float64) * (0.001 if depth_scale is None else depth_scale)
    elif raw.dtype.kind == "f":
        depth = raw.astype(np.float64) * (1.0 if depth_scale is None else depth_scale)
    else:
        raise ValueError(f"depth: {p} has dtype {raw.dtype}; expected integers or floats")
    return _clean_depth(depth, f"depth: {p}")


def _clean_depth(depth: np.ndarray, where: str) -> np.ndarray:
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
    if not np.any(depth > 0):
        raise ValueError(f"{where}: no valid depth (every pixel is 0, NaN or inf)")
    return depth


def make_frame(
    rgb: np.ndarray,
    depth: np.ndarray,
    K: Any,
    T_world_camera: Any = None,
    *,
    name: str = "frame",
) -> CameraFrame:
    """A checked :class:`CameraFrame` from arrays.

    Args:
        rgb: (H, W, 3) uint8 (or (H, W) grey).
        depth: (H, W) metres (any float dtype; 0 / NaN / inf = no depth).
        K: (3, 3) pinhole intrinsics, pixels.
        T_world_camera: (4, 4) camera pose, or ``None`` (the table frame is found later).
        name: a name for messages.
    """
    rgb = np.asarray(rgb)
    if rgb.ndim == 2:
        rgb = np.repeat(rgb[:, :, None], 3, axis=2)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(
            f"rgb ({name}): expected an (H, W, 3) uint8 image, got shape {rgb.shape} dtype {rgb.dtype}"
        )
    depth = np.asarray(depth)
    if depth.ndim != 2 or depth.dtype.kind != "f":
        raise ValueError(
            f"depth ({name}): expected an (H, W) float image in metres, got shape {depth.shape} dtype {depth.dtype}"
        )
    if depth.shape != rgb.shape[:2]:
        raise ValueError(
            f"depth ({name}): its size {depth.shape[1]}x{depth.shape[0]} differs from the RGB image's "
            f"{rgb.shape[1]}x{rgb.shape[0]} (width x height); register the depth to the colour camera first"
        )
    K = _intrinsics_matrix(K, f"K ({name})")
    h, w = depth.shape
    if not (0 <= K[0, 2] <= w and 0 <= K[1, 2] <= h):
        raise ValueError(
            f"K ({name}): the principal point ({K[0, 2]}, {K[1, 2]}) lies outside the {w}x{h} image"
        )
    T = None if T_world_camera is None else _rigid(T_world_camera, f"T_world_camera ({name})")
    return CameraFrame(
        np.ascontiguousarray(rgb), _clean_depth(depth.astype(np.float64), f"depth ({name})"), K, T, name
    )


def load_frame(
    rgb: str | os.PathLike[str],
    depth: str | os.PathLike[str],
    intrinsics: str | os.PathLike[str] | np.ndarray,
    extrinsics: str | os.PathLike[str] | np.ndarray | None = None,
    *,
    depth_scale: float | None = None,
) -> CameraFrame:
    """A :class:`CameraFrame` from files (see the module docstring); ``intrinsics`` and
    ``extrinsics`` may also be matrices."""
    K = read_intrinsics(intrinsics) if isinstance(intrinsics, (str, os.PathLike)) else intrinsics
    T = read_extrinsics(extrinsics) if isinstance(extrinsics, (str, os.PathLike)) else extrinsics
    image = read_rgb(rgb)
    d = read_depth(depth, depth_scale)
    if d.shape != image.shape[:2]:
        raise ValueError(
            f"depth: {depth} is {d.shape[1]}x{d.shape[0]} but rgb: {rgb} is {image.shape[1]}x{image.shape[0]} "
            "(width x height); they must be the same size (register the depth to the colour camera)"
        )
    return make_frame(image, d, K, T, name=Path(rgb).name)
