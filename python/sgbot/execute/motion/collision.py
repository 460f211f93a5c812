"""Collision checking for the Panda in its own PyBullet DIRECT client (:class:`CollisionChecker`), so
that checking never disturbs the simulation it mirrors.

The checker holds a kinematic copy of the arm, the table, named obstacles (convex pieces, boxes) and,
optionally, a held object that follows the TCP. A configuration is in collision when any arm, hand
or held-object piece comes within ``margin`` metres of an obstacle or the table, or when the hand or
the wrist comes that close to the upper arm (self-collision). Queries are per configuration; the
poses of the obstacles change only through :meth:`CollisionChecker.set_pose`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from sgbot.execute.motion.panda import (
    FINGER_LINKS,
    HAND_LINKS,
    MAX_OPENING,
    TCP_LINK,
    link_pose,
    load_panda,
    move_base,
    pybullet_pose,
    set_arm,
)
from sgbot.scene.table import TableSpec

__all__ = ["CollisionChecker", "TABLE"]

#: The name of the table top among the checker's obstacles.
TABLE = "table"

# Self-collision pairs worth checking: the hand and the wrist against the shoulder and upper arm
# (the URDF's adjacent links always touch; joint limits keep the rest apart).
_SELF_PAIRS: tuple[tuple[int, int], ...] = tuple((a, b) for a in (6, 8, 9, 10) for b in (0, 1, 2)) + (
    (8, 3),
    (9, 3),
    (10, 3),
)


class CollisionChecker:
    """A kinematic Panda among obstacles, in a private PyBullet DIRECT client.

    Args:
        table: the table top (a box ``table.thickness`` thick under ``z = table.height``).
        base_position: (3,) robot base, world frame. base_yaw: radians about +z.
        margin: metres; closer than this counts as a collision.

    Use :meth:`close` (or a ``with`` block) to free the client.
    """

    def __init__(
        self, table: TableSpec, base_position: np.ndarray, base_yaw: float, *, margin: float = 0.004
    ) -> None:
        import pybullet as p  # deferred: loads pybullet

        if not margin >= 0:
            raise ValueError(f"margin: expected metres >= 0, got {margin!r}")
        self._p = p
        self.margin = float(margin)
        self.client: int = p.connect(p.DIRECT)
        self.robot = load_panda(self.client, base_position, base_yaw)
        self.obstacles: dict[str, list[int]] = {}
        self._held: list[int] = []
        self._held_name = ""
        self._T_tcp_held = np.eye(4)
        self.finger = MAX_OPENING / 2
        half = [table.length / 2, table.width / 2, table.thickness / 2]
        centre = np.eye(4)
        centre[:3, 3] = (table.cx, table.cy, table.height - table.thickness / 2)
        self.add_box(TABLE, half, centre)

    # -- lifetime
    def close(self) -> None:
        """Disconnect the client (idempotent)."""
        if self.client >= 0:
            self._p.disconnect(physicsClientId=self.client)
            self.client = -1

    def __enter__(self) -> CollisionChecker:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- obstacles
    def add_box(self, name: str, half_extents: Sequence[float], T: np.ndarray) -> None:
        """A box obstacle: ``half_extents`` (3,) metres, centred at the (4, 4) pose ``T``."""
        p, c = self._p, self.client
        shape = p.createCollisionShape(
            p.GEOM_BOX, halfExtents=[float(v) for v in half_extents], physicsClientId=c
        )
        self._add(name, [shape], T)

    def add_pieces(self, name: str, pieces: Sequence[np.ndarray], T: np.ndarray) -> None:
        """An obstacle of convex pieces: each (V, 3) vertices in the object's frame (their convex
        hull is used), the object at the (4, 4) pose ``T``."""
        if not pieces:
            raise ValueError(f"pieces: expected at least one piece for {name!r}")
        p, c = self._p, self.client
        shapes = [
            p.createCollisionShape(p.GEOM_MESH, vertices=np.asarray(v, float).tolist(), physicsClientId=c)
            for v in pieces
        ]
        self._add(name, shapes, T)

    def _add(self, name: str, shapes: list[int], T: np.ndarray) -> None:
        if name in self.obstacles or name == self._held_name:
            raise ValueError(f"name: an obstacle named {name!r} exists already")
        pos, quat = pybullet_pose(np.asarray(T, float))
        self.obstacles[name] = [
            self._p.createMultiBody(0.0, s, -1, pos, quat, physicsClientId=self.client) for s in shapes
        ]

    def set_pose(self, name: str, T: np.ndarray) -> None:
        """Move obstacle ``name`` to the (4, 4) pose ``T`` (the frame its pieces were given in)."""
        if name not in self.obstacles:
            raise ValueError(f"name: no obstacle {name!r} (have {sorted(self.obstacles)})")
        pos, quat = pybullet_pose(np.asarray(T, float))
        for b in self.obstacles[name]:
            self._p.resetBasePositionAndOrientation(b, pos, quat, physicsClientId=self.client)

    def attach(self, name: str, T_tcp_object: np.ndarray) -> None:
        """Obstacle ``name`` is held: from now on it moves with the TCP at ``T_tcp_object`` (4, 4)
        and is checked against the other obstacles and the arm (not the hand holding it)."""
        if self._held_name:
            raise ValueError(f"name: {self._held_name!r} is held already; detach it first")
        if name not in self.obstacles:
            raise ValueError(f"name: no obstacle {name!r} (have {sorted(self.obstacles)})")
        self._held = self.obstacles.pop(name)
        self._held_name = name
        self._T_tcp_held = np.asarray(T_tcp_object, float).copy()

    def detach(self, T: np.ndarray | None = None) -> None:
        """Put the held object back among the obstacles (at ``T``, default where it is now)."""
        if not self._held_name:
            return
        name, bodies = self._held_name, self._held
        self.obstacles[name] = bodies
        self._held, self._held_name = [], ""
        if T is not None:
            self.set_pose(name, T)

    @property
    def held(self) -> str:
        """The name of the held object ('' when the hand is empty)."""
        return self._held_name

    def move_base(self, position: np.ndarray, yaw: float) -> None:
        """Put the arm's base at ``position`` (3,) turned by ``yaw`` (a mobile base driven there)."""
        move_base(self.client, self.robot, position, yaw)

    # -- queries
    def set_configuration(self, q: Sequence[float], finger: float | None = None) -> np.ndarray:
        """Put the kinematic arm at ``q`` (7 radians; each finger at ``finger`` metres, default
        :attr:`finger`), move the held object with it, and return the TCP's (4, 4) world pose."""
        set_arm(self.client, self.robot, q, self.finger if finger is None else finger)
        T = link_pose(self.client, self.robot, TCP_LINK)
        if self._held:
            pos, quat = pybullet_pose(T @ self._T_tcp_held)
            for b in self._held:
                self._p.resetBasePositionAndOrientation(b, pos, quat, physicsClientId=self.client)
        return T

    def collisions(
        self,
        q: Sequence[float],
        *,
        ignore: Iterable[str] = (),
        touch: Iterable[str] = (),
        first: bool = False,
        margin: float | None = None,
    ) -> list[str]:
        """What the arm at ``q`` collides with, as ``"<link> / <obstacle>"`` strings (empty: free).

        Args:
            ignore: obstacles not checked at all (e.g. the object being grasped, during the approach).
            touch: obstacles the fingers (and a held object) may touch (e.g. the table while a lying
                knife is grasped or set down); the rest of the arm may not.
            first: stop at the first collision found.
            margin: metres, instead of :attr:`margin` (e.g. smaller for a straight approach).
        """
        p, c, robot = self._p, self.client, self.robot
        d = self.margin if margin is None else float(margin)
        self.set_configuration(q)
        ignored, touching = set(ignore), set(touch)
        found: list[str] = []
        for a, b in _SELF_PAIRS:
            if p.getClosestPoints(robot, robot, 0.0, linkIndexA=a, linkIndexB=b, physicsClientId=c):
                found.append(f"link {a} / link {b}")
                if first:
                    return found
        for name, bodies in self.obstacles.items():
            if name in ignored:
                continue
            allowed = FINGER_LINKS if name in touching else ()
            for body in bodies:
                for hit in p.getClosestPoints(robot, body, d, physicsClientId=c):
                    link = hit[3]
                    if link < 1 or link in allowed or link == TCP_LINK:  # the base stands beside the table
                        continue
                    found.append(f"link {link} / {name}")
                    break
                if self._held and name not in touching:
                    for h in self._held:
                        if p.getClosestPoints(h, body, d, physicsClientId=c):
                            found.append(f"{self._held_name} / {name}")
                            break
                if found and first:
                    return found
        if self._held:
            for h in self._held:
                hits = p.getClosestPoints(robot, h, 0.0, physicsClientId=c)
                links = {x[3] for x in hits if x[3] not in HAND_LINKS and x[3] != TCP_LINK and x[3] >= 0}
                found.extend(f"link {k} / {self._held_name}" for k in sorted(links))
        return found

    def is_valid(
        self,
        q: Sequence[float],
        *,
        ignore: Iterable[str] = (),
        touch: Iterable[str] = (),
        margin: float | None = None,
    ) -> bool:
        """True when the arm at ``q`` collides with nothing (see :meth:`collisions`)."""
        return not self.collisions(q, ignore=ignore, touch=touch, first=True, margin=margin)

    def tcp(self, q: Sequence[float]) -> np.ndarray:
        """(4, 4) world pose of the TCP at ``q`` (forward kinematics)."""
        return self.set_configuration(q)
