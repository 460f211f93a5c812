"""The graph model's inputs and targets: yaw bins, batches of graphs and mirrored samples.

* :func:`yaw_to_bins` / :func:`bins_to_yaw`: bin ``k`` of ``bins`` covers
  ``[-pi + k d - d/2, -pi + k d + d/2)`` with ``d = 2 pi / bins``; the offset is in bin widths.
* :class:`GraphBatch`: several graph samples (the mappings of
  :func:`sgbot.imagine.train.samples.graph_sample`) as one disjoint graph of tensors.
* :func:`mirror_sample`: the training augmentation that mirrors a goal scene left-right and/or
  front-back and swaps the relations to match.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from sgbot.base import vocab

__all__ = ["yaw_to_bins", "bins_to_yaw", "GraphBatch", "mirror_sample"]


def _wrap(yaw: torch.Tensor) -> torch.Tensor:
    return torch.remainder(yaw + math.pi, 2 * math.pi) - math.pi


def yaw_to_bins(yaw: torch.Tensor, bins: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``(bin index (long), offset in bin widths in [-0.5, 0.5))`` of yaw angles (radians)."""
    d = 2 * math.pi / bins
    u = (_wrap(torch.as_tensor(yaw, dtype=torch.float32)) + math.pi) / d  # in [0, bins)
    k = torch.floor(u + 0.5)
    off = u - k
    return torch.remainder(k, bins).long(), off


def bins_to_yaw(k: torch.Tensor, offset: torch.Tensor, bins: int) -> torch.Tensor:
    """Inverse of :func:`yaw_to_bins`: yaw in ``[-pi, pi)`` radians."""
    d = 2 * math.pi / bins
    return _wrap(-math.pi + (k.to(offset.dtype) + offset) * d)


@dataclass
class GraphBatch:
    """Several graphs as one disjoint graph (node indices offset per graph).

    Attributes (N nodes, E edges in total):
        classes: ``(N,)`` long class ids.
        triples: ``(E, 3)`` long ``[subject index, relation id, object index]``.
        graph_index: ``(N,)`` long, which graph each node belongs to.
        obj_mask: ``(N,)`` bool, object nodes (not the root, not the table).
        boxes: ``(N, 6)`` float table-relative ``[l, w, h, cx, cy, cz]`` metres (targets; zeros
            where unknown).
        yaw: ``(N,)`` float radians.
        alpha: ``(N, C)`` float shape codes of A (targets; zeros for non-objects).
        beta: ``(N, C)`` float shape priors of B (zeros where none).
        log_scale: ``(N,)`` float ``log(scale / 1 m)`` of the normalised partial cloud.
        has_prior: ``(N,)`` bool, beta observed.
    """

    classes: torch.Tensor
    triples: torch.Tensor
    graph_index: torch.Tensor
    obj_mask: torch.Tensor
    boxes: torch.Tensor
    yaw: torch.Tensor
    alpha: torch.Tensor
    beta: torch.Tensor
    log_scale: torch.Tensor
    has_prior: torch.Tensor

    @property
    def num_graphs(self) -> int:
        return int(self.graph_index.max().item()) + 1 if self.graph_index.numel() else 0

    @classmethod
    def collate(cls, samples: Sequence[Mapping[str, np.ndarray]]) -> GraphBatch:
        """Join samples (mappings with the attribute names above, numpy arrays, one graph each)."""
        if not samples:
            raise ValueError("samples: expected at least one graph")
        off = 0
        parts: dict[str, list[np.ndarray]] = {k: [] for k in cls.__dataclass_fields__}
        for g, s in enumerate(samples):
            n = len(s["classes"])
            t = np.asarray(s["triples"], dtype=np.int64).reshape(-1, 3).copy()
            t[:, 0] += off
            t[:, 2] += off
            parts["triples"].append(t)
            parts["graph_index"].append(np.full(n, g, dtype=np.int64))
            for k in ("classes", "obj_mask", "boxes", "yaw", "alpha", "beta", "log_scale", "has_prior"):
                parts[k].append(np.asarray(s[k]))
            off += n
        cat = {k: np.concatenate(v, axis=0) for k, v in parts.items()}
        return cls(
            classes=torch.from_numpy(cat["classes"].astype(np.int64)),
            triples=torch.from_numpy(cat["triples"]),
            graph_index=torch.from_numpy(cat["graph_index"]),
            obj_mask=torch.from_numpy(cat["obj_mask"].astype(bool)),
            boxes=torch.from_numpy(cat["boxes"].astype(np.float32)),
            yaw=torch.from_numpy(cat["yaw"].astype(np.float32)),
            alpha=torch.from_numpy(cat["alpha"].astype(np.float32)),
            beta=torch.from_numpy(cat["beta"].astype(np.float32)),
            log_scale=torch.from_numpy(cat["log_scale"].astype(np.float32)),
            has_prior=torch.from_numpy(cat["has_prior"].astype(bool)),
        )


_REL = {name: i for i, name in enumerate(vocab.RELATIONS)}
_SWAP_X = np.arange(vocab.NUM_RELATIONS)
_SWAP_X[[_REL["left"], _REL["right"]]] = [_REL["right"], _REL["left"]]
_SWAP_Y = np.arange(vocab.NUM_RELATIONS)
_SWAP_Y[[_REL["front"], _REL["behind"]]] = [_REL["behind"], _REL["front"]]


def mirror_sample(sample: Mapping[str, np.ndarray], *, x: bool, y: bool) -> dict[str, np.ndarray]:
    """A goal-scene sample mirrored about the origin of its frame (the table centre, or the
    scene centroid with :attr:`~sgbot.imagine.nets.graph_config.GraphConfig.frame`
    ``"centroid"``): ``x`` negates ``cx`` and swaps left/right edges, ``y`` negates ``cy`` and
    swaps front/behind.  Yaw, sizes, alpha and beta are kept: the mirrored layout holds the same
    objects in their usual orientation, and every relation test gives the swapped relation on the
    mirrored boxes (the yawed footprints' axis-aligned extents do not change)."""
    out = dict(sample)
    if not (x or y):
        return out
    boxes = np.array(sample["boxes"], copy=True)
    t = np.array(sample["triples"], copy=True)
    if x:
        boxes[:, 3] *= -1
        t[:, 1] = _SWAP_X[t[:, 1]]
    if y:
        boxes[:, 4] *= -1
        t[:, 1] = _SWAP_Y[t[:, 1]]
    out["boxes"], out["triples"] = boxes, t
    return out
