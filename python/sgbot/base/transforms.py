"""Rigid transforms and angles, the one home of the pose helpers every stage uses.

Frames: world z-up; ``T_a_b`` is a 4x4 matrix mapping points from frame b into frame a.  Angles in
radians.  :func:`pose_matrix` builds a pose from ``(x, y, z, yaw)``; :func:`yaw_of`,
:func:`tilt_of` and :func:`rotation_angle` read angles back; :func:`wrap_angle` wraps to
``[-pi, pi)``; quaternions are ``(x, y, z, w)`` as PyBullet takes them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "pose_matrix",
    "yaw_of",
    "rotation_angle",
    "tilt_of",
    "wrap_angle",
    "quaternion_xyzw",
    "rotation_from_quaternion",
]


def pose_matrix(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    """4x4 pose: a rotation of ``yaw`` radians about +z and a translation (metres)."""
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = [x, y, z]
    return T


def yaw_of(R: np.ndarray) -> float:
    """Heading (radians) of a rotation's x axis projected on the xy-plane (its y axis when the x
    axis points nearly straight up)."""
    x = R[:, 0]
    if math.hypot(x[0], x[1]) > 1e-6:
        return math.atan2(x[1], x[0])
    y = R[:, 1]
    return math.atan2(y[1], y[0]) - math.pi / 2


def rotation_angle(R: np.ndarray) -> float:
    """Angle (radians, in [0, pi]) of a 3x3 rotation (the upper-left block of ``R``)."""
    c = (float(np.trace(np.asarray(R)[:3, :3])) - 1.0) / 2.0
    return float(math.acos(max(-1.0, min(1.0, c))))


def tilt_of(T: np.ndarray) -> float:
    """Angle (radians, in [0, pi]) between the z axis of a rotation (or pose) and world +z."""
    return math.acos(max(-1.0, min(1.0, float(T[2, 2]))))


def wrap_angle(a: float) -> float:
    """An angle wrapped to [-pi, pi) radians."""
    return float((a + math.pi) % (2 * math.pi) - math.pi)


def quaternion_xyzw(R: np.ndarray) -> list[float]:
    """Unit quaternion (x, y, z, w) of a 3x3 rotation (w >= 0)."""
    m = np.asarray(R, dtype=np.float64)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    return [float(v) for v in q]


def rotation_from_quaternion(q: Sequence[float]) -> np.ndarray:
    """3x3 rotation of a quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
