"""Executors: how one planned move is carried out in the PyBullet world.

An :class:`Executor` has a ``name`` and ``move(world, node, T_delta, *, kind, observation, points)
-> MoveOutcome``: move object ``node`` of a :class:`~sgbot.execute.loop.SimWorld` by the world-frame
motion ``T_delta`` (so its pose becomes ``T_delta @ T_world_object``), and say how it went.

``oracle`` (:class:`OracleExecutor`, the default; what the paper's numbers use)
    Sets the object to the target pose lifted ``lift`` metres (5 cm) and simulates ``steps``
    (1000) steps of ``timestep`` (1/480 s) seconds so that it settles, as the authors' code does.

``pick_place`` (:class:`PickPlaceExecutor`)
    The Franka Panda of ``pybullet_data`` (``franka_panda/panda.urdf``), fixed behind the table.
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
import time
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from sgbot.execute.loop import rotation_angle

__all__ = ["Executor", "MoveOutcome", "OracleExecutor", "PickPlaceExecutor", "EXECUTORS", "make_executor"]


@dataclass
class MoveOutcome:
    """How one move went.

    Attributes:
        success: the object ended within the executor's tolerance of ``target``.
        target: (4, 4) commanded ``T_world_object``. final: (4, 4) pose at the end.
        position_error: metres between final and target positions.
        rotation_error: radians between final and target orientations (yaw only for
            ``pick_place``, whose grasp fixes the object's tilt).
        steps: simulation steps run. seconds: wall time.
        message: what went wrong (empty on success), or a short note.
        blocked_by: nodes the target pose would overlap; non-empty when the executor refused
            the move (the object was not moved).
        retry: ``False`` when trying again cannot help (e.g. an object too wide for the gripper).
    """

    success: bool
    target: np.ndarray
    final: np.ndarray
    position_error: float
    rotation_error: float
    steps: int
    seconds: float
    message: str = ""
    blocked_by: tuple[int, ...] = ()
    retry: bool = True


@runtime_checkable
class Executor(Protocol):
    """The executor interface (module docstring)."""

    name: str

    def move(
        self,
        world: Any,
        node: int,
        T_delta: np.ndarray,
        *,
        kind: str = "move",
        observation: Any = None,
        points: np.ndarray | None = None,
    ) -> MoveOutcome: ...


def _check_T(T: Any) -> np.ndarray:
    from sgbot.base.checks import as_rigid

    return as_rigid(np.asarray(T, dtype=np.float64), "T_delta")


def _yaw(R: np.ndarray) -> float:
    return math.atan2(R[1, 0], R[0, 0])


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _snap_upright(T: np.ndarray, max_tilt: float) -> np.ndarray:
    """``T`` with its rotation replaced by the pure yaw of its x axis when its z axis is within
    ``max_tilt`` radians of world +z."""
    if math.acos(max(-1.0, min(1.0, float(T[2, 2])))) > max_tilt:
        return T
    from sgbot.base.transforms import yaw_of

    yaw = yaw_of(T[:3, :3])
    c, s = math.cos(yaw), math.sin(yaw)
    out = T.copy()
    out[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    return out


class OracleExecutor:
    """Teleport to the target pose lifted ``lift`` metres and let physics settle it.

    Args:
        lift: metres above the target (the authors: 0.05).
        steps: simulation steps after the reset (the authors: 1000).
        timestep: seconds per step during the settle (the authors: 1/480); the scene's own
            timestep is restored afterwards.
        tolerance: ``(metres, radians)``: success when the settled pose is this close to the target.
        max_extra_lift: when the lifted pose still overlaps another body (a goal imagined or
            matched into a neighbour), the object is raised further in 1 cm steps, up to this many
            metres, so that physics drops it instead of throwing it (our addition; 0 disables).
        retry_lift: the lift of a retry after this executor's previous move of the same object
            failed (our addition: dropped from 5 cm, the library's cups fall over in our
            measurements; ``None`` keeps ``lift``).
        upright_snap: a target whose object z axis is within this angle (radians) of world +z is
            stood exactly upright, keeping its heading (our addition: goals on a table stand
            upright, and a match that stands a fallen object up leaves a few degrees of tilt that
            tip it over again; 0 disables).
        overlap_tolerance: a target pose whose collision shape would sink more than this many
            metres into another object is refused, the object is not moved and the outcome names
            the objects in the way (``blocked_by``), so the planner waits for them (our addition:
            a partial view can hide the part of a neighbour that a goal overlaps; 0 disables).
    """

    name = "oracle"

    def __init__(
        self,
        *,
        lift: float = 0.05,
        steps: int = 1000,
        timestep: float = 1.0 / 480.0,
        tolerance: tuple[float, float] = (0.02, math.radians(20.0)),
        max_extra_lift: float = 0.15,
        retry_lift: float | None = 0.01,
        upright_snap: float = math.radians(30.0),
        overlap_tolerance: float = 0.01,
    ) -> None:
        if not (lift >= 0 and math.isfinite(lift)):
            raise ValueError(f"lift: expected metres >= 0, got {lift!r}")
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
            raise ValueError(f"steps: expected an int >= 0, got {steps!r}")
        if not (0 < timestep <= 0.05):
            raise ValueError(f"timestep: expected seconds in (0, 0.05], got {timestep!r}")
        self.lift, self.steps, self.timestep = float(lift), int(steps), float(timestep)
        self.tolerance = (float(tolerance[0]), float(tolerance[1]))
        self.max_extra_lift = float(max_extra_lift)
        if retry_lift is None:
            retry_lift = self.lift
        if not (retry_lift >= 0 and math.isfinite(retry_lift)):
            raise ValueError(f"retry_lift: expected metres >= 0, got {retry_lift!r}")
        self.retry_lift = float(retry_lift)
        self._failed: set[tuple[int, int]] = set()
        self.upright_snap = float(upright_snap)
        self.overlap_tolerance = float(overlap_tolerance)

    def __repr__(self) -> str:
        return f"OracleExecutor(lift={self.lift}, steps={self.steps}, timestep={self.timestep:.6g})"

    def move(
        self,
        world: Any,
        node: int,
        T_delta: np.ndarray,
        *,
        kind: str = "move",
        observation: Any = None,
        points: np.ndarray | None = None,
    ) -> MoveOutcome:
        import pybullet as p

        t0 = time.perf_counter()
        T_delta = _check_T(T_delta)
        current = world.pose(node)
        target = T_delta @ current
        if self.upright_snap > 0:
            target = _snap_upright(target, self.upright_snap)
        key = (id(world), int(node))
        lift = self.lift if key not in self._failed else self.retry_lift
        scene = world.scene
        if self.overlap_tolerance > 0:
            world.set_pose(node, target)
            hits = self._overlaps(world, node)
            blockers = tuple(n for n, depth in hits.items() if depth > self.overlap_tolerance)
            if blockers:
                world.set_pose(node, current)
                worst = max(hits[n] for n in blockers)
                return MoveOutcome(
                    False,
                    target,
                    current,
                    float(np.linalg.norm(current[:3, 3] - target[:3, 3])),
                    rotation_angle(current[:3, :3] @ target[:3, :3].T),
                    0,
                    time.perf_counter() - t0,
                    f"refused: the target overlaps node(s) {list(blockers)} by up to {worst * 100:.1f} cm",
                    blockers,
                )
        lifted = target.copy()
        lifted[2, 3] += lift
        world.set_pose(node, lifted)
        extra = self._clear(world, node, lifted)
        p.setPhysicsEngineParameter(fixedTimeStep=self.timestep, physicsClientId=scene.client)
        try:
            scene.step(self.steps)
        finally:
            p.setPhysicsEngineParameter(fixedTimeStep=scene.timestep, physicsClientId=scene.client)
        final = world.pose(node)
        pe = float(np.linalg.norm(final[:3, 3] - target[:3, 3]))
        re = rotation_angle(final[:3, :3] @ target[:3, :3].T)
        ok = pe < self.tolerance[0] and re < self.tolerance[1]
        msg = "" if ok else f"settled {pe * 100:.1f} cm / {math.degrees(re):.0f} deg from the target"
        if extra > 0:
            msg = (
                msg + "; " if msg else ""
            ) + f"dropped from {100 * (lift + extra):.0f} cm to clear an overlap"
        if lift != self.lift:
            msg = (msg + "; " if msg else "") + f"retry dropped from {100 * lift:.0f} cm"
        if ok:
            self._failed.discard(key)
        else:
            self._failed.add(key)
        return MoveOutcome(ok, target, final, pe, re, self.steps, time.perf_counter() - t0, msg)

    def _overlaps(self, world: Any, node: int) -> dict[int, float]:
        """``{other node: penetration depth (metres)}`` of the object's collision shape now."""
        import pybullet as p

        scene = world.scene
        c = scene.client
        body = scene.objects[node].body
        out: dict[int, float] = {}
        for n, o in scene.objects.items():
            if n == node:
                continue
            pts = p.getClosestPoints(body, o.body, 0.0, physicsClientId=c)
            depth = max((-pt[8] for pt in pts), default=0.0)
            if depth > 0:
                out[n] = float(depth)
        return out

    def _clear(self, world: Any, node: int, lifted: np.ndarray) -> float:
        """Raise the lifted pose in 1 cm steps (at most ``max_extra_lift``) while it still
        penetrates another body by more than 2 mm: teleporting into an overlap makes PyBullet
        throw the object off the table. Returns the extra lift, metres."""
        import pybullet as p

        scene = world.scene
        c = scene.client
        body = scene.objects[node].body
        others = [o.body for n, o in scene.objects.items() if n != node] + [scene.table_body]
        shelf = getattr(world, "shelf_body", None)
        if shelf is not None:
            others.append(shelf)
        extra = 0.0
        T = lifted.copy()
        while extra < self.max_extra_lift:
            hit = any(
                pt[8] < -0.002 for b in others for pt in p.getClosestPoints(body, b, 0.0, physicsClientId=c)
            )
            if not hit:
                break
            extra += 0.01
            T[2, 3] = lifted[2, 3] + extra
            world.set_pose(node, T)
        return extra


class PickPlaceExecutor:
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
        import pybullet as p
        import pybullet_data

        c = world.scene.client
        if c in self._robots:
            return self._robots[c]
        t = world.table
        base = self.base if self.base is not None else (t.cx, t.ymax + 0.05, t.height)
        yaw = math.atan2(t.cy - base[1], t.cx - base[0])
        import os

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
        import pybullet as p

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
        import pybullet as p

        s = p.getLinkState(body, self.TCP, computeForwardKinematics=True, physicsClientId=world.scene.client)
        return np.array(s[4])

    def _ik(self, world: Any, body: int, pos: np.ndarray, yaw: float) -> list[float]:
        import pybullet as p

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
        import pybullet as p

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
    def grasp(self, points: np.ndarray, table: Any) -> tuple[np.ndarray, float, float]:
        """A top-down grasp of a cloud: ``(position (3,), gripper yaw, width across the fingers)``.

        The position is the centre of the cloud's footprint (min-area rectangle), at
        ``max(top - 2 cm, table + 1/2 of the height)`` up to 1 cm above the table; the fingers close
        across the rectangle's long side, so ``width`` is its short side.
        """
        from sgbot.observe.observation import min_area_rectangle

        P = np.asarray(points, dtype=np.float64)
        l, w, cx, cy, yaw = min_area_rectangle(P[:, :2])
        top = float(P[:, 2].max())
        h = top - table.height
        z = max(top - 0.02, table.height + 0.5 * h, table.height + 0.008)
        # with the hand pointing down at heading ``yaw`` the fingers close along world
        # (sin yaw, -cos yaw): across the long side when the heading is the long side's
        return np.array([cx, cy, z]), _wrap(yaw), float(w)

    # -- the move
    def move(
        self,
        world: Any,
        node: int,
        T_delta: np.ndarray,
        *,
        kind: str = "move",
        observation: Any = None,
        points: np.ndarray | None = None,
    ) -> MoveOutcome:
        t0 = time.perf_counter()
        T_delta = _check_T(T_delta)
        self._steps = 0
        start = world.pose(node)
        target = T_delta @ start
        P = points if points is not None else (observation.points if observation is not None else None)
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
        if abs(_wrap(gyaw - self._base_yaw - math.pi / 2)) > math.pi / 2:
            gyaw = _wrap(gyaw + math.pi)
        dyaw = _yaw(T_delta[:3, :3])
        place = T_delta[:3, :3] @ g + T_delta[:3, 3]
        place[2] = g[2] + (T_delta[2, 3] if abs(T_delta[2, 3]) > 0.005 else 0.0) + 0.004
        pyaw = _wrap(gyaw + dyaw)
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
        re = abs(_wrap(_yaw(final[:3, :3]) - _yaw(target[:3, :3])))
        tilt_ok = final[2, 2] > math.cos(math.radians(30.0))
        ok = not message and pe < self.tolerance[0] and re < self.tolerance[1] and tilt_ok
        if not message and not ok:
            message = f"ended {pe * 100:.1f} cm / {math.degrees(re):.0f} deg from the target" + (
                "" if tilt_ok else " and tipped over"
            )
        return MoveOutcome(ok, target, final, pe, re, self._steps, time.perf_counter() - t0, message)


EXECUTORS = {"oracle": OracleExecutor, "pick_place": PickPlaceExecutor}


def make_executor(name: str, **kwargs: Any) -> Any:
    """An executor by name (``"oracle"`` or ``"pick_place"``) with its keyword arguments."""
    if name not in EXECUTORS:
        raise ValueError(f"executor: expected one of {', '.join(EXECUTORS)}, got {name!r}")
    return EXECUTORS[name](**kwargs)
