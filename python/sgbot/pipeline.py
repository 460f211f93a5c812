"""The SG-Bot loop in one object: observe -> imagine -> execute, each callable alone.

    from sgbot.pipeline import SGBot, OracleGoalSource
    from sgbot.execute import SimWorld

    world = SimWorld.from_generated(generated)            # a live PyBullet table
    bot = SGBot(goal_source=OracleGoalSource(generated))  # or SGBot() with trained imagination weights
    result = bot.run(world)                               # RunResult: observation, goal, execution
    print(result.execution.action_log())

The goal comes from a *goal source*: any callable ``(observation, graph) -> GoalScene``. By
default it is the learned imagination (``sgbot.imagine.imaginer.Imaginer(weights, seed).imagine``);
:class:`OracleGoalSource` gives the true goal of a generated or dataset scene
(:func:`goalscene_from_state`), which is how execution is tested apart from imagination.

This module imports the stages below it (``sgbot.base``, ``sgbot.native``, ``sgbot.scene``,
``sgbot.observe``, ``sgbot.execute``) and, of the imagination, only the torch-free
``sgbot.imagine.hints``; the imaginer (and torch) loads only when the learned goal source is first
used.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.execute import DEFAULT_EXECUTOR, ExecutionConfig, ExecutionResult, Executor, as_executor, rearrange
from sgbot.imagine.hints import TRAIN_ALL_HINT
from sgbot.native.geometry import farthest_point_sample
from sgbot.observe.observation import Observation, observe
from sgbot.observe.registry import make_segmenter
from sgbot.scene.goal import GoalObject, GoalScene

__all__ = [
    "SGBot",
    "RunResult",
    "OracleGoalSource",
    "goalscene_from_state",
    "ImaginationUnavailable",
]


class ImaginationUnavailable(RuntimeError):
    """The learned imagination cannot run: the module or its trained weights are missing."""


def _canonical_points(obj: Any, count: int, rng: np.random.Generator) -> np.ndarray:
    if hasattr(obj, "sample_surface"):
        return np.asarray(obj.sample_surface(count, rng), dtype=np.float64)
    pts = getattr(obj, "points", None)
    if pts is None:
        raise ValueError(f"models: {type(obj).__name__} has neither sample_surface() nor points")
    pts = np.asarray(pts, dtype=np.float64)
    if count and len(pts) > count:
        pts = pts[farthest_point_sample(pts, count)]
    return pts


def goalscene_from_state(
    source: Any,
    models: Mapping[int, Any] | None = None,
    *,
    points: int = 2048,
    seed: int = 0,
    graph: Any = None,
) -> GoalScene:
    """The true goal scene of a known goal state (source ``"oracle-goal"``).

    Args:
        source: a :class:`~sgbot.data.generate.GeneratedScene` or a dataset ``SceneRecord`` (its
            ``goal`` state, ``objects`` and ``goal_spec`` are used), or a goal state itself
            (``poses``, ``boxes``, ``on_table``) with ``models``.
        models: ``{node: ObjectModel or ObjectRecord}`` when ``source`` is a state.
        points: dense surface points per object (sampled from the model's mesh, or farthest-point
            subsampled from a record's stored canonical cloud).
        seed: seed of the surface sampling.
        graph: the goal graph (default: ``source.goal_spec``, else the state's labelled graph).

    Returns:
        A :class:`GoalScene`: each object on the table in its goal pose (its canonical surface
        points moved by ``T_world_object``, world frame), the objects off the table in ``removed``.
    """
    state = getattr(source, "goal", None)
    if state is not None and hasattr(source, "objects"):
        models = source.objects if models is None else models
        if graph is None:
            graph = getattr(source, "goal_spec", None)
        scene_id = getattr(source, "scene_id", "")
    else:
        state = source
        scene_id = ""
    if models is None:
        raise ValueError("models: needed when source is a state (pass {node: ObjectModel})")
    for attr in ("poses", "boxes"):
        if not hasattr(state, attr):
            raise ValueError(f"source: expected a generated scene, a scene record or a state with '{attr}'")
    if graph is None:
        graph = getattr(state, "graph", None)
    on_table = getattr(state, "on_table", {}) or {}
    rng = np.random.default_rng(seed)
    objects: dict[int, GoalObject] = {}
    removed: list[int] = []
    for node in sorted(state.poses):
        if node not in models:
            raise ValueError(f"models: no model for node {node}")
        m = models[node]
        if not on_table.get(node, True):
            removed.append(int(node))
            continue
        T = np.asarray(state.poses[node], dtype=np.float64)
        Q = _canonical_points(m, points, rng) @ T[:3, :3].T + T[:3, 3]
        objects[int(node)] = GoalObject(int(node), m.cls, np.asarray(state.boxes[node], dtype=np.float64), Q)
    return GoalScene(
        objects,
        tuple(removed),
        graph,
        "oracle-goal",
        {"scene_id": scene_id, "points": int(points), "seed": int(seed)},
    )


class OracleGoalSource:
    """A goal source that returns the true goal of a known scene (:func:`goalscene_from_state`).

    The ``graph`` argument of a call is not used to change the goal (the true goal realises the
    scene's own goal graph); it is checked to name the same objects when given.
    """

    def __init__(
        self, source: Any, models: Mapping[int, Any] | None = None, *, points: int = 2048, seed: int = 0
    ) -> None:
        self.goal = goalscene_from_state(source, models, points=points, seed=seed)

    def __call__(self, observation: Observation, graph: Any = None) -> GoalScene:
        if graph is not None and self.goal.graph is not None:
            ours = {n for n in self.goal.objects}
            theirs = {n for n in getattr(graph, "node_ids", []) if graph.node(n).cls != vocab.SUPPORT_CLASS}
            if theirs and not theirs <= ours | set(self.goal.removed):
                raise ValueError(
                    f"graph: nodes {sorted(theirs - ours)} are not objects of the oracle goal scene "
                    f"(objects {sorted(ours)})"
                )
        return self.goal


@dataclass
class RunResult:
    """The whole loop: what was seen, the goal graph and scene, and how execution went.

    Attributes:
        observation: the first observation. graph: the goal graph used (``None`` when the goal
            source made its own). goal: the goal scene. execution: the execution result.
        seconds: ``observe``, ``imagine``, ``execute`` and ``total`` wall times.
    """

    observation: Observation
    graph: Any
    goal: GoalScene
    execution: ExecutionResult
    seconds: dict[str, float] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        return self.execution.complete


class SGBot:
    """Observe, imagine and rearrange (module docstring).

    Args:
        imaginer: an object with ``imagine(observation, graph) -> GoalScene``; default: the learned
            ``sgbot.imagine.imaginer.Imaginer`` with ``weights`` (loaded on first use).
        segmenter: the segmenter of :meth:`observe` and :meth:`run`: an object with ``segment(frame)``
            or a name of :data:`sgbot.observe.registry.SEGMENTERS` (``ground-truth``, ``geometric``,
            ``learned``); ``None``: the world's (in :meth:`run`).
        executor: an :class:`~sgbot.execute.Executor` or its name (one of
            :data:`sgbot.execute.EXECUTORS`; default ``"oracle"``).
        goal_source: a callable ``(observation, graph) -> GoalScene`` used instead of the
            imaginer (e.g. :class:`OracleGoalSource`).
        weights: the imagination weights folder (``None``: the shipped ones).
        seed: seed of the imagination sampling.
        config: :class:`~sgbot.execute.ExecutionConfig` of the loop (``None``: its defaults).
        observe_options: keyword arguments of :func:`sgbot.observe.observe`.
        table: the table top (default: the world's, or the default table).
    """

    def __init__(
        self,
        imaginer: Any = None,
        *,
        segmenter: Any = None,
        executor: str | Executor = DEFAULT_EXECUTOR,
        goal_source: Callable[[Observation, Any], GoalScene] | None = None,
        weights: Any = None,
        seed: int = 0,
        config: ExecutionConfig | None = None,
        observe_options: Mapping[str, Any] | None = None,
        table: Any = None,
    ) -> None:
        if imaginer is not None and not hasattr(imaginer, "imagine"):
            raise ValueError(
                f"imaginer: expected an object with imagine(observation, graph), "
                f"got {type(imaginer).__name__}"
            )
        if goal_source is not None and not callable(goal_source):
            raise ValueError(
                f"goal_source: expected a callable (observation, graph) -> GoalScene, got {goal_source!r}"
            )
        self.imaginer = imaginer
        self.segmenter = segmenter
        self.executor = as_executor(executor)
        self.goal_source = goal_source
        self.weights = weights
        self.seed = int(seed)
        self.config = config if config is not None else ExecutionConfig()
        self.observe_options = dict(observe_options or {})
        self.table = table

    def __repr__(self) -> str:
        src = type(self.goal_source).__name__ if self.goal_source is not None else "imagination"
        return (
            f"SGBot(goal={src}, executor={getattr(self.executor, 'name', self.executor)!r}, seed={self.seed})"
        )

    # -- stages
    def observe(self, frames: Any, *, segmenter: Any = None) -> Observation:
        """Frames (one or the views of a state) -> :class:`~sgbot.observe.Observation`."""
        seg = segmenter if segmenter is not None else self.segmenter
        if seg is None:
            raise ValueError(
                "segmenter: SGBot needs a segmenter to observe frames (e.g. 'learned', or "
                "GroundTruthSegmenter({node: class})), or call run(world) with a SimWorld"
            )
        if isinstance(seg, str):
            seg = self.named_segmenter(seg)
        return observe(frames, seg, table=self.table, **self.observe_options)

    def named_segmenter(self, name: str, classes: Mapping[int, str] | None = None) -> Any:
        """A segmenter of the registry, made once per name (the learned model loads once)."""
        cache = self.__dict__.setdefault("_segmenters", {})
        if name == "ground-truth" or name not in cache:
            made = make_segmenter(name, classes=classes)
            if name == "ground-truth":
                return made
            cache[name] = made
        return cache[name]

    def load_imaginer(self) -> Any:
        """The imaginer (loaded on first use); :class:`ImaginationUnavailable` when the
        imagination module or its weights are missing, naming the file and the command that
        trains them."""
        if self.imaginer is not None:
            return self.imaginer
        try:
            from sgbot.imagine.imaginer import Imaginer  # deferred: the imagination loads torch
        except ImportError as exc:
            raise ImaginationUnavailable(
                f"the learned imagination (sgbot.imagine.imaginer) is not available ({exc}); use an oracle goal source "
                f"(SGBot(goal_source=OracleGoalSource(scene)), `sgbot demo --goal-source oracle`)"
            ) from None
        try:
            from sgbot.imagine.checkpoints import CheckpointError  # deferred: loads torch
        except ImportError:  # pragma: no cover - unreachable: the Imaginer imported above imports it
            CheckpointError = ValueError  # type: ignore[misc,assignment]
        try:
            self.imaginer = Imaginer(weights=self.weights, seed=self.seed)
        except (FileNotFoundError, CheckpointError) as exc:
            missing = getattr(exc, "filename", None)
            what = (
                f"imagination weights not found ({missing})"
                if isinstance(exc, FileNotFoundError)
                else "imagination weights cannot be used"
            )
            raise ImaginationUnavailable(
                f"{what}: {exc}. Train them with `{TRAIN_ALL_HINT}`, pass weights=PATH, or use an oracle goal "
                f"source (SGBot(goal_source=OracleGoalSource(scene)), `sgbot demo --goal-source oracle`)"
            ) from None
        return self.imaginer

    def imagine(self, observation: Observation, graph: Any = None) -> GoalScene:
        """The goal scene for an observation (``graph`` ``None``: the commonsense graph of the
        observed classes, made by the goal source)."""
        if not isinstance(observation, Observation):
            raise ValueError(f"observation: expected an Observation, got {type(observation).__name__}")
        if self.goal_source is not None:
            goal = self.goal_source(observation, graph)
        else:
            goal = self.load_imaginer().imagine(observation, graph)
        if not isinstance(goal, GoalScene):
            raise ValueError(f"goal source: expected a GoalScene, got {type(goal).__name__}")
        return goal

    def execute(
        self, world: Any, goal: GoalScene, *, observation: Observation | None = None, image_camera: Any = None
    ) -> ExecutionResult:
        """Rearrange ``world`` towards ``goal`` (:func:`sgbot.execute.rearrange`)."""
        return rearrange(
            world,
            goal,
            executor=self.executor,
            config=self.config,
            observation=observation,
            image_camera=image_camera,
        )

    def run(self, world: Any, graph: Any = None, *, image_camera: Any = None) -> RunResult:
        """The whole loop on a :class:`~sgbot.execute.SimWorld`: observe, imagine, execute."""
        t0 = time.perf_counter()
        if self.segmenter is not None:
            seg = self.segmenter
            if isinstance(seg, str):
                seg = self.named_segmenter(seg, world.classes() if hasattr(world, "classes") else None)
            world.use_segmenter(seg)
        observation = world.observe()
        t1 = time.perf_counter()
        goal = self.imagine(observation, graph)
        t2 = time.perf_counter()
        result = self.execute(world, goal, observation=observation, image_camera=image_camera)
        t3 = time.perf_counter()
        return RunResult(
            observation,
            goal.graph if graph is None else graph,
            goal,
            result,
            {"observe": t1 - t0, "imagine": t2 - t1, "execute": t3 - t2, "total": t3 - t0},
        )
