"""The simulated Panda of the ``pick_place`` executor: the arm in the world's PyBullet client driven
along joint paths by position control (:class:`SimArm`), and the collision model of that world the
motion planner checks against (:func:`checker_for`).

The collision model mirrors the world's objects (their convex collision pieces, at their poses now),
the table and the parking shelf in a separate DIRECT client
(:class:`~sgbot.execute.motion.CollisionChecker`), so planning never disturbs the simulation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sgbot.execute.motion.collision import CollisionChecker
from sgbot.execute.motion.ik import way_out
from sgbot.execute.motion.panda import (
    ARM_JOINTS,
    FINGER_JOINTS,
    HOME,
    LOWER,
    MAX_OPENING,
    TCP_LINK,
    UPPER,
    base_pose,
    link_pose,
    load_panda,
    move_base,
)
from sgbot.execute.motion.planner import interpolate

__all__ = ["PARKING_SHELF", "SimArm", "checker_for", "object_name"]


#: The collision model's name of the parking shelf beside the table (where the world has one).
PARKING_SHELF = "parking shelf"


def object_name(node: int) -> str:
    """The collision model's name of object ``node``."""
    return f"object {int(node)}"


def checker_for(world: Any, base: tuple[float, float, float] | None, *, margin: float) -> CollisionChecker:
    """A :class:`CollisionChecker` of ``world`` (a :class:`~sgbot.execute.world.SimWorld`): the
    Panda at :func:`~sgbot.execute.motion.panda.base_pose`, every object of ``world.scene`` named
    :func:`object_name` at its pose now, and the parking shelf when the world has one."""
    position, yaw = base_pose(world.table, base)
    checker = CollisionChecker(world.table, position, yaw, margin=margin)
    try:
        for node, obj in sorted(world.scene.objects.items()):
            model = obj.model
            pieces = [m.vertices for m in model.collision] or [model.mesh.vertices]
            checker.add_pieces(object_name(node), pieces, world.pose(node))
        parking = getattr(world, "parking", None)
        if getattr(world, "shelf_body", None) is not None and parking is not None:
            x0, x1, y0, y1 = parking.extent
            th = world.table.thickness
            T = np.eye(4)
            T[:3, 3] = ((x0 + x1) / 2, (y0 + y1) / 2, parking.z - th / 2)
            checker.add_box(PARKING_SHELF, ((x1 - x0) / 2, (y1 - y0) / 2, th / 2), T)
    except Exception:
        checker.close()
        raise
    return checker


