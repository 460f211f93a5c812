"""Baselines of the evaluation: goal sources ``(observation, graph=None) -> GoalScene`` beside SG-Bot's.

* :class:`GraphPlacement` (``graph-placement``): the layout solver on observed sizes, no
  generative model.
* :class:`StructFormerBaseline` (``structformer``): a small transformer over per-object observed
  clouds that regresses each object's goal pose, trained here (:func:`train_structformer`,
  ``sgbot baseline-train structformer``).

Both make the goal cloud of an object by moving its observed partial cloud rigidly to the goal
pose (:mod:`sgbot.baselines.common`).  Importing this package does not import torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "GraphPlacement": "graph_placement",
    "GOAL_YAW": "graph_placement",
    "StructFormerBaseline": "structformer",
    "StructFormerConfig": "structformer",
    "StructFormerNet": "structformer",
    "StructFormerTrainConfig": "structformer",
    "StructFormerUnavailable": "structformer",
    "train_structformer": "structformer",
    "structformer_samples": "structformer",
    "save_structformer": "structformer",
    "load_structformer": "structformer",
    "observe_record": "structformer",
    "DEFAULT_CHECKPOINT": "structformer",
    "TRAIN_COMMAND": "structformer",
    "train_structformer_on_dataset": "structformer",
    "evaluate_samples": "structformer",
    "StructFormerSamples": "structformer",
    "rotation_order": "structformer",
    "move_cloud": "common",
    "observation_goal_graph": "common",
}

#: Method names of the evaluation -> the goal source classes here.
BASELINES = {"graph-placement": "GraphPlacement", "structformer": "StructFormerBaseline"}

__all__ = sorted([*_EXPORTS, "BASELINES", "make_baseline"])


def make_baseline(name: str, *, seed: int = 0, **options: Any) -> Any:
    """The goal source of a baseline method: ``make_baseline("graph-placement", seed=s)`` or
    ``make_baseline("structformer", seed=s, checkpoint=PATH)`` (options go to the class).

    Raises:
        ValueError: an unknown name (the known ones are listed).
        StructFormerUnavailable: ``structformer`` without a checkpoint (says what to run).
    """
    if name not in BASELINES:
        raise ValueError(f"name: unknown baseline {name!r}; known: {', '.join(BASELINES)}")
    return __getattr__(BASELINES[name])(seed=seed, **options)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
