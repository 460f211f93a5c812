"""What a move's outcome does to its object's state in the closed loop (:func:`after_move`).

A move that failed with nothing moved (the executor's ``steps`` is 0: no grasp or push could be
planned, say, because a neighbour leaves the hand no room) would most likely fail the same way while
the scene stands as it is: the object *waits* (:attr:`Bookkeeping.waiting`), i.e. the policy tries
every other object first, until any object has moved. An outcome with ``retry=False`` (trying again
cannot help) gives the object up at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sgbot.execute.config import ExecutionConfig
from sgbot.execute.executors import MoveOutcome
from sgbot.execute.records import Decision, ObjectStatus

__all__ = ["Bookkeeping", "after_move"]


@dataclass
class Bookkeeping:
    """The loop's per-object memory that outcomes update.

    Attributes:
        used_slots: parking slots taken.
        pending_after: ``{node: action}`` of a goal move whose result the next look checks.
        waiting: ``{node: why its last move failed}`` for objects whose move failed with nothing
            moved (the policy tries them last); cleared when any object moves.
    """

    used_slots: set[int] = field(default_factory=set)
    pending_after: dict[int, str] = field(default_factory=dict)
    waiting: dict[int, str] = field(default_factory=dict)


def after_move(
    decision: Decision,
    s: ObjectStatus,
    outcome: MoveOutcome,
    refused: bool,
    config: ExecutionConfig,
    book: Bookkeeping,
) -> None:
    """Update object ``s`` (and ``book``) after ``decision`` was carried out with ``outcome``
    (``refused``: the executor refused the move, nothing was tried)."""
    if (outcome.success or outcome.steps) and not refused:  # something moved: what waited may fit now
        book.waiting.clear()
    if decision.kind == "park":
        if outcome.success:
            s.state = "parked"
            book.used_slots.add(int(decision.slot))  # type: ignore[arg-type]
        else:
            s.attempts += 1
            if s.attempts >= config.max_attempts:
                s.state = "failed"
                s.note = f"could not be parked: {outcome.message}"
    elif decision.kind == "temporary":
        s.temporary += 1
        if decision.slot is not None and outcome.success:
            book.used_slots.add(int(decision.slot))
            s.note = f"parked for now in slot {decision.slot + 1}"
    elif not refused:
        book.pending_after[s.node] = "move"
    if outcome.success or refused:
        return
    if not getattr(outcome, "retry", True):
        s.state = "failed"  # trying again cannot help
        s.note = outcome.message
        book.pending_after.pop(s.node, None)
    elif not outcome.steps and s.state == "pending":
        book.waiting[s.node] = outcome.message
