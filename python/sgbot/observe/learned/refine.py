"""The learned segmenter's second pass: object masks at the frame's full resolution.

The network (:class:`~sgbot.observe.learned.net.SegmenterNet`) works at 320 x 240 for the dataset's
640 x 480 renders; a fork's or a teaspoon's handle is 1-2 working pixels wide there, and of the
cutlery pixels it misses, its background probability is 0.4-0.9: no threshold on the upsampled map
gets them back.  The :class:`RefinerNet` looks at the frame itself: per full-resolution pixel the
colour, the relief of the depth above its surroundings, depth validity and the first pass's object
logit (upsampled), through three 3 x 3 convolutions (dilations 1, 2, 4: a 15 px neighbourhood) whose
output is *added* to that logit.  It sees the thin parts the first pass smeared out and trims the
edges it leaned outwards; it does not name or separate objects (the first pass's instances keep
their ids, :func:`assign_to_instances` spreads them over the refined pixels).

It runs only on boxes around the first pass's object pixels (plus a margin, :func:`refine_boxes`), so
its cost follows the objects' area, not the frame's.  Trained by :mod:`~sgbot.observe.learned.refine_train` on the
first pass's outputs for the dataset's training renders (the first pass frozen).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn

from sgbot.observe.learned.config import RefinerConfig
from sgbot.observe.learned.net import fuse_for_inference

__all__ = [
    "REFINE_FEATURES",
    "RefinerNet",
    "refine_features",
    "object_logit",
    "refine_boxes",
    "assign_to_instances",
    "load_refiner",
]

#: Input channels of the refiner, in order.
REFINE_FEATURES: tuple[str, ...] = ("r", "g", "b", "valid", "relief", "coarse")

#: The first pass's object logit is clipped to +-this before it enters (and is added back).
_LOGIT_CLIP = 8.0
_LOGIT_UNIT = 4.0
#: Relief: depth minus its mean over this window (valid pixels), in units of ``_RELIEF_UNIT_M``.
_RELIEF_WINDOW = 15
_RELIEF_UNIT_M = 0.005
#: The refiner runs on the box of the first pass's object pixels above this probability, grown by
#: ``_MARGIN`` pixels (what its receptive field and a lost handle's length need).
_REGION_PROBABILITY = 0.05
_MARGIN = 24


def _block(cin: int, cout: int, dilation: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, padding=dilation, dilation=dilation, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class RefinerNet(nn.Module):
    """``forward(x)``: (B, 6, H, W) :func:`refine_features` -> (B, 1, H, W) refined object logits
    (the input's first-pass logit plus a learned correction)."""

    def __init__(self, config: RefinerConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or RefinerConfig()
        widths = [len(REFINE_FEATURES)] + [int(cfg.width)] * len(cfg.dilations)
        self.body = nn.Sequential(
            *[_block(widths[i], widths[i + 1], int(d)) for i, d in enumerate(cfg.dilations)]
        )
        self.out = nn.Conv2d(int(cfg.width), 1, 1)
        with torch.no_grad():  # start as the identity: the first pass's logit unchanged
            self.out.weight.zero_()
            self.out.bias.zero_()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        coarse = x[:, -1:] * _LOGIT_UNIT
        return coarse + self.out(self.body(x))


def object_logit(object_probability: np.ndarray) -> np.ndarray:
    """The clipped logit (H, W) float32 of an object probability map."""
    p = np.clip(np.asarray(object_probability, dtype=np.float32), 1e-4, 1 - 1e-4)
    return np.clip(np.log(p / (1 - p)), -_LOGIT_CLIP, _LOGIT_CLIP).astype(np.float32)


def refine_features(rgb: np.ndarray, depth: np.ndarray, logit: np.ndarray) -> np.ndarray:
    """The refiner's input (6, H, W) float32 (:data:`REFINE_FEATURES`).

    Args:
        rgb: (H, W, 3) uint8 (or float 0..255) at the frame's resolution.
        depth: (H, W) metres, 0 / NaN where there is none.
        logit: (H, W) the first pass's object logit at that resolution (:func:`object_logit`).
    """
    depth = np.asarray(depth, dtype=np.float32)
    valid = (np.isfinite(depth) & (depth > 0)).astype(np.float32)
    filled = np.where(valid > 0, depth, 0.0).astype(np.float32)
    k = (_RELIEF_WINDOW, _RELIEF_WINDOW)
    num = cv2.boxFilter(filled, -1, k, borderType=cv2.BORDER_REPLICATE)
    den = cv2.boxFilter(valid, -1, k, borderType=cv2.BORDER_REPLICATE)
    relief = np.clip((num / np.maximum(den, 1e-6) - filled) / _RELIEF_UNIT_M * valid, -3.0, 3.0)
    colour = (np.asarray(rgb, dtype=np.float32).transpose(2, 0, 1) / 255.0 - 0.45) / 0.25
    coarse = np.clip(logit, -_LOGIT_CLIP, _LOGIT_CLIP) / _LOGIT_UNIT
    out = np.concatenate([colour, (valid * 2.0 - 1.0)[None], relief[None], coarse[None]])
    return out.astype(np.float32, copy=False)


def refine_boxes(object_probability: np.ndarray) -> list[tuple[int, int, int, int]]:
    """``[(y0, y1, x0, x1)]``: the boxes the refiner runs on, one per connected group of the first
    pass's object pixels (probability above ``_REGION_PROBABILITY``) grown by ``_MARGIN`` pixels
    (what a lost handle's length and the receptive field need), if the group holds a pixel above
    one half (else no instance could take what the refiner finds there); none when it saw nothing.
    Separate boxes, not one around everything: a third of the pixels on the dataset's frames."""
    seen = (np.asarray(object_probability) > _REGION_PROBABILITY).astype(np.uint8)
    if not seen.any():
        return []
    grown = cv2.dilate(seen, np.ones((2 * _MARGIN + 1, 2 * _MARGIN + 1), np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(grown, connectivity=8)
    # a group without one pixel the first pass holds for an object makes no instance to join
    holds = np.bincount(labels[np.asarray(object_probability) > 0.5], minlength=count) > 0
    return [
        (int(y), int(y + h), int(x), int(x + w))
        for k, (x, y, w, h) in enumerate(stats[:count, :4].tolist())
        if k > 0 and holds[k]
    ]


def assign_to_instances(ids: np.ndarray, foreground: np.ndarray, steps: int = 64) -> np.ndarray:
    """The (H, W) instance ids ``ids`` (0 = none) on the refined ``foreground``: ids off it are
    dropped, and foreground pixels without one take the id that reaches them first when every
    instance grows through the foreground one pixel a step (a handle the first pass lost goes to
    the bowl of its spoon). Foreground that no instance reaches in ``steps`` steps stays 0."""
    out = np.where(foreground, ids, 0).astype(np.int32)
    todo = foreground & (out == 0)
    kernel = np.ones((3, 3), np.uint8)
    for _ in range(int(steps)):
        if not todo.any():
            break
        grown = cv2.dilate(out.astype(np.float32), kernel).astype(np.int32)
        # where two instances meet, dilate takes the larger id; ties are rare and on the boundary
        take = todo & (grown > 0)
        if not take.any():
            break
        out[take] = grown[take]
        todo &= ~take
    return out


def load_refiner(doc: Mapping[str, Any], *, argument: str = "weights") -> RefinerNet:
    """The refiner of a weights file's ``"refiner"`` entry, batch norms folded (eval mode).

    Raises:
        ValueError: naming ``argument`` when the entry's config or state dict do not fit.
    """
    try:
        config = RefinerConfig.from_dict(doc["config"])
        net = RefinerNet(config)
        net.load_state_dict(doc["model"])
    except (KeyError, TypeError, RuntimeError) as exc:
        raise ValueError(f"{argument}: its refiner entry does not fit: {str(exc).splitlines()[0]}") from None
    return fuse_for_inference(net)
