"""The "Rearrange" of a table seen from files: its move plan (``sgbot plan``), made in the worker thread.

A table from files has no simulator behind it, so the page's Rearrange plans the moves a real arm
would make instead (:func:`sgbot.execute.plan.plan_moves`: the closed loop dry-run on the observed
clouds, one grasp per move) and shows them:

* :func:`plan_table`: the plan of the imagined goal, a progress line per grasp planned (the grasp
  planner is wrapped) and per planned move, ``plan.json`` (:meth:`~sgbot.execute.plan.MovePlan.to_json`)
  and ``plan.png`` (:func:`~sgbot.execute.plan_figure.draw_plan`) written into the working folder,
  and which goal-graph edges would hold once every planned move is made (:func:`planned_boxes`).
* :meth:`Planned.view`: the JSON the page draws: the moves as rows (order, class, node, grasp kind,
  width and the gripper's path in centimetres, table frame), what could not be planned and why, the
  action log, and the addresses of the picture and of the plan's download.

Poses and positions are in the plan's **table frame** (origin at the table top's centre, z up,
metres in ``plan.json``, centimetres in the rows).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base.files import atomic_write_text
from sgbot.execute import grasp as grasp_planning
from sgbot.execute.plan import MovePlan, plan_moves, table_from_world
from sgbot.execute.plan_figure import draw_plan
from sgbot.graph import SceneGraph
from sgbot.gui.paths import PLAN_JSON, PLAN_PNG, working_file
from sgbot.observe.boxes import box_from_points
from sgbot.observe.observation import Observation
from sgbot.scene.goal import GoalScene

__all__ = ["Planned", "plan_table", "planned_boxes", "move_rows", "ReportingPlanner"]

Report = Callable[[str], None]
#: ``edge_checks(graph, boxes, table)`` of :mod:`sgbot.gui.work` (passed in: work imports this module).
EdgeChecks = Callable[[SceneGraph, dict[int, Any], Any], list[dict[str, Any]]]


class ReportingPlanner:
    """A grasp planner (``plan_grasps``-like) that says which object it plans for, then plans.

    ``inner``: the planner (``None``: :func:`sgbot.execute.grasp.plan_grasps`, looked up on first
    use: it loads the compiled core)."""

    def __init__(self, inner: Callable[..., Sequence[Any]] | None, report: Report) -> None:
        self.inner, self.report, self.calls = inner, report, 0

    def __call__(self, points: np.ndarray, cls: str, table: Any, **kwargs: Any) -> Sequence[Any]:
        self.calls += 1
        self.report(f"move {self.calls}: planning a grasp for the {cls} ({len(points)} points)")
        planner = self.inner if self.inner is not None else grasp_planning.plan_grasps
        grasps = list(planner(points, cls, table, **kwargs))
        if not grasps:
            self.report(f"move {self.calls}: no grasp fits the {cls}")
        return grasps


def move_rows(plan: MovePlan) -> list[dict[str, Any]]:
    """The plan's moves as the page lists them: ``{order (1-based), node, cls, kind, grasp_kind,
    width_cm, from_cm, to_cm, score, sentence}``; ``from_cm`` / ``to_cm``: the grasp and place
    positions of the gripper, ``[x, y, z]`` centimetres, table frame."""

    def cm(pose: np.ndarray) -> list[float]:
        return [round(100.0 * float(v), 1) for v in pose[:3, 3]]

    return [
        {
            "order": i,
            "node": int(m.node),
            "cls": m.cls,
            "kind": m.kind,
            "grasp_kind": m.grasp_kind,
            "width_cm": round(100.0 * float(m.width), 1),
            "from_cm": cm(m.grasp),
            "to_cm": cm(m.place),
            "score": round(float(m.score), 3),
            "sentence": m.sentence,
        }
        for i, m in enumerate(plan.moves, start=1)
    ]


def planned_boxes(plan: MovePlan, observation: Observation) -> dict[int, np.ndarray]:
    """``{node: box}`` (world frame) of every observed object once the plan's moves are made: each
    move carries its object's cloud rigidly by ``place @ inv(grasp)`` (the fingers hold it), the
    moves composed in order; unplanned objects stay where they are."""
    to_table = table_from_world(observation.table)
    to_world = np.linalg.inv(to_table)
    motion = {n: np.eye(4) for n in observation.objects}
    for m in plan.moves:
        motion[m.node] = to_world @ m.place @ np.linalg.inv(m.grasp) @ to_table @ motion[m.node]
    boxes = {}
    for n, o in observation.objects.items():
        T = motion[n]
        boxes[n] = box_from_points(o.points @ T[:3, :3].T + T[:3, 3], observation.table)
    return boxes


@dataclass
class Planned:
    """A finished move plan: the ``plan``, the ``goal`` it plans for, the goal ``graph`` and its
    editor ``version``, the objects' ``boxes`` once it has run (:func:`planned_boxes`), per-edge
    ``checks`` on them, the written ``files`` (``{"plan.json": path, "plan.png": path}``; empty when no
    folder was given) and ``seconds``."""

    plan: MovePlan
    goal: GoalScene
    graph: SceneGraph
    version: int
    boxes: dict[int, np.ndarray]
    checks: list[dict[str, Any]]
    files: dict[str, Path] = field(default_factory=dict)
    seconds: float = 0.0

    def view(self, run: int, current_version: int) -> dict[str, Any]:
        """The page's JSON of this plan (module docstring); ``run``: the job's run count (it keeps
        the browser from showing an older picture), ``current_version``: the editor's version."""
        p = self.plan
        links = {
            name: f"/api/rearrange/{name}?run={run}" if name in self.files else None
            for name in (PLAN_PNG, PLAN_JSON)
        }
        return {
            "kind": "plan",
            "version": self.version,
            "stale": self.version != current_version,
            "complete": p.complete,
            "reason": p.reason,
            "moves": len(p.moves),
            "plan": move_rows(p),
            "unplanned": [
                {"node": int(u["node"]), "cls": str(u["cls"]), "reason": str(u["reason"])}
                for u in p.unplanned
            ],
            "log": list(p.log),
            "checks": self.checks,
            "image": links[PLAN_PNG],
            "download": links[PLAN_JSON],
            "frame": "table",
            "seconds": round(self.seconds, 3),
        }


