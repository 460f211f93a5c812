"""The StructFormer baseline's sizes, training settings and constants (no torch here).

:class:`StructFormerConfig` (model sizes), :class:`StructFormerTrainConfig` (training settings),
the scales of the model's inputs and outputs, where the checkpoint is looked for and the command
that makes it (:data:`TRAIN_COMMAND`), and :func:`rotation_order` (how a class's turn is encoded).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.checks import as_int
from sgbot.scene.boxes import symmetry_of

__all__ = [
    "POS_SCALE",
    "CLOUD_SCALE",
    "DEFAULT_CHECKPOINT",
    "SHIPPED_CHECKPOINT",
    "TRAIN_COMMAND",
    "TRAIN_THREADS",
    "FORMAT",
    "FORMAT_VERSION",
    "N_FEATURES",
    "StructFormerUnavailable",
    "StructFormerConfig",
    "StructFormerTrainConfig",
    "rotation_order",
]

#: Metres per unit of the relative positions the model sees and predicts.
POS_SCALE = 0.3
#: Metres per unit of the object clouds and box extents the model sees.
CLOUD_SCALE = 0.15
#: Where the checkpoint is looked for by default (as ``sgbot train``'s default ``--out`` folder).
DEFAULT_CHECKPOINT = "sgbot-models/structformer.pt"
#: The checkpoint shipped with the package (trained by the recipe in docs/evaluation.md); used when
#: :data:`DEFAULT_CHECKPOINT` does not exist in the working folder.
SHIPPED_CHECKPOINT = Path(__file__).resolve().parents[2] / "weights" / "structformer.pt"
#: The command that makes the checkpoint.
TRAIN_COMMAND = "sgbot baseline-train structformer --data DIR --out FILE"
#: torch threads of :func:`~sgbot.baselines.structformer.recipe.train_structformer_on_dataset` (this small
#: model is fastest on one).
TRAIN_THREADS = 1
FORMAT = "sgbot-baseline"
FORMAT_VERSION = 1
KIND = "structformer"
SAMPLES_VERSION = 2  # the layout of the cached samples (clouds in the observed box frame)
N_BASE = 8  # placement features besides the heading pair
N_FEATURES = N_BASE + 2
N_OUTPUTS = 6


class StructFormerUnavailable(FileNotFoundError):
    """The StructFormer checkpoint is missing or is not a StructFormer checkpoint."""


@dataclass(frozen=True)
class StructFormerConfig:
    """Model sizes (scaled down from StructFormer's d_model 256, 8 + 8 layers, to train on 2 CPU cores).

    Attributes:
        d_model: token width. heads: attention heads. layers: encoder layers.
        feedforward: width of each layer's feed-forward block. dropout: in the encoder.
        point_widths: the PointNet per-point MLP widths (the last is the pooled feature).
        points: points per object cloud given to the PointNet (the PointNet is most of a
            step's time, which grows with the points).
    """

    d_model: int = 64
    heads: int = 4
    layers: int = 3
    feedforward: int = 128
    dropout: float = 0.0
    point_widths: tuple[int, ...] = (32, 64, 128)
    points: int = 128

    def __post_init__(self) -> None:
        for name in ("d_model", "heads", "layers", "feedforward", "points"):
            as_int(getattr(self, name), f"StructFormerConfig.{name}", minimum=1)
        if self.d_model % self.heads:
            raise ValueError(
                f"StructFormerConfig.heads: must divide d_model ({self.d_model}), got {self.heads}"
            )
        if not (0.0 <= self.dropout < 1.0):
            raise ValueError(f"StructFormerConfig.dropout: expected a number in [0, 1), got {self.dropout!r}")
        w = tuple(self.point_widths)
        if not w or any(isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < 1 for x in w):
            raise ValueError(
                f"StructFormerConfig.point_widths: expected ints >= 1, got {self.point_widths!r}"
            )
        object.__setattr__(self, "point_widths", tuple(int(x) for x in w))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["point_widths"] = list(self.point_widths)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> StructFormerConfig:
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"config: unknown StructFormerConfig keys {sorted(unknown)}")
        kw = dict(d)
        if "point_widths" in kw:
            kw["point_widths"] = tuple(kw["point_widths"])
        return cls(**kw)


@dataclass(frozen=True)
class StructFormerTrainConfig:
    """Training settings.

    Attributes:
        epochs: passes over the training scenes. batch_size: scenes per step.
        lr: Adam learning rate (cosine decay to ``lr * 0.05`` over the run). weight_decay: Adam's.
        rotation_weight: weight of the rotation term of the loss.
        yaw_augment: probability that a non-anchor object's observed heading feature is replaced
            by a random one (its goal heading does not depend on where it pointed before).
        flip: probability that a non-anchor object's box frame is turned by pi (its cloud turns
            by pi in that frame and its goal heading by pi).
        jitter: standard deviation of the noise added to the cloud points, metres.
        grad_clip: gradient norm clip (0: none).
        val_fraction: share of the training scenes held out to report a validation loss.
        goal_sources: the scenes' ``goal_source`` values trained on (``()``: all).
        seed: seed of everything random in training.
    """

    epochs: int = 60
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 1e-4
    rotation_weight: float = 1.0
    yaw_augment: float = 0.5
    flip: float = 0.5
    jitter: float = 0.001
    grad_clip: float = 1.0
    val_fraction: float = 0.05
    goal_sources: tuple[str, ...] = ("commonsense",)
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size"):
            as_int(getattr(self, name), f"StructFormerTrainConfig.{name}", minimum=1)
        for name in ("lr", "weight_decay", "rotation_weight", "jitter", "grad_clip"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"StructFormerTrainConfig.{name}: expected a finite number >= 0, got {v!r}")
        for name in ("yaw_augment", "flip"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ValueError(
                    f"StructFormerTrainConfig.{name}: expected a probability in [0, 1], got {v!r}"
                )
        if not (isinstance(self.val_fraction, (int, float)) and 0.0 <= self.val_fraction < 1.0):
            raise ValueError(
                f"StructFormerTrainConfig.val_fraction: expected a share in [0, 1), got {self.val_fraction!r}"
            )
        object.__setattr__(self, "goal_sources", tuple(str(s) for s in self.goal_sources))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["goal_sources"] = list(self.goal_sources)
        return d


def rotation_order(cls: str) -> int:
    """How a class's turn is encoded: 0 no rotation target (a body of revolution), 2 for boxes
    (the same turned by pi), 1 otherwise (:data:`sgbot.scene.boxes.SYMMETRY`)."""
    kind = symmetry_of(vocab.normalise_class(cls))
    return {"z": 0, "d2": 2}.get(kind, 1)
