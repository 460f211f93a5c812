"""The long work behind the page's buttons: imagining the goal scene and rearranging the table.

Both run in the server's worker thread (:mod:`sgbot.gui.jobs`) and tell it how far they are through
``report(message)``.  :class:`Workbench` owns the pipeline (:class:`sgbot.pipeline.SGBot`: the
imagination weights load on the first "Imagine") and keeps what the page reads afterwards:

* :meth:`Workbench.imagine`: the goal graph -> :class:`Imagined`: the goal scene, which edges the
  imagined boxes satisfy (the relation tests of :func:`sgbot.graph.satisfied`, round objects judged at
  yaw 0 as in the evaluation), and the graph version it was made for.
* :meth:`Workbench.rearrange`: the goal imagined for the current graph (the last one when it is
  still current), then for a dataset scene a fresh simulated world of its initial state, the closed
  loop (:func:`sgbot.execute.rearrange`) with a top-down image after every move, the final table and
  which goal-graph edges hold on it (each move is reported as it starts: the executor is wrapped);
  for a table seen from files the move plan instead (:func:`sgbot.gui.planning.plan_table`:
  ``sgbot plan``'s plan, ``plan.json`` and ``plan.png`` in the working folder).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgbot.evaluation import record_observation
from sgbot.evaluation.constraints import unturned_round_boxes
from sgbot.execute import DEFAULT_EXECUTOR, ExecutionConfig, ExecutionResult, as_executor, rearrange
from sgbot.graph import SceneGraph, satisfied
from sgbot.gui.commands import edge_key
from sgbot.gui.planning import Planned, plan_table
from sgbot.gui.scene import TableScene
from sgbot.pipeline import SGBot
from sgbot.scene.goal import GoalScene

__all__ = ["Workbench", "Imagined", "Rearranged", "edge_checks"]

Report = Callable[[str], None]


def edge_checks(graph: SceneGraph, boxes: dict[int, Any], table: Any) -> list[dict[str, Any]]:
    """``[{key, text, relation, holds}]``: each goal-graph edge judged on ``boxes`` (``{node: box}``;
    an edge whose node has no box does not hold)."""
    classes = graph.classes
    have = {n for n in boxes} | {n for n, c in classes.items() if c == "support_table"}
    judged = SceneGraph(
        [(n, c) for n, c in classes.items() if n in have],
        [e for e in graph.edges if e.subject in have and e.object in have],
    )
    report = satisfied(judged, unturned_round_boxes(classes, boxes), table=table)
    holds = {c.edge: c.holds for c in report.checks}
    return [
        {"key": edge_key(e), "text": graph.describe_edge(e), "relation": e.name, "holds": holds.get(e, False)}
        for e in graph.edges
    ]


@dataclass
class Imagined:
    """An imagined goal: ``goal`` (:class:`~sgbot.scene.goal.GoalScene`), the goal ``graph`` and its
    editor ``version``, per-edge ``checks`` (:func:`edge_checks`) and ``seconds``."""

    goal: GoalScene
    graph: SceneGraph
    version: int
    checks: list[dict[str, Any]]
    seconds: float


@dataclass
class Rearranged:
    """A finished rearrangement: the ``execution`` result, top-down ``before`` / ``after`` images and
    the viewer's ``view`` of the final table ((H, W, 3) uint8), the final ``boxes`` from the simulator,
    per-edge ``checks`` on them, the goal graph ``version`` and ``seconds``."""

    execution: ExecutionResult
    before: np.ndarray
    after: np.ndarray
    view: np.ndarray
    boxes: dict[int, np.ndarray]
    checks: list[dict[str, Any]]
    version: int
    seconds: float


class _ReportingExecutor:
    """An executor that says which object it moves before the real one moves it."""

    def __init__(self, inner: Any, report: Report, classes: dict[int, str]) -> None:
        self.inner, self.report, self.classes, self.moves = inner, report, classes, 0
        self.name = inner.name

    def move(self, world: Any, node: int, T_delta: np.ndarray, **kwargs: Any) -> Any:
        """Report, then :meth:`Executor.move` of the wrapped executor."""
        self.moves += 1
        kind = kwargs.get("kind", "move")
        what = {"move": "placing", "park": "parking", "temporary": "moving aside"}.get(kind, kind)
        self.report(f"move {self.moves}: {what} the {self.classes.get(node, 'object')} ({node})")
        return self.inner.move(world, node, T_delta, **kwargs)


class Workbench:
    """The pipeline of one table (module docstring).

    Args:
        scene: the observed table.
        weights: imagination weights folder (``None``: the shipped ones).
        seed: seed of the imagination and of the simulator's sensor noise.
        executor: executor name (:data:`sgbot.execute.EXECUTORS`) for dataset scenes.
        imaginer: an object with ``imagine(observation, graph)`` used instead of the learned one.
        grasp_planner: the move plan's grasp planner for a table from files, ``plan_grasps``-like
            (``(points, cls, table, *, obstacles, seed, num_threads) -> [Grasp]``, best first;
            ``None``: :func:`sgbot.execute.grasp.plan_grasps`).
    """

    def __init__(
        self,
        scene: TableScene,
        *,
        weights: str | None = None,
        seed: int = 0,
        executor: str = DEFAULT_EXECUTOR,
        imaginer: Any = None,
        grasp_planner: Any = None,
    ) -> None:
        self.scene = scene
        self.grasp_planner = grasp_planner
        self.seed = int(seed)
        config = dataclasses.replace(ExecutionConfig(), record_images=True)
        self.bot = SGBot(imaginer, executor=as_executor(executor), weights=weights, seed=seed, config=config)
        self.imagined: Imagined | None = None
        self.rearranged: Rearranged | None = None
        self.planned: Planned | None = None

    def imagine(self, graph: SceneGraph, version: int, report: Report) -> Imagined:
        """Imagine the goal scene of ``graph`` (the editor's ``version``) on the observed table."""
        t0 = time.perf_counter()
        if self.bot.imaginer is None:
            report("loading the imagination weights")
            self.bot.load_imaginer()
        report("imagining the goal scene")
        goal = self.bot.imagine(self.scene.observation, graph)
        boxes = {n: o.box for n, o in goal.objects.items()}
        checks = edge_checks(graph, boxes, self.scene.observation.table)
        done = Imagined(goal, graph, version, checks, time.perf_counter() - t0)
        self.imagined = done
        held = sum(c["holds"] is True for c in checks)
        report(f"imagined {len(goal.objects)} objects; {held} of {len(checks)} edges hold")
        return done

    def _imagined(self, graph: SceneGraph, version: int, report: Report) -> Imagined:
        """The last imagined goal when it was made for ``version``, else a new one."""
        imagined = self.imagined
        if imagined is None or imagined.version != version:
            imagined = self.imagine(graph, version, report)
        return imagined

    def rearrange(
        self, graph: SceneGraph, version: int, report: Report, *, folder: Any = None
    ) -> Rearranged | Planned:
        """Rearrange the table towards ``graph`` (module docstring): in the simulator for a dataset
        scene, as a move plan for a table from files (``plan.json`` and ``plan.png`` written into
        ``folder``, the working folder, when given)."""
        if not self.scene.simulated:
            return self.plan(graph, version, report, folder=folder)
        t0 = time.perf_counter()
        imagined = self._imagined(graph, version, report)
        report("building the simulated table")
        with self.scene.world(self.seed) as world:
            observation = record_observation(self.scene.record, world)  # as `sgbot rearrange` sees it
            before = world.image()
            executor = _ReportingExecutor(self.bot.executor, report, self.scene.classes)
            report("rearranging")
            execution = rearrange(
                world, imagined.goal, executor=executor, config=self.bot.config, observation=observation
            )
            after = world.image()
            view = world.scene.render(world.cameras[0]).rgb
            boxes = {n: world.scene.box(n) for n in self.scene.record.objects}
        checks = edge_checks(
            graph, {n: b for n, b in boxes.items() if n in graph}, self.scene.observation.table
        )
        done = Rearranged(execution, before, after, view, boxes, checks, version, time.perf_counter() - t0)
        self.rearranged = done
        report(
            f"{execution.moves} moves; {len(execution.placed)} placed, {len(execution.parked)} parked, "
            f"{len(execution.failed)} failed"
        )
        return done

    def plan(self, graph: SceneGraph, version: int, report: Report, *, folder: Any = None) -> Planned:
        """The move plan of the observed table towards ``graph`` (:func:`~sgbot.gui.planning.plan_table`)."""
        t0 = time.perf_counter()
        imagined = self._imagined(graph, version, report)
        done = plan_table(
            self.scene.observation,
            imagined.goal,
            graph,
            version,
            report,
            edge_checks=edge_checks,
            grasp_planner=self.grasp_planner,
            folder=folder,
            title=f"{self.scene.name}: move plan",
            seed=self.seed,
        )
        done.seconds = time.perf_counter() - t0
        self.planned = done
        p = done.plan
        report(f"{len(p.moves)} moves planned, {len(p.unplanned)} objects not planned: {p.reason}")
        return done
