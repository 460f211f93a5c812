"""AtlasNet shape auto-encoders A and B: PointNet encoder, square-patch decoder, chamfer loss.

SG-Bot trains two auto-encoders of the same architecture (the authors' legacy AtlasNet v1):

* **A** on full canonical object clouds (:func:`normalise_canonical`); its encoder gives the
  shape code ``alpha`` that Graph-to-3D learns to predict, its decoder ``A_D`` turns a predicted
  code back into a dense cloud.
* **B** on normalised partial clouds as the camera sees them (:func:`normalise_partial`); its
  encoder gives the shape prior ``beta`` of an observed object.

Architecture (sizes are :class:`AtlasConfig` fields; the authors' values in brackets):

* encoder: a shared per-point MLP ``3 -> widths[0] -> ... -> widths[-1]`` with ReLU
  [3-64-128-1024], a max-pool over the points, and a linear layer to ``code_dim`` [128];
  permutation invariant by construction.
* decoder: ``patches`` [25] independent MLPs; patch k maps a 2-D sample ``u`` of the unit square
  ``[0, 1]^2`` concatenated with the code to a 3-D point:
  ``[u, code] -> decoder_widths -> 3`` with ReLU and a final tanh (outputs in ``[-1, 1]^3``, the
  normalised frame) [PointGenCon: 130-130-65-32-3].  Training draws the 2-D samples uniformly
  at random; inference uses a regular grid (:func:`square_grid`), so any number of points per
  patch can be decoded from one trained model.
* loss: the symmetric chamfer distance on squared Euclidean distances,
  ``mean_i min_j |p_i - q_j|^2 + mean_j min_i |p_i - q_j|^2`` (:func:`chamfer_distance`).

Frames and units: every cloud the networks see is normalised (unit sphere); the functions
below return the centre (metres) and scale (metres per unit) that undo it.  All randomness comes
from an explicit ``torch.Generator`` or ``numpy.random.Generator``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from sgbot.imagine.nets.atlas_config import AtlasConfig

__all__ = [
    "PointNetEncoder",
    "PatchDecoder",
    "AtlasNet",
    "chamfer_distance",
    "square_grid",
    "normalise_canonical",
    "normalise_partial",
    "resample_points",
]


def _as_cloud_batch(points: Any, name: str = "points") -> torch.Tensor:
    x = torch.as_tensor(points)
    if x.ndim == 2:
        x = x.unsqueeze(0)
    if x.ndim != 3 or x.shape[-1] != 3 or x.shape[1] == 0:
        raise ValueError(
            f"{name}: expected a (B, N, 3) or (N, 3) tensor with N >= 1, got shape {tuple(x.shape)}"
        )
    if not torch.is_floating_point(x):
        x = x.float()
    return x


class PointNetEncoder(nn.Module):
    """PointNet: shared per-point MLP, max-pool, linear layer to the code.

    ``forward(points (B, N, 3)) -> code (B, code_dim)``; invariant to the order of the N points.

    When gradients are needed, the widest (last) per-point layer is evaluated without autograd
    to find, per channel, the point that wins the max-pool, and recomputed with autograd at
    those points only: ``max_i relu(W h_i + b) = relu(W h_{i*} + b)``, so the value and the
    (sub)gradient are those of the plain max-pool, at about a third of the cost (the backward
    pass through the ``(B, N, 1024)`` layer is the bulk of a training step).
    """

    def __init__(self, widths: Sequence[int] = (64, 128, 1024), code_dim: int = 128) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        prev = 3
        for w in widths:
            layers += [nn.Linear(prev, int(w)), nn.ReLU()]
            prev = int(w)
        self.point_mlp = nn.Sequential(*layers)
        self.head = nn.Linear(prev, int(code_dim))

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        x = _as_cloud_batch(points)
        if not torch.is_grad_enabled():
            # max over points of relu(W h + b) = relu(max over points of (W h + b)): relu is monotone,
            # so the last ReLU runs on (B, C) instead of (B, N, C) -- the same numbers, 2-3x faster
            body, last = self.point_mlp[:-2], self.point_mlp[-2]
            return self.head(torch.relu(last(body(x)).amax(dim=1)))
        body, last = self.point_mlp[:-2], self.point_mlp[-2]
        h = body(x)  # (B, N, C) with autograd
        with torch.no_grad():
            win = torch.nn.functional.linear(h, last.weight, last.bias).argmax(dim=1)  # (B, W)
        h_win = torch.gather(h, 1, win.unsqueeze(-1).expand(-1, -1, h.shape[-1]))  # (B, W, C)
        pooled = torch.relu((h_win * last.weight).sum(-1) + last.bias)  # (B, W)
        return self.head(pooled)


class PatchDecoder(nn.Module):
    """``patches`` MLPs, each mapping ``[u (2), code]`` to a point in ``[-1, 1]^3``.

    The weights of all patches are stacked so that one batched matrix product evaluates them;
    the code's contribution to the first layer is computed once per patch, not per point.
    ``forward(code (B, C), uv (B, K, P, 2)) -> points (B, K * P, 3)``.
    """

    def __init__(self, code_dim: int = 128, patches: int = 25, widths: Sequence[int] = (130, 65, 32)) -> None:
        super().__init__()
        self.code_dim = int(code_dim)
        self.patches = int(patches)
        dims = [int(w) for w in widths] + [3]
        k = self.patches
        h0 = dims[0]
        # first layer split into its uv (2) and code (C) parts
        self.w_uv = nn.Parameter(torch.empty(k, 2, h0))
        self.w_code = nn.Parameter(torch.empty(k, self.code_dim, h0))
        self.b0 = nn.Parameter(torch.empty(k, 1, h0))
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for a, b in zip(dims[:-1], dims[1:]):
            self.weights.append(nn.Parameter(torch.empty(k, a, b)))
            self.biases.append(nn.Parameter(torch.empty(k, 1, b)))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Kaiming-uniform weights, as ``nn.Linear`` does for each patch separately."""
        fan0 = 2 + self.code_dim
        bound0 = 1.0 / math.sqrt(fan0)
        with torch.no_grad():
            for w in (self.w_uv, self.w_code, self.b0):
                w.uniform_(-bound0, bound0)
            for w, b in zip(self.weights, self.biases):
                bound = 1.0 / math.sqrt(w.shape[1])
                w.uniform_(-bound, bound)
                b.uniform_(-bound, bound)

    def forward(self, code: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
        if code.ndim != 2 or code.shape[1] != self.code_dim:
            raise ValueError(f"code: expected shape (B, {self.code_dim}), got {tuple(code.shape)}")
        if uv.ndim == 3:
            uv = uv.unsqueeze(0).expand(code.shape[0], -1, -1, -1)
        if uv.ndim != 4 or uv.shape[1] != self.patches or uv.shape[-1] != 2 or uv.shape[0] != code.shape[0]:
            raise ValueError(
                f"uv: expected shape (B={code.shape[0]}, K={self.patches}, P, 2) or (K, P, 2), "
                f"got {tuple(uv.shape)}"
            )
        # (B, K, 1, h0): the code's part of the first layer, once per patch
        code_part = torch.einsum("bc,kch->bkh", code, self.w_code).unsqueeze(2)
        n = len(self.weights)
        if not torch.is_grad_enabled():
            # inference: the same operations in place (no temporaries), 1.7x faster, the same numbers
            x = torch.matmul(uv, self.w_uv).add_(code_part).add_(self.b0).relu_()
            for i, (w, b) in enumerate(zip(self.weights, self.biases)):
                x = torch.matmul(x, w).add_(b)
                x = x.tanh_() if i == n - 1 else x.relu_()
            return x.reshape(code.shape[0], -1, 3)
        x = torch.relu(torch.matmul(uv, self.w_uv) + code_part + self.b0)  # (B, K, P, h0)
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = torch.matmul(x, w) + b
            x = torch.tanh(x) if i == n - 1 else torch.relu(x)
        return x.reshape(code.shape[0], -1, 3)


def square_grid(points_per_patch: int, patches: int = 1) -> torch.Tensor:
    """A regular grid of about ``points_per_patch`` 2-D samples of the unit square per patch.

    The grid is ``r x c`` with ``r = floor(sqrt(n))`` rows and ``c = ceil(n / r)`` columns, cut to
    exactly ``n`` samples (row-major), so any count works.  Returns ``(patches, n, 2)`` float32.
    """
    n = int(points_per_patch)
    if n < 1:
        raise ValueError(f"points_per_patch: expected an int >= 1, got {points_per_patch!r}")
    r = max(1, int(math.isqrt(n)))
    c = -(-n // r)
    ys = torch.linspace(0.0, 1.0, r) if r > 1 else torch.full((1,), 0.5)
    xs = torch.linspace(0.0, 1.0, c) if c > 1 else torch.full((1,), 0.5)
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    grid = torch.stack([gx.reshape(-1), gy.reshape(-1)], dim=1)[:n]
    return grid.unsqueeze(0).expand(int(patches), -1, -1).contiguous()


class AtlasNet(nn.Module):
    """An AtlasNet auto-encoder (see the module docstring).

    ``encode(points (B, N, 3)) -> (B, code_dim)``; ``decode(code, points_per_patch=None,
    generator=None) -> (B, patches * P, 3)``: random uniform samples when ``generator`` is given
    (training), else a regular grid of ``points_per_patch`` samples per patch (inference);
    ``forward(points, generator)`` = decode(encode(points)).
    """

    def __init__(self, config: AtlasConfig | None = None) -> None:
        super().__init__()
        self.config = config or AtlasConfig()
        c = self.config
        self.encoder = PointNetEncoder(c.encoder_widths, c.code_dim)
        self.decoder = PatchDecoder(c.code_dim, c.patches, c.decoder_widths)

    def encode(self, points: Any) -> torch.Tensor:
        return self.encoder(_as_cloud_batch(points).to(self._dtype()))

    def decode(
        self,
        code: torch.Tensor,
        points_per_patch: int | None = None,
        *,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        c = self.config
        p = c.train_points_per_patch if points_per_patch is None else int(points_per_patch)
        if p < 1:
            raise ValueError(f"points_per_patch: expected an int >= 1, got {points_per_patch!r}")
        if generator is not None:
            uv = torch.rand((code.shape[0], c.patches, p, 2), generator=generator, dtype=code.dtype)
        else:
            uv = square_grid(p, c.patches).to(code.dtype)
        return self.decoder(code, uv)

    def forward(self, points: Any, generator: torch.Generator | None = None) -> torch.Tensor:
        return self.decode(self.encode(points), generator=generator)

    def _dtype(self) -> torch.dtype:
        return self.decoder.w_uv.dtype


def chamfer_distance(a: torch.Tensor, b: torch.Tensor, *, reduce: bool = True) -> torch.Tensor:
    """Symmetric chamfer distance on squared distances, batched.

    ``mean_i min_j |a_i - b_j|^2 + mean_j min_i |a_i - b_j|^2`` per batch element.

    Args:
        a: ``(B, N, 3)`` (or ``(N, 3)``) points.
        b: ``(B, M, 3)`` (or ``(M, 3)``) points, same batch size.
        reduce: return the batch mean (a scalar) when True, else the ``(B,)`` values.
    """
    a = _as_cloud_batch(a, "a")
    b = _as_cloud_batch(b, "b")
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"a, b: batch sizes differ ({a.shape[0]} vs {b.shape[0]})")
    b = b.to(a.dtype)
    # Nearest neighbours from torch.cdist without autograd (its backward through the full
    # (B, N, M) matrix is the slow part); the loss is then recomputed, differentiably, on the
    # matched pairs only: the same value and the same (sub)gradient as min over the matrix.
    with torch.no_grad():
        d = torch.cdist(a, b)  # (B, N, M)
        nn_ab = d.argmin(dim=2)  # (B, N) index into b
        nn_ba = d.argmin(dim=1)  # (B, M) index into a
    b_for_a = torch.gather(b, 1, nn_ab.unsqueeze(-1).expand(-1, -1, 3))
    a_for_b = torch.gather(a, 1, nn_ba.unsqueeze(-1).expand(-1, -1, 3))
    per = (a - b_for_a).square().sum(-1).mean(1) + (b - a_for_b).square().sum(-1).mean(1)
    return per.mean() if reduce else per


# ----------------------------------------------------------------------------- normalisation


def _points_np(points: Any, name: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0:
        raise ValueError(f"{name}: expected a non-empty (N, 3) array, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name}: points must be finite")
    return p


def _unit_sphere(p: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    q = p - centre
    r = float(np.sqrt((q * q).sum(axis=1).max()))
    scale = r if r > 1e-9 else 1.0
    return q / scale, centre, scale


def normalise_canonical(points: Any) -> tuple[np.ndarray, np.ndarray, float]:
    """Normalise a full canonical cloud for A: subtract the axis-aligned bounding-box centre
    and divide by the largest distance from it, so the cloud fills the unit sphere with its
    proportions kept.

    Returns:
        ``(normalised (N, 3), centre (3,) metres, scale metres)``; ``points = normalised * scale
        + centre``.
    """
    p = _points_np(points, "points")
    return _unit_sphere(p, (p.min(axis=0) + p.max(axis=0)) / 2)


def normalise_partial(points: Any) -> tuple[np.ndarray, np.ndarray, float]:
    """Normalise an observed partial cloud for B, in the frame it is given in (the world frame
    of the observation: z up, the object's yaw as seen): subtract the centre of its axis-aligned
    bounding box and divide by the largest distance from it (unit sphere).  The orientation is
    kept, so beta sees how the object stands; the scale (metres) is returned and is given to the
    graph model next to beta (``log(scale)``), so the absolute size observed is not lost.

    Returns:
        ``(normalised (N, 3), centre (3,) metres, scale metres)``.
    """
    p = _points_np(points, "points")
    return _unit_sphere(p, (p.min(axis=0) + p.max(axis=0)) / 2)


def resample_points(points: Any, count: int, rng: np.random.Generator) -> np.ndarray:
    """Exactly ``count`` points of ``points``: a random subset without replacement when there
    are enough, else every point once plus random repeats (the authors' repeat padding).

    Returns ``(count, 3)`` float64 (a copy)."""
    p = _points_np(points, "points")
    n = p.shape[0]
    count = int(count)
    if count < 1:
        raise ValueError(f"count: expected an int >= 1, got {count!r}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
    if n >= count:
        idx = rng.choice(n, size=count, replace=False)
    else:
        idx = np.concatenate([rng.permutation(n), rng.integers(0, n, size=count - n)])
    return p[idx]
