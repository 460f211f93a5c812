"""The methods of ``sgbot evaluate``, their settings, and what a process keeps loaded between scenes.

* :data:`REGISTRY` is the one list of methods: ``{name: Method}``, each with its goal-scene
  builder; :data:`METHODS` (its names, in the order of the paper's table) is derived from it, and
  every other list of method names (the command line, the report's row order) reads it.

  ``sgbot``            :class:`sgbot.imagine.imaginer.Imaginer` (shape priors; ``weights`` folder)
  ``sgbot-dummy``      ``Imaginer(dummy=True)``: no shape priors (the paper's ablation)
  ``graph-placement``  :class:`sgbot.baselines.GraphPlacement`: the generic layout solver on observed
                       boxes (any layout satisfying the graph: constraint satisfaction alone)
  ``structformer``     :class:`sgbot.baselines.StructFormerBaseline` (``structformer`` checkpoint,
                       default the baseline's own :data:`~sgbot.baselines.DEFAULT_CHECKPOINT`)
  ``rules-placement``  reference: :class:`sgbot.baselines.RulesPlacement`, the placement policy on the
                       observed boxes and anchor: the ceiling of any imagination on this data
  ``oracle-goal``      reference: the record's true goal (:class:`sgbot.pipeline.OracleGoalSource`):
                       the ceiling of matching and execution

  The two references (:data:`REFERENCES`, ``Method.reference``) come last and are labelled so in
  the report: they bound the methods, they are not methods.

* :class:`EvaluationSettings` holds every setting of an evaluation with its default (the command
  line reads its defaults from there): how each method is run, which scenes, and how the run goes.
* :func:`goal_source` builds a method's goal function, loading what it needs once per
  :class:`~sgbot.evaluation.context.EvaluationContext`; a method that cannot run here (weights or
  checkpoint missing) raises :class:`MethodUnavailable` naming the file and the command that makes it.

Importing this module loads neither torch nor the compiled core (a builder loads what its method
needs when it runs), so ``sgbot report`` and ``sgbot evaluate --help`` stay light.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sgbot.base import vocab
from sgbot.base.threads import torch_threads
from sgbot.baselines import make_baseline
from sgbot.baselines.structformer.config import TRAIN_COMMAND, StructFormerUnavailable
from sgbot.evaluation.context import EvaluationContext, worker_context
from sgbot.execute.config import ExecutionConfig
from sgbot.execute.executors import DEFAULT_EXECUTOR, EXECUTORS
from sgbot.imagine.hints import TRAIN_ALL_HINT
from sgbot.scene.goal import GoalScene

__all__ = [
    "REGISTRY",
    "METHODS",
    "REFERENCES",
    "FIRST_OBSERVATIONS",
    "SPLITS",
    "Method",
    "GoalFn",
    "EvaluationSettings",
    "MethodUnavailable",
    "images_folder",
    "goal_source",
    "check_method",
]

#: Where the first observation comes from.
FIRST_OBSERVATIONS: tuple[str, ...] = ("stored", "render")
#: The splits a run may evaluate (``None``: every scene).
SPLITS: tuple[str | None, ...] = ("train", "test", None)

#: A method's goal function: ``(record, observation, graph, seed) -> GoalScene``.
GoalFn = Callable[[Any, Any, Any, int], GoalScene]
#: A method's goal-scene builder: ``(settings, context) -> GoalFn``.
Builder = Callable[["EvaluationSettings", EvaluationContext], GoalFn]


class MethodUnavailable(ValueError):
    """A method cannot run here: its weights or checkpoint are missing or unusable (the message
    names the file and the command that makes it)."""


# ----------------------------------------------------------------------------- the goal builders


def _imaginer(settings: EvaluationSettings, dummy: bool) -> Any:
    from sgbot.imagine.checkpoints import CheckpointError  # deferred: loads torch
    from sgbot.imagine.imaginer import WEIGHT_FILES, Imaginer, shipped_weights_dir  # deferred: loads torch

    folder = Path(settings.weights) if settings.weights is not None else shipped_weights_dir()
    try:
        return Imaginer(settings.weights, dummy=dummy, seed=0)
    except (CheckpointError, FileNotFoundError) as exc:
        need = ["atlas-shape", "graph-dummy"] if dummy else ["atlas-shape", "atlas-prior", "graph"]
        files = ", ".join(WEIGHT_FILES[k] for k in need)
        raise MethodUnavailable(
            f"method {settings.method!r}: imagination weights missing or unusable in {str(folder)!r}: {exc}. "
            f"The method needs {files} there: train them with `{TRAIN_ALL_HINT}` (it exports "
            f"OUT/weights; --install copies them into the package) and pass --weights OUT/weights"
        ) from None


def _imagination(*, dummy: bool) -> Builder:
    """The builder of SG-Bot's imagination (``dummy``: without shape priors)."""

    def build(settings: EvaluationSettings, context: EvaluationContext) -> GoalFn:
        key = ("imaginer", settings.method, settings.weights)
        im = context.source(key, lambda: _imaginer(settings, dummy))

        def imagine(record: Any, observation: Any, graph: Any, seed: int) -> GoalScene:
            with torch_threads(settings.threads):
                return im.imagine(observation, graph, seed=seed)

        return imagine

    return build


