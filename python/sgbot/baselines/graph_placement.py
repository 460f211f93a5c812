"""``graph-placement``: the goal from the layout solver alone, no generative model.

    from sgbot.baselines import GraphPlacement
    goal = GraphPlacement(seed=0)(observation)          # or (observation, graph)
    bot = SGBot(goal_source=GraphPlacement(seed=0))

For an observation (and optionally a goal graph):

1. the goal graph is the given one, or the commonsense graph of the observed classes with its
   table edges matched to the observed shapes (:func:`~sgbot.baselines.common.observation_goal_graph`);
   observed objects not in it (obstacles) go to :attr:`GoalScene.removed`;
2. object sizes are the observed boxes' ``(l, w, h)`` (:func:`sgbot.observe.box_from_points`:
   a partial view, so often smaller than the object);
3. the anchor (the plate, else the largest observed footprint; :func:`sgbot.graph.choose_anchor`)
   keeps its observed pose, as in the dataset's goals and the authors' plate anchoring (moved
   inwards only when it stands nearer the table edge than ``table.margin``, which the solver
   requires; ``meta["anchor_shift"]`` says how far, metres);
4. :func:`sgbot.graph.solve_layout` places the others (seeded), with the dataset's goal headings
   (cutlery along +y, everything else along +x; the anchor keeps its observed yaw);
5. the **goal cloud of each object is its observed partial cloud moved rigidly** from its observed
   box to its goal box (:func:`~sgbot.baselines.common.move_cloud`): the turn is the smallest one
   that brings the observed box's long side onto the goal heading (observed boxes are defined
   modulo pi, so which end of a fork points where is not known; about half of the cutlery ends
   up turned 180 degrees from the true goal).

Matching the observed cloud to such a goal cloud is near-trivial (the same points, moved): this
is the baseline's point, geometry without imagination.  What it lacks is the unseen part of each
object (sizes from partial views, so the layout is packed for smaller objects) and the object's
canonical orientation.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.checks import as_int
from sgbot.base.transforms import wrap_angle
from sgbot.baselines.common import (
    clamp_to_table,
    goal_inputs,
    move_cloud,
    nothing_stays,
    observation_goal_graph,
    observed_anchor,
)
from sgbot.graph import solve_layout
from sgbot.scene.goal import GoalObject, GoalScene

__all__ = ["GraphPlacement", "GOAL_YAW"]

#: Goal heading of an object's long side per class (radians about +z; the dataset generator's
#: goal yaw: cutlery points away from the viewer).  Classes not listed: 0.
GOAL_YAW: Mapping[str, float] = {
    "fork": math.pi / 2,
    "knife": math.pi / 2,
    "tablespoon": math.pi / 2,
    "teaspoon": math.pi / 2,
}


class GraphPlacement:
    """The ``graph-placement`` goal source (module docstring): ``(observation, graph=None) -> GoalScene``.

    Args:
        seed: seed of the layout solver (the same seed, observation and graph give the same goal).
        rules: commonsense rules for ``graph=None`` (a table, a JSON path, or ``None``: shipped).
        goal_yaw: goal heading of the long side per class (default :data:`GOAL_YAW`).
        restarts, max_iter: layout solver effort (:func:`sgbot.graph.solve_layout`).
        solver_options: further keyword arguments of :func:`sgbot.graph.solve_layout`
            (``gap``, ``margin``, ``yaw_jitter`` ...).
    """

    name = "graph-placement"

    def __init__(
        self,
        *,
        seed: int = 0,
        rules: Any = None,
        goal_yaw: Mapping[str, float] | None = None,
        restarts: int = 6,
        max_iter: int = 200,
        solver_options: Mapping[str, Any] | None = None,
    ) -> None:
        self.seed = as_int(seed, "seed")
        self.rules = rules
        self.goal_yaw = dict(GOAL_YAW if goal_yaw is None else goal_yaw)
        for c, v in self.goal_yaw.items():
            if not math.isfinite(float(v)):
                raise ValueError(f"goal_yaw[{c!r}]: expected a finite angle in radians, got {v!r}")
        self.restarts = restarts
        self.max_iter = max_iter
        self.solver_options = dict(solver_options or {})

    def __repr__(self) -> str:
        return f"GraphPlacement(seed={self.seed})"

    def goal_graph(self, observation: Any) -> Any:
        """The commonsense goal graph of the observation (see the module docstring)."""
        return observation_goal_graph(observation, rules=self.rules)

    def __call__(self, observation: Any, graph: Any = None, *, seed: int | None = None) -> GoalScene:
        """The goal scene of an observation.

        Args:
            observation: an :class:`~sgbot.observe.Observation` (``objects`` with ``cls``,
                ``points`` (N, 3) world metres, ``box`` (7,); ``table``).
            graph: the goal :class:`~sgbot.graph.SceneGraph` (node ids = observed ids, plus
                ``support_table`` nodes); ``None``: the commonsense graph.
            seed: overrides the source's seed for this call.

        Returns:
            A :class:`GoalScene` (source ``"graph-placement"``); ``meta`` holds the seed, the
            anchor, the solver's unsatisfied edges and overlaps, and the time (ms).

        Raises:
            ValueError: a graph object that was not observed, or a class that differs.
        """
        t0 = time.perf_counter()
        seed = self.seed if seed is None else int(seed)
        objs, g, kept, removed = goal_inputs(observation, graph, self)
        if not kept:
            return nothing_stays(removed, g, self.name, seed)
        table = observation.table
        boxes = {n: np.asarray(objs[n].box, dtype=np.float64).reshape(7) for n in kept}
        sizes = {n: b[:3] for n, b in boxes.items()}
        anchor = observed_anchor(g, objs)
        yaw = {n: float(self.goal_yaw.get(vocab.normalise_class(objs[n].cls), 0.0)) for n in kept}
        anchor_pose = None
        anchor_shift = 0.0
        if anchor is not None:
            ab = boxes[anchor]
            ax, ay = clamp_to_table(ab, table)  # the solver keeps every footprint table.margin inside
            anchor_shift = float(math.hypot(ax - ab[3], ay - ab[4]))
            anchor_pose = (ax, ay, float(ab[6]))
            yaw[anchor] = float(ab[6])
        layout = solve_layout(
            g,
            sizes,
            table,
            np.random.default_rng(seed),
            anchor=anchor,
            anchor_pose=anchor_pose,
            yaw=yaw,
            restarts=self.restarts,
            max_iter=self.max_iter,
            **self.solver_options,
        )
        objects: dict[int, GoalObject] = {}
        for n in kept:
            ob, gb = boxes[n], np.array(layout.boxes[n], dtype=np.float64)
            # the observed box is defined modulo pi: take the smaller of the two turns
            delta = wrap_angle(float(gb[6]) - float(ob[6]))
            if delta >= math.pi / 2:
                delta -= math.pi
            elif delta < -math.pi / 2:
                delta += math.pi
            if n == anchor:
                delta = 0.0
                gb[3:5] = anchor_pose[:2] if anchor_pose is not None else ob[3:5]
            pts, _ = move_cloud(objs[n].points, ob[3:6], gb[3:6], delta)
            box = np.array([ob[0], ob[1], ob[2], gb[3], gb[4], gb[5], wrap_angle(float(ob[6]) + delta)])
            objects[n] = GoalObject(n, vocab.normalise_class(objs[n].cls), box, pts)
        meta = {
            "seed": seed,
            "anchor": anchor,
            "anchor_shift": round(anchor_shift, 5),
            "graph_source": "commonsense" if graph is None else "given",
            "goal_points": "observed partial cloud moved rigidly to the goal box",
            "unsatisfied": [f"{u.edge}: {u.reason}" for u in layout.unsatisfied],
            "overlaps": [list(p) for p in layout.overlaps],
            "solver_attempts": layout.attempts,
            "ms": {"total": round((time.perf_counter() - t0) * 1e3, 2)},
        }
        return GoalScene(objects, removed, g, self.name, meta)
