"""The settings of a training run: :class:`TrainConfig` (one model's optimisation),
:class:`PartialSettings` (how B's partial clouds are cut), the shipped sizes and schedules
(:data:`DEFAULT_SHAPE`, :data:`SHAPE_TRAIN`, ...), the whole :class:`Recipe`, and the defaults of
:func:`~sgbot.imagine.train.recipe.run_recipe` and :func:`~sgbot.imagine.train.measure.evaluate`.

Plain data, no torch: the command line reads the defaults its help shows from here.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from sgbot.base.checks import as_int, as_int_or_none
from sgbot.imagine.nets.atlas_config import AtlasConfig
from sgbot.imagine.nets.graph_config import GraphConfig

__all__ = [
    "TrainConfig",
    "SHAPE_TRAIN",
    "PRIOR_TRAIN",
    "GRAPH_TRAIN",
    "PartialSettings",
    "DEFAULT_SHAPE",
    "DEFAULT_PRIOR",
    "DEFAULT_GRAPH",
    "Recipe",
    "RECIPE_WORKERS",
    "RECIPE_THREADS",
    "EVALUATE_NOVEL_PER_CLASS",
    "EVALUATE_SEED",
]

#: Defaults of :func:`~sgbot.imagine.train.recipe.run_recipe`: processes, and torch threads of the worker.
RECIPE_WORKERS = 2
RECIPE_THREADS = 1
#: Defaults of :func:`~sgbot.imagine.train.measure.evaluate`: novel library instances per class for A, seed.
EVALUATE_NOVEL_PER_CLASS = 3
EVALUATE_SEED = 0


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings (stored in the checkpoint; a resumed run must use the same).

    Attributes:
        epochs: passes over the training items.
        batch_size: items per step.
        lr: Adam learning rate.
        lr_decay_epoch: from this epoch on the rate is ``lr * lr_decay`` (None: constant).
        lr_decay: the factor.
        grad_clip: gradient-norm clip (0: none).
        seed: seed of the data order and of every random draw.
        checkpoint_every: steps between checkpoints (the last step always writes one).
    """

    epochs: int = 10
    batch_size: int = 16
    lr: float = 1e-3
    lr_decay_epoch: int | None = None
    lr_decay: float = 0.1
    grad_clip: float = 0.0
    seed: int = 0
    checkpoint_every: int = 200

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "checkpoint_every"):
            as_int(getattr(self, name), f"TrainConfig.{name}", minimum=1)
        if not (isinstance(self.lr, (int, float)) and math.isfinite(self.lr) and self.lr > 0):
            raise ValueError(f"TrainConfig.lr: expected a finite number > 0, got {self.lr!r}")
        as_int_or_none(self.lr_decay_epoch, "TrainConfig.lr_decay_epoch", minimum=0)
        if self.grad_clip < 0:
            raise ValueError(f"TrainConfig.grad_clip: expected >= 0, got {self.grad_clip!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def identity(self) -> dict[str, Any]:
        """The settings a resumed run must share (all but ``checkpoint_every``)."""
        d = self.to_dict()
        d.pop("checkpoint_every")
        return d

    def lr_at(self, epoch: int) -> float:
        if self.lr_decay_epoch is not None and epoch >= self.lr_decay_epoch:
            return self.lr * self.lr_decay
        return self.lr


#: Default recipes (the shipped weights; sizes and the time arithmetic in docs/models.md).
SHAPE_TRAIN = TrainConfig(
    epochs=240, batch_size=16, lr=1e-3, lr_decay_epoch=180, seed=0, checkpoint_every=200
)


PRIOR_TRAIN = TrainConfig(epochs=6, batch_size=16, lr=1e-3, lr_decay_epoch=5, seed=0, checkpoint_every=200)


GRAPH_TRAIN = TrainConfig(
    epochs=60, batch_size=8, lr=5e-4, lr_decay_epoch=45, grad_clip=5.0, seed=0, checkpoint_every=500
)


@dataclass(frozen=True)
class PartialSettings:
    """How a partial cloud is cut out of the views (recorded with B's data hash).

    The defaults are those of :func:`sgbot.observe.observe` (what the imagination stage is
    given at run time), so B learns on clouds like the ones it will see.

    Attributes:
        erode_pixels: mask erosion against flying pixels at borders (sgbot.backproject).
        keep_fraction: a view where erosion would keep less than this share of an object's
            points (a thin fork, a spoon handle) takes the object without erosion.
        depth_range: metres kept along the optical axis (authors: 0.2-1.8).
        outlier_k, outlier_std: statistical outlier removal (k neighbours, std ratio).
        voxel: voxel size (metres) of the fused cloud (0: none).
        min_points: clouds with fewer points are dropped (not observed).
        max_points: :func:`collect_partials` keeps a seeded random subset of at most this many
            points per cloud (B samples 512 per step; a random subset of a random subset is a
            random subset), which keeps the cache and the memory small.
    """

    erode_pixels: int = 1
    keep_fraction: float = 0.5
    depth_range: tuple[float, float] = (0.2, 1.8)
    outlier_k: int = 16
    outlier_std: float = 2.0
    voxel: float = 0.003
    min_points: int = 10
    max_points: int = 2048

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["depth_range"] = list(self.depth_range)
        return d


#: Shipped sizes (docs/models.md explains each change from the authors').
DEFAULT_SHAPE = AtlasConfig(
    input_points=512,
    encoder_widths=(64, 128, 1024),
    code_dim=128,
    patches=25,
    decoder_widths=(130, 65, 32),
    train_points_per_patch=20,
)


DEFAULT_PRIOR = DEFAULT_SHAPE


DEFAULT_GRAPH = GraphConfig(frame="centroid")


@dataclass(frozen=True)
class Recipe:
    """Every setting of a training run."""

    shape: AtlasConfig = DEFAULT_SHAPE
    shape_train: TrainConfig = SHAPE_TRAIN
    prior: AtlasConfig = DEFAULT_PRIOR
    prior_train: TrainConfig = PRIOR_TRAIN
    graph: GraphConfig = DEFAULT_GRAPH
    graph_train: TrainConfig = GRAPH_TRAIN
    partial: PartialSettings = field(default_factory=PartialSettings)

    def with_epochs(
        self, atlas: int | None = None, prior: int | None = None, graph: int | None = None
    ) -> Recipe:
        """A copy with other epoch counts (the lr decay epoch scaled along)."""

        def scaled(t: TrainConfig, e: int | None) -> TrainConfig:
            if e is None:
                return t
            dec = None if t.lr_decay_epoch is None else int(round(t.lr_decay_epoch * e / t.epochs))
            return replace(t, epochs=int(e), lr_decay_epoch=dec)

        return replace(
            self,
            shape_train=scaled(self.shape_train, atlas),
            prior_train=scaled(self.prior_train, prior),
            graph_train=scaled(self.graph_train, graph),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "shape": self.shape.to_dict(),
            "shape_train": self.shape_train.to_dict(),
            "prior": self.prior.to_dict(),
            "prior_train": self.prior_train.to_dict(),
            "graph": self.graph.to_dict(),
            "graph_train": self.graph_train.to_dict(),
            "partial": self.partial.to_dict(),
        }
