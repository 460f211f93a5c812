"""Graph-to-3D with shape priors: a scene graph (+ beta) -> a box, a yaw and a shape code per node.

The shared-latent Graph-to-3D of SG-Bot (Dhamo et al. 2021, as modified by the SG-Bot authors),
with an explicit yaw head (the original Graph-to-3D's angle bins; the SG-Bot code had none and hid
the goal orientation inside pre-rotated shape codes):

* **Embeddings** ``M_O`` (class, :data:`sgbot.base.vocab.CLASSES`) and ``M_Gamma`` (relation,
  :data:`sgbot.base.vocab.RELATIONS`), shared by the encoder and the decoder.
* **Triplet GCN** (:class:`TripletGCN`, sg2im / Graph-to-3D): for every edge an MLP over
  ``[subject, predicate, object]`` features gives new subject, predicate and object vectors; each
  node averages the vectors of the edges it takes part in and a second MLP maps the average to
  the node's new feature (residual when the sizes agree).
* **Encoder** (training only): a layout branch over ``[class, box]`` (box normalised,
  :meth:`Graph2Box.normalise_boxes`, plus ``sin/cos yaw``) and a shape branch over
  ``[class, alpha]``, one GCN each, then a shared GCN on both and two heads giving the mean and
  log-variance of one latent ``z`` per node (the VAE bottleneck both branches share).
* **Decoder**: per node ``[class, beta, log scale, z]`` (the latent shape-aware graph
  ``G_z^beta``; without ``beta`` and the scale in the *dummy* variant, the paper's ablation), a
  layout GCN with a box head (6 normalised box values, ``yaw_bins`` yaw logits and one in-bin
  offset per bin) and a shape GCN with a shape head (``alpha`` hat, normalised).
* **Losses** (:meth:`Graph2Box.loss`): L1 on normalised boxes and shape codes, cross-entropy on
  the yaw bin plus L1 on the in-bin offset, ``kl_weight`` (0.1) times the KL divergence of
  ``z`` from N(0, I), a hinge on the violated order / proximity relations of the predicted
  boxes (:meth:`Graph2Box.relation_loss`, in place of the authors' box-relation discriminator),
  a hinge on overlapping footprints (:meth:`Graph2Box.overlap_loss`), and both hinges again on
  a decoding with ``z ~ N(0, I)`` (a sampled scene must be valid too).
  Training mirrors goal scenes left-right / front-back (:func:`mirror_sample`) so that edited
  graphs (the fork right of the plate) are followed.  Only object nodes count; the ``_scene_`` root and ``support_table`` nodes
  are context (their boxes are known) and get ``z = 0`` in the decoder.
* **Sampling**: after training, a Gaussian ``N(mean, cov)`` (full covariance) is fitted to the
  encoder means of the training object nodes (:meth:`Graph2Box.fit_latent`) and stored with the
  model; at test time ``z`` of every object node is drawn from it with a seeded generator.

Yaw: bin ``k`` of ``yaw_bins`` covers ``[-pi + k d - d/2, -pi + k d + d/2)`` with ``d = 2 pi /
yaw_bins``, so the bin centres ``-pi + k d`` include 0 and +-pi/2 (the dataset's goal headings);
the offset is in bin widths, in ``[-0.5, 0.5)``.

Boxes are table-relative before normalisation: ``[l, w, h, cx - table.cx, cy - table.cy, cz -
table.height]``, so a model is independent of where the table stands (with ``frame="centroid"``,
``cx, cy`` are measured from the scene objects' mean centre instead); the mean and standard
deviation of each entry, and of alpha and beta, are fitted on the training data and stored.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from sgbot.base import vocab

__all__ = [
    "GraphConfig",
    "TripletGCN",
    "Graph2Box",
    "GraphBatch",
    "yaw_to_bins",
    "bins_to_yaw",
    "mirror_sample",
]


#: Frames of the training targets' box centres (:attr:`GraphConfig.frame`).
FRAMES = ("table", "centroid")


@dataclass(frozen=True)
class GraphConfig:
    """Sizes and loss weights of :class:`Graph2Box` (stored in every checkpoint; the authors'
    values in brackets).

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
        relation_weight: weight of the relation hinge loss (:meth:`Graph2Box.relation_loss`;
            our stand-in for the authors' box-relation discriminator, weight 0.1 there).
        relation_margin: metres the hinge asks beyond each relation test.
        overlap_weight: weight of the footprint-overlap hinge between objects of a scene
            (:meth:`Graph2Box.overlap_loss`; goal layouts never overlap).
        prior_weight: weight of the same two hinges on a second decoding with ``z ~ N(0, I)``
            (no reconstruction target): test-time ``z`` is a sample, not an encoding, so the
            decoder is taught that any ``z`` must give a valid layout.
        mirror_augment: in training, mirror each goal scene left-right and/or front-back with
            probability ``mirror_probability`` each, swapping left/right and front/behind edges
            (so the model must read the edges instead of the classes; see :func:`mirror_sample`).
        mirror_probability: that probability [0, 1] (default 1/2).  Mirroring also hides the
            side the dataset's solver prefers for an object the graph leaves free (a spoon that is
            only "in front of the plate"), so less than 1/2 trades edge-reading for that bias.
        frame: where the training targets' ``(cx, cy)`` are measured from: ``"table"`` (the
            table centre, as the authors do) or ``"centroid"`` (the mean ``(cx, cy)`` of the
            scene's objects).  The decoder sees no positions, so it cannot know where on the
            table a goal scene stands; with ``"table"`` that spread (the anchor keeps its random
            initial place) is noise in every target, with ``"centroid"`` only the layout itself
            is learnt.  Either way the imagination moves the scene onto the observed anchor
            afterwards (:func:`sgbot.imagine.imaginer.anchor_scene`).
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
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"GraphConfig.{name}: expected an int >= 1, got {v!r}")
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


