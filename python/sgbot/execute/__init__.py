"""The execution stage: match every object to its goal, then move them one at a time, closed-loop.

    from sgbot.execute import SimWorld, rearrange
    with SimWorld.from_generated(generated) as world:     # a live PyBullet table
        result = rearrange(world, goal)                    # goal: a GoalScene (imagined or true)
    print(result.action_log())

Given a :class:`~sgbot.scene.goal.GoalScene` and a world to act on (a :class:`World`, e.g. a
:class:`SimWorld`), :func:`rearrange` repeats, until every object is placed or no move is possible
(bounded by ``ExecutionConfig.max_moves``):

1. **Observe** the table afresh (:meth:`World.observe`).
2. **Match** (:func:`match_objects`): for every object still to be placed,
   ``T_goal_current = sgbot.match(observed partial cloud, goal cloud of the same node)`` with the
   seed preset ``ExecutionConfig.seeds`` (default ``"yaw20"``, the authors' 20 yaw seeds: objects on
   a table turn about z; ``cutlery_seeds="yaw20_flip"`` adds the authors' half-turn about x for
   cutlery, ``"euler125"`` is the paper's grid), point-to-point ICP with a 2 cm correspondence
   distance. The observed cloud is thinned to ``match_points`` points first (speed; the result
   barely changes). ``fix_targets`` turns on the authors' target fix-up: the goal
   cloud is scaled about its centroid by observed height / goal height and its bottom moved to the
   observed bottom. A standing object's heading then comes from planar fits (``planar``,
   :mod:`.planar`): the match, its turns every 10 degrees about the goal's vertical axis, the
   loop's previous estimate (moved by the commanded motions since) and the object's current pose,
   each refined over turns about z and shifts on the table; the best score wins, a tie
   (``heading_tie``) goes to the previous estimate, then to the current pose. An object whose last
   move failed, or whose observed top is not its goal's height, is also matched with the six-DoF
   ``fallback_seeds``, so that a cup lying on its side is stood up (``tilt_evidence``).
3. **In place?** An object whose observed cloud already sits on its goal (the goal cloud's
   centroid moves less than ``place_tolerance[0]`` under ``T^-1`` and ``T`` turns less than
   ``place_tolerance[1]`` modulo the object's symmetry; or, for smooth and symmetric objects whose
   partial view slides on the goal surface, it moves less than twice that, turns less than the
   tolerance and the unmoved cloud fits the goal cloud about as well as the aligned one) is
   *placed*. A match that turns the object by more than the tolerance is never overruled by that
   fit test: a knife turned end for end fits its goal within the margin. The **anchor** (the graph's plate, else the largest object
   that stays: :func:`sgbot.graph.choose_anchor`) uses the looser ``anchor_tolerance``, so it stays
   unless its goal really differs; if it must move, it moves last.
4. **Decide** (:func:`decide`): candidates in the authors' order, *cutlery first*, then the other
   objects, then the objects that leave the table (obstacles, ``GoalScene.removed``), then the
   anchor. A goal move is allowed when
   * its goal region is free: the nearest distance on the table plane between the goal cloud and
     the observed cloud of every other current object is at least ``sigma`` (the authors: 1e-4 m on
     dense clouds; default 5 mm here, as our clouds are voxelised at 3 mm). Plates and the table are
     skipped, as the authors do (things are placed on and beside plates), once they are placed (a
     plate that has still to move is in the way like any other object). A close object that is
     itself already placed does not block (it will not move away); it still has to pass the next
     test;
   * and the goal pose does not collide (FCL convex hulls: the goal cloud's hull against the hull
     of each other object's observed cloud extended down to the table top) with what is there.
   Obstacles are parked off the table, on a parking shelf beside it (:class:`ParkingArea`).
   The first candidate that passes moves; blocked candidates are skipped (and retried after the
   next move). When nothing can move but some goal is blocked by an object that could itself move
   (a deadlock, e.g. two objects each standing on the other's goal), one blocker is moved to a free
   *temporary spot* on the table (clear of every object and of the pending goals), or parked if the
   table has none. Otherwise the loop stops and reports which objects block which.
   Each other object is seen as its observed cloud plus its goal cloud brought back to where it
   stands (the inverse of its match), because a partial view misses its far side
   (``complete_shapes``).
5. **Execute** the move with an :class:`Executor` (``oracle`` by default) and go back to 1: every
   decision is re-made from the new observation. An executor may refuse a move whose target would
   sink into another object (``MoveOutcome.blocked_by``): the object then waits for those objects to
   move. A move that does not end at the goal is retried up to ``max_attempts`` times; one that
   failed with nothing moved (no grasp or path planned) waits: every other object is tried first,
   until anything has moved (:mod:`~sgbot.execute.outcomes`). A placed object found pushed away
   later is moved again; an object that is not visible after its move is not trusted to be
   anywhere.

Every step is a :class:`StepRecord`: the object, the commanded motion and target pose, the
occupancy and collision verdicts of the chosen and of the skipped objects, a sentence for the
action log, the executor's outcome, timings and optionally an image of the table after the step.

Modules: :mod:`.config` (:class:`ExecutionConfig`, :class:`ParkingArea`), :mod:`.records` (the
result types), :mod:`.world` (the :class:`World` contract, :class:`SimWorld`, :func:`top_camera`),
:mod:`.matching` (step 2 and 3), :mod:`.planar` (planar fits of a standing object), :mod:`.checks` (occupancy, collision, temporary spots, the inputs),
:mod:`.policy` (step 4), :mod:`.sentences` (the action log's wording), :mod:`.loop`
(:func:`rearrange`), :mod:`.executors` (the :class:`Executor` contract, ``oracle``, ``pick_place``
and :data:`EXECUTORS`, the one list of executor names).

This room imports from ``sgbot.base``, ``sgbot.native``, ``sgbot.scene``, ``sgbot.graph``,
``sgbot.sim`` and ``sgbot.observe`` (never from imagination, the pipeline or above). Names load on
first use, so ``import sgbot.execute`` loads neither the compiled extension nor PyBullet.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sgbot.base.lazy import lazy_exports

# public name -> submodule of sgbot.execute that defines it
_EXPORTS = {
    "ExecutionConfig": "config",
    "ParkingArea": "config",
    "Verdict": "records",
    "Decision": "records",
    "StepRecord": "records",
    "ObjectStatus": "records",
    "ExecutionResult": "records",
    "World": "world",
    "SimWorld": "world",
    "top_camera": "world",
    "match_objects": "matching",
    "decide": "policy",
    "rearrange": "loop",
    "Executor": "executors",
    "MoveOutcome": "executors",
    "OracleExecutor": "executors",
    "PickPlaceExecutor": "executors",
    "EXECUTORS": "executors",
    "DEFAULT_EXECUTOR": "executors",
    "make_executor": "executors",
    "as_executor": "executors",
}

__all__ = [
    "ExecutionConfig",
    "ParkingArea",
    "Verdict",
    "Decision",
    "StepRecord",
    "ObjectStatus",
    "ExecutionResult",
    "World",
    "SimWorld",
    "top_camera",
    "match_objects",
    "decide",
    "rearrange",
    "Executor",
    "MoveOutcome",
    "OracleExecutor",
    "PickPlaceExecutor",
    "EXECUTORS",
    "DEFAULT_EXECUTOR",
    "make_executor",
    "as_executor",
]


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:  # static checkers see the real names
    from sgbot.execute.config import ExecutionConfig, ParkingArea
    from sgbot.execute.executors import (
        DEFAULT_EXECUTOR,
        EXECUTORS,
        Executor,
        MoveOutcome,
        OracleExecutor,
        PickPlaceExecutor,
        as_executor,
        make_executor,
    )
    from sgbot.execute.loop import rearrange
    from sgbot.execute.matching import match_objects
    from sgbot.execute.policy import decide
    from sgbot.execute.records import Decision, ExecutionResult, ObjectStatus, StepRecord, Verdict
    from sgbot.execute.world import SimWorld, World, top_camera
