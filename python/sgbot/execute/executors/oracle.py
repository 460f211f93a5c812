"""The ``oracle`` executor (:class:`OracleExecutor`, the default; what the paper's numbers use): set
the object to the target pose lifted ``lift`` metres (5 cm) and let it settle for 2.08 s of
simulated time, as the authors' code does (their 1000 steps of 1/480 s; we integrate the same time
in 2000 steps of 1/960 s, see the class)."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from sgbot.base.checks import as_int
from sgbot.base.transforms import rotation_angle, tilt_of, yaw_of
from sgbot.execute.executors.base import MoveOutcome, SimExecutor

__all__ = ["OracleExecutor"]


def _snap_upright(T: np.ndarray, max_tilt: float) -> np.ndarray:
    """``T`` with its rotation replaced by the pure yaw of its x axis when its z axis is within
    ``max_tilt`` radians of world +z."""
    if tilt_of(T) > max_tilt:
        return T
    yaw = yaw_of(T[:3, :3])
    c, s = math.cos(yaw), math.sin(yaw)
    out = T.copy()
    out[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    return out


class OracleExecutor(SimExecutor):
    """Teleport to the target pose lifted ``lift`` metres and let physics settle it.

    Args:
        lift: metres above the target (the authors: 0.05).
        steps: simulation steps after the reset (the authors: 1000 of 1/480 s; default 2000 of
            1/960 s, the same 2.08 s).
        timestep: seconds per step during the settle (default 1/960, the authors' 1/480); the
            scene's own timestep is restored afterwards. At 1/480 s an object dropped from 5 cm meets
            the table at 1 m/s and sinks 2 mm into it within one step, and the contact impulse throws
            tall, light objects over: measured on the test split, a pitcher dropped exactly at its
            goal fell over 18 times in 40 (offsets of 2 mm, seeded), 1 in 40 at 1/960 s; a cup 2 in 30
            and 1 in 30. A move costs 0.28 s instead of 0.14 s.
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
        steps: int = 2000,
        timestep: float = 1.0 / 960.0,
        tolerance: tuple[float, float] = (0.02, math.radians(20.0)),
        max_extra_lift: float = 0.15,
        retry_lift: float | None = 0.01,
        upright_snap: float = math.radians(30.0),
        overlap_tolerance: float = 0.01,
    ) -> None:
        if not (lift >= 0 and math.isfinite(lift)):
            raise ValueError(f"lift: expected metres >= 0, got {lift!r}")
        as_int(steps, "steps", minimum=0)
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

    def _carry_out(
        self,
        world: Any,
        node: int,
        T_delta: np.ndarray,
        t0: float,
        obs: Any,
        points: np.ndarray | None,
        *,
        shape: np.ndarray | None = None,  # the oracle grasps nothing: unused
    ) -> MoveOutcome:
        import pybullet as p  # deferred: loads pybullet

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
        import pybullet as p  # deferred: loads pybullet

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
        import pybullet as p  # deferred: loads pybullet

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
