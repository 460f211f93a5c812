"""Pinhole cameras looking at the table, and the RGB-D frames PyBullet's TinyRenderer gives.

Conventions:

* ``K`` (3x3) uses OpenCV's pixel convention (pixel ``(u, v)`` is the image point ``(u, v)``).
  TinyRenderer samples each pixel at integer window coordinates and stores the rows bottom-up,
  so for its images ``cx = W/2`` and ``cy = H/2 - 1`` (with an off-centre projection
  ``cx = W (1 - P02) / 2``, ``cy = H (1 + P12) / 2 - 1``); ``fx = fy = (H/2) / tan(fov_y/2)``.
  Measured: back-projected depth of a rendered box lies on its faces to < 1e-5 m with this K,
  and 1-2 mm off with the half-pixel-centre guess ``(W/2 - 0.5, H/2 - 0.5)`` at 1 m.
* ``T_world_camera`` (4x4) maps points from the OpenCV camera frame (x right, y down, z forward)
  into the world frame (z-up, metres).
* Depth is metric z along the optical axis (metres): ``z = far*near / (far - (far - near)*d)`` of
  the depth buffer ``d``.
* Segmentation holds *segmentation ids*: 0 for the background (floor, sky), ``node id + 1`` for
  the table and every object (see :class:`sgbot.sim.scene.Scene`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgbot.base.checks import as_int

__all__ = ["Camera", "FixedCamera", "Frame", "look_at", "table_cameras", "add_noise", "camera_from_dict"]


@dataclass(frozen=True)
class Camera:
    """A pinhole camera.

    Attributes:
        width, height: image size in pixels.
        fov_y: vertical field of view, degrees.
        eye: (3,) camera centre, world metres.
        target: (3,) the point it looks at, world metres.
        up: (3,) world up hint (default +z).
        near, far: clipping planes, metres.
    """

    width: int
    height: int
    fov_y: float
    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    near: float = 0.01
    far: float = 10.0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            as_int(getattr(self, name), name, minimum=8, maximum=8192)
        if not (0 < self.fov_y < 170):
            raise ValueError(f"fov_y: expected degrees in (0, 170), got {self.fov_y!r}")
        if not (0 < self.near < self.far):
            raise ValueError(f"near, far: expected 0 < near < far metres, got {self.near!r}, {self.far!r}")
        if np.linalg.norm(np.subtract(self.eye, self.target)) < 1e-6:
            raise ValueError("eye: must differ from target")

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsics, OpenCV convention."""
        f = (self.height / 2) / math.tan(math.radians(self.fov_y) / 2)
        return np.array([[f, 0.0, self.width / 2], [0.0, f, self.height / 2 - 1.0], [0.0, 0.0, 1.0]])

    def view_matrix(self) -> list[float]:
        """PyBullet's (OpenGL, column-major) view matrix."""
        import pybullet as p  # deferred: importing the camera does not load the simulator

        return list(
            p.computeViewMatrix(
                list(map(float, self.eye)), list(map(float, self.target)), list(map(float, self.up))
            )
        )

    def projection_matrix(self) -> list[float]:
        import pybullet as p  # deferred: importing the camera does not load the simulator

        return list(
            p.computeProjectionMatrixFOV(
                float(self.fov_y), self.width / self.height, float(self.near), float(self.far)
            )
        )

    @property
    def T_world_camera(self) -> np.ndarray:
        """(4, 4) OpenCV camera frame -> world."""
        V = np.asarray(self.view_matrix(), dtype=np.float64).reshape(4, 4).T
        return np.linalg.inv(V) @ np.diag([1.0, -1.0, -1.0, 1.0])

    def to_dict(self) -> dict[str, Any]:
        """JSON record: intrinsics, pose and the look-at parameters."""
        return {
            "width": int(self.width),
            "height": int(self.height),
            "fov_y": float(self.fov_y),
            "eye": [float(x) for x in self.eye],
            "target": [float(x) for x in self.target],
            "up": [float(x) for x in self.up],
            "near": float(self.near),
            "far": float(self.far),
            "K": self.K.tolist(),
            "T_world_camera": self.T_world_camera.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Camera:
        return cls(
            int(d["width"]),
            int(d["height"]),
            float(d["fov_y"]),
            tuple(d["eye"]),
            tuple(d["target"]),
            tuple(d.get("up", (0.0, 0.0, 1.0))),
            float(d.get("near", 0.01)),
            float(d.get("far", 10.0)),
        )


@dataclass(frozen=True, eq=False)
class FixedCamera:
    """A pinhole camera given by its intrinsics and pose (e.g. read from a dataset), with the
    same interface as :class:`Camera`.

    Attributes:
        width, height: image size in pixels.
        K_matrix: (3, 3) intrinsics, OpenCV convention (see the module docstring).
        T_matrix: (4, 4) ``T_world_camera`` (OpenCV camera frame -> world).
        near, far: clipping planes for rendering, metres.
    """

    width: int
    height: int
    K_matrix: np.ndarray
    T_matrix: np.ndarray
    near: float = 0.01
    far: float = 10.0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            as_int(getattr(self, name), name, minimum=1, maximum=65536)
        K = np.array(self.K_matrix, dtype=np.float64)
        T = np.array(self.T_matrix, dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ValueError(f"K: expected a finite (3, 3) matrix with fx, fy > 0, got shape {K.shape}")
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"T_world_camera: expected a finite (4, 4) matrix, got shape {T.shape}")
        if not (0 < self.near < self.far):
            raise ValueError(f"near, far: expected 0 < near < far metres, got {self.near!r}, {self.far!r}")
        object.__setattr__(self, "K_matrix", K)
        object.__setattr__(self, "T_matrix", T)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsics, OpenCV convention."""
        return self.K_matrix.copy()

    @property
    def T_world_camera(self) -> np.ndarray:
        """(4, 4) OpenCV camera frame -> world."""
        return self.T_matrix.copy()

    def view_matrix(self) -> list[float]:
        """PyBullet's (OpenGL, column-major) view matrix."""
        V = np.linalg.inv(self.T_matrix @ np.diag([1.0, -1.0, -1.0, 1.0]))
        return [float(x) for x in V.T.reshape(-1)]

    def projection_matrix(self) -> list[float]:
        """OpenGL projection (column-major) that reproduces ``K`` for PyBullet's renderer."""
        W, H = self.width, self.height
        K, n, f = self.K_matrix, float(self.near), float(self.far)
        P = np.zeros((4, 4))
        P[0, 0] = 2 * K[0, 0] / W
        P[1, 1] = 2 * K[1, 1] / H
        P[0, 2] = 1 - 2 * K[0, 2] / W  # the inverse of the module's K convention
        P[1, 2] = 2 * (K[1, 2] + 1.0) / H - 1
        P[2, 2] = -(f + n) / (f - n)
        P[2, 3] = -2 * f * n / (f - n)
        P[3, 2] = -1.0
        return [float(x) for x in P.T.reshape(-1)]

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "fixed",
            "width": int(self.width),
            "height": int(self.height),
            "near": float(self.near),
            "far": float(self.far),
            "K": self.K_matrix.tolist(),
            "T_world_camera": self.T_matrix.tolist(),
        }

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, FixedCamera)
            and (self.width, self.height, self.near, self.far)
            == (other.width, other.height, other.near, other.far)
            and np.array_equal(self.K_matrix, other.K_matrix)
            and np.array_equal(self.T_matrix, other.T_matrix)
        )

    __hash__ = None  # type: ignore[assignment]


