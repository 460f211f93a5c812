"""Pushing an object across the table with the open hand (:func:`plan_push`): for what no grasp fits
(a plate 1.4-2.5 cm tall whose rim the fingers cannot get under, a can wider than the 8 cm opening)
where its yaw does not matter: a round object (only its centre has a goal), or anything on its way
to the parking shelf beside the table.

The hand leans forward by a tilt (its approach, z, points down and along the push), open, the
closing line (y) square to the push: the two fingertips, 8 cm apart, meet the object's back low
down and cradle it (a round object pushed at two points keeps to the line between them; the palm,
4 cm behind the fingertips, stays behind and above it). The TCP moves in straight lines: down to
``gap`` behind the object's back, along the push until the object's centre is over its target,
back off, up. Everything the arm does is checked in the executor's collision model, with the
object carried by the hand over the push; the object's swept footprint must stay clear of the
others' clouds, and where the straight way is blocked the push goes to the corner of an L-shaped way
round (:func:`push_way`), the next push on from there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgbot.execute.executors.panda import PARKING_SHELF
from sgbot.execute.grasp.fits import fit_circle
from sgbot.execute.grasp.gripper import PANDA_HAND
from sgbot.execute.motion.collision import TABLE, CollisionChecker
from sgbot.execute.motion.ik import cartesian_path, solve_ik
from sgbot.execute.motion.panda import MAX_OPENING, REST
from sgbot.execute.motion.planner import plan_joint_path
from sgbot.observe.boxes import min_area_rectangle

__all__ = [
    "PUSH_CLASSES",
    "PushPlan",
    "PushPoses",
    "PushSettings",
    "plan_push",
    "push_pose",
    "push_poses",
    "push_way",
    "round_centre",
    "run_push",
]

# what the fingers and the pushed object slide along: the table and the parking shelf beside it
_TOUCH = (TABLE, PARKING_SHELF)
_PAD = 0.0143  # a finger pad's thickness along the closing line (sgbot.execute.grasp.gripper)

#: Classes that may be pushed: round about their vertical axis (the push turns them at random).
PUSH_CLASSES = frozenset({"plate", "can", "bowl"})


@dataclass(frozen=True)
class PushSettings:
    """Distances of a push (metres, degrees).

    Attributes:
        tilts_deg: the hand's lean from vertical, towards the push, tried in turn (less lean reaches
            further; the palm then meets a tall object before the fingertips do).
        clearance: the lowest finger point above the table.
        gap: the fingertips start this far behind the object's back.
        above: the descent starts this far above the start.
        back_off: after the push, the hand backs off this far before going up.
        lane: the object's swept footprint keeps this far from every other object's points.
        seed, max_iterations, max_time: the planner's (the path to above the start).
    """

    tilts_deg: tuple[float, ...] = (45.0, 25.0, 0.0)
    clearance: float = 0.004
    gap: float = 0.02
    above: float = 0.10
    back_off: float = 0.02
    lane: float = 0.005
    seed: int = 0
    max_iterations: int = 3000
    max_time: float = 10.0


@dataclass
class PushPlan:
    """Joint paths (K, 7) of one push: ``to_above``, ``descent``, ``push``, ``back_off``, ``up``;
    ``distance``: metres the object is pushed; ``opening``: metres the hand is open throughout;
    ``waypoint``: the push ends at the corner of an L-shaped way (the rest is another push)."""

    to_above: np.ndarray
    descent: np.ndarray
    push: np.ndarray
    back_off: np.ndarray
    up: np.ndarray
    distance: float
    opening: float = MAX_OPENING
    waypoint: bool = False


def push_pose(direction: np.ndarray, tilt_deg: float) -> np.ndarray:
    """(3, 3) TCP orientation for pushing along the unit horizontal ``direction``: z (the approach)
    down and forward by ``tilt_deg`` from vertical, y (the closing line) horizontal, square to it."""
    d = np.array([direction[0], direction[1], 0.0])
    d /= np.linalg.norm(d)
    t = math.radians(tilt_deg)
    z = math.sin(t) * d + np.array([0.0, 0.0, -math.cos(t)])
    y = np.array([-d[1], d[0], 0.0])
    return np.column_stack([np.cross(y, z), y, z])


def _finger_corners(R: np.ndarray, opening: float = MAX_OPENING) -> np.ndarray:
    """The open fingers' box corners (pads and bases), relative to the TCP, world axes."""
    boxes, fingers = PANDA_HAND.boxes()
    boxes = boxes[fingers != 0].copy()
    inward = 0.5 * (PANDA_HAND.opening - opening) * fingers[fingers != 0]
    boxes[:, [1, 4]] -= inward[:, None]
    corners = np.array(
        [[b[i], b[j], b[k]] for b in boxes for i in (0, 3) for j in (1, 4) for k in (2, 5)], dtype=np.float64
    )
    return corners @ R.T


