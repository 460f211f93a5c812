"""Evaluation: the paper's metrics, scene fidelity, per-scene result records and result tables.

* :mod:`.metrics`: R_e, t_e, R_f, t_f (and symmetry-aware rotation errors), a real 3-D IoU of
  yawed boxes (:mod:`sgbot.scene.boxes`) and success at IoU > 0.25 / 0.5, goal-graph constraint accuracy, and
  :func:`evaluate_scene`, which turns plain poses and boxes into a :class:`SceneResult`.
* :mod:`.fidelity`: the Fréchet distance; FID / FID-CLIP through clean-fid when its weights are
  on disk (never downloaded); weight-free layout Fréchet and chamfer distances.
* :mod:`.results`: the per-scene JSON schema, atomic writes and loading.
* :mod:`.runner`: the resumable, seeded benchmark loop (one record per scene; processes or Ray)
  and :func:`scene_result_from_run`, from a pipeline run to a record.
* :mod:`.replay`: the simulated world of a dataset scene's initial state, rebuilt from its record
  (:func:`record_world`) and its stored first observation (:func:`record_observation`).
* :mod:`.evaluate`: the methods (``sgbot``, ``sgbot-dummy``, ``graph-placement``,
  ``structformer``, ``oracle-goal``) run on dataset scenes (:func:`evaluate_record`) and over a
  split (:func:`run_evaluation`); ``sgbot evaluate``.
* :mod:`.report`: Markdown tables like the paper's Table I and plots; ``sgbot report``.

Importing this package loads numpy only; shapely, scipy and matplotlib load when used.
"""

from __future__ import annotations

from sgbot.evaluation.evaluate import (
    METHODS,
    EvaluationRun,
    EvaluationSettings,
    MethodUnavailable,
    evaluate_dataset_scene,
    evaluate_record,
    run_evaluation,
)
from sgbot.evaluation.metrics import (
    IOU_THRESHOLDS,
    ConstraintResult,
    ObjectOutcome,
    PoseErrors,
    constraint_accuracy,
    evaluate_object,
    evaluate_scene,
    final_pose_errors,
    relative_pose_errors,
    rotation_error,
    symmetric_rotation_error,
    translation_error,
)
from sgbot.evaluation.replay import WorldMismatch, record_models, record_observation, record_world
from sgbot.evaluation.results import (
    FidelityRecord,
    LoadedResults,
    ObjectResult,
    SceneResult,
    load_results,
    load_scene_result,
    result_path,
    save_fidelity,
    save_scene_result,
)
from sgbot.evaluation.runner import BenchmarkSummary, run_benchmark, scene_result_from_run, scene_seed

__all__ = [
    "IOU_THRESHOLDS",
    "ConstraintResult",
    "ObjectOutcome",
    "PoseErrors",
    "constraint_accuracy",
    "evaluate_object",
    "evaluate_scene",
    "final_pose_errors",
    "relative_pose_errors",
    "rotation_error",
    "symmetric_rotation_error",
    "translation_error",
    "FidelityRecord",
    "LoadedResults",
    "ObjectResult",
    "SceneResult",
    "load_results",
    "load_scene_result",
    "result_path",
    "save_fidelity",
    "save_scene_result",
    "BenchmarkSummary",
    "run_benchmark",
    "scene_result_from_run",
    "scene_seed",
    "METHODS",
    "EvaluationRun",
    "EvaluationSettings",
    "MethodUnavailable",
    "evaluate_dataset_scene",
    "evaluate_record",
    "run_evaluation",
    "WorldMismatch",
    "record_models",
    "record_observation",
    "record_world",
]
