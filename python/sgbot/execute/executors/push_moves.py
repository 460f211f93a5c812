"""The pushes of the ``pick_place`` executor (:class:`PushMoves`, a mixin of
:class:`~sgbot.execute.executors.pick_place.PickPlaceExecutor`): a round object no grasp takes, a
box wider than the hand, anything on its way to the parking shelf, and a round object that slipped
out of the hand, pushed with the open hand (:mod:`~sgbot.execute.executors.push`).

Frames and units: world frame, metres.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from sgbot.execute.executors.base import MoveOutcome
from sgbot.execute.executors.panda import SimArm, object_name
from sgbot.execute.executors.pick_plan import other_clouds
from sgbot.execute.executors.push import PUSH_CLASSES, SLIDE_CLASSES, plan_push, push_rest, run_push
from sgbot.execute.executors.push_geometry import BLOCKED
from sgbot.execute.motion.panda import LOWER, UPPER

__all__ = ["PushMoves"]


class PushMoves:
    """Pushing moves for an executor that has ``push`` (:class:`~sgbot.execute.executors.push.PushSettings`),
    ``pushes``, ``settle_steps``, ``max_steps``, ``last_timing``, ``_push_only`` and the methods
    ``_setup(world) -> (arm, checker)``, ``_home_and(...)`` and ``_outcome(...)`` of
    :class:`~sgbot.execute.executors.pick_place.PickPlaceExecutor`."""

    push: Any
    pushes: bool
    settle_steps: int
    max_steps: int
    last_timing: dict[str, float]
    _push_only: set[int]
    #: a push of this move found its way blocked (and did not look for a way round on a grid)
    way_blocked: bool = False

    def _pushed_as(
        self, world: Any, node: int, T_delta: np.ndarray, cls: str | None
    ) -> tuple[bool, bool] | None:
        """``(to the parking shelf, a wide box turned as it goes)`` where object ``node`` (class
        ``cls``) is pushed when no grasp takes it on the move ``T_delta``; ``None`` where it is not."""
        target = T_delta @ world.pose(node)
        shelf = getattr(getattr(world, "parking", None), "extent", None)
        x, y = target[:2, 3]
        park = shelf is not None and shelf[0] <= x <= shelf[1] and shelf[2] <= y <= shelf[3]
        slide = cls in SLIDE_CLASSES and not park  # a wide box: pushed, turned as it goes
        if not self.pushes or (cls not in PUSH_CLASSES and not park and not slide):
            return None
        return park, slide

    def _push(
        self,
        world: Any,
        arm: SimArm,
        checker: Any,
        node: int,
        T_delta: np.ndarray,
        points: np.ndarray,
        cls: str | None,
        t0: float,
        why_not_grasped: str,
        route: bool = True,
    ) -> MoveOutcome | None:
        """Push a round object no grasp could take, a wide box, or any object to the parking shelf
        (:mod:`~sgbot.execute.executors.push`; ``route``: also round the others on a grid); ``None``
        where ``pushes`` is off or none of these holds (:meth:`_pushed_as`). A push that cannot be
        planned reports why no grasp worked and why no push does."""
        target, t1, here = T_delta @ world.pose(node), time.perf_counter(), world.pose(node)
        kind = self._pushed_as(world, node, T_delta, cls)
        if kind is None:
            return None
        park, slide = kind
        t = world.table
        if not park and not (t.xmin <= target[0, 3] <= t.xmax and t.ymin <= target[1, 3] <= t.ymax):
            return self._outcome(
                world,
                node,
                target,
                t0,
                arm.steps,
                f"{why_not_grasped}; no push either: its target is off the table",
            )
        where = (world.table, T_delta, here, object_name(node), np.clip(arm.q(), LOWER, UPPER))
        others = other_clouds(world, node)
        plan = plan_push(checker, points, *where, others, self.push, cls in PUSH_CLASSES, slide, route)
        self.last_timing["motion"] = self.last_timing.get("motion", 0.0) + time.perf_counter() - t1
        if isinstance(plan, str):
            self.way_blocked |= not route and BLOCKED in plan  # a way round on a grid may do
            return self._outcome(
                world, node, target, t0, arm.steps, f"{why_not_grasped}; no push either: {plan}"
            )
        run_push(arm, plan, settle_steps=self.settle_steps, max_steps=self.max_steps)
        if cls in PUSH_CLASSES:  # pushed once, pushed on: no grasp fitted it among the neighbours, and one
            self._push_only.add(node)  # tried later tipped a can 7.9 cm wide off the table (scene_00585)
        more = 0
        if slide or plan.waypoint:  # look again and push what is left (a turn costs some way; a way round
            steps = {"settle_steps": self.settle_steps, "max_steps": self.max_steps}  # has corners)
            ctx = (node, object_name(node), points, T_delta, other_clouds(world, node), self.push)
            kind = {"rounds": 2 + 2 * plan.waypoint, "round_object": cls in PUSH_CLASSES, "turn": slide}
            more = push_rest(world, lambda: self._setup(world), *ctx, **steps, **kind)
        done = f"pushed {plan.distance * 100:.1f} cm" + " (turned towards its heading)" * slide
        done += " to the corner of a way round a neighbour" * plan.waypoint + f", then {more} more" * bool(
            more
        )
        out = self._home_and(world, arm, node, target, t0, "", done, symmetric=True)
        end = world.pose(node)
        shelf = world.parking.extent if park else None
        if shelf is not None and shelf[0] + 0.01 < end[0, 3] < shelf[1] and end[2, 2] > 0.9:
            out.success, out.message = (
                True,
                f"{done} onto the shelf ({out.position_error * 100:.1f} cm from the slot)",
            )
        return out

    def _push_after_slip(
        self, world: Any, node: int, P: np.ndarray, T_delta: Any, target: Any, t0: float, out: MoveOutcome
    ) -> MoveOutcome:
        """A round object that slipped out of the hand (``out``: that failure) is pushed at once, and
        from then on (a plate's rim gives the pads 1.4-2.5 cm, and a grasp that slipped once mostly
        slips again)."""
        self._push_only.add(node)
        steps = {"settle_steps": self.settle_steps, "max_steps": self.max_steps, "rounds": 3}
        ctx = (node, object_name(node), P, T_delta, other_clouds(world, node), self.push)
        made = push_rest(world, lambda: self._setup(world), *ctx, **steps, round_object=True, turn=False)
        if not made:
            return out
        note = f"{out.message}; pushed instead ({made} push{'es' * (made > 1)})"
        return self._home_and(world, self._setup(world)[0], node, target, t0, "", note, symmetric=True)
