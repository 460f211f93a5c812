"""The move policy (step 4 of :mod:`sgbot.execute`): which object moves next, and where.

:func:`decide` takes the candidates in the authors' order (cutlery first, then the other objects,
then the objects that leave the table, then the anchor, :func:`anchor_of`) and moves the first
whose goal is free and collision-free (:func:`~sgbot.execute.checks.goal_verdict`); an object
that leaves the table goes to a free parking slot. When nothing can move, one object that stands
on another's goal is moved out of the way, to a free temporary spot on the table or to the
parking shelf; otherwise the decision is ``"stuck"``.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from sgbot.base import vocab
from sgbot.execute.checks import HullCache, goal_verdict, temporary_spot
from sgbot.execute.config import ExecutionConfig, ParkingArea
from sgbot.execute.records import Decision, ObjectStatus, Verdict
from sgbot.execute.sentences import Names, move_sentence
from sgbot.graph import choose_anchor
from sgbot.native.match import MatchResult
from sgbot.observe.observation import Observation
from sgbot.scene.goal import GoalScene
from sgbot.scene.table import TableSpec

__all__ = ["decide", "anchor_of"]


def _translation(dx: float, dy: float, dz: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [dx, dy, dz]
    return T


def _to_slot(points: np.ndarray, parking: ParkingArea, slot: int, table: TableSpec) -> np.ndarray:
    """The translation that takes a cloud's centroid to parking slot ``slot``, from the table top
    to the shelf top."""
    c = points.mean(axis=0)
    x, y = parking.slot(slot)
    return _translation(x - c[0], y - c[1], parking.z - table.height)


def _free_slot(parking: ParkingArea, used_slots: set[int]) -> int | None:
    return next((k for k in range(parking.slots) if k not in used_slots), None)


@dataclass
class _Scene:
    """What one decision looks at."""

    goal: GoalScene
    status: Mapping[int, ObjectStatus]
    config: ExecutionConfig
    parking: ParkingArea
    used_slots: set[int]
    table: TableSpec
    names: Names
    clouds: dict[int, np.ndarray]  # current cloud of every object
    others: dict[int, np.ndarray]  # the objects the checks test a goal against
    pending: list[int]

    def priority(self, n: int) -> tuple[int, int]:
        """The authors' order: cutlery, other objects, objects that leave the table, the anchor."""
        s = self.status[n]
        if s.role != "goal":
            group = 2
        elif s.anchor:
            group = 3
        elif s.cls in vocab.CUTLERY:
            group = 0
        else:
            group = 1
        return (group, n)


def _others(
    observation: Observation,
    status: Mapping[int, ObjectStatus],
    clouds: Mapping[int, np.ndarray],
    skip_classes: Iterable[str],
) -> dict[int, np.ndarray]:
    """The "others" of occupancy and collision: observed objects on the table, not of a skipped
    class (plates, the table), unless such an object has still to move: then it is in the way like
    any other."""
    skip = set(skip_classes)
    others: dict[int, np.ndarray] = {}
    for n, P in clouds.items():
        cls = status[n].cls if n in status else observation.objects[n].cls
        pending_here = n in status and status[n].state == "pending"
        if (cls in skip and not pending_here) or (n in status and status[n].state == "parked"):
            continue
        o = observation.objects.get(n)
        if o is not None and not o.on_table:
            continue
        others[n] = P
    return others


def _with_learned(
    v: Verdict, learned: Mapping[int, Iterable[int]] | None, movable: set[int], names: Names
) -> Verdict:
    """The verdict with the objects the executor found in the way of the node's goal added."""
    n = v.node
    extra = sorted(set(learned.get(n, ())) - set(v.blocked_by) - set(v.collides_with)) if learned else []
    if not extra:
        return v
    blocked = v.blocked_by + tuple(b for b in extra if b in movable)
    collides = v.collides_with + tuple(b for b in extra if b not in movable)
    reason = (
        v.reason + " and " if v.reason else f"{names.possessive(n)} goal "
    ) + f"overlaps {names.join(extra)} (found by the executor)"
    return Verdict(n, False, blocked, v.touching, collides, v.min_distance, reason)


