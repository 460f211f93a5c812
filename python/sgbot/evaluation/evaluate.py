"""``sgbot evaluate``: every method on the same dataset scenes, one result record per (method, scene).

For each scene of a split, :func:`evaluate_record` runs one method end to end and measures it
against the scene's true goal:

1. **World**: the scene's initial state rebuilt in PyBullet from its record
   (:func:`sgbot.evaluation.replay.record_world`: the library instances, set exactly at the
   recorded poses, checked against the recorded boxes; the manifest's table; the record's cameras
   with the dataset's sensor settings).
2. **First observation**: the dataset's *stored* frames of the initial state
   (:func:`~sgbot.evaluation.replay.record_observation`; ``first_observation="render"`` renders the
   rebuilt world instead).  Every later observation of the execution loop renders the world.
3. **Goal graph**: the scene's ``goal_spec`` (the graph the recorded goal realises: the
   commonsense graph or a user-style variant), the same for every method, restricted to the
   objects the first observation sees (an object hidden in both views cannot be given a goal;
   such objects are listed in ``extra.unobserved`` and are still scored, where they stand).
4. **Goal scene**, by method (:data:`METHODS`), all seeded by the scene's seed:

   ``sgbot``            :class:`sgbot.imagine.imaginer.Imaginer` (shape priors; ``weights`` folder)
   ``sgbot-dummy``      ``Imaginer(dummy=True)``: no shape priors (the paper's ablation)
   ``graph-placement``  :class:`sgbot.baselines.GraphPlacement`: the layout solver on observed boxes
   ``structformer``     :class:`sgbot.baselines.StructFormerBaseline` (``structformer`` checkpoint,
                        default the baseline's own :data:`~sgbot.baselines.DEFAULT_CHECKPOINT`)
   ``oracle-goal``      the record's true goal (:class:`sgbot.pipeline.OracleGoalSource`): the upper
                        bound of matching and execution

5. **Execution**: the same loop for all (:class:`sgbot.pipeline.SGBot` ``.execute``, i.e.
   :func:`sgbot.execute.loop.rearrange`) with the same executor (``oracle`` by default, the paper's;
   or ``pick_place``) and :class:`~sgbot.execute.loop.ExecutionConfig` (``max_moves``; observed
   objects without a goal are ignored).
6. **Metrics**: :func:`sgbot.evaluation.scene_result_from_run` (definitions in
   :mod:`sgbot.evaluation.metrics`), plus in ``extra``: the goal scene's boxes (where the method
   wanted each object: to tell imagination errors from matching and execution errors), the action
   log, each object's state at the end (``placed``, ``parked``, ``failed`` ...), the world check,
   the settings.

:func:`run_evaluation` runs methods over a split with :func:`sgbot.evaluation.run_benchmark`
(resumable: a scene with a record is skipped; seeded per scene; local processes or Ray) and
summarises each method.  Every method is checked before any scene runs: missing weights or a
missing checkpoint raise :class:`MethodUnavailable` naming the file and the command that makes it.
"""

from __future__ import annotations

import functools
import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.evaluation.results import SceneResult, load_scene_result, result_path

__all__ = [
    "METHODS",
    "EXECUTORS",
    "FIRST_OBSERVATIONS",
    "EvaluationSettings",
    "MethodUnavailable",
    "goal_source",
    "check_method",
    "evaluation_graph",
    "evaluate_record",
    "evaluate_dataset_scene",
    "image_camera",
    "scene_images",
    "EvaluationRun",
    "run_evaluation",
    "summary_line",
    "IMAGINATION_TRAIN_COMMAND",
]

#: The method names, in the order of the paper's table.
METHODS: tuple[str, ...] = ("sgbot", "sgbot-dummy", "graph-placement", "structformer", "oracle-goal")
#: Executor names (:func:`sgbot.execute.executors.make_executor`).
EXECUTORS: tuple[str, ...] = ("oracle", "pick_place")
#: Where the first observation comes from.
FIRST_OBSERVATIONS: tuple[str, ...] = ("stored", "render")
#: The command that trains and exports the imagination weights (issue 5).
IMAGINATION_TRAIN_COMMAND = "sgbot train all --data DIR --out OUT"


class MethodUnavailable(ValueError):
    """A method cannot run here: its weights or checkpoint are missing or unusable (the message
    names the file and the command that makes it)."""