def camera_from_dict(d: dict[str, Any]) -> Camera | FixedCamera:
    """The camera of a JSON record: a look-at :class:`Camera` (``eye``/``target`` given) or a
    :class:`FixedCamera` (``K`` and ``T_world_camera`` only)."""
    if not isinstance(d, dict):
        raise ValueError(f"camera: expected a JSON object, got {type(d).__name__}")
    if d.get("type") != "fixed" and "eye" in d and "target" in d:
        return Camera.from_dict(d)
    try:
        return FixedCamera(
            int(d["width"]),
            int(d["height"]),
            np.asarray(d["K"], dtype=np.float64),
            np.asarray(d["T_world_camera"], dtype=np.float64),
            float(d.get("near", 0.01)),
            float(d.get("far", 10.0)),
        )
    except KeyError as exc:
        raise ValueError(f"camera: missing key {exc.args[0]!r}") from None


def look_at(
    target: Sequence[float],
    distance: float,
    azimuth_deg: float,
    elevation_deg: float,
    *,
    width: int = 640,
    height: int = 480,
    fov_y: float = 50.0,
    near: float = 0.01,
    far: float = 10.0,
) -> Camera:
    """A camera ``distance`` metres from ``target``, at ``azimuth_deg`` about +z from +x
    (-90 = on the viewer's side, -y) and ``elevation_deg`` above the horizon."""
    if distance <= 0:
        raise ValueError(f"distance: expected metres > 0, got {distance!r}")
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    t = np.asarray(target, dtype=np.float64)
    eye = t + distance * np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    return Camera(
        int(width),
        int(height),
        float(fov_y),
        tuple(float(x) for x in eye),
        tuple(float(x) for x in t),
        near=near,
        far=far,
    )


