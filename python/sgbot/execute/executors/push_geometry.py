"""The geometry of a push with the open hand (:mod:`sgbot.execute.executors.push` plans and runs it):
the hand's lean (:func:`push_pose`), where the fingertips meet the object (:func:`push_poses`), the
object's centre (:func:`round_centre`) and its way across the table past the other clouds
(:func:`push_way`: straight, else to the corner of an L-shaped way round, else to the first corner
of a way round found on a grid, :mod:`~sgbot.execute.executors.push_route`).

Frames and units: world frame, z up, metres; a push moves the object's centre along the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgbot.execute.executors.push_route import route_corner
from sgbot.execute.grasp.fits import fit_circle
from sgbot.execute.grasp.gripper import PANDA_HAND
from sgbot.execute.motion.panda import MAX_OPENING
from sgbot.native.kdtree import KDTree
from sgbot.observe.boxes import min_area_rectangle

__all__ = [
    "BLOCKED",
    "PushPoses",
    "PushSettings",
    "box_outline",
    "fence_for",
    "push_pose",
    "push_poses",
    "push_way",
    "round_centre",
]

#: How a push whose way another object blocks begins its verdict.
BLOCKED = "the way is blocked by another object"
_PAD = 0.0143  # a finger pad's thickness along the closing line (sgbot.execute.grasp.gripper)
_FINGER_OUT = 0.0264 - _PAD  # how far a finger's base reaches outward past its pad
_RISES = (0.0, 0.015, 0.03, 0.045)  # metres a push's contact may rise up a tall side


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


def box_outline(P: np.ndarray, grow: float = 0.003) -> tuple[np.ndarray, np.ndarray]:
    """``(centre (2,), outline (M, 2))`` of a cloud seen from above as its min-area rectangle, grown
    by ``grow`` metres (a mask's outline loses a few millimetres), the outline's points 5 mm apart,
    relative to the centre. A partial view of a box misses corners (its cloud's rearmost point was
    1.3 cm short of a yawed 12 cm box's); the rectangle of its seen top face does not."""
    centre, half, R = _rectangle(P, grow)
    return centre, _outline(half, R)


def _outline(half: tuple[float, float], R: np.ndarray) -> np.ndarray:
    """(M, 2) points 5 mm apart round a rectangle of half sides ``half`` and axes ``R`` (2, 2),
    relative to its centre."""
    a, b = half
    u = np.linspace(-1.0, 1.0, max(3, int(2 * max(a, b) / 0.005) + 1))
    local = np.vstack([np.c_[u * a, np.full_like(u, s * b)] for s in (-1, 1)])
    local = np.vstack([local, *[np.c_[np.full_like(u, s * a), u * b] for s in (-1, 1)]])
    return local @ R.T


def _rectangle(P: np.ndarray, grow: float = 0.003) -> tuple[np.ndarray, tuple[float, float], np.ndarray]:
    """``(centre (2,), (half length, half width), R (2, 2) the rectangle's axes as columns)`` of the
    cloud's min-area rectangle seen from above, grown by ``grow``."""
    length, width, cx, cy, yaw = min_area_rectangle(P[:, :2])
    c, sn = math.cos(yaw), math.sin(yaw)
    return np.array([cx, cy]), (length / 2 + grow, width / 2 + grow), np.array([[c, -sn], [sn, c]])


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
    round_object: bool = True,
    rect: tuple[np.ndarray, tuple[float, float], np.ndarray] | None = None,
) -> str:
    """'' when the footprint of ``P`` with its centre moved from ``start`` to ``end`` (xy) keeps
    ``lane`` from every other cloud's points below its top, else which one is in the way. A round
    object's footprint is its disc about ``centre``; another's (a box) its outline seen from above
    (:func:`box_outline`, about its own centre, ``centre`` then), swept in steps of ``lane`` (the
    disc through a box's corners blocked ways a box fits through)."""
    c = start[:2]
    top = float(P[:, 2].max())
    seg = end[:2] - c
    length2 = float(seg @ seg)
    obstacles = [O[O[:, 2] < top + 0.02] for O in others]
    O = np.vstack([o[:, :2] for o in obstacles if len(o)]) if any(len(o) for o in obstacles) else None
    if O is None:
        return ""
    unit = seg / max(math.sqrt(length2), 1e-12)
    along = (O - c) @ unit  # how far ahead of the centre
    if round_object:
        radius = _radius(P, centre[:2]) + lane
        s = np.clip(((O - c) @ seg) / max(length2, 1e-12), 0.0, 1.0)
        dist = np.linalg.norm(O - (c + s[:, None] * seg), axis=1)
        touching, reach = np.linalg.norm(O - c, axis=1) < radius, radius - lane
    else:
        _, (a, b), R = rect if rect is not None else _rectangle(P)  # the caller's, where it has it
        foot = _outline((a, b), R)
        tree = KDTree(np.c_[foot, np.zeros(len(foot))])
        steps = max(1, math.ceil(math.sqrt(length2) / max(lane, 1e-3)))
        dist = np.full(len(O), np.inf)
        # only points within the footprint's reach of the centre's way can come within the lane
        s = np.clip(((O - c) @ seg) / max(length2, 1e-12), 0.0, 1.0)
        near = np.flatnonzero(
            np.linalg.norm(O - (c + s[:, None] * seg), axis=1) <= math.hypot(a, b) + 2 * lane
        )
        for t in np.linspace(0.0, 1.0, steps + 1):  # the obstacles in the moving footprint's frame
            X = O[near] - (c + t * seg)
            dist[near] = np.minimum(dist[near], tree.query(np.c_[X, np.zeros(len(X))])[0][:, 0])
        local = np.abs((O - c) @ R)
        touching = (local[:, 0] <= a + lane) & (local[:, 1] <= b + lane)
        reach, radius = float(np.max(foot @ unit)), lane
    # a neighbour touching the object as it stands (a cup against a box) is in the way only ahead of
    # it (beyond half its reach along the push): behind it is left, beside it slid along
    blocking = np.where(touching, along > 0.5 * reach, dist < radius)
    if np.any(blocking):
        gap = max(0.0, float(dist[blocking].min()) - (radius - lane))
        return f"{BLOCKED} ({100 * gap:.1f} cm from the path)"
    return ""


def _way(
    P: np.ndarray,
    centre: np.ndarray,
    target: np.ndarray,
    others: list[np.ndarray],
    table: Any,
    lane: float,
    round_object: bool = True,
    near: float = 0.04,
    route: bool = True,
) -> np.ndarray | str:
    """Where this push ends: ``target`` where the straight way is clear, else the corner of the first
    clear L-shaped way (x first, then y first) with the object's footprint on the table there, else
    the first corner of a way round found on a grid (:func:`route_corner`; to the reachable point
    nearest the target within ``near`` metres where a neighbour crowds the target itself; not with
    ``route`` False)."""
    rect = None if round_object else _rectangle(P)  # a box's, once: every sweep below needs it

    def swept(a: np.ndarray, b: np.ndarray) -> str:
        return _swept_clear(P, centre, a, b, others, lane, round_object, rect)

    blocked = swept(centre, target)
    if not blocked:
        return target
    radius = _radius(P, centre[:2])
    for corner in (np.array([target[0], centre[1], 0.0]), np.array([centre[0], target[1], 0.0])):
        on_table = (
            table.xmin + radius <= corner[0] <= table.xmax - radius
            and table.ymin + radius <= corner[1] <= table.ymax - radius
        )
        if on_table and not swept(centre, corner) and not swept(corner, target):
            return corner
    if not route:
        return blocked
    # round the neighbours on a grid of the centre (the footprint keeps its heading while pushed)
    axes = None
    if round_object:
        foot = radius * np.c_[np.cos(np.linspace(0, 2 * np.pi, 33)), np.sin(np.linspace(0, 2 * np.pi, 33))]
    else:
        _, half, axes = rect  # type: ignore[misc]
        foot = _outline(half, axes)
    top = float(P[:, 2].max())
    low = [O[O[:, 2] < top + 0.02][:, :2] for O in others]
    lo, hi = foot.min(axis=0), foot.max(axis=0)
    bounds = (table.xmin - lo[0], table.xmax - hi[0], table.ymin - lo[1], table.ymax - hi[1])

    def clear(a: np.ndarray, b: np.ndarray) -> bool:
        return not swept(np.array([*a, 0.0]), np.array([*b, 0.0]))

    obstacles = np.vstack(low) if low else np.zeros((0, 2))
    found = route_corner(centre[:2], target[:2], obstacles, foot, bounds, lane, clear, axes=axes, near=near)
    return blocked if found is None else np.array([found[0][0], found[0][1], 0.0])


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


def _back(P: np.ndarray, d: np.ndarray, lateral: float) -> float:
    """How far behind the centre of a box's outline (:func:`box_outline`) along the push ``d`` the
    first fingertip meets it: the outline's rearmost point across each finger's width (from its pad's
    inner face, ``lateral`` less half a pad from the push line, out to its base, 2.6 cm further; a
    yawed box's corner may poke between the fingers: then its edges meet them)."""
    outline = box_outline(P)[1]
    along, across = outline @ d[:2], np.abs(outline @ np.array([-d[1], d[0]]))
    band = (across >= lateral - _PAD / 2) & (across <= lateral + _PAD / 2 + _FINGER_OUT)
    return float(np.max(-along[band])) if band.any() else float(np.max(-along))


def fence_for(P: np.ndarray, T_delta: np.ndarray, d: np.ndarray, max_turn_deg: float = 25.0) -> np.ndarray:
    """(2,) the closing line that turns a box (cloud ``P``) towards its heading under ``T_delta`` while
    the open hand pushes it along ``d``: parallel to the face of the box *at its target* whose outward
    normal is the most opposed to ``d``, but turned at most ``max_turn_deg`` from the box's face as
    it stands (turned 34 deg at once, a 12 cm box pivoted the other way). Pushed square to that
    line by two fingertips 8 cm apart (the hand's closing line lies across every push), a box turns
    until its back face lies flush with them (a flat pusher)."""
    _, _, R = _rectangle(P)
    yaw = math.atan2(T_delta[1, 0], T_delta[0, 0])
    c, sn = math.cos(yaw), math.sin(yaw)
    now = np.vstack([R.T, -R.T])
    there = now @ np.array([[c, -sn], [sn, c]]).T  # the same faces' normals at the target
    n_to = there[int(np.argmax(-(there @ d[:2])))]
    n_from = now[int(np.argmax(now @ n_to))]
    turn = math.atan2(n_from[0] * n_to[1] - n_from[1] * n_to[0], float(n_from @ n_to))
    turn = max(-math.radians(max_turn_deg), min(math.radians(max_turn_deg), turn))
    c, sn = math.cos(turn), math.sin(turn)
    n = np.array([c * n_from[0] - sn * n_from[1], sn * n_from[0] + c * n_from[1]])
    return np.array([-n[1], n[0]])


def push_poses(
    P: np.ndarray,
    table_height: float,
    centre: np.ndarray,
    end: np.ndarray,
    s: PushSettings,
    tilt: float,
    round_object: bool = True,
) -> PushPoses | str:
    """The hand's poses pushing an object (cloud ``P``, its centre ``centre`` (3,)) straight until its
    centre is at ``end`` (3,), the hand leaning ``tilt`` degrees; or why it cannot. Where the
    fingertips meet it: on a round body's circle, or (``round_object`` False: a box, ``centre`` its
    outline's) on its outline (:func:`_back`; a circle through a box's corners puts its back 1-2 cm
    too far behind, and the push overshoots by that)."""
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
    back = math.sqrt(max(radius**2 - lateral**2, 0.0)) if round_object else _back(P, d, lateral)
    front = float(np.max(corners @ d))  # the fingertips' lead over the TCP along the push
    contact = centre[:2] - d[:2] * (back + front)  # the TCP where the fingertips meet the back
    T_contact = np.eye(4)
    T_contact[:3, :3] = R
    # a tall object is pushed higher up its side where the palm would meet its top: the fingertips
    # rise until the palm clears it, 1.5 cm under the top at most (4.5 cm up a can 9 cm wide tips
    # it only at a table friction above 1)
    top = float(P[:, 2].max()) - table_height
    rises = tuple(r for r in _RISES if s.clearance + r <= top - 0.015) or (0.0,)
    for rise in rises:
        tcp_z = table_height + s.clearance + rise - float(corners[:, 2].min())
        T_contact[:3, 3] = (contact[0], contact[1], tcp_z)
        if not _palm_touches(P, T_contact):
            break
    else:
        return "the palm would meet the object before the fingertips (too tall to push this low)"
    T_start, T_end = T_contact.copy(), T_contact.copy()
    T_start[:3, 3] -= s.gap * d
    T_end[:3, 3] += distance * d
    T_above = T_start.copy()
    T_above[2, 3] += s.above
    return PushPoses(T_above, T_start, T_contact, T_end, opening, distance, move)


def push_way(
    points: np.ndarray,
    table: Any,
    T_delta: np.ndarray,
    others: list[np.ndarray],
    lane: float,
    round_object: bool = True,
    route: bool = True,
) -> tuple[np.ndarray, np.ndarray, bool] | str:
    """``(centre (3,), end (3,), waypoint)`` of the next push of a round object's cloud towards its
    image under ``T_delta``: straight where the way is clear, else to the corner of an L-shaped way
    or (``route``) of a way round on a grid (:func:`_way`; ``waypoint`` True); or why there is none."""
    P = np.asarray(points, float)
    centre = np.array([*(round_centre(P) if round_object else box_outline(P)[0]), 0.0])
    target = np.asarray(T_delta, float)[:3, :3] @ centre + np.asarray(T_delta, float)[:3, 3]
    if float(np.linalg.norm(target[:2] - centre[:2])) < 0.005:
        return "already there (under 5 mm to push)"
    end = _way(P, centre, target, others, table, lane, round_object, route=route)
    if isinstance(end, str):
        return end
    return centre, end, bool(np.linalg.norm(end[:2] - target[:2]) > 1e-9)