@dataclass(frozen=True)
class EvaluationSettings:
    """How one method is run (the same for every scene).

    Attributes:
        method: one of :data:`METHODS`.
        executor: ``"oracle"`` (default) or ``"pick_place"``.
        weights: imagination weights folder of ``sgbot`` / ``sgbot-dummy`` (``None``: the
            package's shipped weights, :func:`sgbot.imagine.imaginer.shipped_weights_dir`).
        structformer: the StructFormer checkpoint (``None``: the baseline's default,
            :data:`sgbot.baselines.DEFAULT_CHECKPOINT`, relative to the working folder).
        first_observation: ``"stored"`` (the dataset's frames, default) or ``"render"``.
        lift: the oracle executor's drop height, metres (``None``: its default, the authors' 5 cm).
        max_moves: bound on the moves of one scene (:class:`~sgbot.execute.loop.ExecutionConfig`).
        oracle_points: surface points per object of the ``oracle-goal`` goal scene.
        threads: torch threads of a goal prediction (set for the call, then restored).
        images: a folder to write fixed-view renders to, for FID (:func:`scene_images`):
            ``images/<method>/<scene_id>.png`` (the final table) and ``images/goal/<scene_id>.png``
            (the true goal); ``None``: none.  image_size: their ``(width, height)``, pixels.
    """

    method: str
    executor: str = "oracle"
    weights: str | None = None
    structformer: str | None = None
    first_observation: str = "stored"
    lift: float | None = None
    max_moves: int = 40
    oracle_points: int = 2048
    threads: int = 1
    images: str | None = None
    image_size: tuple[int, int] = (320, 256)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method: unknown method {self.method!r}; known: {', '.join(METHODS)}")
        if self.executor not in EXECUTORS:
            raise ValueError(f"executor: expected one of {', '.join(EXECUTORS)}, got {self.executor!r}")
        if self.first_observation not in FIRST_OBSERVATIONS:
            raise ValueError(
                f"first_observation: expected one of {', '.join(FIRST_OBSERVATIONS)}, "
                f"got {self.first_observation!r}"
            )
        if self.lift is not None:
            if self.executor != "oracle":
                raise ValueError(f"lift: only the oracle executor drops objects (executor {self.executor!r})")
            if not (isinstance(self.lift, (int, float)) and math.isfinite(self.lift) and self.lift >= 0):
                raise ValueError(f"lift: expected metres >= 0, got {self.lift!r}")
        for name in ("max_moves", "oracle_points", "threads"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {v!r}")
        w, h = self.image_size
        if any(isinstance(v, bool) or not isinstance(v, int) or not 16 <= v <= 4096 for v in (w, h)):
            raise ValueError(
                f"image_size: expected (width, height) pixels in [16, 4096], got {self.image_size!r}"
            )
        for name in ("weights", "structformer", "images"):
            v = getattr(self, name)
            if v is not None and not isinstance(v, (str, os.PathLike)):
                raise ValueError(f"{name}: expected a path or None, got {v!r}")
            if v is not None:
                object.__setattr__(self, name, os.fspath(v))

    def describe(self) -> dict[str, Any]:
        """The settings as JSON values (kept in each record's ``extra.settings``)."""
        d: dict[str, Any] = {
            "method": self.method,
            "executor": self.executor,
            "first_observation": self.first_observation,
            "max_moves": self.max_moves,
        }
        if self.method in ("sgbot", "sgbot-dummy"):
            d["weights"] = self.weights
        if self.method == "structformer":
            d["structformer"] = self.structformer
        if self.method == "oracle-goal":
            d["oracle_points"] = self.oracle_points
        if self.lift is not None:
            d["lift"] = self.lift
        if self.images is not None:
            d["images"] = self.images
        return d


# ----------------------------------------------------------------------------- goal sources

GoalFn = Callable[[Any, Any, Any, int], Any]  # (record, observation, graph, seed) -> GoalScene
_SOURCES: dict[tuple[Any, ...], Any] = {}


class _torch_threads:
    """Set torch's intra-op threads for a block (only if torch is loaded), then restore them."""

    def __init__(self, n: int) -> None:
        self.n, self.old = int(n), None

    def __enter__(self) -> _torch_threads:
        torch = sys.modules.get("torch")
        if torch is not None:
            self.old = torch.get_num_threads()
            torch.set_num_threads(self.n)
        return self

    def __exit__(self, *exc: Any) -> None:
        torch = sys.modules.get("torch")
        if torch is not None and self.old is not None:
            torch.set_num_threads(self.old)


def _imaginer(settings: EvaluationSettings) -> Any:
    key = ("imaginer", settings.method, settings.weights)
    if key not in _SOURCES:
        try:
            from sgbot.imagine.checkpoints import CheckpointError
            from sgbot.imagine.imaginer import WEIGHT_FILES, Imaginer, shipped_weights_dir
        except ImportError as exc:  # pragma: no cover - ships with the package
            raise MethodUnavailable(
                f"method {settings.method!r}: the imagination module cannot be imported ({exc})"
            ) from None
        folder = Path(settings.weights) if settings.weights is not None else shipped_weights_dir()
        dummy = settings.method == "sgbot-dummy"
        try:
            _SOURCES[key] = Imaginer(settings.weights, dummy=dummy, seed=0)
        except (CheckpointError, FileNotFoundError) as exc:
            need = ["atlas-shape", "graph-dummy"] if dummy else ["atlas-shape", "atlas-prior", "graph"]
            files = ", ".join(WEIGHT_FILES[k] for k in need)
            raise MethodUnavailable(
                f"method {settings.method!r}: imagination weights missing or unusable in {str(folder)!r}: {exc}. "
                f"The method needs {files} there: train them with `{IMAGINATION_TRAIN_COMMAND}` (it exports "
                f"OUT/weights; --install copies them into the package) and pass --weights OUT/weights"
            ) from None
    return _SOURCES[key]


def _structformer(settings: EvaluationSettings) -> Any:
    key = ("structformer", settings.structformer)
    if key not in _SOURCES:
        from sgbot.baselines import make_baseline
        from sgbot.baselines.structformer import TRAIN_COMMAND, StructFormerUnavailable

        opts = {} if settings.structformer is None else {"checkpoint": settings.structformer}
        try:
            _SOURCES[key] = make_baseline("structformer", seed=0, **opts)
        except StructFormerUnavailable as exc:
            where = "default " if settings.structformer is None else ""
            raise MethodUnavailable(
                f"method 'structformer': {exc} [{where}checkpoint; on the command line pass "
                f"--structformer FILE, the --out of `{TRAIN_COMMAND}`]"
            ) from None
    return _SOURCES[key]


def goal_source(settings: EvaluationSettings) -> GoalFn:
    """The goal function of a method: ``(record, observation, graph, seed) -> GoalScene``.

    Learned models are loaded once per process and kept (the seed is passed per call).

    Raises:
        MethodUnavailable: the weights or checkpoint are missing or unusable.
    """
    m = settings.method
    if m in ("sgbot", "sgbot-dummy"):
        im = _imaginer(settings)

        def imagine(record: Any, observation: Any, graph: Any, seed: int) -> Any:
            with _torch_threads(settings.threads):
                return im.imagine(observation, graph, seed=seed)

        return imagine
    if m == "structformer":
        sf = _structformer(settings)

        def structformer(record: Any, observation: Any, graph: Any, seed: int) -> Any:
            with _torch_threads(settings.threads):
                return sf(observation, graph, seed=seed)

        return structformer
    if m == "graph-placement":
        key = ("graph-placement",)
        if key not in _SOURCES:
            from sgbot.baselines import make_baseline

            _SOURCES[key] = make_baseline("graph-placement", seed=0)
        gp = _SOURCES[key]
        return lambda record, observation, graph, seed: gp(observation, graph, seed=seed)
    # oracle-goal: the record's own goal, made per scene
    from sgbot.pipeline import OracleGoalSource

    def oracle(record: Any, observation: Any, graph: Any, seed: int) -> Any:
        return OracleGoalSource(record, points=settings.oracle_points, seed=seed)(observation, graph)

    return oracle


def check_method(settings: EvaluationSettings) -> None:
    """Load what a method needs (raises :class:`MethodUnavailable` when it cannot run)."""
    goal_source(settings)


# ----------------------------------------------------------------------------- one scene


def evaluation_graph(record: Any, observation: Any) -> tuple[Any, list[int]]:
    """``(goal graph, unobserved nodes)``: the record's ``goal_spec`` without the objects the
    observation does not see (and their edges); the table node(s) stay."""
    from sgbot.base import vocab

    g = record.goal_spec
    seen = set(observation.objects)
    missing = sorted(n for n, c in g.classes.items() if c != vocab.SUPPORT_CLASS and n not in seen)
    if missing:
        g = g.subgraph([n for n in g.node_ids if n not in set(missing)])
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


def _executor(settings: EvaluationSettings) -> Any:
    from sgbot.execute.executors import make_executor

    kwargs = {} if settings.lift is None else {"lift": float(settings.lift)}
    return make_executor(settings.executor, **kwargs)


def image_camera(table: Any, size: tuple[int, int] = (320, 256)) -> Any:
    """The camera of :func:`scene_images`: looking straight down at the table centre from 1.6 m
    (:func:`sgbot.execute.loop.top_camera`), ``size = (width, height)`` pixels."""
    from sgbot.execute.loop import top_camera

    return top_camera(table, width=int(size[0]), height=int(size[1]))


def _render_on_table(world: Any, nodes: Sequence[int], camera: Any) -> np.ndarray:
    """RGB of the world from ``camera`` with only ``nodes`` in view (the others are moved far
    below the floor first; the world is changed)."""
    away = np.eye(4)
    for k, n in enumerate(sorted(set(world.nodes) - set(nodes))):
        away[:3, 3] = [50.0 + k, 50.0, -50.0]
        world.set_pose(n, away.copy())
    return world.scene.render(camera, shadow=True).rgb


def scene_images(
    record: Any,
    world: Any,
    folder: str | os.PathLike[str],
    method: str,
    *,
    manifest: Mapping[str, Any] | None = None,
    root: str | os.PathLike[str] | None = None,
    size: tuple[int, int] = (320, 256),
) -> dict[str, Path]:
    """Write the fidelity renders of one scene: the final table ``folder/<method>/<scene_id>.png``
    (from ``world``, after execution) and the true goal ``folder/goal/<scene_id>.png`` (the
    record's goal state rebuilt; written once, shared by the methods).  Both show only the
    objects that stay on the table in the true goal (obstacles are drawn in neither), from
    :func:`image_camera`, with shadows and without sensor noise.  ``world`` is changed (the other
    objects are moved out of view).  Returns ``{"final": path, "goal": path}``."""
    from sgbot.base.files import atomic_write_bytes
    from sgbot.data.png import encode_png
    from sgbot.evaluation.replay import record_world

    keep = [n for n, on in record.goal.on_table.items() if on]
    cam = image_camera(world.table, size)
    base = Path(folder)
    paths = {
        "final": base / method / f"{record.scene_id}.png",
        "goal": base / "goal" / f"{record.scene_id}.png",
    }
    atomic_write_bytes(paths["final"], encode_png(_render_on_table(world, keep, cam), level=1))
    if not paths["goal"].is_file():
        with record_world(record, manifest=manifest, root=root, state="goal") as goal_world:
            atomic_write_bytes(paths["goal"], encode_png(_render_on_table(goal_world, keep, cam), level=1))
    return paths


def evaluate_record(
    record: Any,
    settings: EvaluationSettings,
    *,
    seed: int = 0,
    manifest: Mapping[str, Any] | None = None,
    root: str | os.PathLike[str] | None = None,
    library: Any = None,
) -> SceneResult:
    """Run one method on one scene record and measure it (module docstring).

    Args:
        record: a :class:`~sgbot.data.SceneRecord` (from a dataset or :func:`sgbot.data.record_of`).
        settings: the method and its options.
        seed: the scene's seed (goal prediction, oracle goal sampling, sensor noise of renders).
        manifest, root: the dataset's manifest and folder (library, table, sensor settings;
            see :func:`~sgbot.evaluation.replay.record_world`).
        library: an object library to use instead of the manifest's.

    Returns:
        The :class:`SceneResult` (``status="ok"``); ``timings`` holds ``load`` (world build),
        ``observe``, ``imagine`` (the goal scene), ``execute``, ``metrics`` and ``total`` seconds.

    Raises:
        MethodUnavailable: the method's weights are missing. ValueError: anything else wrong
        with the scene (the benchmark runner records it as an error).
    """
    from sgbot.evaluation.replay import record_observation, record_world
    from sgbot.evaluation.runner import scene_result_from_run
    from sgbot.execute.loop import ExecutionConfig
    from sgbot.pipeline import RunResult, SGBot

    if not isinstance(settings, EvaluationSettings):
        raise ValueError(f"settings: expected EvaluationSettings, got {type(settings).__name__}")
    make_goal = goal_source(settings)  # loaded once per process: not part of a scene's time
    t0 = time.perf_counter()
    world = record_world(record, manifest=manifest, root=root, seed=seed, library=library)
    try:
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
        run = RunResult(
            observation, graph, goal, execution, {"observe": t2 - t1, "imagine": t3 - t2, "execute": t4 - t3}
        )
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
    meta = {k: v for k, v in dict(goal.meta or {}).items() if k not in ("ms",)}
    result.extra.update(
        {
            "settings": settings.describe(),
            "goal_spec_source": str(getattr(record, "goal_source", "")),
            "first_observation": settings.first_observation,
            "world_check": world_check,
            "unobserved": unobserved,
            "goal_scene": {
                "source": goal.source,
                "removed": [int(n) for n in goal.removed],
                "boxes": {
                    str(n): [round(float(x), 6) for x in o.box] for n, o in sorted(goal.objects.items())
                },
                "meta": _jsonable(meta),
            },
            "status": {str(n): str(getattr(st, "state", st)) for n, st in sorted(execution.status.items())},
            "log": list(execution.log),
        }
    )
    json.dumps(result.extra, allow_nan=False)  # fails here, not in the writer
    return result


_DATASETS: dict[str, Any] = {}


def _dataset(data: str) -> Any:
    from sgbot.data import load_dataset

    key = os.path.abspath(data)
    if key not in _DATASETS:
        _DATASETS[key] = load_dataset(data)
    return _DATASETS[key]


def evaluate_dataset_scene(settings: EvaluationSettings, data: str, scene_id: str, seed: int) -> SceneResult:
    """:func:`evaluate_record` of scene ``scene_id`` of the dataset folder ``data`` (the dataset
    is opened once per process).  ``functools.partial(evaluate_dataset_scene, settings, data)`` is
    the picklable ``evaluate(scene_id, seed)`` of :func:`sgbot.evaluation.run_benchmark`."""
    ds = _dataset(data)
    t0 = time.perf_counter()
    record = ds.scene(scene_id)
    t_read = time.perf_counter() - t0
    result = evaluate_record(record, settings, seed=seed, manifest=ds.manifest, root=ds.root)
    result.timings["load"] += t_read  # reading the record belongs to the scene's set-up
    result.timings["total"] += t_read
    return result


# ----------------------------------------------------------------------------- a whole run


@dataclass
class EvaluationRun:
    """What :func:`run_evaluation` did.

    Attributes:
        out: the results folder. data: the dataset folder. split: the split (``None``: all).
        scene_ids: the scenes evaluated. benchmarks: ``{method: BenchmarkSummary}``.
        summaries: ``{method: MethodSummary}`` over the records of ``scene_ids`` (this run's
            and earlier ones'). lines: one summary line per method.
    """

    out: Path
    data: Path
    split: str | None
    scene_ids: list[str]
    benchmarks: dict[str, Any] = field(default_factory=dict)
    summaries: dict[str, Any] = field(default_factory=dict)
    lines: dict[str, str] = field(default_factory=dict)


def summary_line(method: str, summary: Any, bench: Any = None) -> str:
    """One line about a method: scenes, errors, t_f, R_f, success rates, constraint accuracy,
    moves and seconds per scene (a :class:`~sgbot.evaluation.report.MethodSummary`)."""

    def pct(v: float | None) -> str:
        return "n/a" if v is None else f"{100 * v:.1f} %"

    def num(v: float | None, scale: float = 1.0, unit: str = "", digits: int = 2) -> str:
        return "n/a" if v is None else f"{v * scale:.{digits}f}{unit}"

    s = summary
    head = f"{method}: {s.scenes} scene(s)"
    if bench is not None:
        head += f" ({len(bench.written)} run now, {len(bench.skipped)} resumed)"
    if s.errors:
        head += f", {s.errors} error(s)"
    return (
        f"{head}; t_f {num(s['t_f'], 100, ' cm')}, R_f {num(s['R_f'], 1, ' rad')}, "
        f"IoU>0.25 {pct(s['success_25'])}, IoU>0.5 {pct(s['success_50'])}, "
        f"constraints {pct(s.constraint_accuracy)}, moves {num(s.moves, 1, '', 1)}, "
        f"{num(s.seconds, 1, ' s', 1)}/scene"
    )


def run_evaluation(
    data: str | os.PathLike[str],
    methods: Sequence[str],
    out: str | os.PathLike[str],
    *,
    split: str | None = "test",
    scenes: int | None = None,
    seed: int = 0,
    workers: int = 1,
    use_ray: bool = False,
    ray_address: str | None = None,
    executor: str = "oracle",
    weights: str | os.PathLike[str] | None = None,
    structformer: str | os.PathLike[str] | None = None,
    first_observation: str = "stored",
    lift: float | None = None,
    max_moves: int = 40,
    images: bool = False,
    resume: bool = True,
    retry_errors: bool = False,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
) -> EvaluationRun:
    """Evaluate ``methods`` on the scenes of ``split`` of the dataset ``data`` into ``out``.

    Records go to ``out/<method>/<scene_id>.json`` (:func:`sgbot.evaluation.result_path`);
    a scene that already has a record is skipped (``resume``).  Every method is checked before
    any scene runs.

    Args:
        data: the dataset folder (:func:`sgbot.data.load_dataset`).
        methods: names of :data:`METHODS` (each once).
        out: the results folder.
        split: ``"test"`` (default), ``"train"`` or ``None`` (every scene).
        scenes: evaluate only the first N scenes of the split (index order).
        seed: the run's seed (each scene's: :func:`sgbot.evaluation.scene_seed`).
        workers, use_ray, ray_address: as :func:`sgbot.evaluation.run_benchmark` (on Ray every
            worker must see ``data`` at the same path).
        executor, weights, structformer, first_observation, lift, max_moves: the
            :class:`EvaluationSettings` of every method.
        images: also write the fidelity renders (:func:`scene_images`) under ``out/images``
            (workers write them: on Ray, ``out`` must be on a shared filesystem).
        resume, retry_errors, progress: as :func:`~sgbot.evaluation.run_benchmark`.
        log: called with each method's summary line (e.g. ``print``).

    Raises:
        ValueError: an unknown or repeated method, a folder that is not a dataset, a split with
            no scenes, bad numbers. MethodUnavailable: a method's weights or checkpoint are missing.
    """
    from sgbot.data import load_dataset
    from sgbot.evaluation.report import summarise
    from sgbot.evaluation.runner import run_benchmark

    methods = list(methods)
    if not methods:
        raise ValueError(f"methods: expected at least one of {', '.join(METHODS)}")
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ValueError(
            f"method: unknown method(s) {', '.join(map(repr, bad))}; known: {', '.join(METHODS)}"
        )
    if len(set(methods)) != len(methods):
        raise ValueError(f"methods: each method once, got {methods}")
    if split not in ("train", "test", None):
        raise ValueError(f"split: expected 'train', 'test' or None (all scenes), got {split!r}")
    if scenes is not None and (isinstance(scenes, bool) or not isinstance(scenes, int) or scenes < 1):
        raise ValueError(f"scenes: expected an int >= 1 or None, got {scenes!r}")
    all_settings = [
        EvaluationSettings(
            m,
            executor=executor,
            weights=None if weights is None else os.fspath(weights),
            structformer=None if structformer is None else os.fspath(structformer),
            first_observation=first_observation,
            lift=lift,
            max_moves=max_moves,
            images=os.fspath(Path(out) / "images") if images else None,
        )
        for m in methods
    ]
    try:
        ds = load_dataset(data)
    except ValueError as exc:
        raise ValueError(f"data: {exc}") from None
    _DATASETS[os.path.abspath(os.fspath(data))] = ds
    ids = ds.scene_ids(split)
    if not ids:
        counts = ", ".join(f"{s}: {len(ds.scene_ids(s))}" for s in ("train", "test"))
        raise ValueError(f"split: the dataset {str(ds.root)!r} has no {split or 'any'} scenes ({counts})")
    if scenes is not None:
        ids = ids[:scenes]
    for s in all_settings:
        check_method(s)
    run = EvaluationRun(Path(out), Path(data), split, ids)
    for s in all_settings:
        fn = functools.partial(evaluate_dataset_scene, s, os.fspath(data))
        bench = run_benchmark(
            ids,
            fn,
            out,
            method=s.method,
            seed=seed,
            resume=resume,
            retry_errors=retry_errors,
            workers=workers,
            progress=progress,
            use_ray=use_ray,
            ray_address=ray_address,
        )
        records = []
        for sid in ids:
            p = result_path(out, s.method, sid)
            if p.is_file():
                records.append(load_scene_result(p))
        summary = summarise(records)[0] if records else None
        run.benchmarks[s.method] = bench
        run.summaries[s.method] = summary
        line = summary_line(s.method, summary, bench) if summary is not None else f"{s.method}: no records"
        run.lines[s.method] = line
        if log is not None:
            log(line)
    return run