def table_cameras(
    rng: np.random.Generator,
    *,
    views: int = 2,
    table_centre: Sequence[float] = (0.0, 0.0, 0.0),
    width: int = 640,
    height: int = 480,
    fov_y: float = 50.0,
) -> list[Camera]:
    """``views`` cameras on the viewer's side of the table (-y), spread in azimuth from left to
    right, 0.95-1.15 m from a point near the table centre, 45-62 degrees above the horizon
    (seeded jitter)."""
    as_int(views, "views", minimum=1)
    cams = []
    centre = np.asarray(table_centre, dtype=np.float64)
    for k in range(views):
        base = -90.0 if views == 1 else -90.0 + (-18.0 + 36.0 * k / (views - 1))
        az = base + rng.uniform(-6.0, 6.0)
        el = rng.uniform(45.0, 62.0)
        dist = rng.uniform(0.95, 1.15)
        target = centre + np.array([rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.05), 0.0])
        cams.append(look_at(target, dist, az, el, width=width, height=height, fov_y=fov_y))
    return cams


@dataclass
class Frame:
    """One rendered view.

    Attributes:
        rgb: (H, W, 3) uint8.
        depth: (H, W) float32 metric depth, metres (optical-axis z).
        seg: (H, W) int32 segmentation ids (0 background, node id + 1 otherwise).
        camera: the camera.
    """

    rgb: np.ndarray
    depth: np.ndarray
    seg: np.ndarray
    camera: Camera | FixedCamera

    @property
    def K(self) -> np.ndarray:
        return self.camera.K

    @property
    def T_world_camera(self) -> np.ndarray:
        return self.camera.T_world_camera


def add_noise(
    frame: Frame, rng: np.random.Generator, *, depth_sigma: float = 0.003, rgb_sigma: float = 3.0
) -> Frame:
    """A copy of ``frame`` with Gaussian sensor noise: depth + N(0, depth_sigma) metres, RGB +
    N(0, rgb_sigma) levels (rounded, clipped to 0..255)."""
    if depth_sigma < 0 or rgb_sigma < 0:
        raise ValueError(f"depth_sigma, rgb_sigma: expected >= 0, got {depth_sigma!r}, {rgb_sigma!r}")
    depth = frame.depth
    if depth_sigma > 0:
        n = rng.standard_normal(size=depth.shape, dtype=np.float32)
        depth = (depth.astype(np.float32) + np.float32(depth_sigma) * n).astype(np.float32)
    rgb = frame.rgb
    if rgb_sigma > 0:
        n = rng.standard_normal(size=rgb.shape, dtype=np.float32)
        rgb = np.clip(np.rint(rgb.astype(np.float32) + np.float32(rgb_sigma) * n), 0, 255).astype(np.uint8)
    return Frame(rgb, depth, frame.seg.copy(), frame.camera)
