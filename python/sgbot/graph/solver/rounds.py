"""Step 3 of the layout solver, whole: optimise over every active edge, then set conflicting edges aside
one at a time while that makes fewer edges fail.

Centres ``P`` are ``(n, 2)`` arrays, metres, world frame, rows as in
:class:`~sgbot.graph.solver.problem.Problem`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from sgbot.graph.elements import Edge
from sgbot.graph.relations import satisfied
from sgbot.graph.solver.optimise import Score, optimise
from sgbot.graph.solver.problem import Problem

__all__ = ["DROPPED_REASON", "Search", "failing_edges", "search"]

#: The reason given for an edge the drop rounds set aside.
DROPPED_REASON = (
    "it conflicts with the other edges: no placement found satisfies it together with "
    "them, non-overlap and the table bounds, so it was set aside to satisfy the rest"
)


@dataclass
class Search:
    """The outcome of :func:`search`: the best centres ``P`` (n, 2), their score, the optimiser starts
    used, and the edges the drop rounds set aside (``{edge: reason}``)."""

    P: np.ndarray
    score: Score
    attempts: int
    dropped: dict[Edge, str]


def failing_edges(
    p: Problem, P: np.ndarray, set_aside: Mapping[Edge, str], static: Mapping[Edge, str]
) -> list[Edge]:
    """The graph edges that do not hold at centres ``P``, but those set aside or static, in graph order."""
    return [
        c_.edge
        for c_ in satisfied(p.graph, p.boxes(P), tests=p.tests).checks
        if c_.holds is False and c_.edge not in set_aside and c_.edge not in static
    ]


def search(
    p: Problem,
    active: Sequence[Edge],
    static: dict[Edge, str],
    set_aside: Mapping[Edge, str],
    restarts: int,
    drop_rounds: int,
    gen: np.random.Generator,
) -> Search:
    """:func:`~sgbot.graph.solver.optimise.optimise` over ``active`` with ``restarts`` starts; then up to
    ``min(len(active), drop_rounds)`` rounds, each setting aside the last failing edge still in use and
    optimising again with ``max(2, restarts // 2)`` starts (none without restarts: the warm start only).
    A round is kept when fewer edges fail (ties: a lower penalty), else the rounds stop.

    ``static`` grows as the optimiser finds impossible close-by edges.
    """
    use = list(active)
    score, P, attempts = optimise(p, use, static, restarts, gen)
    dropped: dict[Edge, str] = {}
    bad_now = failing_edges(p, P, set_aside, static)
    rounds = 0
    while bad_now and rounds < min(len(active), drop_rounds):
        rounds += 1
        cand = [e for e in bad_now if e in use]
        if not cand:
            break
        e_drop = cand[-1]
        trial = [e for e in use if e != e_drop]
        s2, P2, a2 = optimise(p, trial, static, max(2, restarts // 2) if restarts else 0, gen)
        attempts += a2
        bad2 = failing_edges(p, P2, set_aside, static)
        if (len(bad2), s2[2]) < (len(bad_now), score[2]):
            use, P, score, bad_now = trial, P2, s2, bad2
            dropped[e_drop] = DROPPED_REASON
        else:
            break
    return Search(P, score, attempts, dropped)
