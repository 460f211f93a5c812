"""The motion plan of one pick and place with one grasp (:func:`plan_pick_place`): joint paths for
pre-grasp, approach, lift, transfer, descent and retreat, every one checked against the collision
model of the world (:class:`~sgbot.execute.motion.CollisionChecker`).

Poses (world frame, (4, 4) of the TCP; :class:`~sgbot.execute.grasp.Grasp` conventions):

* grasp ``T_g`` and pre-grasp ``T_pre`` (the grasp's);
* lift: ``T_g`` raised ``lift`` metres along world +z;
* place: ``T_delta @ T_g`` raised ``clearance`` and the grasp's ``drop`` (the grasp composed with
  the object's commanded motion, so the object lands at ``T_delta @ T_world_object``; it falls the
  drop where the hand has no room lower); pre-place: the place raised ``lift``;
* retreat: the place backed off along the gripper's −z by the grasp's approach distance.

The sequence is: planned path to the pre-grasp -> straight approach -> (close) -> straight lift ->
planned transfer to the pre-place -> straight descent -> (open) -> straight retreat. Where the
pre-grasp or the pre-place is out of reach, a shorter approach or lift is tried
(:attr:`PlanSettings.shorter`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgbot.execute.grasp import Grasp
from sgbot.execute.motion.collision import TABLE, CollisionChecker
from sgbot.execute.motion.ik import cartesian_path, solve_ik
from sgbot.execute.motion.panda import MAX_OPENING, REST
from sgbot.execute.motion.planner import plan_joint_path
from sgbot.observe.boxes import min_area_rectangle

__all__ = [
    "RELEASE_MARGIN",
    "RELEASE_SLACK",
    "PlanSettings",
    "PickPlan",
    "by_kind_in_turn",
    "flipped",
    "footprint_grasp",
    "other_clouds",
    "plan_pick_place",
    "raised",
    "run_pick_place",
]


#: Where the room at the place (``Grasp.release``) is narrow, the hand lets go opening this much
#: (metres) wider than the object it holds (the pads leave it 6 mm a side), not to the whole room:
#: opened as far as the room allowed, a finger beside a plate's rim ended within the motion
#: checker's margin of it and the retreat was refused (the whole-scene logs: in 25 of the 90 test
#: scenes a "fork left of the plate" failed there). The plan checks the retreat at the planned width;
#: the hand opens from the width it closed to (a fork's head held 2.3 cm apart where its cloud said
#: 0.8 cm: opened to 0.8 + 1.2 cm it carried the fork off).
RELEASE_SLACK = 0.012
#: ... but a rim grasp opens to within this (metres) of the room: a bowl let go by its rim shifts a
#: few millimetres as it lands, and pads left 6 mm from its wall dragged it up the retreat. (Opened so
#: wide, a knife let go from a few centimetres up tumbled onto a fingertip and was carried off.)
RELEASE_MARGIN = 0.01


@dataclass(frozen=True)
class PlanSettings:
    """Bounds and distances of :func:`plan_pick_place` (metres, radians).

    Attributes:
        lift: the object is lifted, and set down from, this far above its start and place.
        clearance: the place pose is raised this much (the object drops the rest).
        seed: the planner's and the IK restarts' seed.
        max_iterations, max_time: the planner's bounds per planned path.
        fine_margin: collision margin of the straight segments near the table and the object.
        shorter: shares of the approach distance and of ``lift`` tried in turn where the full
            pre-grasp or pre-place is out of reach (or in collision).
    """

    lift: float = 0.10
    clearance: float = 0.006
    seed: int = 0
    max_iterations: int = 3000
    max_time: float = 10.0
    fine_margin: float = 0.001
    shorter: tuple[float, ...] = (1.0, 0.5)


@dataclass
class PickPlan:
    """The joint paths of one pick and place (each (K, 7) radians) and what planning took.

    Attributes:
        to_pre_grasp, approach, lift, transfer, descent, retreat: the segments in order.
        width: metres between the fingers at the grasp (the grasp's contact width).
        T_tcp_object: (4, 4) the object in the TCP's frame while it is held.
        seconds: planning wall time. planned: how many segments needed the planner.
        grasp: the :class:`~sgbot.execute.grasp.Grasp` planned for.
        release: metres the hand opens to let go and retreats with, as planned: the room at the
            place less :data:`RELEASE_MARGIN` for a rim grasp, else the grasp's width plus
            :data:`RELEASE_SLACK` (whichever is wider; never more than the room).
    """

    to_pre_grasp: np.ndarray
    approach: np.ndarray
    lift: np.ndarray
    transfer: np.ndarray
    descent: np.ndarray
    retreat: np.ndarray
    width: float
    T_tcp_object: np.ndarray
    seconds: float = 0.0
    planned: int = 0
    grasp: Any = None
    release: float = MAX_OPENING


def raised(T: np.ndarray, dz: float) -> np.ndarray:
    """``T`` (4, 4) moved ``dz`` metres along world +z."""
    out = np.array(T, dtype=np.float64)
    out[2, 3] += dz
    return out


def _backed_off(T: np.ndarray, distance: float) -> np.ndarray:
    """``T`` moved ``distance`` metres along its own −z (back along the approach line)."""
    out = np.array(T, dtype=np.float64)
    out[:3, 3] -= distance * out[:3, 2]
    return out


def plan_pick_place(
    checker: CollisionChecker,
    grasp: Any,
    T_delta: np.ndarray,
    T_object: np.ndarray,
    name: str,
    q_start: np.ndarray,
    settings: PlanSettings = PlanSettings(),
) -> PickPlan | str:
    """Plan picking object ``name`` (the checker's obstacle; at ``T_object`` (4, 4) now) with
    ``grasp`` (a :class:`~sgbot.execute.grasp.Grasp`, world frame) and placing it at
    ``T_delta @ T_object``, starting from ``q_start`` (7,); the plan, or why it failed.

    The checker is left with ``name`` back among the obstacles at ``T_object``, fingers open.
    """
    try:
        return _plan(checker, grasp, T_delta, T_object, name, q_start, settings)
    finally:
        checker.detach(T_object)
        checker.set_pose(name, T_object)
        checker.finger = MAX_OPENING / 2


def _first_reachable(
    checker: CollisionChecker, poses: list[np.ndarray], seeds: list[Any], seed: int
) -> tuple[Any, int]:
    """The IK answer of the first of ``poses`` (TCP, (4, 4)) with a collision-free solution and its
    index; the last pose's failed answer when none has one."""
    for k, T in enumerate(poses):
        ik = solve_ik(checker, T, seeds=seeds, seed=seed)
        if ik.ok:
            return ik, k
    return ik, len(poses) - 1


def _line_either_way(
    checker: CollisionChecker, q_from: np.ndarray, T_to: np.ndarray, seed: int, **options: Any
) -> tuple[np.ndarray | None, str]:
    """A straight TCP line from the TCP at ``q_from`` to ``T_to`` (:func:`cartesian_path`); where
    it breaks (a singularity, a joint limit), the line solved backwards from an IK answer at
    ``T_to`` and reversed, so its first configuration may differ from ``q_from`` (same TCP pose)."""
    path, why = cartesian_path(checker, q_from, T_to, **options)
    if path is not None:
        return path, why
    T_from = checker.tcp(q_from)
    touch, ignore = options.get("touch", ()), options.get("ignore", ())
    end = solve_ik(
        checker, T_to, seeds=[REST], seed=seed, touch=touch, ignore=ignore, margin=options.get("margin")
    )
    if not end.ok:
        return None, why
    back, _ = cartesian_path(checker, end.q, T_from, **options)
    if back is None:
        return None, why
    start = back[-1]
    if not checker.is_valid(start, ignore=ignore, touch=touch):
        return None, why
    return back[::-1], ""


def _planned_release(grasp: Any, opening: float, width: float) -> float:
    """Metres the hand opens to let go of a grasp ``width`` wide (``opening``: as it came down): the
    room at the place less :data:`RELEASE_MARGIN` for a rim grasp, else the width plus
    :data:`RELEASE_SLACK` (whichever is wider), never more than the room."""
    room = _room(grasp, opening)
    wide = room - RELEASE_MARGIN if getattr(grasp, "kind", "") == "rim" else 0.0
    return min(room, max(width + RELEASE_SLACK, wide))


def _room(grasp: Any, opening: float) -> float:
    """Metres the place leaves the hand to open in (``Grasp.release``), at most ``opening``."""
    return min(opening, float(getattr(grasp, "release", opening)))


def _plan(
    checker: CollisionChecker,
    grasp: Any,
    T_delta: np.ndarray,
    T_object: np.ndarray,
    name: str,
    q_start: np.ndarray,
    s: PlanSettings,
) -> PickPlan | str:
    t0 = time.perf_counter()
    T_g = np.asarray(grasp.pose, float)
    approach_distance = float(np.linalg.norm(T_g[:3, 3] - np.asarray(grasp.pre_grasp, float)[:3, 3]))
    drop = s.clearance + float(getattr(grasp, "drop", 0.0))
    T_place = raised(T_delta @ T_g, drop)
    T_target = raised(T_delta @ T_object, drop)
    width = float(grasp.width)
    # the hand goes down and comes back open this far (less than fully beside a neighbour)
    opening = min(MAX_OPENING, float(getattr(grasp, "opening", MAX_OPENING)))
    if width > MAX_OPENING:
        return f"{width * 100:.1f} cm across is wider than the gripper's {MAX_OPENING * 100:.0f} cm"
    planned = 0

    def plan(a: np.ndarray, b: np.ndarray, what: str, k: int) -> np.ndarray | str:
        nonlocal planned
        r = plan_joint_path(
            checker.is_valid, a, b, seed=s.seed + k, max_iterations=s.max_iterations, max_time=s.max_time
        )
        planned += int(r.planned)
        return r.path if r.ok else f"{what}: {r.reason}"

    fine: dict[str, Any] = {"touch": (TABLE,), "margin": s.fine_margin}
    # IK and straight lines first (cheap, and where most grasps fail), the planner last.
    # 1. pre-grasp, fingers open, the object an obstacle like the others; a shorter approach
    #    where the grasp's own pre-grasp is out of reach
    checker.finger = opening / 2
    pre = [_backed_off(T_g, approach_distance * share) for share in s.shorter]
    ik, _ = _first_reachable(checker, pre, [q_start, REST], s.seed)
    if not ik.ok:
        return f"pre-grasp {ik.reason}"
    q_pre = ik.q
    # 2. the straight approach may touch the object (between the fingers) and the table (fingertips)
    approach, why = _line_either_way(checker, q_pre, T_g, s.seed, ignore=(name,), **fine)
    if approach is None:
        return f"approach: {why}"
    # 3. closed on the object: it moves with the hand
    T_tcp_object = np.linalg.inv(checker.tcp(approach[-1])) @ T_object
    checker.finger = min(MAX_OPENING / 2, width / 2)
    checker.attach(name, T_tcp_object)
    ik, k = _first_reachable(
        checker, [raised(T_place, s.lift * a) for a in s.shorter], [approach[-1], REST], s.seed + 1
    )
    if not ik.ok:
        return f"pre-place {ik.reason}"
    lift, why = cartesian_path(checker, approach[-1], raised(T_g, s.lift * s.shorter[k]), **fine)
    if lift is None:
        return f"lift: {why}"
    descent, why = _line_either_way(checker, ik.q, T_place, s.seed, **fine)
    if descent is None:
        return f"descent: {why}"
    transfer = plan(lift[-1], descent[0], "transfer", 1)
    if isinstance(transfer, str):
        return transfer
    # 4. let go, opening no wider than the place leaves room for; back off along the approach line
    checker.detach(T_target)
    release = _planned_release(grasp, opening, width)
    checker.finger, T_back = release / 2, _backed_off(T_place, approach_distance)
    retreat, why = cartesian_path(checker, descent[-1], T_back, ignore=(name,), **fine)
    if retreat is None:
        return f"retreat: {why}"
    # 5. the way to the pre-grasp, the object back where it stands
    checker.set_pose(name, T_object)
    to_pre = plan(np.asarray(q_start, float), approach[0], "path to the pre-grasp", 0)
    if isinstance(to_pre, str):
        return to_pre
    return PickPlan(
        to_pre,
        approach,
        lift,
        transfer,
        descent,
        retreat,
        width,
        T_tcp_object,
        time.perf_counter() - t0,
        planned,
        grasp,
        release,
    )


def run_pick_place(
    world: Any,
    arm: Any,
    node: int,
    plan: PickPlan,
    grasp: Any,
    settle_steps: int,
    max_steps: int,
    blocked_distance: float,
) -> tuple[str, bool]:
    """Run ``plan`` with a :class:`~sgbot.execute.executors.panda.SimArm` in ``world``: ``(what went
    wrong or '', whether the arm backed off to the pre-grasp with the object left where it was, so
    that another grasp may be tried)``. The arm
    feels its way like a real one: by its joints and fingers (an approach stopped short of the
    grasp, fingers that close on nothing). The hand goes down open to the grasp's ``opening``
    (less than fully where a neighbour or the table leaves no room) and lets go opening to its
    ``release`` (less where a neighbour of the place leaves no room)."""
    T_grasp, opening = grasp.pose, grasp.opening
    budget = max_steps
    start_z = world.pose(node)[2, 3]
    arm.release(settle_steps // 4, opening)  # pre-shaped as the plan's collision checks assumed
    arm.follow(plan.to_pre_grasp, max_steps=budget)
    if float(np.max(np.abs(arm.q() - plan.to_pre_grasp[-1]))) > 0.05:
        return "did not reach the pre-grasp", False
    arm.follow(plan.approach, max_steps=budget, tolerance=0.004, settle=120)  # arrive, then feel
    short = float(np.linalg.norm(arm.tcp()[:3, 3] - T_grasp[:3, 3]))
    if short > blocked_distance:
        arm.follow(plan.approach[::-1], max_steps=budget)
        return (
            f"the approach was stopped {short * 100:.1f} cm short of the grasp (the fingers hit something)",
            True,
        )
    arm.grip(settle_steps)
    if arm.finger_gap() < 0.002:
        arm.release(settle_steps // 2)
        arm.follow(plan.approach[::-1], max_steps=budget)
        return "the fingers closed on nothing", True
    arm.follow(plan.lift, max_steps=budget)
    lifted = world.pose(node)[2, 3] - start_z
    if lifted < 0.5 * (arm.tcp()[2, 3] - T_grasp[2, 3]):  # it stayed behind the hand
        return f"the object slipped (lifted {lifted * 100:.1f} cm)", False
    carried = arm.follow(plan.transfer, max_steps=budget)
    if not carried or not arm.follow(plan.descent, max_steps=budget, tolerance=0.004, settle=120):
        arm.release(settle_steps // 2)
        return "ran out of steps carrying the object", False
    # open from the width the fingers closed to, within the room at the place; but always a little
    # (the room was measured at the planned width, and a hand that does not open carries it off)
    held, room = arm.finger_gap(), _room(grasp, opening)
    wanted = max(min(room, max(plan.release, held + RELEASE_SLACK)), held + 0.004)
    arm.release(settle_steps // 2, wanted)
    if arm.finger_gap() < wanted - 0.003:  # a finger is stopped (inside a cup's handle): go limp, or
        arm.release(settle_steps // 4, arm.finger_gap(), force=0.0)  # the pads' friction lifts it off
    arm.follow(plan.retreat, max_steps=budget + 2000)
    return "", False


def footprint_grasp(points: np.ndarray, table: Any, approach: float = 0.10) -> Any:
    """A top-down grasp (kind ``top``) of an (N, 3) cloud: at its footprint's (min-area rectangle's)
    centre, ``max(top - 2 cm, table + 1/2 of the height)`` up to 1 cm above the table, closing across
    the long side (``width``: the short side); the pre-grasp ``approach`` metres above."""
    P = np.asarray(points, dtype=np.float64)
    _, w, cx, cy, yaw = min_area_rectangle(P[:, :2])
    top = float(P[:, 2].max())
    z = max(top - 0.02, table.height + 0.5 * (top - table.height), table.height + 0.008)
    # with the hand pointing down at heading ``yaw`` the fingers close along world
    # (sin yaw, -cos yaw): across the long side when the heading is the long side's
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])  # x at yaw, z down
    T[:3, 3] = (cx, cy, z)
    pre = T.copy()
    pre[2, 3] += approach
    return Grasp(T, pre, float(w), 1.0, "top")


def flipped(grasp: Grasp) -> Grasp:
    """The same grasp with the gripper turned half a turn about its approach (z) axis."""
    F = np.diag([-1.0, -1.0, 1.0, 1.0])
    return dataclasses.replace(grasp, pose=grasp.pose @ F, pre_grasp=grasp.pre_grasp @ F)


def other_clouds(world: Any, node: int) -> list[np.ndarray]:
    """The clouds of the world's last observation but ``node``'s (the obstacles of a move)."""
    last = getattr(world, "last_observation", None)
    return [o.points for n, o in (last.objects.items() if last is not None else ()) if n != node]


def by_kind_in_turn(grasps: list[Any], limit: int, *, spread_deg: float = 25.0) -> list[Any]:
    """At most ``limit`` of ``grasps`` (best first), the kinds taking turns: the best of each kind, then
    the second best of each, ... (kinds in the order of their best). A cup's six best grasps are often
    all on its handle, which the arm cannot reach from where it stands; its rim then gets a try.
    Within a kind, grasps whose approach differs by more than ``spread_deg`` from every better one
    come first: the arm fails alike on one approach at five heights (a pitcher's handle facing away,
    only reachable from above)."""
    kinds: dict[str, list[Any]] = {}
    for g in grasps:
        kinds.setdefault(g.kind, []).append(g)
    cos_spread = np.cos(np.radians(spread_deg))
    for kind, ranked in kinds.items():
        first: list[Any] = []
        for g in ranked:
            if all(float(g.pose[:3, 2] @ f.pose[:3, 2]) < cos_spread for f in first):
                first.append(g)
        kinds[kind] = first + [g for g in ranked if not any(g is f for f in first)]
    turns = [
        g
        for rank in range(max(map(len, kinds.values()), default=0))
        for ks in kinds.values()
        for g in ks[rank : rank + 1]
    ]
    return turns[:limit]
