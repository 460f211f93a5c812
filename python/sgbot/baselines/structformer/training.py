"""Training the StructFormer baseline on samples: :func:`train_structformer`, :func:`evaluate_samples`.

Adam with a cosine learning-rate decay, seeded (point subsets, the per-object turn augmentation,
the validation split and the initial weights); the loss and augmentation are described in
:mod:`sgbot.baselines.structformer`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from sgbot.base.threads import torch_threads
from sgbot.baselines.structformer.config import (
    CLOUD_SCALE,
    POS_SCALE,
    StructFormerConfig,
    StructFormerTrainConfig,
)
from sgbot.baselines.structformer.net import StructFormerNet, decode_heading, placement_features
from sgbot.baselines.structformer.samples import StructFormerSamples

__all__ = ["train_structformer", "evaluate_samples", "batch_tensors"]


def batch_tensors(
    s: StructFormerSamples,
    idx: np.ndarray,
    cfg: StructFormerConfig,
    train: StructFormerTrainConfig | None,
    gen: Any,
) -> dict[str, Any]:
    """Tensors of the scenes ``idx``; with ``train`` (and a torch Generator ``gen``): random point
    subsets, jitter and turn augmentation; without: the first ``cfg.points`` stored points."""
    mask = torch.from_numpy(s.mask[idx])
    clouds = torch.from_numpy(s.clouds[idx])
    P = clouds.shape[2]
    if cfg.points > P:
        raise ValueError(f"config.points: {cfg.points} points per object asked, the samples store {P}")
    base = torch.from_numpy(s.base[idx]).clone()
    yaw = torch.from_numpy(s.yaw[idx]).clone()
    heading = torch.from_numpy(s.yaw[idx] + s.delta[idx])  # goal heading of the observed long side
    order = torch.from_numpy(s.order[idx])
    if train is not None:
        B, M = mask.shape
        sel = torch.argsort(torch.rand(B, M, P, generator=gen), dim=-1)[..., : cfg.points]
        clouds = torch.gather(clouds, 2, sel[..., None].expand(B, M, cfg.points, 3))
        if train.jitter > 0:
            clouds = clouds + torch.randn(clouds.shape, generator=gen) * (train.jitter / CLOUD_SCALE)
        free = base[..., 7] < 0.5  # not the anchor
        if train.yaw_augment > 0:  # another initial heading: the goal heading stays
            turn = (torch.rand(B, M, generator=gen, dtype=torch.float64) * 2 - 1) * math.pi
            use = (torch.rand(B, M, generator=gen) < train.yaw_augment) & free
            yaw = yaw + torch.where(use, turn, torch.zeros_like(turn))
        if train.flip > 0:  # the box frame turned by pi: the cloud turns in it, the goal heading too
            use = (torch.rand(B, M, generator=gen) < train.flip) & free
            sign = torch.where(use, -1.0, 1.0)[..., None, None]
            clouds = torch.cat([clouds[..., :2] * sign, clouds[..., 2:]], dim=-1)
            heading = heading + torch.where(use, math.pi, 0.0).double()
    else:
        clouds = clouds[:, :, : cfg.points]
    target = torch.cat(
        [
            torch.from_numpy(s.target_xy[idx]),
            torch.stack(
                [torch.sin(2 * heading), torch.cos(2 * heading), torch.sin(heading), torch.cos(heading)],
                dim=-1,
            ).float(),
        ],
        dim=-1,
    )
    return {
        "clouds": clouds.contiguous().float(),
        "classes": torch.from_numpy(s.classes[idx]),
        "features": placement_features(base, yaw),
        "mask": mask,
        "target": target,
        "axis_mask": (order > 0) & mask,
        "dir_mask": (order == 1) & mask,
        "order": order,
        "heading": heading,
    }


def _loss(pred: Any, b: Mapping[str, Any], rotation_weight: float) -> tuple[Any, dict[str, float]]:
    m = b["mask"].float()
    ra = b["axis_mask"].float()
    rd = b["dir_mask"].float()
    t = b["target"]
    pos = ((pred[..., :2] - t[..., :2]) ** 2).sum(-1)
    axis = ((pred[..., 2:4] - t[..., 2:4]) ** 2).sum(-1)
    direction = ((pred[..., 4:6] - t[..., 4:6]) ** 2).sum(-1)
    n = m.sum().clamp_min(1.0)
    loss_pos = (pos * m).sum() / n
    loss_axis = (axis * ra).sum() / ra.sum().clamp_min(1.0)
    loss_dir = (direction * rd).sum() / rd.sum().clamp_min(1.0)
    loss = loss_pos + rotation_weight * (loss_axis + loss_dir)
    with torch.no_grad():
        err = torch.sqrt(pos) * POS_SCALE
        psi = decode_heading(pred.double(), b["order"])
        k = b["order"].double().clamp_min(1.0)
        dd = torch.remainder(psi - b["heading"] + math.pi / k, 2 * math.pi / k) - math.pi / k
        da = torch.remainder(psi - b["heading"] + math.pi / 2, math.pi) - math.pi / 2
        na = ra.sum().clamp_min(1.0)
        stats = {
            "loss": float(loss),
            "pos": float(loss_pos),
            "axis": float(loss_axis),
            "dir": float(loss_dir),
            "pos_err_cm": float((err * m).sum() / n * 100),
            "yaw_err_deg": float((dd.abs() * ra).sum() / na * 180 / math.pi),
            "axis_err_deg": float((da.abs() * ra).sum() / na * 180 / math.pi),
        }
    return loss, stats


def train_structformer(
    samples: StructFormerSamples,
    *,
    config: StructFormerConfig | None = None,
    train: StructFormerTrainConfig | None = None,
    progress: bool = False,
    max_steps: int | None = None,
    log: Any = None,
    log_every: int = 1,
    num_threads: int | None = 1,
) -> tuple[Any, dict[str, Any]]:
    """Train a fresh model on ``samples`` (see the module docstring).

    Args:
        samples: from :func:`~sgbot.baselines.structformer_samples`.
        config, train: model sizes and training settings (defaults: the shipped recipe).
        max_steps: stop after this many optimiser steps (tests; ``None``: all epochs).
        log: a callable taking a line of text every ``log_every`` epochs and after the last
            (e.g. ``print``), or ``None``.
        num_threads: torch threads while training (restored after; ``None``: leave as is).
            One thread is the default: with this small model two threads on a busy 2-core
            machine were measured 10x slower per step (3.7 s vs 0.29 s at batch 32).

    Returns:
        ``(model in eval mode, info)``; ``info`` holds ``history`` (per epoch: train and
        validation loss, position error cm, yaw error degrees), ``steps``, ``seconds``,
        ``seconds_per_step``, the ``train``/``val`` scene ids and the sample ``stats``.
    """
    cfg = StructFormerConfig() if config is None else config
    tc = StructFormerTrainConfig() if train is None else train
    if not isinstance(samples, StructFormerSamples) or len(samples) == 0:
        raise ValueError("samples: expected non-empty StructFormerSamples (structformer_samples(records))")
    with torch_threads(num_threads):
        return _train(samples, cfg, tc, progress, max_steps, log, log_every)


def _train_epoch(
    model: Any,
    opt: Any,
    sched: Any,
    samples: StructFormerSamples,
    order: np.ndarray,
    cfg: StructFormerConfig,
    tc: StructFormerTrainConfig,
    gen: Any,
    budget: int,
    bar: Any,
) -> tuple[dict[str, float], int]:
    """One pass over the training scenes in ``order``, at most ``budget`` optimiser steps:
    ``(summed batch statistics, steps)``."""
    acc: dict[str, float] = {}
    nb = 0
    for j in range(0, len(order), tc.batch_size):
        if nb >= budget:
            break
        b = batch_tensors(samples, order[j : j + tc.batch_size], cfg, tc, gen)
        pred = model(b["clouds"], b["classes"], b["features"], b["mask"])
        loss, st = _loss(pred, b, tc.rotation_weight)
        opt.zero_grad()
        loss.backward()
        if tc.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(model.parameters(), tc.grad_clip)
        opt.step()
        sched.step()
        nb += 1
        for k_, v in st.items():
            acc[k_] = acc.get(k_, 0.0) + v
        bar.update(1)
    return acc, nb


def _train(
    samples: StructFormerSamples,
    cfg: StructFormerConfig,
    tc: StructFormerTrainConfig,
    progress: bool,
    max_steps: int | None,
    log: Any,
    log_every: int,
) -> tuple[Any, dict[str, Any]]:
    rng = np.random.default_rng([tc.seed, 0x57F])
    S = len(samples)
    perm = rng.permutation(S)
    n_val = int(round(S * tc.val_fraction)) if S > 1 else 0
    n_val = min(n_val, S - 1)
    val_idx, train_idx = np.sort(perm[:n_val]), np.sort(perm[n_val:])
    torch.manual_seed(tc.seed)
    model = StructFormerNet(cfg)
    gen = torch.Generator().manual_seed(tc.seed)
    opt = torch.optim.Adam(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    per_epoch = -(-len(train_idx) // tc.batch_size)
    total = per_epoch * tc.epochs if max_steps is None else min(per_epoch * tc.epochs, int(max_steps))
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda step: 0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(step, total) / max(total, 1)))
    )
    history: list[dict[str, Any]] = []
    steps = 0
    t0 = time.perf_counter()
    from tqdm import tqdm  # deferred: tqdm loads when training starts

    bar = tqdm(total=total, unit="step", desc="structformer", disable=not progress)
    for epoch in range(tc.epochs):
        if steps >= total:
            break
        model.train()
        order = rng.permutation(train_idx)
        acc, nb = _train_epoch(model, opt, sched, samples, order, cfg, tc, gen, total - steps, bar)
        steps += nb
        row: dict[str, Any] = {
            "epoch": epoch + 1,
            "steps": steps,
            **{f"train_{k_}": round(v / max(nb, 1), 5) for k_, v in acc.items()},
        }
        if len(val_idx):
            row.update(
                {
                    f"val_{k_}": round(v, 5)
                    for k_, v in _evaluate(
                        model, samples.subset(val_idx), cfg, tc.rotation_weight, 64
                    ).items()
                }
            )
        history.append(row)
        if log is not None and (
            (epoch + 1) % max(1, log_every) == 0 or epoch + 1 == tc.epochs or steps >= total
        ):
            log(_epoch_line(row, tc.epochs))
    bar.close()
    seconds = time.perf_counter() - t0
    model.eval()
    info = {
        "history": history,
        "steps": steps,
        "seconds": round(seconds, 2),
        "seconds_per_step": round(seconds / max(steps, 1), 4),
        "train_scenes": [str(x) for x in samples.scene_ids[train_idx]],
        "val_scenes": [str(x) for x in samples.scene_ids[val_idx]],
        "stats": dict(samples.stats),
    }
    return model, info


def _epoch_line(row: Mapping[str, Any], epochs: int) -> str:
    line = (
        f"epoch {row['epoch']}/{epochs} step {row['steps']}: train loss {row.get('train_loss', float('nan')):.4f} "
        f"pos {row.get('train_pos_err_cm', float('nan')):.1f} cm"
    )
    if "val_loss" in row:
        line += (
            f" | val loss {row['val_loss']:.4f} pos {row['val_pos_err_cm']:.1f} cm "
            f"axis {row['val_axis_err_deg']:.1f} deg yaw {row['val_yaw_err_deg']:.1f} deg"
        )
    return line


def evaluate_samples(
    model: Any,
    samples: StructFormerSamples,
    config: StructFormerConfig | None = None,
    rotation_weight: float = 1.0,
    batch_size: int = 64,
    num_threads: int | None = 1,
) -> dict[str, float]:
    """Loss, position error (cm) and yaw error (degrees, modulo the class's rotation order) of
    ``model`` on ``samples`` (no augmentation; the first ``points`` stored points; torch on
    ``num_threads`` threads, restored after)."""
    with torch_threads(num_threads):
        return _evaluate(model, samples, config, rotation_weight, batch_size)


def _evaluate(
    model: Any,
    samples: StructFormerSamples,
    config: StructFormerConfig | None,
    rotation_weight: float,
    batch_size: int,
) -> dict[str, float]:
    cfg = model.config if config is None else config
    was = model.training
    model.eval()
    tot: dict[str, float] = {}
    w_sum = 0.0
    with torch.no_grad():
        for j in range(0, len(samples), batch_size):
            idx = np.arange(j, min(j + batch_size, len(samples)))
            b = batch_tensors(samples, idx, cfg, None, None)
            pred = model(b["clouds"], b["classes"], b["features"], b["mask"])
            _, st = _loss(pred, b, rotation_weight)
            w = float(b["mask"].sum())
            w_sum += w
            for k, v in st.items():
                tot[k] = tot.get(k, 0.0) + v * w
    model.train(was)
    return {k: v / max(w_sum, 1.0) for k, v in tot.items()}