def _structformer_source(settings: EvaluationSettings) -> Any:
    opts = {} if settings.structformer is None else {"checkpoint": settings.structformer}
    try:
        return make_baseline("structformer", seed=0, **opts)
    except StructFormerUnavailable as exc:
        where = "default " if settings.structformer is None else ""
        raise MethodUnavailable(
            f"method {settings.method!r}: {exc} [{where}checkpoint; on the command line pass "
            f"--structformer FILE, the --out of `{TRAIN_COMMAND}`]"
        ) from None


def _structformer(settings: EvaluationSettings, context: EvaluationContext) -> GoalFn:
    sf = context.source(("structformer", settings.structformer), lambda: _structformer_source(settings))

    def structformer(record: Any, observation: Any, graph: Any, seed: int) -> GoalScene:
        with torch_threads(settings.threads):
            return sf(observation, graph, seed=seed)

    return structformer


def _layout_baseline(name: str) -> Builder:
    """The builder of a layout baseline (``graph-placement``, ``rules-placement``): made once per
    context, seeded per call."""

    def build(settings: EvaluationSettings, context: EvaluationContext) -> GoalFn:
        source = context.source((name,), lambda: make_baseline(name, seed=0))

        def layout_baseline(record: Any, observation: Any, graph: Any, seed: int) -> GoalScene:
            return source(observation, graph, seed=seed)

        return layout_baseline

    return build


def _oracle_goal(settings: EvaluationSettings, context: EvaluationContext) -> GoalFn:
    from sgbot.pipeline import OracleGoalSource  # deferred: loads the compiled core (sgbot report, --help)

    def oracle(record: Any, observation: Any, graph: Any, seed: int) -> GoalScene:
        # the record's own goal, made per scene
        return OracleGoalSource(record, points=settings.oracle_points, seed=seed)(observation, graph)

    return oracle


@dataclass(frozen=True)
class Method:
    """One method of the evaluation.

    Attributes:
        build: ``(settings, context) -> GoalFn``; loads what the method needs (kept in the
            context) and raises :class:`MethodUnavailable` when it cannot run.
        options: the settings the method reads besides the common ones, kept in each record's
            ``extra.settings`` (:meth:`EvaluationSettings.describe`).
        reference: for a reference row (a bound on the methods, not a method), what it bounds,
            as the report says it; ``None`` for a method.
    """

    build: Builder
    options: tuple[str, ...] = ()
    reference: str | None = None


