"""The Franka Panda of ``pybullet_data`` (``franka_panda/panda.urdf``): its joints, limits, named
configurations, where it stands by the table, and loading it into a PyBullet client.

Frames: the world frame of the simulation (z up, metres). The tool centre point (TCP) is the
URDF's ``panda_grasptarget`` link (:data:`TCP_LINK`), midway between the fingertips; its z axis is
the approach direction and its y axis the closing direction, as in
:class:`~sgbot.execute.grasp.Grasp`.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from sgbot.base.transforms import quaternion_xyzw, rotation_from_quaternion
from sgbot.scene.table import TableSpec

__all__ = [
    "URDF",
    "ARM_JOINTS",
    "FINGER_JOINTS",
    "HAND_LINKS",
    "FINGER_LINKS",
    "TCP_LINK",
    "LOWER",
    "UPPER",
    "HOME",
    "REST",
    "MAX_OPENING",
    "base_pose",
    "MAX_STATIONS",
    "stations",
    "station_name",
    "load_panda",
    "move_base",
    "set_arm",
    "link_pose",
    "pose_of",
]

URDF = "franka_panda/panda.urdf"
#: Revolute arm joints (``panda_joint1..7``); the joint index is also the child link's index.
ARM_JOINTS: tuple[int, ...] = tuple(range(7))
#: Prismatic finger joints; each opens 0..0.04 m.
FINGER_JOINTS: tuple[int, ...] = (9, 10)
#: The hand and fingers (link 7 is the massless flange ``panda_link8``).
HAND_LINKS: tuple[int, ...] = (7, 8, 9, 10)
FINGER_LINKS: tuple[int, ...] = (9, 10)
TCP_LINK = 11
#: Joint limits, radians (the URDF's).
LOWER: tuple[float, ...] = (-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671)
UPPER: tuple[float, ...] = (2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671)
#: Folded back, clear of the table and the cameras (where every move starts and ends).
HOME: tuple[float, ...] = (0.0, -1.76, 0.0, -2.9, 0.0, 1.2, math.pi / 4)
#: The null-space rest pose of the inverse kinematics: hand down over the table, elbow up.
REST: tuple[float, ...] = (0.0, -0.9, 0.0, -2.5, 0.0, 1.65, math.pi / 4)
#: Finger gap when fully open, metres.
MAX_OPENING = 0.08


def base_pose(table: TableSpec, base: tuple[float, float, float] | None = None) -> tuple[np.ndarray, float]:
    """``(position (3,), yaw)`` of the robot base: ``base`` (default 5 cm behind the middle of the
    table's back edge, at table height), turned to face the table centre."""
    position = np.array(base if base is not None else (table.cx, table.ymax + 0.05, table.height), float)
    if position.shape != (3,) or not np.all(np.isfinite(position)):
        raise ValueError(f"base: expected a finite (x, y, z), got {base!r}")
    yaw = math.atan2(table.cy - position[1], table.cx - position[0])
    return position, yaw


#: Stations a move tries besides the first at most (the nearest to its pick and place first).
MAX_STATIONS = 3


def stations(
    table: TableSpec,
    base: tuple[float, float, float] | None = None,
    *,
    mobile: bool = True,
    near: Any = None,
    shelf: tuple[float, float, float, float] | None = None,
    limit: int = MAX_STATIONS,
) -> list[tuple[np.ndarray, float]]:
    """Where the arm's base may stand for a move, in the order tried: ``base`` (:func:`base_pose`)
    and, with ``mobile`` and the default base, up to ``limit`` more of: 5 cm behind the back edge
    at a quarter of the table's length either side of its middle, 5 cm in front of the front edge at
    its middle and at those quarters, 5 cm left of the left edge at its middle, and (given the
    parking ``shelf``'s extent ``(x0, x1, y0, y1)`` beyond the right edge) 5 cm behind the shelf's
    middle. A base driven round the table: from one spot the arm reaches about 0.8 m, short of the
    far corners of a 1 m x 0.8 m table and of the shelf's front slots. With ``near`` ((K, 2 or 3)
    points: where the move picks and places), the nearest by the farther of the points come first.
    Each is ``(position (3,), yaw)``, facing the table centre."""
    first = base_pose(table, base)
    if not mobile or base is not None:
        return [first]
    quarter, z = table.length / 4, table.height
    spots = [(table.cx + dx, table.ymax + 0.05) for dx in (-quarter, quarter)]
    spots += [(table.cx + dx, table.ymin - 0.05) for dx in (0.0, -quarter, quarter)]
    spots.append((table.xmin - 0.05, table.cy))
    if shelf is not None:
        spots.append(((shelf[0] + shelf[1]) / 2, shelf[3] + 0.05))
    others = [base_pose(table, (x, y, z)) for x, y in spots]
    if near is not None:
        P = np.asarray(near, dtype=np.float64).reshape(-1, np.shape(near)[-1])[:, :2]
        others.sort(key=lambda s: float(np.max(np.linalg.norm(P - s[0][:2], axis=1))))
    return [first, *others[: max(0, int(limit))]]


def station_name(table: TableSpec, position: np.ndarray) -> str:
    """Where a base at ``position`` (3,) stands: ``behind`` or ``front`` (past the back or front
    edge), with ``left``/``right`` of the middle by more than an eighth of the length or ``beyond
    the left``/``right edge``; else ``left`` or ``right`` (past a side edge)."""
    x, y = float(position[0]), float(position[1])
    if table.ymin <= y <= table.ymax:
        return "left" if x < table.cx else "right"
    side = "behind" if y > table.ymax else "front"
    if x > table.xmax or x < table.xmin:
        return f"{side}, beyond the {'right' if x > table.xmax else 'left'} edge"
    if abs(x - table.cx) > table.length / 8:
        return f"{side}, {'right' if x > table.cx else 'left'}"
    return side


def load_panda(client: int, position: np.ndarray, yaw: float, *, self_collision: bool = False) -> int:
    """Load the Panda with a fixed base at ``position`` turned by ``yaw`` into PyBullet client
    ``client``, set to :data:`HOME` with open fingers; returns its body id."""
    import pybullet as p  # deferred: loads pybullet
    import pybullet_data  # deferred: loads pybullet

    flags = p.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT if self_collision else 0
    body = p.loadURDF(
        os.path.join(pybullet_data.getDataPath(), URDF),
        [float(v) for v in position],
        p.getQuaternionFromEuler([0.0, 0.0, float(yaw)]),
        useFixedBase=True,
        flags=flags,
        physicsClientId=client,
    )
    set_arm(client, body, HOME, MAX_OPENING / 2)
    return body


def move_base(client: int, body: int, position: np.ndarray, yaw: float) -> None:
    """Put the Panda ``body``'s base frame (the URDF's, as :func:`load_panda` places it) at
    ``position`` (3,) turned by ``yaw``. PyBullet moves a body by its base's centre of mass, which
    sits off the URDF frame: that offset is carried along."""
    import pybullet as p  # deferred: loads pybullet

    info = p.getDynamicsInfo(body, -1, physicsClientId=client)
    quat = p.getQuaternionFromEuler([0.0, 0.0, float(yaw)])
    com, com_quat = p.multiplyTransforms([float(v) for v in position], quat, info[3], info[4])
    p.resetBasePositionAndOrientation(body, com, com_quat, physicsClientId=client)


def set_arm(client: int, body: int, q: Any, finger: float | None = None) -> None:
    """Reset the arm's joints to ``q`` (7 radians) and, when given, each finger to ``finger`` metres
    (kinematic: no dynamics are stepped)."""
    import pybullet as p  # deferred: loads pybullet

    for j, v in zip(ARM_JOINTS, q):
        p.resetJointState(body, j, float(v), physicsClientId=client)
    if finger is not None:
        for j in FINGER_JOINTS:
            p.resetJointState(body, j, float(finger), physicsClientId=client)


def link_pose(client: int, body: int, link: int = TCP_LINK) -> np.ndarray:
    """(4, 4) world pose of a link's frame (default: the TCP) for the joints as they are now."""
    import pybullet as p  # deferred: loads pybullet

    s = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
    return pose_of(s[4], s[5])


def pose_of(position: Any, quaternion: Any) -> np.ndarray:
    """(4, 4) pose of a position and an ``(x, y, z, w)`` quaternion."""
    T = np.eye(4)
    T[:3, :3] = rotation_from_quaternion(quaternion)
    T[:3, 3] = np.asarray(position, dtype=np.float64)
    return T


def pybullet_pose(T: np.ndarray) -> tuple[list[float], list[float]]:
    """``(position, quaternion xyzw)`` lists of a (4, 4) pose, for PyBullet calls."""
    return [float(v) for v in T[:3, 3]], quaternion_xyzw(T[:3, :3])
