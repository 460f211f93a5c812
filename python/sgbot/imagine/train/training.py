"""Training A, B and Graph-to-3D (:func:`train_atlas`, :func:`train_graph`) on the loop of
:mod:`sgbot.imagine.train.loop`, and encoding clouds with a trained auto-encoder.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sgbot.base.hashing import stable_seed
from sgbot.imagine.nets.atlas_config import AtlasConfig
from sgbot.imagine.nets.atlasnet import (
    AtlasNet,
    chamfer_distance,
    normalise_canonical,
    normalise_partial,
    resample_points,
)
from sgbot.imagine.nets.graph2box import Graph2Box
from sgbot.imagine.nets.graph_config import GraphConfig
from sgbot.imagine.nets.graph_data import GraphBatch, mirror_sample
from sgbot.imagine.train.config import GRAPH_TRAIN, PRIOR_TRAIN, SHAPE_TRAIN, TrainConfig
from sgbot.imagine.train.loop import TrainResult, generator, train_loop

__all__ = [
    "train_atlas",
    "train_graph",
    "encode_clouds",
    "graph_statistics",
    "batch_points",
]


# ----------------------------------------------------------------------------- AtlasNet


def _normalised(clouds: Sequence[np.ndarray], kind: str) -> tuple[list[np.ndarray], np.ndarray]:
    norm = normalise_canonical if kind == "atlas-shape" else normalise_partial
    out, scales = [], []
    for c in clouds:
        p, _, s = norm(c)
        out.append(p.astype(np.float32))
        scales.append(s)
    return out, np.asarray(scales)


def batch_points(clouds: Sequence[np.ndarray], idx: np.ndarray, count: int, *parts: Any) -> torch.Tensor:
    """``(len(idx), count, 3)`` float32: ``count`` points of each cloud ``clouds[i]`` for ``i`` in
    ``idx`` (:func:`~sgbot.imagine.nets.atlasnet.resample_points`), each drawn with the seed
    ``stable_seed(*parts, i)``, so a batch depends only on ``parts`` and the indices."""
    rows = [
        resample_points(clouds[int(i)], count, np.random.default_rng(stable_seed(*parts, int(i))))
        for i in idx
    ]
    return torch.from_numpy(np.stack(rows).astype(np.float32))


def train_atlas(
    clouds: Sequence[np.ndarray],
    *,
    kind: str = "atlas-shape",
    config: AtlasConfig | None = None,
    train: TrainConfig | None = None,
    path: str | Path | None = None,
    data_hash: str = "",
    progress: bool = False,
    restart: bool = False,
    stop_after: int | None = None,
    extra: Mapping[str, Any] | None = None,
    position: int = 0,
) -> TrainResult:
    """Train AtlasNet A (``kind="atlas-shape"``, canonical clouds) or B (``"atlas-prior"``,
    partial clouds in the world frame) on raw clouds (metres); each is normalised with
    :func:`normalise_canonical` / :func:`normalise_partial` and resampled to
    ``config.input_points`` points per step.

    Args:
        clouds: ``(N_i, 3)`` arrays.
        path: the checkpoint (resumed when it exists; see the module docstring).
        stop_after: run at most this many steps in this call (to test resuming).

    Returns:
        :class:`TrainResult`; ``extra["chamfer"]`` is the mean chamfer distance of the
        reconstructions of (up to 256 of) the training clouds at the end, in normalised units.
    """
    if kind not in ("atlas-shape", "atlas-prior"):
        raise ValueError(f"kind: expected 'atlas-shape' or 'atlas-prior', got {kind!r}")
    cfg = config or AtlasConfig()
    tr = train or (SHAPE_TRAIN if kind == "atlas-shape" else PRIOR_TRAIN)
    torch.manual_seed(stable_seed(tr.seed, kind, "init"))
    model = AtlasNet(cfg)
    norm, _ = _normalised(clouds, kind)

    def step_fn(idx: np.ndarray, epoch: int, step: int) -> tuple[torch.Tensor, dict[str, float]]:
        x = batch_points(norm, idx, cfg.input_points, tr.seed, kind, "points", step)
        y = model(x, generator=generator(tr.seed, kind, "uv", step))
        loss = chamfer_distance(y, x)
        return loss, {"chamfer": float(loss.detach())}

    def finish() -> dict[str, Any]:
        n = min(len(norm), 256)
        vals = []
        with torch.no_grad():
            for start in range(0, n, 64):
                x = batch_points(
                    norm, np.arange(start, min(start + 64, n)), cfg.input_points, tr.seed, kind, "eval"
                )
                y = model.decode(model.encode(x), cfg.train_points_per_patch)
                vals.append(chamfer_distance(y, x, reduce=False))
        return {"chamfer": float(torch.cat(vals).mean()), "items": len(norm)}

    return train_loop(
        kind=kind,
        model=model,
        model_config=cfg.to_dict(),
        train=tr,
        n_items=len(norm),
        step_fn=step_fn,
        path=None if path is None else Path(path),
        data_hash=data_hash,
        progress=progress,
        restart=restart,
        desc="A (shape)" if kind == "atlas-shape" else "B (prior)",
        finish=finish,
        stop_after=stop_after,
        extra=extra,
        position=position,
    )


@torch.no_grad()
def encode_clouds(
    model: AtlasNet, clouds: Sequence[np.ndarray], *, kind: str, seed: int = 0, batch_size: int = 64
) -> tuple[np.ndarray, np.ndarray]:
    """Codes ``(M, code_dim)`` float32 and normalisation scales ``(M,)`` (metres) of raw clouds,
    each normalised for ``kind`` and resampled (seeded per index) to ``input_points``."""
    norm, scales = _normalised(clouds, kind)
    model.eval()
    codes = []
    n_pts = model.config.input_points
    for start in range(0, len(norm), batch_size):
        idx = np.arange(start, min(start + batch_size, len(norm)))
        x = batch_points(norm, idx, n_pts, seed, kind, "encode")
        codes.append(model.encode(x).numpy())
    out = np.concatenate(codes, 0) if codes else np.zeros((0, model.config.code_dim), np.float32)
    return out.astype(np.float32), scales


# ----------------------------------------------------------------------------- Graph-to-3D


def graph_statistics(samples: Sequence[Mapping[str, np.ndarray]]) -> dict[str, torch.Tensor]:
    """Training statistics for :meth:`Graph2Box.set_statistics` from object nodes."""
    boxes = np.concatenate([s["boxes"][s["obj_mask"]] for s in samples], 0)
    alpha = np.concatenate([s["alpha"][s["obj_mask"]] for s in samples], 0)
    pm = [s["obj_mask"] & s["has_prior"] for s in samples]
    beta = np.concatenate([s["beta"][m] for s, m in zip(samples, pm)], 0)
    log_scale = np.concatenate([s["log_scale"][m] for s, m in zip(samples, pm)], 0)
    return {
        "boxes": torch.from_numpy(boxes).float(),
        "alpha": torch.from_numpy(alpha).float(),
        "beta": torch.from_numpy(beta).float(),
        "log_scale": torch.from_numpy(log_scale).float(),
    }


def train_graph(
    samples: Sequence[Mapping[str, np.ndarray]],
    *,
    config: GraphConfig | None = None,
    train: TrainConfig | None = None,
    path: str | Path | None = None,
    data_hash: str = "",
    progress: bool = False,
    restart: bool = False,
    stop_after: int | None = None,
    extra: Mapping[str, Any] | None = None,
    position: int = 0,
) -> TrainResult:
    """Train Graph-to-3D with shape priors (or the dummy variant, ``config.use_prior=False``) on
    graph samples (:func:`sgbot.imagine.train.samples.graph_sample`); at the end the latent Gaussian is
    fitted to the encoder means of every training object node.

    Returns:
        :class:`TrainResult`; ``extra`` holds the final loss terms on the training set.
    """
    cfg = config or GraphConfig()
    tr = train or GRAPH_TRAIN
    kind = "graph" if cfg.use_prior else "graph-dummy"
    torch.manual_seed(stable_seed(tr.seed, kind, "init"))
    model = Graph2Box(cfg)
    model.set_statistics(**graph_statistics(samples))

    def step_fn(idx: np.ndarray, epoch: int, step: int) -> tuple[torch.Tensor, dict[str, float]]:
        batch = []
        for i in idx:
            s = samples[int(i)]
            if cfg.mirror_augment:
                draw = np.random.default_rng(stable_seed(tr.seed, kind, "mirror", step, int(i))).random(2)
                flip = draw < cfg.mirror_probability
                s = mirror_sample(s, x=bool(flip[0]), y=bool(flip[1]))
            batch.append(s)
        b = GraphBatch.collate(batch)
        out = model(b, generator=generator(tr.seed, kind, "z", step))
        loss, terms = model.loss(b, out)
        return loss, {k: terms[k] for k in ("box", "shape", "yaw_bin", "kl", "relation", "overlap", "prior")}

    def finish() -> dict[str, Any]:
        mus, totals = [], []
        with torch.no_grad():
            for start in range(0, len(samples), 64):
                b = GraphBatch.collate(samples[start : start + 64])
                mu, _ = model.encode(b)
                mus.append(mu[b.obj_mask])
                out = model(b, generator=generator(tr.seed, kind, "final", start))
                totals.append(model.loss(b, out)[1])
        model.fit_latent(torch.cat(mus, 0))
        return {
            "final_terms": {k: float(np.mean([t[k] for t in totals])) for k in totals[0]},
            "latent_nodes": int(sum(m.shape[0] for m in mus)),
            "items": len(samples),
        }

    return train_loop(
        kind=kind,
        model=model,
        model_config=cfg.to_dict(),
        train=tr,
        n_items=len(samples),
        step_fn=step_fn,
        path=None if path is None else Path(path),
        data_hash=data_hash,
        progress=progress,
        restart=restart,
        desc="Graph-to-3D" + ("" if cfg.use_prior else " (dummy)"),
        finish=finish,
        stop_after=stop_after,
        extra=extra,
        position=position,
    )