class SimArm:
    """The Panda in a simulated world, moved by position control.

    Args:
        world: the :class:`~sgbot.execute.world.SimWorld` (its ``scene.client``).
        base: robot base (:func:`~sgbot.execute.motion.panda.base_pose`).
        arm_force: newtons-metres per arm joint. grip_force: newtons per finger.
        finger_friction: lateral friction of the finger pads.
        pad_torque: spinning and rolling friction of the pads, metres (torque per newton of grip):
            a point contact resists no turning, a 1.8 cm rubber pad does (a plate held by its rim
            would swing down about the fingers without it).
        steps_per_waypoint: simulation steps per joint waypoint of a path (waypoints are
            ``max_step`` radians apart at most).
    """

    def __init__(
        self,
        world: Any,
        base: tuple[float, float, float] | None,
        *,
        arm_force: float = 240.0,
        grip_force: float = 60.0,
        finger_friction: float = 2.0,
        pad_torque: float = 0.01,
        steps_per_waypoint: int = 3,
        max_step: float = 0.03,
    ) -> None:
        import pybullet as p  # deferred: loads pybullet

        self._p = p
        self.world = world
        self.client = world.scene.client
        position, self.yaw = base_pose(world.table, base)
        self.body = load_panda(self.client, position, self.yaw)
        for j in FINGER_JOINTS:
            p.changeDynamics(
                self.body,
                j,
                lateralFriction=finger_friction,
                spinningFriction=pad_torque,
                rollingFriction=pad_torque,
                frictionAnchor=True,
                physicsClientId=self.client,
            )
        self.arm_force, self.grip_force = float(arm_force), float(grip_force)
        self.finger_force = self.grip_force  # newtons per finger now (0: limp, see release)
        self.steps_per_waypoint, self.max_step = int(steps_per_waypoint), float(max_step)
        self.finger = MAX_OPENING / 2
        self.target = np.asarray(HOME, float)
        self.steps = 0
        self.hold(HOME)

    def q(self) -> np.ndarray:
        """(7,) the arm's joint angles now, radians."""
        s = self._p.getJointStates(self.body, list(ARM_JOINTS), physicsClientId=self.client)
        return np.array([x[0] for x in s])

    def tcp(self) -> np.ndarray:
        """(4, 4) the TCP's world pose now."""
        return link_pose(self.client, self.body, TCP_LINK)

    def finger_gap(self) -> float:
        """Metres between the fingers now."""
        s = self._p.getJointStates(self.body, list(FINGER_JOINTS), physicsClientId=self.client)
        return float(sum(x[0] for x in s))

    def hold(self, q: Any, finger: float | None = None, force: float | None = None) -> None:
        """Command the arm to ``q`` (7 radians) and each finger to ``finger`` metres with ``force``
        newtons (default: as last commanded)."""
        p, c = self._p, self.client
        self.target = np.asarray(q, float).copy()
        if finger is not None:
            self.finger = float(finger)
        p.setJointMotorControlArray(
            self.body,
            list(ARM_JOINTS),
            p.POSITION_CONTROL,
            targetPositions=[float(v) for v in q],
            forces=[self.arm_force] * 7,
            physicsClientId=c,
        )
        if force is not None:
            self.finger_force = float(force)
        f = self.finger_force
        p.setJointMotorControlArray(
            self.body,
            list(FINGER_JOINTS),
            p.POSITION_CONTROL,
            targetPositions=[self.finger, self.finger],
            forces=[f, f],
            physicsClientId=c,
        )

    def move_base(self, position: np.ndarray, yaw: float) -> None:
        """Drive the base to ``position`` (3,) turned by ``yaw`` (teleported: the arm keeps its joints)."""
        move_base(self.client, self.body, position, yaw)
        self.yaw = float(yaw)

    def step(self, n: int) -> None:
        self.world.scene.step(int(n))
        self.steps += int(n)

    def follow(
        self,
        path: np.ndarray,
        *,
        max_steps: int,
        tolerance: float = 0.02,
        settle: int = 60,
        steps_per_waypoint: int | None = None,
    ) -> bool:
        """Follow the joint path (K, 7) waypoint by waypoint (``steps_per_waypoint`` simulation steps
        each, default the arm's: more is slower), then wait up to ``settle`` steps for the arm to
        arrive within ``tolerance`` radians in every joint; False only when the step budget
        ``max_steps`` (of this arm, all moves) runs out (where the arm got to: :meth:`q`)."""
        dense = interpolate(np.asarray(path, float), self.max_step)
        per = self.steps_per_waypoint if steps_per_waypoint is None else int(steps_per_waypoint)
        for q in dense[1:]:
            self.hold(q)
            self.step(per)
            if self.steps > max_steps:
                return False
        goal = dense[-1]
        for _ in range(max(1, settle // 10)):
            if float(np.max(np.abs(self.q() - goal))) < tolerance:
                break
            self.step(10)
        return True

    def grip(self, steps: int) -> None:
        """Close the fingers with the grip force for ``steps`` steps (they stop on what they hold),
        the arm held at its last target."""
        self.hold(self.target, 0.0, self.grip_force)
        self.step(steps)

    def free(self, checker: CollisionChecker, max_steps: int) -> None:
        """Raise an arm left touching something straight up until it is clear (a path can be planned
        from there: :func:`~sgbot.execute.motion.ik.way_out`; ``checker`` mirrors the world); where
        no rise frees it, it stays."""
        path = way_out(checker, np.clip(self.q(), LOWER, UPPER))
        if path is not None and len(path) > 1:
            self.follow(path, max_steps=max_steps)

    def release(self, steps: int, opening: float = MAX_OPENING, force: float | None = None) -> None:
        """Open the fingers to ``opening`` metres apart (default fully) for ``steps`` steps, the arm
        held at its last target; ``force``: newtons per finger from now on (default the grip force;
        0 leaves them limp, pushed by what they touch)."""
        self.hold(
            self.target, min(MAX_OPENING, float(opening)) / 2, self.grip_force if force is None else force
        )
        self.step(steps)