#: The methods by name, in the order of the paper's table, then the references.
REGISTRY: Mapping[str, Method] = {
    "sgbot": Method(_imagination(dummy=False), ("weights",)),
    "sgbot-dummy": Method(_imagination(dummy=True), ("weights",)),
    "graph-placement": Method(_layout_baseline("graph-placement")),
    "structformer": Method(_structformer, ("structformer",)),
    "rules-placement": Method(
        _layout_baseline("rules-placement"),
        reference="the ceiling of any imagination on this data: the placement policy that made the "
        "goals, run on the observed sizes and anchor",
    ),
    "oracle-goal": Method(
        _oracle_goal,
        ("oracle_points",),
        reference="the ceiling of matching and execution: the true goal",
    ),
}
#: The method names (the rows of the tables, in this order).
METHODS: tuple[str, ...] = tuple(REGISTRY)
#: The reference rows: ``{name: what it bounds}`` (``Method.reference``).
REFERENCES: Mapping[str, str] = {m: r.reference for m, r in REGISTRY.items() if r.reference is not None}


def images_folder(out: str | os.PathLike[str]) -> str:
    """Where ``sgbot evaluate --images`` writes the fidelity renders of a run into ``out``:
    ``out/images`` (:attr:`EvaluationSettings.images`)."""
    return os.fspath(Path(out) / "images")


def _check_count(settings: Any, name: str) -> None:
    v = getattr(settings, name)
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise ValueError(f"{name}: expected an int >= 1, got {v!r}")


