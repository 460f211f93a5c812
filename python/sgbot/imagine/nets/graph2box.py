"""Graph-to-3D with shape priors: a scene graph (+ beta) -> a box, a yaw and a shape code per node.

Its settings are :class:`~sgbot.imagine.nets.graph_config.GraphConfig`, its inputs
:class:`~sgbot.imagine.nets.graph_data.GraphBatch`.

The shared-latent Graph-to-3D of SG-Bot (Dhamo et al. 2021, as modified by the SG-Bot authors),
with an explicit yaw head (the original Graph-to-3D's angle bins; the SG-Bot code had none and hid
the goal orientation inside pre-rotated shape codes):

* **Embeddings** ``M_O`` (class, :data:`sgbot.base.vocab.CLASSES`) and ``M_Gamma`` (relation,
  :data:`sgbot.base.vocab.RELATIONS`), shared by the encoder and the decoder.
* **Triplet GCN** (:class:`~sgbot.imagine.nets.gcn.TripletGCN`, sg2im / Graph-to-3D): for every
  edge an MLP over ``[subject, predicate, object]`` features gives new subject, predicate and
  object vectors; each node averages the vectors of the edges it takes part in and a second MLP
  maps the average to the node's new feature (residual when the sizes agree).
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
  Training mirrors goal scenes left-right / front-back
  (:func:`~sgbot.imagine.nets.graph_data.mirror_sample`) so that edited graphs (the fork right of
  the plate) are followed.  Only object nodes count; the ``_scene_`` root and ``support_table``
  nodes are context (their boxes are known) and get ``z = 0`` in the decoder.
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

from collections.abc import Mapping

import torch
from torch import nn
from torch.nn import functional as F

from sgbot.base import vocab
from sgbot.imagine.nets.gcn import TripletGCN, mlp
from sgbot.imagine.nets.graph_config import GraphConfig
from sgbot.imagine.nets.graph_data import GraphBatch, bins_to_yaw, yaw_to_bins

__all__ = ["Graph2Box"]

# the order and proximity relations, left ... close by, are consecutive ids in the vocabulary
_LEFT = vocab.relation_id("left")
_CLOSE_BY = vocab.relation_id("close by")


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
        self.mu_head = mlp([H, H, Dz], final_relu=False)
        self.logvar_head = mlp([H, H, Dz], final_relu=False)
        # decoder
        d_in = E + c.prior_dim + Dz
        self.dec_layout = TripletGCN(d_in, E, H, L)
        self.dec_shape = TripletGCN(d_in, E, H, L)
        self.box_head = mlp([H, H, 6 + 2 * c.yaw_bins], final_relu=False)
        self.shape_head = mlp([H, H, C], final_relu=False)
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
        keep = b.obj_mask[s] & b.obj_mask[o] & (r >= _LEFT) & (r <= _CLOSE_BY)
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
        pick = v.gather(1, (r - _LEFT).unsqueeze(1)).squeeze(1)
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
