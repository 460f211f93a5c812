"""One method on one dataset scene, end to end, measured against the scene's true goal.

:func:`evaluate_record` runs a method (:mod:`sgbot.evaluation.methods`) on one scene record:

1. **World**: the scene's initial state rebuilt in PyBullet from its record
   (:func:`sgbot.evaluation.replay.record_world`: the library instances, set exactly at the
   recorded poses, checked against the recorded boxes; the manifest's table; the record's cameras
   with the dataset's sensor settings).
2. **First observation**: the dataset's *stored* frames of the initial state
   (:func:`~sgbot.evaluation.replay.record_observation`; ``first_observation="render"`` renders the
   rebuilt world instead).  Every later observation of the execution loop renders the world.
3. **Goal graph**: the scene's ``goal_spec`` (the graph the recorded goal realises: the
   commonsense graph or a user-style variant), the same for every method, restricted to the
   objects the first observation sees (:func:`evaluation_graph`; an object hidden in both views
   cannot be given a goal; such objects are listed in ``extra.unobserved`` and are still scored,
   where they stand).
4. **Goal scene**: the method's goal function (:func:`~sgbot.evaluation.methods.goal_source`),
   seeded by the scene's seed.
5. **Execution**: the same loop for all (:class:`sgbot.pipeline.SGBot` ``.execute``, i.e.
   :func:`sgbot.execute.loop.rearrange`) with the same executor (``oracle`` by default, the paper's;
   or ``pick_place``) and :class:`~sgbot.execute.config.ExecutionConfig` (``max_moves``; observed
   objects without a goal are ignored).
6. **Metrics**: :func:`sgbot.evaluation.scoring.scene_result_from_run` (definitions in
   :mod:`sgbot.evaluation.metrics`), plus in ``extra``: the goal scene's boxes (where the method
   wanted each object: to tell imagination errors from matching and execution errors), the action
   log, each object's state at the end (``placed``, ``parked``, ``failed`` ...), the world check,
   the settings.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.evaluation.context import EvaluationContext, worker_context
from sgbot.evaluation.images import scene_images
from sgbot.evaluation.methods import EvaluationSettings, GoalFn, goal_source, segmenter_of
from sgbot.evaluation.records import SceneResult
from sgbot.evaluation.replay import record_observation, record_world
from sgbot.evaluation.scoring import scene_result_from_run
from sgbot.execute.config import ExecutionConfig
from sgbot.execute.executors import Executor, make_executor
from sgbot.pipeline import RunResult, SGBot

__all__ = ["evaluation_graph", "evaluate_record", "evaluate_dataset_scene"]


def evaluation_graph(record: Any, observation: Any) -> tuple[Any, list[int]]:
    """``(goal graph, unobserved nodes)``: the record's ``goal_spec`` without the objects the
    observation does not see (and their edges); the table node(s) stay. An object the segmenter
    gave another class (a learned or geometric one) keeps its node and edges with the observed class:
    the goal is imagined for what the robot believes it sees."""
    g = record.goal_spec
    seen = set(observation.objects)
    missing = sorted(n for n, c in g.classes.items() if c != vocab.SUPPORT_CLASS and n not in seen)
    if missing:
        g = g.subgraph([n for n in g.node_ids if n not in set(missing)])
    wrong = {
        n: observation.objects[n].cls
        for n, c in g.classes.items()
        if c != vocab.SUPPORT_CLASS and vocab.normalise_class(observation.objects[n].cls) != c
    }
    if wrong:
        g = g.copy()
        for n, cls in wrong.items():
            g.set_class(n, cls)
    return g, missing


def _jsonable(value: Any) -> Any:
    """JSON-safe values (numpy made plain), or a string for anything else."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


def _executor(settings: EvaluationSettings) -> Executor:
    kwargs = {} if settings.lift is None else {"lift": float(settings.lift)}
    return make_executor(settings.executor, **kwargs)


def _run(
    record: Any, settings: EvaluationSettings, world: Any, make_goal: GoalFn, seed: int
) -> tuple[RunResult, list[int], float, float]:
    """Observe, imagine and execute on the rebuilt ``world``: ``(RunResult, unobserved nodes, start,
    end)`` (``perf_counter`` seconds)."""
    t1 = time.perf_counter()
    if settings.first_observation == "stored":
        observation = record_observation(record, world)
    else:
        observation = world.observe()
    graph, unobserved = evaluation_graph(record, observation)
    t2 = time.perf_counter()
    config = ExecutionConfig(max_moves=settings.max_moves, unknown="ignore")
    bot = SGBot(
        goal_source=lambda obs, g: make_goal(record, obs, g, int(seed)),
        executor=_executor(settings),
        config=config,
        seed=int(seed),
    )
    goal = bot.imagine(observation, graph)
    t3 = time.perf_counter()
    execution = bot.execute(world, goal, observation=observation)
    t4 = time.perf_counter()
    seconds = {"observe": t2 - t1, "imagine": t3 - t2, "execute": t4 - t3}
    return RunResult(observation, graph, goal, execution, seconds), unobserved, t1, t4


