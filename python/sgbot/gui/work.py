"""The long work behind the page's buttons: imagining the goal scene and rearranging the table.

Both run in the server's worker thread (:mod:`sgbot.gui.jobs`) and tell it how far they are through
``report(message)``.  :class:`Workbench` owns the pipeline (:class:`sgbot.pipeline.SGBot`: the
imagination weights load on the first "Imagine") and keeps what the page reads afterwards:

* :meth:`Workbench.imagine`: the goal graph -> :class:`Imagined`: the goal scene, which edges the
  imagined boxes satisfy (the relation tests of :func:`sgbot.graph.satisfied`, round objects judged at
  yaw 0 as in the evaluation), and the graph version it was made for.
* :meth:`Workbench.rearrange`: a dataset scene only.  A fresh simulated world of the scene's initial
  state, the goal imagined for the current graph (the last one when it is still current), the closed
  loop (:func:`sgbot.execute.rearrange`) with a top-down image after every move, the final table and
  which goal-graph edges hold on it.  Each move is reported as it starts (the executor is wrapped).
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
from sgbot.gui.errors import NotImplementedYet
from sgbot.gui.scene import TableScene
from sgbot.pipeline import SGBot
from sgbot.scene.goal import GoalScene

__all__ = ["Workbench", "Imagined", "Rearranged", "edge_checks", "MOVE_PLAN_ISSUE"]

#: The issue that builds the move plan of a table seen from files (``sgbot plan``).
MOVE_PLAN_ISSUE = 17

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
    """

    def __init__(
        self,
        scene: TableScene,
        *,
        weights: str | None = None,
        seed: int = 0,
        executor: str = DEFAULT_EXECUTOR,
        imaginer: Any = None,
    ) -> None:
        self.scene = scene
        self.seed = int(seed)
        config = dataclasses.replace(ExecutionConfig(), record_images=True)
        self.bot = SGBot(imaginer, executor=as_executor(executor), weights=weights, seed=seed, config=config)
        self.imagined: Imagined | None = None
        self.rearranged: Rearranged | None = None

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

    def rearrange(self, graph: SceneGraph, version: int, report: Report) -> Rearranged:
        """Rearrange the simulated table towards ``graph`` (module docstring); a table from files
        answers :class:`~sgbot.gui.errors.NotImplementedYet` (its move plan is issue 17)."""
        if not self.scene.simulated:
            raise NotImplementedYet(
                f"Rearrange of a table seen from files produces the move plan (`sgbot plan`, issue "
                f"{MOVE_PLAN_ISSUE}), which is not built yet; Imagine works, and the goal graph can be saved",
                issue=MOVE_PLAN_ISSUE,
            )
        t0 = time.perf_counter()
        imagined = self.imagined
        if imagined is None or imagined.version != version:
            imagined = self.imagine(graph, version, report)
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