@dataclass(frozen=True)
class EvaluationSettings:
    """Every setting of an evaluation, with its default (the command line reads them from here).

    How one method is run (the same for every scene):

    Attributes:
        method: one of :data:`METHODS` (:func:`~sgbot.evaluation.evaluate.run_evaluation` runs
            the settings once per method it is given, with this set to each).
        executor: one of :data:`sgbot.execute.executors.EXECUTORS` (default ``"oracle"``).
        weights: imagination weights folder of ``sgbot`` / ``sgbot-dummy`` (``None``: the
            package's shipped weights, :func:`sgbot.imagine.imaginer.shipped_weights_dir`).
        structformer: the StructFormer checkpoint (``None``: the baseline's default,
            :data:`sgbot.baselines.DEFAULT_CHECKPOINT`, relative to the working folder).
        first_observation: ``"stored"`` (the dataset's frames, default) or ``"render"``.
        segmenter: one of :data:`sgbot.observe.registry.SEGMENTERS` (default ``"ground-truth"``,
            the simulator's masks); ``learned`` and ``geometric`` see without them (their objects
            are named after the scene's once, by mask overlap, then tracked).
        lift: the oracle executor's drop height, metres (``None``: its default, the authors' 5 cm).
        max_moves: bound on the moves of one scene (:class:`~sgbot.execute.config.ExecutionConfig`).
        oracle_points: surface points per object of the ``oracle-goal`` goal scene.
        threads: torch threads of a goal prediction (set for the call, then restored).
        images: a folder to write fixed-view renders to, for FID
            (:func:`~sgbot.evaluation.images.scene_images`): ``images/<method>/<scene_id>.png``
            (the final table) and ``images/goal/<scene_id>.png`` (the true goal); ``None``: none
            (``sgbot evaluate --images``: :func:`images_folder` of the results folder).
            image_size: their ``(width, height)``, pixels.

    Which scenes, and how the run goes (:func:`~sgbot.evaluation.runner.run_benchmark`):

    Attributes:
        split: ``"test"`` (default), ``"train"`` or ``None`` (every scene).
        scenes: evaluate only the first N scenes of the split (index order; ``None``: all).
        seed: the run's seed (each scene's: :func:`~sgbot.evaluation.runner.scene_seed`).
        workers: local worker processes (1: in this process).
        use_ray, ray_address: one Ray task per scene (``ray_address`` ``None`` starts or joins a
            local Ray; on Ray every worker must see the dataset at the same path).
        resume: skip scenes that already have a record. retry_errors: on resume, evaluate again
            the scenes recorded as errors. progress: a progress bar on standard error.
    """

    method: str = METHODS[0]
    executor: str = DEFAULT_EXECUTOR
    weights: str | None = None
    structformer: str | None = None
    first_observation: str = FIRST_OBSERVATIONS[0]
    segmenter: str = vocab.SEGMENTERS[0]
    lift: float | None = None
    max_moves: int = ExecutionConfig.max_moves
    oracle_points: int = 2048
    threads: int = 1
    images: str | None = None
    image_size: tuple[int, int] = (320, 256)
    split: str | None = "test"
    scenes: int | None = None
    seed: int = 0
    workers: int = 1
    use_ray: bool = False
    ray_address: str | None = None
    resume: bool = True
    retry_errors: bool = False
    progress: bool = True

    def __post_init__(self) -> None:
        if self.method not in REGISTRY:
            raise ValueError(f"method: unknown method {self.method!r}; known: {', '.join(METHODS)}")
        if self.executor not in EXECUTORS:
            raise ValueError(f"executor: expected one of {', '.join(EXECUTORS)}, got {self.executor!r}")
        if self.first_observation not in FIRST_OBSERVATIONS:
            raise ValueError(
                f"first_observation: expected one of {', '.join(FIRST_OBSERVATIONS)}, "
                f"got {self.first_observation!r}"
            )
        if self.segmenter not in vocab.SEGMENTERS:
            raise ValueError(
                f"segmenter: expected one of {', '.join(vocab.SEGMENTERS)}, got {self.segmenter!r}"
            )
        if self.lift is not None:
            if self.executor != "oracle":
                raise ValueError(f"lift: only the oracle executor drops objects (executor {self.executor!r})")
            if not (isinstance(self.lift, (int, float)) and math.isfinite(self.lift) and self.lift >= 0):
                raise ValueError(f"lift: expected metres >= 0, got {self.lift!r}")
        for name in ("max_moves", "oracle_points", "threads"):
            _check_count(self, name)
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
        self._check_run()

    def _check_run(self) -> None:
        if self.split not in SPLITS:
            raise ValueError(f"split: expected 'train', 'test' or None (all scenes), got {self.split!r}")
        s = self.scenes
        if s is not None and (isinstance(s, bool) or not isinstance(s, int) or s < 1):
            raise ValueError(f"scenes: expected an int >= 1 or None, got {s!r}")
        _check_count(self, "workers")

    def describe(self) -> dict[str, Any]:
        """How the method was run, as JSON values (kept in each record's ``extra.settings``)."""
        d: dict[str, Any] = {
            "method": self.method,
            "executor": self.executor,
            "first_observation": self.first_observation,
            "max_moves": self.max_moves,
        }
        for name in REGISTRY[self.method].options:
            d[name] = getattr(self, name)
        if self.lift is not None:
            d["lift"] = self.lift
        if self.segmenter != vocab.SEGMENTERS[0]:
            d["segmenter"] = self.segmenter
        if self.images is not None:
            d["images"] = self.images
        return d


def segmenter_of(settings: EvaluationSettings, context: EvaluationContext | None = None) -> Any:
    """The settings' segmenter (``None`` for ground truth: each world has its own), loaded once per
    context."""
    if settings.segmenter == vocab.SEGMENTERS[0]:
        return None
    from sgbot.observe.registry import make_segmenter  # deferred: the compiled core (and torch)

    ctx = context if context is not None else worker_context()
    return ctx.source(("segmenter", settings.segmenter), lambda: make_segmenter(settings.segmenter))


def goal_source(settings: EvaluationSettings, context: EvaluationContext | None = None) -> GoalFn:
    """The goal function of ``settings.method``: ``(record, observation, graph, seed) -> GoalScene``.

    Learned models are loaded once per context and kept (the seed is passed per call);
    ``context`` defaults to this process's (:func:`worker_context`).

    Raises:
        MethodUnavailable: the weights or checkpoint are missing or unusable.
    """
    return REGISTRY[settings.method].build(settings, worker_context() if context is None else context)


def check_method(settings: EvaluationSettings, context: EvaluationContext | None = None) -> None:
    """Load what a method needs (raises :class:`MethodUnavailable` when it cannot run)."""
    goal_source(settings, context)