def _palm_touches(points: np.ndarray, T_tcp: np.ndarray) -> bool:
    """Whether any point lies in the hand's palm or wrist box at ``T_tcp`` (the fingers may touch)."""
    boxes, fingers = PANDA_HAND.boxes()
    q = (points - T_tcp[:3, 3]) @ T_tcp[:3, :3]
    for b in boxes[fingers == 0]:
        if np.any(np.all((q >= b[:3] - 0.003) & (q <= b[3:] + 0.003), axis=1)):
            return True
    return False


def round_centre(P: np.ndarray) -> np.ndarray:
    """(2,) the centre of a round object's (N, 3) cloud: a circle through its top band (a plate's
    rim, a can's lid; seen from above, so the far side's missing points do not pull it towards the
    cameras as the footprint's box would)."""
    z = P[:, 2]
    band = P[z >= float(np.percentile(z, 99.5)) - 0.008]
    if len(band) < 8:
        _, _, cx, cy, _ = min_area_rectangle(P[:, :2])
        return np.array([cx, cy])
    return fit_circle(band[:, :2])[0]


def _radius(P: np.ndarray, c: np.ndarray) -> float:
    """The footprint's radius about ``c``: the 98th percentile of the points' distances (one stray
    point of a neighbour's edge in the cloud does not widen the lane)."""
    return float(np.percentile(np.linalg.norm(P[:, :2] - c, axis=1), 98))


def _swept_clear(
    P: np.ndarray,
    centre: np.ndarray,
    start: np.ndarray,
    end: np.ndarray,
    others: list[np.ndarray],
    lane: float,
) -> str:
    """'' when the footprint of ``P`` (round, about ``centre``) with its centre moved from ``start``
    to ``end`` (xy) keeps ``lane`` from every other cloud's points below its top, else which one is
    in the way."""
    c = start[:2]
    radius = _radius(P, centre[:2]) + lane
    top = float(P[:, 2].max())
    seg = end[:2] - c
    length2 = float(seg @ seg)
    for O in others:
        O = O[O[:, 2] < top + 0.02]
        if not len(O):
            continue
        s = np.clip(((O[:, :2] - c) @ seg) / max(length2, 1e-12), 0.0, 1.0)
        dist = np.linalg.norm(O[:, :2] - (c + s[:, None] * seg), axis=1)
        if np.any(dist < radius):
            return f"the way is blocked by another object ({100 * float(dist.min()):.1f} cm from the path)"
    return ""


def plan_push(
    checker: CollisionChecker,
    points: np.ndarray,
    table: Any,
    T_delta: np.ndarray,
    T_object: np.ndarray,
    name: str,
    q_start: np.ndarray,
    others: list[np.ndarray],
    settings: PushSettings = PushSettings(),
) -> PushPlan | str:
    """Plan pushing object ``name`` (the checker's obstacle, at ``T_object`` (4, 4) now, observed as
    ``points`` (N, 3), world frame) on ``table`` (a :class:`~sgbot.scene.table.TableSpec`) so that its
    centre ends at ``T_delta``'s image of it, from arm configuration ``q_start`` (7,); ``others``: the
    other objects' clouds. Where the straight way is blocked, the push goes to the corner of an
    L-shaped way around (``PushPlan.waypoint``: the rest is another push). The plan, or why not.
    The checker is left with ``name`` among the obstacles at ``T_object``, the fingers open."""
    P = np.asarray(points, float)
    way = push_way(P, table, T_delta, others, settings.lane)
    if isinstance(way, str):
        return way
    centre, end, waypoint = way
    why: list[str] = []
    for tilt in settings.tilts_deg:  # leaning forward first: the palm stays behind a tall object
        try:
            plan = _plan(checker, P, table.height, centre, end, T_object, name, q_start, settings, tilt)
        finally:
            checker.detach(T_object)
            checker.set_pose(name, T_object)
            checker.finger = MAX_OPENING / 2
        if not isinstance(plan, str):
            plan.waypoint = waypoint
            return plan
        why.append(f"leaning {tilt:.0f} deg: {plan}")
    return "; ".join(why)


