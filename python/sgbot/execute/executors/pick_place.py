"""The ``pick_place`` executor (:class:`PickPlaceExecutor`): the Franka Panda of ``pybullet_data``
(``franka_panda/panda.urdf``), fixed behind the table.

A top-down grasp is chosen from the object's observed point cloud: at the cloud's centre, the
fingers closing across its principal (long) axis on the table plane, at a height inside the
cloud's top. The arm follows straight Cartesian segments by inverse kinematics (position
control, bounded steps per segment): above the grasp, down, close, lift, over the place pose
(the grasp pose moved by ``T_delta``: its yaw and translation), down, open, up, home. Success is
checked by where the object ends up. It is slower and fails more often than the oracle (objects
wider than the gripper's 8 cm, goals out of the arm's reach, slips); every failure is reported
with its reason, never hidden.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any

import numpy as np

from sgbot.base.transforms import wrap_angle
from sgbot.execute.executors.base import MoveOutcome, SimExecutor
from sgbot.observe.boxes import min_area_rectangle
from sgbot.scene.table import TableSpec

__all__ = ["PickPlaceExecutor"]


def _yaw(R: np.ndarray) -> float:
    """Heading of a rotation's x axis on the table plane (no fallback for a vertical x axis)."""
    return math.atan2(R[1, 0], R[0, 0])


