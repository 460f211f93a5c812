"""What the execution stage reports: per-object verdicts (:class:`Verdict`), the policy's choice
(:class:`Decision`), one record per executed move (:class:`StepRecord`), each object's standing in
the loop (:class:`ObjectStatus`) and the whole run (:class:`ExecutionResult`, with its action log and
a JSON summary).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sgbot.observe.observation import Observation
from sgbot.scene.goal import GoalScene

__all__ = ["Verdict", "Decision", "StepRecord", "ObjectStatus", "ExecutionResult", "initial_status"]


@dataclass
class Verdict:
    """Occupancy and collision verdict of one object's goal (or of a spot) at one step.

    Attributes:
        node: the object.
        free: whether it may move there now.
        blocked_by: objects that will move later and are closer than sigma to the goal region.
        touching: placed (static) objects closer than sigma: they do not block, but are noted.
        collides_with: objects whose hull the goal pose would intersect.
        min_distance: nearest distance on the table plane to any other object, metres (+inf when
            none is within 5 cm).
        reason: a sentence ("the cup's goal is occupied by the bowl"), empty when free.
    """

    node: int
    free: bool
    blocked_by: tuple[int, ...] = ()
    touching: tuple[int, ...] = ()
    collides_with: tuple[int, ...] = ()
    min_distance: float = math.inf
    reason: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "node": self.node,
            "free": self.free,
            "blocked_by": list(self.blocked_by),
            "touching": list(self.touching),
            "collides_with": list(self.collides_with),
            "min_distance": None if not math.isfinite(self.min_distance) else round(self.min_distance, 6),
            "reason": self.reason,
        }


@dataclass
class Decision:
    """What :func:`~sgbot.execute.policy.decide` chose.

    Attributes:
        kind: ``"move"`` (to the goal), ``"park"`` (off the table), ``"temporary"`` (out of the
            way), ``"done"`` (nothing left) or ``"stuck"`` (nothing can move).
        node: the object to move (``None`` for done / stuck).
        T_delta: (4, 4) world-frame motion to apply to the object (``T_goal_current`` for a goal
            move), or ``None``.
        verdict: the chosen object's verdict. skipped: verdicts of the candidates passed over.
        sentence: the action-log sentence.
        slot: the parking slot used (park), else ``None``.
    """

    kind: str
    node: int | None = None
    T_delta: np.ndarray | None = None
    verdict: Verdict | None = None
    skipped: list[Verdict] = field(default_factory=list)
    sentence: str = ""
    slot: int | None = None


@dataclass
class StepRecord:
    """One executed move.

    Attributes:
        index: step number (0-based). node, cls: the object. action: ``move``/``park``/``temporary``.
        T_delta: (4, 4) commanded world motion. target: (4, 4) commanded ``T_world_object``
            (from the executor). final: (4, 4) pose after the move.
        match: the object's match (``score``, ``inlier_fraction``, ``rmse``, ``seed_index``) or ``{}``.
        verdict: the chosen object's :class:`Verdict`; skipped: the candidates passed over.
        sentence: the action-log line; notes: further lines (blocked objects, failures).
        success: the executor's verdict; error: ``(metres, radians)`` of final vs target.
        placed: whether the next observation found the object at its goal (goal moves).
        seconds: ``observe``, ``match``, ``decide``, ``execute``, ``image`` timings of the step.
        image: optional (H, W, 3) uint8 top-down image of the table after the step.
        refused_by: the objects the executor found in the way when it refused the move (the
            object did not move; it waits for them).
    """

    index: int
    node: int
    cls: str
    action: str
    T_delta: np.ndarray
    target: np.ndarray | None
    final: np.ndarray | None
    match: dict[str, Any]
    verdict: Verdict | None
    skipped: list[Verdict]
    sentence: str
    notes: list[str]
    success: bool
    error: tuple[float, float]
    placed: bool | None
    seconds: dict[str, float]
    image: np.ndarray | None = None
    refused_by: tuple[int, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable summary (no image)."""
        return {
            "index": self.index,
            "node": self.node,
            "cls": self.cls,
            "action": self.action,
            "T_delta": np.round(self.T_delta, 6).tolist(),
            "target": None if self.target is None else np.round(self.target, 6).tolist(),
            "final": None if self.final is None else np.round(self.final, 6).tolist(),
            "match": self.match,
            "verdict": None if self.verdict is None else self.verdict.to_dict(),
            "skipped": [v.to_dict() for v in self.skipped],
            "sentence": self.sentence,
            "notes": self.notes,
            "success": self.success,
            "error_m": round(self.error[0], 6),
            "error_rad": round(self.error[1], 6),
            "placed": self.placed,
            "refused_by": list(self.refused_by),
            "seconds": {k: round(v, 6) for k, v in self.seconds.items()},
        }