def _way(
    P: np.ndarray, centre: np.ndarray, target: np.ndarray, others: list[np.ndarray], table: Any, lane: float
) -> np.ndarray | str:
    """Where this push ends: ``target`` where the straight way is clear, else the corner of the first
    clear L-shaped way (x first, then y first) with the object's footprint on the table there."""
    blocked = _swept_clear(P, centre, centre, target, others, lane)
    if not blocked:
        return target
    radius = _radius(P, centre[:2])
    for corner in (np.array([target[0], centre[1], 0.0]), np.array([centre[0], target[1], 0.0])):
        on_table = (
            table.xmin + radius <= corner[0] <= table.xmax - radius
            and table.ymin + radius <= corner[1] <= table.ymax - radius
        )
        if (
            on_table
            and not _swept_clear(P, centre, centre, corner, others, lane)
            and not _swept_clear(P, centre, corner, target, others, lane)
        ):
            return corner
    return blocked


@dataclass(frozen=True)
class PushPoses:
    """The TCP poses (4, 4, world frame) of one straight push: ``above`` the ``start`` (the fingertips
    ``gap`` behind the object), ``contact`` (they meet it), ``end`` (its centre over the end of the
    push); ``opening`` metres; ``distance`` metres the object moves; ``move`` (2,) its xy shift."""

    above: np.ndarray
    start: np.ndarray
    contact: np.ndarray
    end: np.ndarray
    opening: float
    distance: float
    move: np.ndarray


def push_poses(
    P: np.ndarray, table_height: float, centre: np.ndarray, end: np.ndarray, s: PushSettings, tilt: float
) -> PushPoses | str:
    """The hand's poses pushing a round object (cloud ``P``, its centre ``centre`` (3,)) straight
    until its centre is at ``end`` (3,), the hand leaning ``tilt`` degrees; or why it cannot."""
    move = end[:2] - centre[:2]
    distance = float(np.linalg.norm(move))
    d = np.array([move[0] / distance, move[1] / distance, 0.0])
    R = push_pose(d, tilt)
    # the fingertips meet the round back at +-lateral from the push line (pad centres), where it is
    # sqrt(r^2 - lateral^2) behind the centre; the hand opens so that both meet it
    radius = _radius(P, centre[:2])
    lateral = min(MAX_OPENING / 2 + _PAD / 2, 0.6 * radius)
    opening = max(0.0, 2 * lateral - _PAD)
    corners = _finger_corners(R, opening)
    back = math.sqrt(max(radius**2 - lateral**2, 0.0))
    tcp_z = table_height + s.clearance - float(corners[:, 2].min())
    front = float(np.max(corners @ d))  # the fingertips' lead over the TCP along the push
    contact = centre[:2] - d[:2] * (back + front)  # the TCP where the fingertips meet the back
    T_contact = np.eye(4)
    T_contact[:3, :3] = R
    T_contact[:3, 3] = (contact[0], contact[1], tcp_z)
    if _palm_touches(P, T_contact):
        return "the palm would meet the object before the fingertips (too tall to push this low)"
    T_start, T_end = T_contact.copy(), T_contact.copy()
    T_start[:3, 3] -= s.gap * d
    T_end[:3, 3] += distance * d
    T_above = T_start.copy()
    T_above[2, 3] += s.above
    return PushPoses(T_above, T_start, T_contact, T_end, opening, distance, move)


