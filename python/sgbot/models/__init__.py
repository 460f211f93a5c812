"""The imagination models: AtlasNet A and B, Graph-to-3D with shape priors, their training.

* :mod:`~sgbot.models.atlasnet`: PointNet encoder, patch decoder, chamfer loss, normalisation.
* :mod:`~sgbot.models.graph2box`: Graph-to-3D (triplet GCN VAE) with shape priors and a yaw head.
* :mod:`~sgbot.models.data`: training data from dataset records (SceneRecord-like objects).
* :mod:`~sgbot.models.training`: seeded, resumable training loops; :mod:`~sgbot.models.recipe`:
  the whole recipe and the export; :mod:`~sgbot.models.checkpoints`: files and their errors.
* :mod:`~sgbot.models.cli`: ``sgbot train ...``; :mod:`~sgbot.models.toy`: tiny synthetic records.

Names load lazily: importing this package does not import torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "AtlasConfig": "atlasnet", "AtlasNet": "atlasnet", "PointNetEncoder": "atlasnet", "PatchDecoder": "atlasnet",
    "chamfer_distance": "atlasnet", "normalise_canonical": "atlasnet", "normalise_partial": "atlasnet",
    "resample_points": "atlasnet", "square_grid": "atlasnet",
    "GraphConfig": "graph2box", "Graph2Box": "graph2box", "GraphBatch": "graph2box", "TripletGCN": "graph2box",
    "TrainConfig": "training", "TrainResult": "training", "train_atlas": "training", "train_graph": "training",
    "encode_clouds": "training",
    "Recipe": "recipe", "run_recipe": "recipe", "export_weights": "recipe",
    "CheckpointError": "checkpoints", "load_checkpoint": "checkpoints", "save_checkpoint": "checkpoints",
    "export_inference": "checkpoints", "load_atlas": "checkpoints", "load_graph": "checkpoints",
    "PartialSettings": "data", "partial_clouds": "data", "graph_sample": "data", "load_records": "data",
    "toy_records": "toy",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'sgbot.models' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
