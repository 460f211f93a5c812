"""Triplet graph convolutions (sg2im / Graph-to-3D), the building block of :mod:`.graph2box`.

For every edge an MLP over ``[subject, predicate, object]`` features gives new subject,
predicate and object vectors; each node averages the vectors of the edges it takes part in and
a second MLP maps the average to the node's new feature (residual when the sizes agree).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

__all__ = ["mlp", "TripletConv", "TripletGCN"]


def mlp(dims: Sequence[int], final_relu: bool) -> nn.Sequential:
    """Linear layers of sizes ``dims`` with ReLUs between them (and after the last with ``final_relu``)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(dims[:-1], dims[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(dims) - 2 or final_relu:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class TripletConv(nn.Module):
    """One triplet graph convolution (sg2im's GraphTripleConv with average pooling)."""

    def __init__(
        self, obj_in: int, pred_in: int, hidden: int, obj_out: int, pred_out: int, residual: bool = True
    ) -> None:
        super().__init__()
        self.hidden = hidden
        self.pred_out = pred_out
        self.net1 = mlp([2 * obj_in + pred_in, hidden, 2 * hidden + pred_out], final_relu=True)
        self.net2 = mlp([hidden, hidden, obj_out], final_relu=True)
        self.residual = residual and obj_in == obj_out

    def forward(
        self, obj: torch.Tensor, pred: torch.Tensor, edges: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        s, o = edges[:, 0], edges[:, 1]
        t = self.net1(torch.cat([obj[s], pred, obj[o]], dim=1))
        h, p = self.hidden, self.pred_out
        new_s, new_p, new_o = t[:, :h], t[:, h : h + p], t[:, h + p :]
        pooled = obj.new_zeros((obj.shape[0], h))
        pooled = pooled.index_add(0, s, new_s).index_add(0, o, new_o)
        count = obj.new_zeros(obj.shape[0]).index_add(0, s, torch.ones_like(s, dtype=obj.dtype))
        count = count.index_add(0, o, torch.ones_like(o, dtype=obj.dtype)).clamp(min=1.0)
        out = self.net2(pooled / count.unsqueeze(1))
        if self.residual:
            out = out + obj
        return out, new_p


class TripletGCN(nn.Module):
    """``layers`` triplet convolutions: node ``(N, obj_in)`` and edge ``(E, pred_in)`` features
    with ``edges (E, 2)`` [subject, object] indices -> ``(N, hidden)``, ``(E, hidden)``."""

    def __init__(self, obj_in: int, pred_in: int, hidden: int, layers: int) -> None:
        super().__init__()
        convs = []
        for i in range(layers):
            convs.append(
                TripletConv(
                    obj_in if i == 0 else hidden, pred_in if i == 0 else hidden, hidden, hidden, hidden
                )
            )
        self.convs = nn.ModuleList(convs)

    def forward(
        self, obj: torch.Tensor, pred: torch.Tensor, edges: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        for conv in self.convs:
            obj, pred = conv(obj, pred, edges)
        return obj, pred