def plan_table(
    observation: Observation,
    goal: GoalScene,
    graph: SceneGraph,
    version: int,
    report: Report,
    *,
    edge_checks: EdgeChecks,
    grasp_planner: Callable[..., Sequence[Any]] | None = None,
    folder: Path | None = None,
    title: str = "",
    seed: int = 0,
) -> Planned:
    """Plan the moves from ``observation`` to ``goal`` (module docstring), reporting as it goes.

    Args:
        observation: the table as seen (world frame).
        goal: the imagined goal scene of ``graph`` (the editor's ``version``).
        report: progress messages.
        edge_checks: judges the goal graph's edges on boxes (:func:`sgbot.gui.work.edge_checks`).
        grasp_planner: ``plan_grasps``-like (``None``: :func:`sgbot.execute.grasp.plan_grasps`).
        folder: the working folder: ``plan.json`` and ``plan.png`` are written there (``None``: not
            written).
        title: the picture's title.
        seed: the grasp sampling's seed.
    """
    t0 = time.perf_counter()
    if not observation.objects:
        raise ValueError("rearrange: no objects were found on the table: nothing to plan")
    planner = ReportingPlanner(grasp_planner, report)
    report("planning the moves on the observed clouds")
    plan = plan_moves(observation, goal, grasp_planner=planner, seed=seed)
    for row in move_rows(plan):
        x0, y0, _ = row["from_cm"]
        x1, y1, _ = row["to_cm"]
        report(
            f"planned {row['order']}: {row['cls']} ({row['node']}), {row['grasp_kind'] or 'a'} grasp "
            f"{row['width_cm']} cm wide, ({x0}, {y0}) -> ({x1}, {y1}) cm"
        )
    for u in plan.unplanned:
        report(f"not planned: {u['cls']} ({u['node']}): {u['reason']}")
    boxes = planned_boxes(plan, observation)
    checks = edge_checks(graph, {n: b for n, b in boxes.items() if n in graph}, observation.table)
    files: dict[str, Path] = {}
    if folder is not None:
        json_path = working_file(folder, PLAN_JSON, ".json")
        atomic_write_text(json_path, json.dumps(plan.to_json(), indent=1) + "\n", make_parents=False)
        report(f"drawing {PLAN_PNG}")
        png_path = working_file(folder, PLAN_PNG, ".png")
        draw_plan(plan, observation, goal, png_path, title=title or f"{len(plan.moves)} moves")
        files = {PLAN_JSON: json_path, PLAN_PNG: png_path}
    return Planned(plan, goal, graph, version, boxes, checks, files, time.perf_counter() - t0)
