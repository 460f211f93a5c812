"""The StructFormer-style network: a PointNet token per object cloud, a transformer encoder, a pose head.

:class:`StructFormerNet` (sizes in :class:`~sgbot.baselines.structformer.config.StructFormerConfig`);
:func:`placement_features` makes its placement features from the base features and the observed heading,
:func:`decode_heading` the goal heading of each object from its outputs.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import nn

from sgbot.base import vocab
from sgbot.baselines.structformer.config import N_FEATURES, N_OUTPUTS, StructFormerConfig

__all__ = ["StructFormerNet", "placement_features", "decode_heading"]


class StructFormerNet(nn.Module):
    """The model (module docstring): ``forward(clouds, classes, features, mask) -> (B, M, 6)``.

    Args:
        config: the sizes (default :class:`StructFormerConfig`).  Seed torch with
            ``torch.manual_seed`` before: the initial weights are drawn here.
    """

    def __init__(self, config: StructFormerConfig | None = None) -> None:
        cfg = StructFormerConfig() if config is None else config
        if not isinstance(cfg, StructFormerConfig):
            raise ValueError(f"config: expected a StructFormerConfig, got {type(cfg).__name__}")
        super().__init__()
        self.config = config = cfg
        d = config.d_model
        widths = (3,) + tuple(config.point_widths)
        layers: list[Any] = []
        for a, b in zip(widths[:-1], widths[1:]):
            layers += [nn.Linear(a, b), nn.ReLU()]
        self.point_mlp = nn.Sequential(*layers[:-1])  # no ReLU before the max-pool
        self.point_out = nn.Linear(widths[-1], d)
        self.class_embedding = nn.Embedding(vocab.NUM_CLASSES, d)
        self.placement = nn.Sequential(nn.Linear(N_FEATURES, d), nn.ReLU(), nn.Linear(d, d))
        layer = nn.TransformerEncoderLayer(
            d, config.heads, config.feedforward, config.dropout, batch_first=True, norm_first=True
        )
        self.encoder = nn.TransformerEncoder(layer, config.layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(d)
        self.head = nn.Sequential(nn.Linear(d, d), nn.ReLU(), nn.Linear(d, N_OUTPUTS))

    def forward(self, clouds: Any, classes: Any, features: Any, mask: Any) -> Any:
        """Goal poses of the object tokens.

        Args:
            clouds: ``(B, M, P, 3)`` float32 normalised object clouds.
            classes: ``(B, M)`` int64 class ids (:mod:`sgbot.base.vocab`).
            features: ``(B, M, N_FEATURES)`` float32 placement features.
            mask: ``(B, M)`` bool, True for real objects (False: padding).

        Returns:
            ``(B, M, 6)``: goal ``x, y`` relative to the anchor (/ POS_SCALE), the goal
            heading ``psi`` of the long side as an axis ``sin 2 psi, cos 2 psi`` and as a
            direction ``sin psi, cos psi`` (padding rows are meaningless).
        """
        if clouds.dim() != 4 or clouds.shape[-1] != 3:
            raise ValueError(f"clouds: expected (B, M, P, 3), got {tuple(clouds.shape)}")
        B, M = clouds.shape[:2]
        if (
            tuple(classes.shape) != (B, M)
            or tuple(mask.shape) != (B, M)
            or tuple(features.shape) != (B, M, N_FEATURES)
        ):
            raise ValueError(
                f"classes, mask: expected ({B}, {M}), features ({B}, {M}, {N_FEATURES}); got "
                f"{tuple(classes.shape)}, {tuple(mask.shape)}, {tuple(features.shape)}"
            )
        pooled = self.point_mlp(clouds).amax(dim=2)
        tokens = self.point_out(pooled) + self.class_embedding(classes) + self.placement(features)
        out = self.encoder(tokens, src_key_padding_mask=~mask)
        return self.head(self.norm(out))


def placement_features(base: Any, yaw: Any) -> Any:
    """The ``(..., N_FEATURES)`` placement features: the base features and the observed heading
    ``yaw`` as ``sin 2 yaw, cos 2 yaw``."""
    return torch.cat([base, torch.sin(2 * yaw)[..., None], torch.cos(2 * yaw)[..., None]], dim=-1).float()


def decode_heading(pred: Any, order: Any) -> Any:
    """The goal heading ``psi`` (radians) from the outputs: the axis from ``sin 2 psi, cos 2 psi``;
    for order 1 the end of the axis that agrees with the direction output."""
    a = torch.atan2(pred[..., 2], pred[..., 3]) / 2
    agree = torch.cos(a) * pred[..., 5] + torch.sin(a) * pred[..., 4]
    flip = (order == 1) & (agree < 0)
    return torch.where(flip, a + math.pi, a)