class PickPlaceExecutor(SimExecutor):
    """Pick and place with the Franka Panda from ``pybullet_data`` (module docstring).

    Args:
        base: ``(x, y, z)`` of the robot base, metres (default: 5 cm behind the middle of the
            table's back edge, at table height, facing the table centre; the arm reaches about
            0.8 m, so the front corners of the default 1 m x 0.8 m table are out of reach).
        max_opening: finger gap when open, metres (the Panda: 0.08).
        grip_force: newtons per finger. finger_friction: lateral friction of the finger pads.
        transit_height: metres above the table top for moves between grasp and place.
        segment_steps: simulation steps per 1 cm Cartesian waypoint; settle_steps: steps to
            close or open the gripper.
        tolerance: ``(metres, radians)``: success when the object ends this close to the target
            (yaw compared).
        max_steps: bound on the steps of one pick-and-place.
        width_margin: an object must be this much narrower than ``max_opening`` across the
            fingers to be grasped (metres), so that the open fingers clear it on the way down.
    """

    name = "pick_place"
    URDF = "franka_panda/panda.urdf"
    ARM = tuple(range(7))
    FINGERS = (9, 10)
    TCP = 11
    HOME = (0.0, -1.76, 0.0, -2.9, 0.0, 1.2, math.pi / 4)  # folded back, clear of the table and the cameras
    REST = (0.0, -0.9, 0.0, -2.5, 0.0, 1.65, math.pi / 4)  # the null-space rest pose of the IK
    LOWER = (-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671)
    UPPER = (2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671)

    def __init__(
        self,
        *,
        base: tuple[float, float, float] | None = None,
        max_opening: float = 0.08,
        grip_force: float = 60.0,
        finger_friction: float = 2.0,
        transit_height: float = 0.25,
        segment_steps: int = 4,
        settle_steps: int = 120,
        tolerance: tuple[float, float] = (0.03, math.radians(25.0)),
        max_steps: int = 6000,
        width_margin: float = 0.01,
    ) -> None:
        self.base = base
        self.max_opening = float(max_opening)
        self.grip_force = float(grip_force)
        self.finger_friction = float(finger_friction)
        self.transit_height = float(transit_height)
        self.segment_steps = int(segment_steps)
        self.settle_steps = int(settle_steps)
        self.tolerance = (float(tolerance[0]), float(tolerance[1]))
        self.max_steps = int(max_steps)
        self.width_margin = float(width_margin)
        self._robots: dict[int, int] = {}  # scene client -> robot body
        self._steps = 0

    def __repr__(self) -> str:
        return f"PickPlaceExecutor(base={self.base}, grip_force={self.grip_force})"

    # -- robot set-up
    def robot(self, world: Any) -> int:
        """The robot's body id in the world's physics client (loaded on first use)."""
        import pybullet as p  # deferred: loads pybullet
        import pybullet_data  # deferred: loads pybullet

        c = world.scene.client
        if c in self._robots:
            return self._robots[c]
        t = world.table
        base = self.base if self.base is not None else (t.cx, t.ymax + 0.05, t.height)
        yaw = math.atan2(t.cy - base[1], t.cx - base[0])
        path = os.path.join(pybullet_data.getDataPath(), self.URDF)
        body = p.loadURDF(
            path,
            list(base),
            p.getQuaternionFromEuler([0.0, 0.0, yaw]),
            useFixedBase=True,
            flags=p.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT,
            physicsClientId=c,
        )
        for j, q in zip(self.ARM, self.HOME):
            p.resetJointState(body, j, q, physicsClientId=c)
        for j in self.FINGERS:
            p.resetJointState(body, j, self.max_opening / 2, physicsClientId=c)
            p.changeDynamics(
                body,
                j,
                lateralFriction=self.finger_friction,
                spinningFriction=0.01,
                frictionAnchor=True,
                physicsClientId=c,
            )
        self._robots[c] = body
        self._base_yaw = yaw
        self._hold(world, body, list(self.HOME), self.max_opening / 2)
        return body

    def _hold(self, world: Any, body: int, q: list[float], finger: float, force: float | None = None) -> None:
        import pybullet as p  # deferred: loads pybullet

        c = world.scene.client
        p.setJointMotorControlArray(
            body, list(self.ARM), p.POSITION_CONTROL, targetPositions=q, forces=[240.0] * 7, physicsClientId=c
        )
        f = self.grip_force if force is None else force
        p.setJointMotorControlArray(
            body,
            list(self.FINGERS),
            p.POSITION_CONTROL,
            targetPositions=[finger, finger],
            forces=[f, f],
            physicsClientId=c,
        )

    def _step(self, world: Any, n: int) -> None:
        world.scene.step(n)
        self._steps += n

    def _tcp(self, world: Any, body: int) -> np.ndarray:
        import pybullet as p  # deferred: loads pybullet

        s = p.getLinkState(body, self.TCP, computeForwardKinematics=True, physicsClientId=world.scene.client)
        return np.array(s[4])

    def _ik(self, world: Any, body: int, pos: np.ndarray, yaw: float) -> list[float]:
        import pybullet as p  # deferred: loads pybullet

        orn = p.getQuaternionFromEuler([math.pi, 0.0, yaw])
        ranges = [u - l for l, u in zip(self.LOWER, self.UPPER)]
        q = p.calculateInverseKinematics(
            body,
            self.TCP,
            list(map(float, pos)),
            orn,
            lowerLimits=list(self.LOWER),
            upperLimits=list(self.UPPER),
            jointRanges=ranges,
            restPoses=list(self.REST),
            maxNumIterations=200,
            residualThreshold=1e-4,
            physicsClientId=world.scene.client,
        )
        return list(q[:7])

    def _finger_gap(self, world: Any, body: int) -> float:
        import pybullet as p  # deferred: loads pybullet

        c = world.scene.client
        return float(sum(p.getJointState(body, j, physicsClientId=c)[0] for j in self.FINGERS))

    def _go(
        self,
        world: Any,
        body: int,
        pos: np.ndarray,
        yaw: float,
        finger: float,
        *,
        step: float = 0.01,
        tol: float = 0.01,
    ) -> bool:
        """Follow a straight line from the current TCP to ``pos`` (waypoints ``step`` apart)."""
        start = self._tcp(world, body)
        n = max(1, int(math.ceil(np.linalg.norm(pos - start) / step)))
        for k in range(1, n + 1):
            wp = start + (pos - start) * k / n
            self._hold(world, body, self._ik(world, body, wp, yaw), finger)
            self._step(world, self.segment_steps)
            if self._steps > self.max_steps:
                return False
        for _ in range(30):  # converge at the end
            if np.linalg.norm(self._tcp(world, body) - pos) < tol * 0.5:
                break
            self._hold(world, body, self._ik(world, body, pos, yaw), finger)
            self._step(world, 4)
        return bool(np.linalg.norm(self._tcp(world, body) - pos) < tol)

    # -- grasp choice
    def grasp(self, points: np.ndarray, table: TableSpec) -> tuple[np.ndarray, float, float]:
        """A top-down grasp of a cloud: ``(position (3,), gripper yaw, width across the fingers)``.

        The position is the centre of the cloud's footprint (min-area rectangle), at
        ``max(top - 2 cm, table + 1/2 of the height)`` up to 1 cm above the table; the fingers close
        across the rectangle's long side, so ``width`` is its short side.
        """
        P = np.asarray(points, dtype=np.float64)
        l, w, cx, cy, yaw = min_area_rectangle(P[:, :2])
        top = float(P[:, 2].max())
        h = top - table.height
        z = max(top - 0.02, table.height + 0.5 * h, table.height + 0.008)
        # with the hand pointing down at heading ``yaw`` the fingers close along world
        # (sin yaw, -cos yaw): across the long side when the heading is the long side's
        return np.array([cx, cy, z]), wrap_angle(yaw), float(w)

    # -- the move
    def _carry_out(
        self, world: Any, node: int, T_delta: np.ndarray, t0: float, obs: Any, points: np.ndarray | None
    ) -> MoveOutcome:
        self._steps = 0
        start = world.pose(node)
        target = T_delta @ start
        P = points if points is not None else (obs.points if obs is not None else None)
        if P is None or len(P) < 3:
            return self._outcome(world, node, target, t0, "no point cloud to grasp from")
        body = self.robot(world)
        table = world.table
        g, gyaw, width = self.grasp(P, table)
        if width > self.max_opening - self.width_margin:
            out = self._outcome(
                world,
                node,
                target,
                t0,
                f"too wide for the gripper ({width * 100:.1f} cm across, opening "
                f"{self.max_opening * 100:.0f} cm)",
            )
            out.retry = False
            return out
        # the grasp yaw is defined modulo pi: pick the one nearer the wrist's rest
        if abs(wrap_angle(gyaw - self._base_yaw - math.pi / 2)) > math.pi / 2:
            gyaw = wrap_angle(gyaw + math.pi)
        dyaw = _yaw(T_delta[:3, :3])
        place = T_delta[:3, :3] @ g + T_delta[:3, 3]
        place[2] = g[2] + (T_delta[2, 3] if abs(T_delta[2, 3]) > 0.005 else 0.0) + 0.004
        pyaw = wrap_angle(gyaw + dyaw)
        up = table.height + self.transit_height
        opening = self.max_opening / 2
        ok = self._go(world, body, np.array([g[0], g[1], up]), gyaw, opening, step=0.03, tol=0.02)
        if not ok:
            return self._home_and(world, body, node, target, t0, "the grasp is out of the arm's reach")
        self._step(world, self.settle_steps // 2)  # let the wrist turn before going down
        ok = self._go(world, body, g, gyaw, opening, tol=0.012)
        if not ok:
            return self._home_and(world, body, node, target, t0, "could not reach down to the grasp")
        q = self._ik(world, body, g, gyaw)
        self._hold(world, body, q, 0.0)
        self._step(world, self.settle_steps)
        if self._finger_gap(world, body) < 0.002:
            return self._home_and(world, body, node, target, t0, "the fingers closed on nothing")
        self._go(world, body, np.array([g[0], g[1], up]), gyaw, 0.0, tol=0.03)
        lifted = world.pose(node)[2, 3] - start[2, 3]
        if lifted < 0.5 * (up - g[2]):
            return self._home_and(
                world, body, node, target, t0, f"the object slipped (lifted {lifted * 100:.1f} cm)"
            )
        ok = self._go(world, body, np.array([place[0], place[1], up]), pyaw, 0.0, step=0.02, tol=0.03)
        if not ok:
            self._open_and_retreat(world, body, pyaw)
            return self._home_and(world, body, node, target, t0, "the place pose is out of the arm's reach")
        self._go(world, body, place, pyaw, 0.0, tol=0.015)
        self._open_and_retreat(world, body, pyaw)
        return self._home_and(world, body, node, target, t0, "")

    def _open_and_retreat(self, world: Any, body: int, yaw: float) -> None:
        tcp = self._tcp(world, body)
        q = self._ik(world, body, tcp, yaw)
        self._hold(world, body, q, self.max_opening / 2)
        self._step(world, self.settle_steps // 2)
        self._go(
            world,
            body,
            np.array([tcp[0], tcp[1], world.table.height + self.transit_height]),
            yaw,
            self.max_opening / 2,
            step=0.02,
            tol=0.05,
        )

    def _home_and(
        self, world: Any, body: int, node: int, target: np.ndarray, t0: float, message: str
    ) -> MoveOutcome:
        self._hold(world, body, list(self.HOME), self.max_opening / 2)
        self._step(world, 240)
        world.scene.settle(240)
        return self._outcome(world, node, target, t0, message)

    def _outcome(self, world: Any, node: int, target: np.ndarray, t0: float, message: str) -> MoveOutcome:
        final = world.pose(node)
        pe = float(np.linalg.norm(final[:3, 3] - target[:3, 3]))
        re = abs(wrap_angle(_yaw(final[:3, :3]) - _yaw(target[:3, :3])))
        tilt_ok = final[2, 2] > math.cos(math.radians(30.0))
        ok = not message and pe < self.tolerance[0] and re < self.tolerance[1] and tilt_ok
        if not message and not ok:
            message = f"ended {pe * 100:.1f} cm / {math.degrees(re):.0f} deg from the target" + (
                "" if tilt_ok else " and tipped over"
            )
        return MoveOutcome(ok, target, final, pe, re, self._steps, time.perf_counter() - t0, message)