# ----------------------------------------------------------------------------- yaw bins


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


# ----------------------------------------------------------------------------- layers


def _mlp(dims: Sequence[int], final_relu: bool) -> nn.Sequential:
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
        self.net1 = _mlp([2 * obj_in + pred_in, hidden, 2 * hidden + pred_out], final_relu=True)
        self.net2 = _mlp([hidden, hidden, obj_out], final_relu=True)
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


# ----------------------------------------------------------------------------- batch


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
    scene centroid with :attr:`GraphConfig.frame` ``"centroid"``): ``x`` negates ``cx`` and swaps
    left/right edges, ``y`` negates ``cy`` and swaps front/behind.  Yaw, sizes,
    alpha and beta are kept: the mirrored layout holds the same objects in their usual
    orientation, and every relation test gives the swapped relation on the mirrored boxes (the
    yawed footprints' axis-aligned extents do not change)."""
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


# ----------------------------------------------------------------------------- model


class Graph2Box(nn.Module):
    """Graph-to-3D with shape priors (see the module docstring).

    Buffers (saved with the weights): ``box_mean/box_std (6,)``, ``alpha_mean/alpha_std (C,)``,
    ``beta_mean/beta_std (C,)``, ``scale_mean/scale_std ()`` (data statistics), ``z_mean (Dz,)``,
    ``z_cov (Dz, Dz)`` and ``z_fitted`` (the latent Gaussian).
    """

    def __init__(self, config: GraphConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or GraphConfig()
        E, H, L, Dz, C = c.embed_dim, c.hidden_dim, c.layers, c.latent_dim, c.code_dim
        self.class_embedding = nn.Embedding(vocab.NUM_CLASSES, E)  # M_O
        self.relation_embedding = nn.Embedding(vocab.NUM_RELATIONS, E)  # M_Gamma
        # encoder
        self.box_in = nn.Linear(8, E)
        self.shape_in = nn.Linear(C, E)
        self.enc_layout = TripletGCN(2 * E, E, H, L)
        self.enc_shape = TripletGCN(2 * E, E, H, L)
        self.enc_shared = TripletGCN(2 * H, 2 * H, H, L)
        self.mu_head = _mlp([H, H, Dz], final_relu=False)
        self.logvar_head = _mlp([H, H, Dz], final_relu=False)
        # decoder
        d_in = E + c.prior_dim + Dz
        self.dec_layout = TripletGCN(d_in, E, H, L)
        self.dec_shape = TripletGCN(d_in, E, H, L)
        self.box_head = _mlp([H, H, 6 + 2 * c.yaw_bins], final_relu=False)
        self.shape_head = _mlp([H, H, C], final_relu=False)
        # statistics
        self.register_buffer("box_mean", torch.zeros(6))
        self.register_buffer("box_std", torch.ones(6))
        self.register_buffer("alpha_mean", torch.zeros(C))
        self.register_buffer("alpha_std", torch.ones(C))
        self.register_buffer("beta_mean", torch.zeros(C))
        self.register_buffer("beta_std", torch.ones(C))
        self.register_buffer("scale_mean", torch.zeros(()))
        self.register_buffer("scale_std", torch.ones(()))
        self.register_buffer("z_mean", torch.zeros(Dz))
        self.register_buffer("z_cov", torch.eye(Dz))
        self.register_buffer("z_fitted", torch.zeros((), dtype=torch.bool))

    # ------------------------------------------------------------------ statistics
    def set_statistics(
        self,
        *,
        boxes: torch.Tensor,
        alpha: torch.Tensor,
        beta: torch.Tensor | None,
        log_scale: torch.Tensor | None,
    ) -> None:
        """Fit the normalisation of boxes ``(N, 6)``, alpha ``(N, C)``, beta ``(M, C)`` and
        ``log_scale (M,)`` on training object nodes (beta only where observed)."""

        def mstd(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            x = x.float()
            if x.shape[0] < 2:
                return x.mean(0) if x.shape[0] else torch.zeros(x.shape[1:]), torch.ones(x.shape[1:])
            return x.mean(0), x.std(0).clamp(min=1e-4)

        with torch.no_grad():
            m, s = mstd(boxes)
            self.box_mean.copy_(m), self.box_std.copy_(s)
            m, s = mstd(alpha)
            self.alpha_mean.copy_(m), self.alpha_std.copy_(s)
            if beta is not None and beta.shape[0]:
                m, s = mstd(beta)
                self.beta_mean.copy_(m), self.beta_std.copy_(s)
            if log_scale is not None and log_scale.shape[0]:
                m, s = mstd(log_scale.reshape(-1, 1))
                self.scale_mean.copy_(m[0]), self.scale_std.copy_(s[0])

    def normalise_boxes(self, boxes: torch.Tensor) -> torch.Tensor:
        return (boxes - self.box_mean) / self.box_std

    def denormalise_boxes(self, boxes_n: torch.Tensor) -> torch.Tensor:
        return boxes_n * self.box_std + self.box_mean

    def denormalise_alpha(self, alpha_n: torch.Tensor) -> torch.Tensor:
        return alpha_n * self.alpha_std + self.alpha_mean

    def _prior_features(self, b: GraphBatch) -> torch.Tensor | None:
        c = self.config
        if not c.use_prior:
            return None
        have = b.has_prior.unsqueeze(1).float()
        feats = [(b.beta - self.beta_mean) / self.beta_std * have]
        if c.prior_scale:
            feats.append(((b.log_scale - self.scale_mean) / self.scale_std).unsqueeze(1) * have)
        return torch.cat(feats, dim=1)

    # ------------------------------------------------------------------ encoder / decoder
    def encode(self, b: GraphBatch) -> tuple[torch.Tensor, torch.Tensor]:
        """``(mu, logvar)``, each ``(N, latent_dim)``, from the true boxes, yaw and alpha."""
        edges = b.triples[:, [0, 2]]
        cls = self.class_embedding(b.classes)
        rel = self.relation_embedding(b.triples[:, 1])
        mask = b.obj_mask.unsqueeze(1).float()
        box_feat = torch.cat(
            [self.normalise_boxes(b.boxes), torch.sin(b.yaw).unsqueeze(1), torch.cos(b.yaw).unsqueeze(1)],
            dim=1,
        )
        is_ctx = (~b.obj_mask) & (b.classes != vocab.SCENE_CLASS_ID)  # table: its box is known
        box_feat = box_feat * (mask + is_ctx.unsqueeze(1).float())
        lay, lay_p = self.enc_layout(torch.cat([cls, self.box_in(box_feat)], 1), rel, edges)
        alpha_n = (b.alpha - self.alpha_mean) / self.alpha_std * mask
        shp, shp_p = self.enc_shape(torch.cat([cls, self.shape_in(alpha_n)], 1), rel, edges)
        h, _ = self.enc_shared(torch.cat([lay, shp], 1), torch.cat([lay_p, shp_p], 1), edges)
        return self.mu_head(h), self.logvar_head(h)

    def decode(self, b: GraphBatch, z: torch.Tensor) -> dict[str, torch.Tensor]:
        """Decoder outputs for latent ``z (N, latent_dim)`` (zeroed on non-object nodes):
        ``box_n (N, 6)`` normalised boxes, ``yaw_logits (N, bins)``, ``yaw_offset (N, bins)``
        (in bin widths), ``alpha_n (N, C)`` normalised shape codes."""
        c = self.config
        edges = b.triples[:, [0, 2]]
        cls = self.class_embedding(b.classes)
        rel = self.relation_embedding(b.triples[:, 1])
        z = z * b.obj_mask.unsqueeze(1).float()
        parts = [cls]
        prior = self._prior_features(b)
        if prior is not None:
            parts.append(prior)
        parts.append(z)
        x = torch.cat(parts, dim=1)
        lay, _ = self.dec_layout(x, rel, edges)
        shp, _ = self.dec_shape(x, rel, edges)
        out = self.box_head(lay)
        nb = c.yaw_bins
        return {
            "box_n": out[:, :6],
            "yaw_logits": out[:, 6 : 6 + nb],
            "yaw_offset": 0.5 * torch.tanh(out[:, 6 + nb : 6 + 2 * nb]),
            "alpha_n": self.shape_head(shp),
        }

    def forward(self, b: GraphBatch, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """Training pass: encode, reparameterise (noise from ``generator``), decode."""
        mu, logvar = self.encode(b)
        eps = torch.randn(mu.shape, generator=generator, dtype=mu.dtype)
        z = mu + torch.exp(0.5 * logvar) * eps
        out = self.decode(b, z)
        out["mu"], out["logvar"] = mu, logvar
        if self.config.prior_weight > 0:
            zp = torch.randn(mu.shape, generator=generator, dtype=mu.dtype)
            out["box_n_prior"] = self.decode(b, zp)["box_n"]
        return out

    # ------------------------------------------------------------------ loss
    def loss(self, b: GraphBatch, out: Mapping[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """Total loss and its terms (floats) over the object nodes of the batch."""
        c = self.config
        m = b.obj_mask
        if not bool(m.any()):
            raise ValueError("batch: no object nodes to learn from")
        box_t = self.normalise_boxes(b.boxes[m])
        l_box = (out["box_n"][m] - box_t).abs().mean()
        alpha_t = (b.alpha[m] - self.alpha_mean) / self.alpha_std
        l_shape = (out["alpha_n"][m] - alpha_t).abs().mean()
        k, off = yaw_to_bins(b.yaw[m], c.yaw_bins)
        l_bin = F.cross_entropy(out["yaw_logits"][m], k)
        pred_off = out["yaw_offset"][m].gather(1, k.unsqueeze(1)).squeeze(1)
        l_off = (pred_off - off).abs().mean()
        mu, logvar = out["mu"][m], out["logvar"][m]
        kl = (-0.5 * (1 + logvar - mu.square() - logvar.exp()).sum(1)).mean()
        zero = out["box_n"].new_zeros(())
        l_rel = self.relation_loss(b, out["box_n"]) if c.relation_weight > 0 else zero
        l_ov = self.overlap_loss(b, out["box_n"]) if c.overlap_weight > 0 else zero
        l_prior = zero
        if c.prior_weight > 0 and "box_n_prior" in out:
            l_prior = c.relation_weight * self.relation_loss(
                b, out["box_n_prior"]
            ) + c.overlap_weight * self.overlap_loss(b, out["box_n_prior"])
        total = (
            c.box_weight * l_box
            + c.shape_weight * l_shape
            + c.yaw_weight * (l_bin + l_off)
            + c.kl_weight * kl
            + c.relation_weight * l_rel
            + c.overlap_weight * l_ov
            + c.prior_weight * l_prior
        )
        terms = {
            k: float(v.detach())
            for k, v in (
                ("box", l_box),
                ("shape", l_shape),
                ("yaw_bin", l_bin),
                ("yaw_off", l_off),
                ("kl", kl),
                ("relation", l_rel),
                ("overlap", l_ov),
                ("prior", l_prior),
                ("total", total),
            )
        }
        return total, terms

    def overlap_loss(self, b: GraphBatch, box_n: torch.Tensor) -> torch.Tensor:
        """Mean footprint overlap (in units of 0.1 m, with ``relation_margin`` of clearance) of
        the pairs of object nodes of each graph: ``min(ox, oy)`` of the axis-aligned footprints
        (true yaw), where ``ox = (ex_a + ex_b) / 2 - |cx_a - cx_b|`` (0 when apart)."""
        idx = torch.nonzero(b.obj_mask).squeeze(1)
        if idx.numel() < 2:
            return box_n.new_zeros(())
        gi = b.graph_index[idx]
        same = (gi.unsqueeze(0) == gi.unsqueeze(1)).triu(diagonal=1)
        ia, ib = torch.nonzero(same, as_tuple=True)
        if ia.numel() == 0:
            return box_n.new_zeros(())
        a, c = idx[ia], idx[ib]
        box = self.denormalise_boxes(box_n)
        cos, sin = torch.cos(b.yaw).abs(), torch.sin(b.yaw).abs()
        ex = box[:, 0] * cos + box[:, 1] * sin
        ey = box[:, 0] * sin + box[:, 1] * cos
        m = self.config.relation_margin
        ox = (ex[a] + ex[c]) / 2 + m - (box[a, 3] - box[c, 3]).abs()
        oy = (ey[a] + ey[c]) / 2 + m - (box[a, 4] - box[c, 4]).abs()
        return torch.minimum(torch.relu(ox), torch.relu(oy)).mean() / 0.1

    def relation_loss(self, b: GraphBatch, box_n: torch.Tensor) -> torch.Tensor:
        """Mean hinge violation (in units of 0.1 m) of the order and proximity edges between
        object nodes on the predicted boxes, with the labelling tests of
        :mod:`sgbot.graph.relations` (``left``: ``cx(A) < xmin(B)``, ..., ``close by``: centre
        distance <= xy circumradius of B + 0.05 m) and ``relation_margin`` to spare.  The
        footprints use the true yaw (the predicted one is a class, not differentiable)."""
        tr = b.triples
        s, r, o = tr[:, 0], tr[:, 1], tr[:, 2]
        keep = b.obj_mask[s] & b.obj_mask[o] & (r >= _REL["left"]) & (r <= _REL["close by"])
        if not bool(keep.any()):
            return box_n.new_zeros(())
        s, r, o = s[keep], r[keep], o[keep]
        box = self.denormalise_boxes(box_n)
        ca, cb = box[s, 3:6], box[o, 3:6]
        yaw = b.yaw[o]
        cos, sin = torch.cos(yaw).abs(), torch.sin(yaw).abs()
        ex = box[o, 0] * cos + box[o, 1] * sin
        ey = box[o, 0] * sin + box[o, 1] * cos
        m = self.config.relation_margin
        v = torch.stack(
            [
                ca[:, 0] - (cb[:, 0] - ex / 2) + m,  # left
                (cb[:, 0] + ex / 2) - ca[:, 0] + m,  # right
                ca[:, 1] - (cb[:, 1] - ey / 2) + m,  # front
                (cb[:, 1] + ey / 2) - ca[:, 1] + m,  # behind
                (ca - cb).norm(dim=1)
                - (torch.sqrt(box[o, 0] ** 2 + box[o, 1] ** 2) / 2 + 0.05)
                + m,  # close by
            ],
            dim=1,
        )
        pick = v.gather(1, (r - _REL["left"]).unsqueeze(1)).squeeze(1)
        return torch.relu(pick).mean() / 0.1

    # ------------------------------------------------------------------ sampling
    @torch.no_grad()
    def fit_latent(self, mus: torch.Tensor, ridge: float = 1e-4) -> None:
        """Fit ``N(mean, cov)`` (full covariance, ``ridge`` added to the diagonal) to encoder
        means ``(M, latent_dim)`` of training object nodes."""
        mus = mus.float()
        if mus.ndim != 2 or mus.shape[1] != self.config.latent_dim or mus.shape[0] < 2:
            raise ValueError(f"mus: expected (M >= 2, {self.config.latent_dim}), got {tuple(mus.shape)}")
        mean = mus.mean(0)
        x = mus - mean
        cov = x.T @ x / (mus.shape[0] - 1) + ridge * torch.eye(mus.shape[1])
        self.z_mean.copy_(mean)
        self.z_cov.copy_(cov)
        self.z_fitted.fill_(True)

    @torch.no_grad()
    def sample_latent(self, n: int, generator: torch.Generator) -> torch.Tensor:
        """``n`` draws ``(n, latent_dim)`` from the fitted Gaussian (N(0, I) before fitting)."""
        chol = torch.linalg.cholesky(self.z_cov)
        eps = torch.randn((int(n), self.config.latent_dim), generator=generator, dtype=self.z_mean.dtype)
        return self.z_mean + eps @ chol.T

    @torch.no_grad()
    def generate(
        self, b: GraphBatch, generator: torch.Generator, z: torch.Tensor | None = None
    ) -> dict[str, torch.Tensor]:
        """Test-time decoding: ``z`` drawn from the fitted Gaussian for every node (used on
        object nodes only) unless given.  Returns the :meth:`decode` outputs plus
        ``boxes (N, 6)`` table-relative metres (sizes at least 1 mm), ``yaw (N,)`` radians and
        ``alpha (N, C)`` shape codes for A's decoder."""
        if z is None:
            z = self.sample_latent(b.classes.shape[0], generator)
        out = self.decode(b, z)
        boxes = self.denormalise_boxes(out["box_n"])
        boxes = torch.cat([boxes[:, :3].clamp(min=1e-3), boxes[:, 3:]], dim=1)
        k = out["yaw_logits"].argmax(1)
        off = out["yaw_offset"].gather(1, k.unsqueeze(1)).squeeze(1)
        out["boxes"] = boxes
        out["yaw"] = bins_to_yaw(k, off, self.config.yaw_bins)
        out["alpha"] = self.denormalise_alpha(out["alpha_n"])
        return out