def decide(
    observation: Observation,
    goal: GoalScene,
    matches: Mapping[int, MatchResult],
    status: Mapping[int, ObjectStatus],
    config: ExecutionConfig,
    *,
    parking: ParkingArea,
    used_slots: set[int],
    hulls: HullCache | None = None,
    clouds: Mapping[int, np.ndarray] | None = None,
    learned: Mapping[int, Iterable[int]] | None = None,
    waiting: Collection[int] = (),
) -> Decision:
    """Choose the next move from the current observation (module docstring).

    Args:
        observation: the current observation.
        goal: the goal scene.
        matches: ``{node: MatchResult}`` of the pending goal objects.
        status: ``{node: ObjectStatus}`` (``pending`` objects are candidates).
        config: thresholds.
        parking: the parking area; used_slots: its occupied slots.
        hulls: a hull cache (a fresh one when ``None``).
        clouds: current clouds per node (default: the observation's).
        learned: ``{node: blocker nodes}`` the executor reported in the way of the node's goal
            (a refused move); they block it until they move.
        waiting: objects whose last move failed with nothing moved (no grasp or push could be
            planned): they come after every other candidate, since while nothing else moves they
            would most likely fail again the same way.

    Returns:
        A :class:`~sgbot.execute.records.Decision`; ``kind`` ``"done"`` when no object is pending,
        ``"stuck"`` when none can move (``skipped`` then holds every blocked object's verdict).
    """
    table = observation.table
    hulls = hulls if hulls is not None else HullCache(table)
    names = Names({**{n: s.cls for n, s in status.items()}, **observation.classes})
    cur = dict(clouds) if clouds is not None else {n: o.points for n, o in observation.objects.items()}
    others = _others(observation, status, cur, config.skip_classes)
    pending = [n for n, s in status.items() if s.state == "pending"]
    if not pending:
        return Decision("done", sentence="every object is placed")
    scene = _Scene(goal, status, config, parking, used_slots, table, names, cur, others, pending)
    movable = set(pending)
    skipped: list[Verdict] = []
    for n in sorted(pending, key=lambda n: (n in waiting, scene.priority(n))):
        s = status[n]
        if n not in cur:
            skipped.append(Verdict(n, False, reason=f"{names(n)} is not visible"))
            continue
        if s.role != "goal":
            slot = _free_slot(parking, used_slots)
            if slot is None:
                skipped.append(Verdict(n, False, reason="the parking area is full"))
                continue
            what = "an obstacle" if s.cls == vocab.OBSTACLE_CLASS else "not in the goal"
            return Decision(
                "park",
                n,
                _to_slot(cur[n], parking, slot, table),
                Verdict(n, True),
                skipped,
                f"taking {names(n)} off the table ({what}) to parking spot {slot + 1}",
                slot,
            )
        if n not in matches:
            skipped.append(Verdict(n, False, reason=f"{names(n)} could not be matched"))
            continue
        v = goal_verdict(n, goal.objects[n].points, others, movable, config, hulls, names)
        v = _with_learned(v, learned, movable, names)
        if v.free:
            T = np.asarray(matches[n].T, dtype=np.float64)
            return Decision("move", n, T, v, skipped, move_sentence(n, goal, names))
        skipped.append(v)
    return _break_deadlock(scene, skipped)


def _break_deadlock(scene: _Scene, skipped: list[Verdict]) -> Decision:
    """Nothing can move. A blocker that could itself move breaks the deadlock with a temporary
    move: to a free spot on the table clear of the pending goals (else of its victims' goals),
    else to a free parking slot. ``"stuck"`` when there is none."""
    movable = set(scene.pending)
    names, goal, cur = scene.names, scene.goal, scene.clouds
    blocks: dict[int, set[int]] = {}
    for v in skipped:
        for b in v.blocked_by + tuple(c for c in v.collides_with if c in movable):
            blocks.setdefault(v.node, set()).add(b)
    blockers = sorted(
        {b for bs in blocks.values() for b in bs},
        key=lambda b: (
            0 if any(b in blocks.get(a, ()) and a in blocks.get(b, ()) for a in blocks) else 1,
            scene.priority(b),
        ),
    )
    for b in blockers:
        if scene.status[b].temporary >= scene.config.max_temporary or b not in cur:
            continue
        victims = sorted(a for a, bs in blocks.items() if b in bs)
        pending_goals = [goal.objects[a].points for a in scene.pending if a in goal.objects and a != b]
        spot = temporary_spot(b, cur[b], scene.others, pending_goals, scene.table, scene.config)
        if spot is None:
            victim_goals = [goal.objects[a].points for a in victims]
            spot = temporary_spot(b, cur[b], scene.others, victim_goals, scene.table, scene.config)
        why = f"it stands on {' and '.join(names.possessive(a) + ' goal' for a in victims)}"
        if spot is not None:
            return Decision(
                "temporary",
                b,
                _translation(spot[0], spot[1]),
                Verdict(b, True),
                skipped,
                f"moving {names(b)} out of the way to a free spot: {why}",
            )
        slot = _free_slot(scene.parking, scene.used_slots)
        if slot is not None:
            return Decision(
                "temporary",
                b,
                _to_slot(cur[b], scene.parking, slot, scene.table),
                Verdict(b, True),
                skipped,
                f"moving {names(b)} off the table for now (parking spot {slot + 1}): {why}",
                slot,
            )
    return Decision("stuck", skipped=skipped, sentence="no move is possible")


def anchor_of(goal: GoalScene, observation: Observation) -> int | None:
    """The anchor, the object that stays unless its goal really differs (and moves last): the
    goal graph's choice (:func:`sgbot.graph.choose_anchor`), else the first plate, else the object
    with the largest footprint."""
    sizes = {n: o.box[:3] for n, o in observation.objects.items() if n in goal.objects}
    if goal.graph is not None:
        try:
            graph = goal.graph.subgraph(
                [
                    n
                    for n in goal.graph.node_ids
                    if n in sizes or goal.graph.node(n).cls == vocab.SUPPORT_CLASS
                ]
            )
            a = choose_anchor(graph, sizes)
            if a is not None:
                return int(a)
        except (ValueError, KeyError):
            pass
    plates = sorted(n for n in sizes if goal.objects[n].cls == "plate")
    if plates:
        return plates[0]
    if not sizes:
        return None
    return sorted(sizes, key=lambda n: (-float(sizes[n][0] * sizes[n][1]), n))[0]
