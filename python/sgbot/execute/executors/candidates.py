"""The grasps the ``pick_place`` executor tries for one object, best first
(:func:`grasp_candidates`): the grasp planner's on the observed cloud (completed by the imagined shape
where the cloud alone gives none), the kinds in turn, then the top-down grasp across the footprint.

Frames and units: world frame, metres.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sgbot.execute.executors.pick_plan import by_kind_in_turn, other_clouds
from sgbot.execute.grasp import Grasp

__all__ = ["grasp_candidates"]


def grasp_candidates(
    world: Any,
    node: int,
    points: np.ndarray,
    cls: str | None,
    top: Grasp,
    *,
    T_delta: np.ndarray | None = None,
    shape: np.ndarray | None = None,
    planner: bool = True,
    max_opening: float,
    width_margin: float,
    max_candidates: int,
) -> tuple[list[Grasp], str, bool]:
    """``(candidates best first, why there are none, crowded)`` for object ``node``'s cloud ``points``
    (N, 3): :func:`~sgbot.execute.grasp.plan_grasps`'s best ``max_candidates`` (class ``cls``, the
    other observed objects' clouds as obstacles; with the move ``T_delta``, only grasps whose hand
    also clears them where it lets go), then ``top`` (the top-down grasp) where the object fits the
    opening less ``width_margin``; only ``top`` with no ``planner``, no class, or the grasp planner
    not installed. Where none fits, the cloud completed by the imagined ``shape`` (N', 3)
    (:func:`~sgbot.execute.grasp.plan.completed_by`). ``crowded``: no candidate, but the object
    alone (without its neighbours) has grasps: once they move, it may."""
    plan_grasps = None
    if planner:
        try:
            from sgbot.execute.grasp.plan import completed_by, plan_grasps  # where installed
        except ImportError:
            plan_grasps = None
    too_wide = top.width > max_opening - width_margin
    fallback = [] if too_wide else [top]
    if plan_grasps is None or cls is None:
        why = (
            f"too wide for the gripper ({top.width * 100:.1f} cm across, opening {max_opening * 100:.0f} cm)"
        )
        return fallback, "" if fallback else why, False
    # more than are tried: the kinds take turns (by_kind_in_turn)
    ask = dict(obstacles=other_clouds(world, node), place=T_delta, max_candidates=40, seed=int(node))
    crowded = False
    try:
        grasps = list(plan_grasps(points, cls, world.table, **ask))
        if not grasps and completed_by(points, cls, shape) is not None:
            ask["shape"] = shape
            grasps = list(plan_grasps(points, cls, world.table, **ask))
        # none among the neighbours, but the object alone has grasps: once they move, it may
        crowded = not grasps and bool(plan_grasps(points, cls, world.table, shape=ask.get("shape")))
    except ValueError as error:  # a cloud the planner cannot use: a verdict, not a crash
        grasps, planner_note = [], f"grasp planning failed ({error})"
    else:
        planner_note = f"no grasp fits the {cls}'s observed cloud" + (
            "" if T_delta is None else " and clears its neighbours at the place"
        )
    # the top-down grasp across the footprint is the last resort (its score: 0)
    candidates = by_kind_in_turn(grasps, max_candidates)
    if not too_wide:
        candidates.append(Grasp(top.pose, top.pre_grasp, top.width, 0.0, "top"))
    return (
        candidates,
        "" if candidates else planner_note + " (nor a top-down grasp)",
        crowded and not candidates,
    )
