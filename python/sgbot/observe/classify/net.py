"""The classifier network: a small CNN on the canonical patch, joined with the size features.

:class:`ClassifierNet`: a 3 x 3 stem at the patch's resolution (a fork's tines are a pixel or two
there), three stages at strides 2, 4 and 8, each a strided 3 x 3 convolution and a 3 x 3
convolution (batch norm and ReLU after each), global average and max pooling; the scalar size
features (:data:`~sgbot.observe.classify.patches.SCALARS`) through one layer; both into a hidden
layer and the logits.  :func:`fuse_for_inference` folds the batch norms into the convolutions.
"""

from __future__ import annotations

import torch
from torch import nn

from sgbot.observe.classify.config import NetConfig
from sgbot.observe.classify.views import CHANNELS, SCALARS

__all__ = ["ClassifierNet", "bf16_supported", "fuse_for_inference"]


def _block(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)
    )


class ClassifierNet(nn.Module):
    """``forward(x (B, len(CHANNELS), h, w), scalars (B, len(SCALARS))) -> logits (B, len(classes))``."""

    def __init__(self, config: NetConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or NetConfig()
        w = [int(c) for c in cfg.widths]
        layers = [_block(len(CHANNELS), w[0])]
        for i in range(1, 4):
            layers += [_block(w[i - 1], w[i], stride=2), _block(w[i], w[i])]
        self.features = nn.Sequential(*layers)
        self.scalars = nn.Sequential(nn.Linear(len(SCALARS), cfg.scalar_width), nn.ReLU(inplace=True))
        self.head = nn.Sequential(
            nn.Linear(2 * w[3] + cfg.scalar_width, cfg.hidden),
            nn.ReLU(inplace=True),
            nn.Dropout(cfg.dropout),
            nn.Linear(cfg.hidden, len(cfg.classes)),
        )

    def forward(self, x: torch.Tensor, scalars: torch.Tensor) -> torch.Tensor:
        y = self.features(x)
        pooled = torch.cat([y.mean(dim=(2, 3)), y.amax(dim=(2, 3))], dim=1)
        return self.head(torch.cat([pooled.float(), self.scalars(scalars)], dim=1))


def bf16_supported() -> bool:
    """Whether this CPU runs bfloat16 convolutions natively (oneDNN with AVX512-BF16 or AMX)."""
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


def _fold(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> nn.Conv2d:
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    fused = nn.Conv2d(
        conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride, conv.padding, bias=True
    )
    with torch.no_grad():
        fused.weight.copy_(conv.weight * scale.view(-1, 1, 1, 1))
        bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
        fused.bias.copy_((bias - bn.running_mean) * scale + bn.bias)
    return fused


def fuse_for_inference(net: ClassifierNet) -> ClassifierNet:
    """Fold every batch norm into its convolution (in place; eval mode) and return ``net``."""
    net.eval()
    for block in net.features:
        if isinstance(block[1], nn.BatchNorm2d):
            block[0] = _fold(block[0], block[1])
            block[1] = nn.Identity()
    return net
