"""Pushing an object across the table with the open hand (:func:`plan_push`): for what no grasp fits
(a plate 1.4-2.5 cm tall whose rim the fingers cannot get under, a can wider than the 8 cm opening):
a round object (only its centre has a goal), a box (:data:`SLIDE_CLASSES`: turned towards its heading
as it goes, then pushed again for what is left, :func:`push_rest`), or anything on its way to the
parking shelf beside the table. The geometry (poses, the way across the table) is
:mod:`sgbot.execute.executors.push_geometry`.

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
from sgbot.execute.executors.push_geometry import (
    PushPoses,
    PushSettings,
    fence_for,
    push_pose,
    push_poses,
    push_way,
    round_centre,
)
from sgbot.execute.motion.collision import TABLE, CollisionChecker
from sgbot.execute.motion.ik import cartesian_path, solve_ik
from sgbot.execute.motion.panda import LOWER, MAX_OPENING, REST, UPPER
from sgbot.execute.motion.planner import plan_joint_path
from sgbot.observe.boxes import min_area_rectangle

__all__ = [
    "PUSH_CLASSES",
    "SLIDE_CLASSES",
    "PushPlan",
    "PushPoses",
    "PushSettings",
    "plan_push",
    "push_pose",
    "push_poses",
    "push_rest",
    "push_way",
    "round_centre",
    "run_push",
]

# what the fingers and the pushed object slide along: the table and the parking shelf beside it
_TOUCH = (TABLE, PARKING_SHELF)

#: Classes that may be pushed: round about their vertical axis (the push turns them at random).
PUSH_CLASSES = frozenset({"plate", "can", "bowl"})
#: Classes pushed where no grasp takes them (a box wider than the 8 cm opening every way): flat-bottomed
#: and stable, they slide without tipping; the fingertips along the target's back face turn them as
#: they go (``plan_push(turn=True)``, :func:`push_rest`).
SLIDE_CLASSES = frozenset({"box"})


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


def plan_push(
    checker: CollisionChecker,
    points: np.ndarray,
    table: Any,
    T_delta: np.ndarray,
    T_object: np.ndarray,
    name: str,
    q_start: np.ndarray,
    others: list[np.ndarray],
    settings: PushSettings | None = None,
    round_object: bool = True,
    turn: bool = False,
    route: bool = True,
) -> PushPlan | str:
    """Plan pushing object ``name`` (the checker's obstacle, at ``T_object`` (4, 4) now, observed as
    ``points`` (N, 3), world frame) on ``table`` (a :class:`~sgbot.scene.table.TableSpec`) so that its
    centre ends at ``T_delta``'s image of it, from arm configuration ``q_start`` (7,); ``others``: the
    other objects' clouds. Where the straight way is blocked, the push goes to the corner of an
    L-shaped way around, or (``route``) of a way round found on a grid (:func:`push_way`;
    ``PushPlan.waypoint``: the rest is another push); ``round_object``: see :func:`push_poses`;
    ``turn``: a box is also turned towards its heading under ``T_delta``: the fingertips lie along
    its target's back face (:func:`fence_for`) and push square to it, as far as the move goes that
    way (what is left across is the next push's, on another face); where that way is blocked or the
    turned push cannot be planned, the push goes to the target as without ``turn``. The plan, or why
    not. The checker is left with ``name`` among the obstacles at ``T_object``, the fingers open."""
    settings = settings if settings is not None else PushSettings()
    P = np.asarray(points, float)
    way = push_way(P, table, T_delta, others, settings.lane, round_object, route)
    if isinstance(way, str):
        return way
    tries: list[tuple[Any, str]] = [(way, "")]
    if turn and not round_object:
        T = np.asarray(T_delta, float)
        centre, target = way[0], T[:3, :3] @ way[0] + T[:3, 3]
        fence = fence_for(P, T, (target - centre) / np.linalg.norm(target - centre))
        u = np.array([fence[1], -fence[0], 0.0])
        u *= np.sign(u @ (target - centre)) or 1.0
        T_square = np.eye(4)
        T_square[:3, 3] = u * max(float(u @ (target - centre)), 0.01)
        square = push_way(P, table, T_square, others, settings.lane, round_object, route)
        if not isinstance(square, str):  # else that way is blocked: the push as without ``turn``
            tries.insert(0, (square, "turning, "))
        tries += [
            (leg, "along one face, ") for leg in _legs(P, table, centre, target, others, settings, route)
        ]
    why: list[str] = []
    for (centre, end, waypoint), label in tries:
        for tilt in settings.tilts_deg:  # leaning forward first: the palm stays behind a tall object
            try:
                where = (T_object, name, q_start, settings, tilt, round_object)
                plan = _plan(checker, P, table.height, centre, end, *where)
            finally:
                checker.detach(T_object)
                checker.set_pose(name, T_object)
                checker.finger = MAX_OPENING / 2
            if not isinstance(plan, str):
                plan.waypoint = waypoint or label == "along one face, "  # the rest is another push
                return plan
            why.append(f"{label}leaning {tilt:.0f} deg: {plan}")
    return "; ".join(why)


def _legs(
    P: np.ndarray,
    table: Any,
    centre: np.ndarray,
    target: np.ndarray,
    others: list[np.ndarray],
    s: PushSettings,
    route: bool,
) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """The ways (:func:`push_way`) of a box's move from ``centre`` to ``target`` (3,) along one of its
    faces' normals at a time, the longer first, each more than 1 cm and ending on the ``table``
    (a :class:`~sgbot.scene.table.TableSpec`): the hand comes down behind
    another face (a neighbour close behind the box can leave no room behind the one the move faces)."""
    *_, yaw = min_area_rectangle(P[:, :2])
    out = []
    for a in sorted(
        (np.array([math.cos(yaw), math.sin(yaw), 0.0]), np.array([-math.sin(yaw), math.cos(yaw), 0.0])),
        key=lambda a: -abs(float(a @ (target - centre))),
    ):
        along = float(a @ (target - centre))
        x, y = (centre + along * a)[:2]
        if abs(along) > 0.01 and table.xmin <= x <= table.xmax and table.ymin <= y <= table.ymax:
            T_leg = np.eye(4)
            T_leg[:3, 3] = along * a
            leg = push_way(P, table, T_leg, others, s.lane, False, route)
            if not isinstance(leg, str):
                out.append(leg)
    return out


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
    round_object: bool = True,
) -> PushPlan | str:
    """One straight push of the object's centre from ``centre`` to ``end`` (3,), the hand leaning ``tilt``."""
    poses = push_poses(P, table_height, centre, end, s, tilt, round_object)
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


def push_rest(
    world: Any,
    setup: Any,
    node: int,
    name: str,
    points: np.ndarray,
    T_delta: np.ndarray,
    others: list[np.ndarray],
    settings: PushSettings,
    *,
    settle_steps: int,
    max_steps: int,
    rounds: int = 2,
    tolerance: tuple[float, float] = (0.008, math.radians(6.0)),
    round_object: bool = False,
    turn: bool = True,
) -> int:
    """The closed loop after a push: look again (``world.observe()``), and while the object is more
    than ``tolerance`` ``(metres, radians)`` from where its cloud before the move, ``points``, is
    carried by ``T_delta``, push what is left, at most ``rounds`` times (on round a way, each push to
    its next corner); ``setup()`` gives ``(arm, checker)`` for the world as it is now. Returns the
    pushes made. A box (``turn``) is judged by its outline (its min-area rectangle; the heading modulo a
    quarter turn: the fence takes whichever face meets it) and turned as it goes: a push square to a
    face moves it only as far as the move goes that way, and one that turns it gives away 2-3 cm to
    the turn (a 12 cm box turned 20-30 deg): the next push makes it up. Anything else is judged by
    its centre alone (:func:`round_centre` for a ``round_object``, else its outline's)."""
    made = 0
    target = _pose_2d(np.asarray(points), round_object)
    T_delta = np.asarray(T_delta, float)
    target = (
        T_delta[:2, :2] @ target[0] + T_delta[:2, 3],
        target[1] + math.atan2(T_delta[1, 0], T_delta[0, 0]),
    )
    for _ in range(rounds):
        seen = world.observe().objects.get(node)
        if seen is None or len(seen.points) < 3:
            break
        centre, yaw = _pose_2d(np.asarray(seen.points), round_object)
        turn_by = (target[1] - yaw + math.pi / 4) % (math.pi / 2) - math.pi / 4 if turn else 0.0
        shift = np.asarray(target[0]) - centre
        if float(np.linalg.norm(shift)) < tolerance[0] and abs(turn_by) < tolerance[1]:
            break
        c, sn = math.cos(turn_by), math.sin(turn_by)
        T = np.eye(4)
        T[:2, :2] = [[c, -sn], [sn, c]]
        T[:2, 3] = np.asarray(target[0]) - T[:2, :2] @ centre
        arm, checker = setup()
        where = (world.table, T, world.pose(node), name, np.clip(arm.q(), LOWER, UPPER))
        plan = plan_push(checker, seen.points, *where, others, settings, round_object, turn)
        if isinstance(plan, str):
            break
        run_push(arm, plan, settle_steps=settle_steps, max_steps=max_steps)
        world.scene.settle(240)
        made += 1
    return made


def _pose_2d(P: np.ndarray, round_object: bool) -> tuple[np.ndarray, float]:
    """``(centre (2,), yaw)`` of a cloud seen from above: its min-area rectangle's, a round object's
    centre from :func:`round_centre` (its yaw is of no account)."""
    *_, x, y, yaw = min_area_rectangle(P[:, :2])
    return (round_centre(P) if round_object else np.array([x, y])), yaw
