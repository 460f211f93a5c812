"""The settings of Graph-to-3D (:class:`GraphConfig`), stored in every checkpoint.

Plain data, no torch: the command line and the recipe read the defaults from here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

from sgbot.base.checks import as_int

__all__ = ["FRAMES", "GraphConfig"]


#: Frames of the training targets' box centres (:attr:`GraphConfig.frame`).
FRAMES = ("table", "centroid")


@dataclass(frozen=True)
class GraphConfig:
    """Sizes and loss weights of :class:`~sgbot.imagine.nets.graph2box.Graph2Box` (stored in
    every checkpoint; the authors' values in brackets).

    Attributes:
        embed_dim: class / relation embedding size [128].
        hidden_dim: GCN hidden and output size [512].
        layers: triplet-GCN layers per block (encoder branches, shared, decoder branches) [5].
        latent_dim: ``z`` per node [256 = 128 box + 128 shape].
        code_dim: size of alpha and beta (must match the auto-encoders) [128].
        use_prior: condition the decoder on beta (False = SG-Bot-dummy).
        prior_scale: also give ``log(scale)`` of the normalised partial cloud (the observed size).
        yaw_bins: yaw classes [Graph-to-3D: 24].
        kl_weight: weight of the KL term [0.1].
        box_weight, shape_weight, yaw_weight: weights of the reconstruction terms [1, 1, -].
        relation_weight: weight of the relation hinge loss
            (:meth:`~sgbot.imagine.nets.graph2box.Graph2Box.relation_loss`; our stand-in for the
            authors' box-relation discriminator, weight 0.1 there).
        relation_margin: metres the hinge asks beyond each relation test.
        overlap_weight: weight of the footprint-overlap hinge between objects of a scene
            (:meth:`~sgbot.imagine.nets.graph2box.Graph2Box.overlap_loss`; goal layouts never
            overlap).
        prior_weight: weight of the same two hinges on a second decoding with ``z ~ N(0, I)``
            (no reconstruction target): test-time ``z`` is a sample, not an encoding, so the
            decoder is taught that any ``z`` must give a valid layout.
        mirror_augment: in training, mirror each goal scene left-right and/or front-back with
            probability ``mirror_probability`` each, swapping left/right and front/behind edges
            (so the model must read the edges instead of the classes; see
            :func:`~sgbot.imagine.nets.graph_data.mirror_sample`).
        mirror_probability: that probability [0, 1] (default 1/2).  Mirroring also hides the
            side the dataset's solver prefers for an object the graph leaves free (a spoon that is
            only "in front of the plate"), so less than 1/2 trades edge-reading for that bias.
        frame: where the training targets' ``(cx, cy)`` are measured from: ``"table"`` (the
            table centre, as the authors do) or ``"centroid"`` (the mean ``(cx, cy)`` of the
            scene's objects).  The decoder sees no positions, so it cannot know where on the
            table a goal scene stands; with ``"table"`` that spread (the anchor keeps its random
            initial place) is noise in every target, with ``"centroid"`` only the layout itself
            is learnt.  Either way the imagination moves the scene onto the observed anchor
            afterwards (:func:`sgbot.imagine.fixups.anchor_scene`).
    """

    embed_dim: int = 64
    hidden_dim: int = 128
    layers: int = 3
    latent_dim: int = 64
    code_dim: int = 128
    use_prior: bool = True
    prior_scale: bool = True
    yaw_bins: int = 24
    kl_weight: float = 0.1
    box_weight: float = 1.0
    shape_weight: float = 1.0
    yaw_weight: float = 0.5
    relation_weight: float = 1.0
    relation_margin: float = 0.005
    overlap_weight: float = 1.0
    prior_weight: float = 1.0
    mirror_augment: bool = True
    mirror_probability: float = 0.5
    frame: str = "table"

    def __post_init__(self) -> None:
        for name in ("embed_dim", "hidden_dim", "layers", "latent_dim", "code_dim", "yaw_bins"):
            as_int(getattr(self, name), f"GraphConfig.{name}", minimum=1)
        for name in (
            "kl_weight",
            "box_weight",
            "shape_weight",
            "yaw_weight",
            "relation_weight",
            "relation_margin",
            "overlap_weight",
            "prior_weight",
        ):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"GraphConfig.{name}: expected a finite number >= 0, got {v!r}")
        for name in ("use_prior", "prior_scale", "mirror_augment"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"GraphConfig.{name}: expected a bool, got {getattr(self, name)!r}")
        p = self.mirror_probability
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not (0.0 <= p <= 1.0):
            raise ValueError(f"GraphConfig.mirror_probability: expected a number in [0, 1], got {p!r}")
        if self.frame not in FRAMES:
            raise ValueError(f"GraphConfig.frame: expected one of {FRAMES}, got {self.frame!r}")

    @property
    def prior_dim(self) -> int:
        """Per-node prior features given to the decoder (0 for the dummy variant)."""
        if not self.use_prior:
            return 0
        return self.code_dim + (1 if self.prior_scale else 0)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> GraphConfig:
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"GraphConfig: unknown keys {sorted(unknown)}")
        return cls(**dict(d))