def push_way(
    points: np.ndarray, table: Any, T_delta: np.ndarray, others: list[np.ndarray], lane: float
) -> tuple[np.ndarray, np.ndarray, bool] | str:
    """``(centre (3,), end (3,), waypoint)`` of the next push of a round object's cloud towards its
    image under ``T_delta``: straight where the way is clear, else to the corner of an L-shaped way
    (``waypoint`` True); or why there is none."""
    P = np.asarray(points, float)
    centre = np.array([*round_centre(P), 0.0])
    target = np.asarray(T_delta, float)[:3, :3] @ centre + np.asarray(T_delta, float)[:3, 3]
    if float(np.linalg.norm(target[:2] - centre[:2])) < 0.005:
        return "already there (under 5 mm to push)"
    end = _way(P, centre, target, others, table, lane)
    if isinstance(end, str):
        return end
    return centre, end, bool(np.linalg.norm(end[:2] - target[:2]) > 1e-9)


def _plan(
    checker: CollisionChecker,
    P: np.ndarray,
    table_height: float,
    centre: np.ndarray,
    end: np.ndarray,
    T_object: np.ndarray,
    name: str,
    q_start: np.ndarray,
    s: PushSettings,
    tilt: float,
) -> PushPlan | str:
    """One straight push of the object's centre from ``centre`` to ``end`` (3,), the hand leaning ``tilt``."""
    poses = push_poses(P, table_height, centre, end, s, tilt)
    if isinstance(poses, str):
        return poses
    d = np.array([*poses.move / poses.distance, 0.0])
    checker.finger = poses.opening / 2
    ik = solve_ik(checker, poses.above, seeds=[q_start, REST], seed=s.seed)
    if not ik.ok:
        return f"above the push {ik.reason}"
    descent, why = cartesian_path(checker, ik.q, poses.start, touch=_TOUCH, margin=0.001)
    if descent is None:
        return f"descent: {why}"
    # over the push the object goes with the hand (from where the fingertips meet it)
    checker.attach(name, np.linalg.inv(poses.contact) @ T_object)
    push, why = cartesian_path(checker, descent[-1], poses.end, touch=_TOUCH, margin=0.001)
    if push is None:
        return f"push: {why}"
    T_final = np.array(T_object, dtype=np.float64)
    T_final[:2, 3] += poses.move  # round: where it turns does not matter
    checker.detach(T_final)
    T_back = poses.end.copy()
    T_back[:3, 3] -= s.back_off * d
    retreat, why = cartesian_path(checker, push[-1], T_back, ignore=(name,), touch=_TOUCH, margin=0.001)
    if retreat is None:
        return f"back off: {why}"
    T_up = T_back.copy()
    T_up[2, 3] += s.above
    up, why = cartesian_path(checker, retreat[-1], T_up, touch=_TOUCH, margin=0.001)
    if up is None:
        return f"up: {why}"
    checker.set_pose(name, T_object)
    r = plan_joint_path(
        checker.is_valid,
        np.asarray(q_start, float),
        descent[0],
        seed=s.seed,
        max_iterations=s.max_iterations,
        max_time=s.max_time,
    )
    if not r.ok:
        return f"path above the push: {r.reason}"
    return PushPlan(r.path, descent, push, retreat, up, poses.distance, poses.opening)


def run_push(arm: Any, plan: PushPlan, *, settle_steps: int, max_steps: int) -> None:
    """Carry out ``plan`` with a :class:`~sgbot.execute.executors.panda.SimArm` (position control,
    the hand open to the plan's opening)."""
    arm.release(settle_steps // 4, plan.opening)
    arm.follow(plan.to_above, max_steps=max_steps)
    arm.follow(plan.descent, max_steps=max_steps, tolerance=0.004, settle=120)
    # slowly (about 10 cm/s: the path's waypoints are 1 cm apart): a plate pushed fast slides on
    arm.follow(plan.push, max_steps=max_steps + 4000, tolerance=0.004, settle=120, steps_per_waypoint=24)
    for path in (plan.back_off, plan.up):
        arm.follow(path, max_steps=max_steps + 4000)