def _extra(
    record: Any, settings: EvaluationSettings, run: RunResult, unobserved: list[int], world_check: float
) -> dict[str, Any]:
    """The ``extra`` of a record beyond the metrics (module docstring, step 6)."""
    goal, execution = run.goal, run.execution
    meta = {k: v for k, v in dict(goal.meta or {}).items() if k not in ("ms",)}
    return {
        "settings": settings.describe(),
        "goal_spec_source": str(getattr(record, "goal_source", "")),
        "first_observation": settings.first_observation,
        "world_check": world_check,
        "unobserved": unobserved,
        "misclassified": {
            str(n): str(o.cls)
            for n, o in sorted(run.observation.objects.items())
            if n in record.goal_spec.classes and vocab.normalise_class(o.cls) != record.goal_spec.classes[n]
        },
        "goal_scene": {
            "source": goal.source,
            "removed": [int(n) for n in goal.removed],
            "boxes": {str(n): [round(float(x), 6) for x in o.box] for n, o in sorted(goal.objects.items())},
            "meta": _jsonable(meta),
        },
        "status": {str(n): str(getattr(st, "state", st)) for n, st in sorted(execution.status.items())},
        "log": list(execution.log),
    }


def evaluate_record(
    record: Any,
    settings: EvaluationSettings,
    *,
    seed: int = 0,
    manifest: Mapping[str, Any] | None = None,
    root: str | os.PathLike[str] | None = None,
    library: Any = None,
    context: EvaluationContext | None = None,
) -> SceneResult:
    """Run one method on one scene record and measure it (module docstring).

    Args:
        record: a :class:`~sgbot.data.SceneRecord` (from a dataset or :func:`sgbot.data.record_of`).
        settings: the method and its options.
        seed: the scene's seed (goal prediction, oracle goal sampling, sensor noise of renders).
        manifest, root: the dataset's manifest and folder (library, table, sensor settings;
            see :func:`~sgbot.evaluation.replay.record_world`).
        library: an object library to use instead of the manifest's.
        context: where the method's loaded models are kept (default: this process's,
            :func:`~sgbot.evaluation.context.worker_context`).

    Returns:
        The :class:`SceneResult` (``status="ok"``); ``timings`` holds ``load`` (world build),
        ``observe``, ``imagine`` (the goal scene), ``execute``, ``metrics`` and ``total`` seconds.

    Raises:
        MethodUnavailable: the method's weights are missing. ValueError: anything else wrong
        with the scene (the benchmark runner records it as an error).
    """
    if not isinstance(settings, EvaluationSettings):
        raise ValueError(f"settings: expected EvaluationSettings, got {type(settings).__name__}")
    make_goal = goal_source(settings, context)  # loaded once per context: not part of a scene's time
    segmenter = segmenter_of(settings, context)
    t0 = time.perf_counter()
    world = record_world(record, manifest=manifest, root=root, seed=seed, library=library)
    if segmenter is not None:
        world.use_segmenter(segmenter)
    try:
        run, unobserved, t1, t4 = _run(record, settings, world, make_goal, seed)
        result = scene_result_from_run(record, run, world, method=settings.method, seed=int(seed))
        world_check = float(getattr(world, "record_check", float("nan")))
        t5 = time.perf_counter()
        images = None
        if settings.images is not None:
            images = scene_images(
                record,
                world,
                settings.images,
                settings.method,
                manifest=manifest,
                root=root,
                size=settings.image_size,
            )
    finally:
        world.close()
    t6 = time.perf_counter()
    result.timings.update({"load": t1 - t0, "metrics": t5 - t4, "total": t6 - t0})
    if images is not None:
        result.timings["images"] = t6 - t5
        result.extra["images"] = {k: str(v) for k, v in images.items()}
    result.extra.update(_extra(record, settings, run, unobserved, world_check))
    json.dumps(result.extra, allow_nan=False)  # fails here, not in the writer
    return result


def evaluate_dataset_scene(
    settings: EvaluationSettings,
    data: str,
    scene_id: str,
    seed: int,
    *,
    context: EvaluationContext | None = None,
) -> SceneResult:
    """:func:`evaluate_record` of scene ``scene_id`` of the dataset folder ``data`` (the dataset
    is opened once per context; ``context`` defaults to this process's).
    ``functools.partial(evaluate_dataset_scene, settings, data, context=context)`` is the
    picklable ``evaluate(scene_id, seed)`` of :func:`sgbot.evaluation.runner.run_benchmark`."""
    ctx = worker_context() if context is None else context
    ds = ctx.dataset(data)
    t0 = time.perf_counter()
    record = ds.scene(scene_id)
    t_read = time.perf_counter() - t0
    result = evaluate_record(record, settings, seed=seed, manifest=ds.manifest, root=ds.root, context=ctx)
    result.timings["load"] += t_read  # reading the record belongs to the scene's set-up
    result.timings["total"] += t_read
    return result