@dataclass
class ObjectStatus:
    """Where one object stands in the loop: ``state`` is ``pending``, ``placed``, ``parked``,
    ``failed`` or ``ignored``; counters of goal attempts and temporary moves."""

    node: int
    cls: str
    role: str  # "goal", "removed", "unknown"
    state: str = "pending"
    attempts: int = 0
    temporary: int = 0
    anchor: bool = False
    note: str = ""
    fit: float = 0.0  # mean distance of the observed cloud to the goal cloud when it was placed, metres


def initial_status(observation: Observation, goal: GoalScene, unknown: str) -> dict[int, ObjectStatus]:
    """Every observed object's role (``goal``, ``removed``, ``unknown``) and starting state;
    ``unknown`` is ``ExecutionConfig.unknown`` (``"park"`` the objects with no goal, else ignore them)."""
    removed = set(goal.removed)
    status: dict[int, ObjectStatus] = {}
    for n, o in sorted(observation.objects.items()):
        if n in goal.objects:
            status[n] = ObjectStatus(n, o.cls, "goal")
        elif n in removed:
            status[n] = ObjectStatus(n, o.cls, "removed")
        elif unknown == "park":
            status[n] = ObjectStatus(n, o.cls, "unknown")
        else:
            status[n] = ObjectStatus(n, o.cls, "unknown", state="ignored", note="no goal; left where it is")
        if not o.on_table and status[n].role != "goal":
            status[n].state = "parked"
            status[n].note = "already off the table"
    return status


@dataclass
class ExecutionResult:
    """Outcome of :func:`~sgbot.execute.loop.rearrange`.

    Attributes:
        steps: the executed moves, in order.
        status: ``{node: ObjectStatus}`` at the end.
        complete: every object with a goal is placed and every removed object parked.
        reason: why the loop ended (a sentence).
        blocked: at the end, ``{node: blocker nodes}`` of the objects that could not move.
        log: the action log, one sentence per line, in order.
        matches: the first match of every object (``{node: dict}``: T, score, inliers ...).
        moves: number of executed moves.
        seconds: totals per stage (observe, match, decide, execute, image) and ``total``.
        final_observation: the last observation.
    """

    steps: list[StepRecord]
    status: dict[int, ObjectStatus]
    complete: bool
    reason: str
    blocked: dict[int, tuple[int, ...]]
    log: list[str]
    matches: dict[int, dict[str, Any]]
    moves: int
    seconds: dict[str, float]
    final_observation: Observation | None = None

    @property
    def placed(self) -> list[int]:
        return sorted(n for n, s in self.status.items() if s.state == "placed")

    @property
    def parked(self) -> list[int]:
        return sorted(n for n, s in self.status.items() if s.state == "parked")

    @property
    def failed(self) -> dict[int, str]:
        return {n: s.note for n, s in self.status.items() if s.state == "failed"}

    def action_log(self) -> str:
        """The action log as text (numbered lines)."""
        return "\n".join(f"{k + 1:3d}. {line}" for k, line in enumerate(self.log)) + "\n"

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable summary."""
        return {
            "complete": self.complete,
            "reason": self.reason,
            "moves": self.moves,
            "placed": self.placed,
            "parked": self.parked,
            "failed": {str(k): v for k, v in self.failed.items()},
            "blocked": {str(k): list(v) for k, v in self.blocked.items()},
            "status": {
                str(n): {
                    "cls": s.cls,
                    "role": s.role,
                    "state": s.state,
                    "attempts": s.attempts,
                    "temporary": s.temporary,
                    "anchor": s.anchor,
                    "note": s.note,
                }
                for n, s in self.status.items()
            },
            "matches": {str(k): v for k, v in self.matches.items()},
            "seconds": {k: round(v, 6) for k, v in self.seconds.items()},
            "steps": [s.to_dict() for s in self.steps],
            "log": self.log,
        }
