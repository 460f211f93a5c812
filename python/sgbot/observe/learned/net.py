"""The learned segmenter's network: a compact encoder-decoder with semantic, centre and offset heads.

A Panoptic-DeepLab-lite for small objects on a table (:class:`SegmenterNet`):

* a stem of one 3 x 3 convolution at the working resolution (the dataset's renders at 320 x 240),
  then four stages at strides 2, 4, 8 and 16, each a strided 3 x 3 convolution and a 3 x 3
  convolution (the last also a dilated one: the context that tells a plate from a bowl);
* an FPN-like decoder: 1 x 1 laterals into ``decoder`` channels, top-down bilinear upsampling and
  one 3 x 3 convolution per level, up to stride 2;
* the last layer at the working resolution adds the decoder's output (narrowed to ``head`` channels,
  then upsampled) to the stem's features (thin cutlery, 2 px wide at 320 x 240, lives there) through
  1 x 1 convolutions, then two branches (classes; instances) of a depthwise 3 x 3 and a 1 x 1
  convolution, and three 1 x 1 heads: semantic logits over ``classes`` (background first), an
  instance-centre heatmap (1) and the offset from each pixel to its instance's centre (2: dy, dx,
  in ``offset_scale`` working pixels).

Every convolution is followed by batch norm and ReLU; :func:`fuse_for_inference` folds the batch
norms into the convolutions for the shipped model's speed.
"""

from __future__ import annotations

from typing import TypeVar

import torch
import torch.nn.functional as F
from torch import nn

from sgbot.observe.learned.config import NetConfig
from sgbot.observe.learned.features import FEATURES

__all__ = ["SegmenterNet", "fuse_for_inference"]


def _block(
    cin: int, cout: int, *, stride: int = 1, dilation: int = 1, groups: int = 1, k: int = 3
) -> nn.Sequential:
    pad = dilation * (k // 2)
    return nn.Sequential(
        nn.Conv2d(cin, cout, k, stride, padding=pad, dilation=dilation, groups=groups, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


def _up(x: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    return F.interpolate(x, size=like.shape[-2:], mode="bilinear", align_corners=False)


class SegmenterNet(nn.Module):
    """The network of :mod:`sgbot.observe.learned.net`.

    ``forward(x)`` takes (B, 9, h, w) features (:func:`~sgbot.observe.learned.features.input_features`,
    h and w multiples of 16) and returns ``(semantic (B, C, h, w) logits, centre (B, 1, h, w),
    offset (B, 2, h, w))``.
    """

    def __init__(self, config: NetConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or NetConfig()
        w, d = [int(c) for c in cfg.widths], int(cfg.decoder)
        self.stem = _block(len(FEATURES), w[0])
        self.stages = nn.ModuleList(
            [nn.Sequential(_block(w[i], w[i + 1], stride=2), _block(w[i + 1], w[i + 1])) for i in range(4)]
        )
        self.stages[3].append(_block(w[4], w[4], dilation=2))
        self.laterals = nn.ModuleList([nn.Conv2d(w[i], d, 1) for i in range(1, 5)])
        self.smooth = nn.ModuleList([_block(d, d) for _ in range(3)])
        self.top_head = nn.Conv2d(d, cfg.head, 1)
        self.stem_head = nn.Conv2d(w[0], cfg.head, 1, bias=False)
        self.fuse = nn.Sequential(nn.BatchNorm2d(cfg.head), nn.ReLU(inplace=True))
        # one branch for the classes, one for the instances (centre and offset): sharing the last
        # layers made the instance-class loss starve the heatmap
        self.semantic_branch = nn.Sequential(
            _block(cfg.head, cfg.head, groups=cfg.head), _block(cfg.head, cfg.head, k=1)
        )
        self.instance_branch = nn.Sequential(
            _block(cfg.head, cfg.head, groups=cfg.head), _block(cfg.head, cfg.head, k=1)
        )
        self.semantic = nn.Conv2d(cfg.head, len(cfg.classes), 1)
        self.centre = nn.Conv2d(cfg.head, 1, 1)
        self.offset = nn.Conv2d(cfg.head, 2, 1)
        with torch.no_grad():  # start with a low heatmap and a background-leaning semantic head
            self.centre.bias.fill_(0.0)
            self.semantic.bias.zero_()
            self.semantic.bias[0] = 2.0

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x0 = self.stem(x)
        skips = []
        y = x0
        for stage in self.stages:
            y = stage(y)
            skips.append(y)
        top = self.laterals[3](skips[3])
        for level in (2, 1, 0):
            top = self.smooth[level](_up(top, skips[level]) + self.laterals[level](skips[level]))
        # upsample after narrowing to ``head`` channels: the full-resolution part is most of the cost
        z = self.fuse(_up(self.top_head(top), x0) + self.stem_head(x0))
        zs, zi = self.semantic_branch(z), self.instance_branch(z)
        return self.semantic(zs), self.centre(zi), self.offset(zi)


_Net = TypeVar("_Net", bound=nn.Module)


def _fold(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> nn.Conv2d:
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    fused = nn.Conv2d(
        conv.in_channels,
        conv.out_channels,
        conv.kernel_size,
        conv.stride,
        conv.padding,
        conv.dilation,
        conv.groups,
        bias=True,
    )
    with torch.no_grad():
        fused.weight.copy_(conv.weight * scale.view(-1, 1, 1, 1))
        bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
        fused.bias.copy_((bias - bn.running_mean) * scale + bn.bias)
    return fused


def fuse_for_inference(net: _Net) -> _Net:
    """Fold every batch norm that follows a convolution in a (conv, batch norm, ReLU) block into
    that convolution (in place; eval mode only) and return ``net`` (either pass's network)."""
    net.eval()
    for module in net.modules():
        if isinstance(module, nn.Sequential) and len(module) == 3 and isinstance(module[1], nn.BatchNorm2d):
            module[0] = _fold(module[0], module[1])
            module[1] = nn.Identity()
    return net
