"""Training the learned segmenter: seeded, resumable at epoch ends, a progress line every 100 steps.

:func:`train_segmenter` caches the frames of the given records (:func:`~sgbot.observe.learned.data.build_cache`),
then runs ``epochs * ceil(frames / batch_size)`` AdamW steps on augmented crops:

* epoch ``e`` visits the frames in ``numpy.random.default_rng([seed, e]).permutation`` order; step
  ``s`` draws its crops and augmentation from ``default_rng([seed, s])``; the initial weights come
  from ``torch.manual_seed(seed)``: the same data, recipe and seed give the same weights (on one
  machine and thread count), and a run resumed from its checkpoint ends where an uninterrupted one
  would;
* the loss (:func:`segmenter_loss`): the semantic cross-entropy against the class fractions of each
  pixel (object pixels weighted ``object_weight``, small objects more), the instance-class
  cross-entropy of each object's mean logits (:func:`instance_loss`), the centre heatmap's MSE and
  the offsets' L1 on object pixels; the forward pass in bfloat16 where the CPU has it;
* the next batch is made in a worker thread while the network trains on the current one;
* after every epoch a checkpoint ``OUT.ckpt`` beside the weights; at the end the weights file
  ``OUT`` (:mod:`sgbot.observe.learned.weights`), the network without the optimiser.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from sgbot.base.threads import torch_threads
from sgbot.base.version import code_version
from sgbot.data.loaders import records_hash
from sgbot.observe.learned.config import SegmenterRecipe
from sgbot.observe.learned.data import FrameCache, build_cache, sample_batch
from sgbot.observe.learned.net import SegmenterNet
from sgbot.observe.learned.refine_train import add_refiner
from sgbot.observe.learned.weights import load_file, save_file

#: Objects with fewer pixels in a crop are left out of the instance loss (a sliver at its border).
_MIN_INSTANCE_PIXELS = 4
#: A progress line every this many steps within an epoch (and one at each epoch's end).
_LOG_EVERY = 100

__all__ = ["instance_loss", "segmenter_loss", "train_segmenter", "learning_rate", "bf16_supported"]


def segmenter_loss(
    net: SegmenterNet, batch: Mapping[str, torch.Tensor], recipe: SegmenterRecipe
) -> tuple[torch.Tensor, dict[str, float]]:
    """The training loss of one batch (:func:`~sgbot.observe.learned.data.sample_batch`) and its terms."""
    s = recipe.train
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=s.bf16 and bf16_supported()):
        outputs = net(batch["input"].contiguous(memory_format=torch.channels_last))
    semantic, centre, offset = (o.float() for o in outputs)
    target, weight = batch["semantic"], batch["weight"]
    ce = -(target * F.log_softmax(semantic, dim=1)).sum(1, keepdim=True)
    sem = (ce * weight).sum() / weight.sum()
    heat = F.mse_loss(centre, batch["heat"])
    mask = (batch["instance"] > 0).float()
    off = ((offset - batch["offset"]).abs() * mask).sum() / (2.0 * mask.sum()).clamp_min(1.0)
    inst = instance_loss(semantic, batch["instance"], batch["instance_class"])
    total = sem + s.centre_weight * heat + s.offset_weight * off + s.instance_weight * inst
    terms = {"semantic": sem, "heat": heat, "offset": off, "instance": inst, "total": total}
    return total, {k: float(v.detach()) for k, v in terms.items()}


def instance_loss(semantic: torch.Tensor, instance: torch.Tensor, classes: torch.Tensor) -> torch.Tensor:
    """Cross-entropy of each object's *mean* object-class logits over its pixels (what the
    segmenter classifies an instance by), every object of the batch weighing the same.

    Args:
        semantic: (B, C, h, w) logits; channel 0 (background) is left out.
        instance: (B, 1, h, w) object of each pixel (0 none, j + 1 object j).
        classes: (B, M) head class of object j (-1 none).
    """
    B, C = semantic.shape[:2]
    owner = instance.long().flatten(1)  # (B, hw)
    M = classes.shape[1]
    logits = semantic[:, 1:].flatten(2).transpose(1, 2)  # (B, hw, C - 1)
    sums = semantic.new_zeros(B, M + 1, C - 1).scatter_add_(1, owner[..., None].expand(-1, -1, C - 1), logits)
    counts = semantic.new_zeros(B, M + 1).scatter_add_(1, owner, torch.ones_like(owner, dtype=semantic.dtype))
    mean = sums[:, 1:] / counts[:, 1:, None].clamp_min(1.0)
    listed = (classes >= 1) & (counts[:, 1:] >= _MIN_INSTANCE_PIXELS)
    if not listed.any():
        return semantic.sum() * 0.0
    return F.cross_entropy(mean[listed], classes[listed].long() - 1)


def bf16_supported() -> bool:
    """Whether this CPU runs bfloat16 convolutions natively (oneDNN with AVX512-BF16 or AMX)."""
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


def learning_rate(step: int, total: int, recipe: SegmenterRecipe) -> float:
    """Linear warm-up over ``warmup_steps``, then a cosine from ``lr`` to ``lr / 50``."""
    s = recipe.train
    if step < s.warmup_steps:
        return s.lr * (step + 1) / s.warmup_steps
    t = (step - s.warmup_steps) / max(1, total - s.warmup_steps)
    return s.lr / 50 + (s.lr - s.lr / 50) * 0.5 * (1 + math.cos(math.pi * min(1.0, t)))


def _resume(
    ckpt: Path, recipe: SegmenterRecipe, data_hash: str, net: SegmenterNet, opt: Any
) -> tuple[int, list[list[float]]]:
    """Load a checkpoint of this run (recipe and data) into ``net`` and ``opt``; (step, history)."""
    doc = load_file(ckpt, argument="checkpoint")
    same_recipe = json.dumps(doc.get("recipe"), sort_keys=True) == json.dumps(
        recipe.to_dict(), sort_keys=True
    )
    if not same_recipe or doc.get("data_hash") != data_hash:
        raise ValueError(
            f"checkpoint: {str(ckpt)!r} belongs to another recipe or other data; "
            "remove it or pass restart=True (--restart)"
        )
    net.load_state_dict(doc["model"])
    opt.load_state_dict(doc["optimiser"])
    return int(doc["step"]), [list(map(float, h)) for h in doc.get("history", [])]


class _Batches:
    """The batch of every step (epoch order, then the step's crops and augmentation), made one step
    ahead in a worker thread while the network trains on the current one."""

    def __init__(self, cache: FrameCache, recipe: SegmenterRecipe) -> None:
        self.cache, self.recipe = cache, recipe
        self.per_epoch = math.ceil(len(cache) / recipe.train.batch_size)
        self.orders: dict[int, np.ndarray] = {}
        self.pool = ThreadPoolExecutor(max_workers=1)

    def make(self, step: int) -> dict[str, torch.Tensor]:
        epoch, k = divmod(step, self.per_epoch)
        if epoch not in self.orders:
            self.orders = {
                epoch: np.random.default_rng([self.recipe.train.seed, epoch]).permutation(len(self.cache))
            }
        b = self.recipe.train.batch_size
        rng = np.random.default_rng([self.recipe.train.seed, 1_000_003, step])
        return sample_batch(
            self.cache, self.orders[epoch][k * b : (k + 1) * b], rng, self.recipe.train, self.recipe.net
        )

    def run(self, first: int, total: int) -> Iterator[tuple[int, dict[str, torch.Tensor]]]:
        try:
            pending = self.pool.submit(self.make, first) if first < total else None
            for step in range(first, total):
                batch = pending.result()
                pending = self.pool.submit(self.make, step + 1) if step + 1 < total else None
                yield step, batch
        finally:
            self.pool.shutdown(wait=True, cancel_futures=True)


def _run_steps(
    net: SegmenterNet,
    opt: torch.optim.Optimizer,
    cache: FrameCache,
    recipe: SegmenterRecipe,
    state: dict[str, Any],
    save: Callable[[], None],
    log: Callable[[str], None] | None,
) -> None:
    """Train from ``state["step"]`` to the end, saving after every epoch; ``state`` is updated."""
    batches = _Batches(cache, recipe)
    per_epoch, epochs = batches.per_epoch, recipe.train.epochs
    total = per_epoch * epochs
    start = time.perf_counter()
    sums: dict[str, float] = {}
    for step, batch in batches.run(state["step"], total):
        for group in opt.param_groups:
            group["lr"] = learning_rate(step, total, recipe)
        loss, terms = segmenter_loss(net, batch, recipe)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), recipe.train.grad_clip)
        opt.step()
        for name, v in terms.items():
            sums[name] = sums.get(name, 0.0) + v
        state["step"] = step + 1
        if log is not None and state["step"] % _LOG_EVERY == 0 and state["step"] % per_epoch:
            seconds = time.perf_counter() - start + state["seconds_before"]
            done = state["step"] % per_epoch
            log(f"  step {state['step']}/{total}  loss {sums['total'] / done:.4f}  {seconds:.0f} s")
        if state["step"] % per_epoch:
            continue
        means = {name: v / per_epoch for name, v in sums.items()}
        sums = {}
        state["history"].append([float(state["step"]), means["total"]])
        state["final_terms"] = means
        save()
        if log is not None:
            terms_text = ", ".join(f"{k} {v:.4f}" for k, v in means.items() if k != "total")
            seconds = time.perf_counter() - start + state["seconds_before"]
            log(
                f"epoch {state['step'] // per_epoch}/{epochs}  step {state['step']}/{total}  "
                f"loss {means['total']:.4f} ({terms_text})  {seconds:.0f} s"
            )


def train_segmenter(
    records: Sequence[Any],
    out: str | os.PathLike[str],
    *,
    recipe: SegmenterRecipe | None = None,
    manifest: Mapping[str, Any] | None = None,
    threads: int | None = 2,
    restart: bool = False,
    log: Callable[[str], None] | None = print,
) -> dict[str, Any]:
    """Train the segmenter on every frame of ``records`` and write the weights to ``out``.

    Args:
        records: scene records (both states and every view of each are used).
        out: the weights file (``.pt``); the checkpoint is ``out`` with the suffix ``.ckpt``.
        recipe: network and run (default :class:`~sgbot.observe.learned.config.SegmenterRecipe`).
        manifest: the dataset's manifest (its checksums identify the data in the checkpoint).
        threads: torch threads (``None`` leaves the count as it is).
        restart: ignore an existing checkpoint.
        log: where progress lines go (``None``: silent).

    Returns:
        A summary: ``path``, ``checkpoint``, ``frames``, ``steps``, ``steps_run``, ``seconds``
        (the first pass's training), ``cache_seconds``, ``final_loss``, ``final_terms``, ``bytes``,
        ``data_hash``, and ``refiner`` (the second pass's :func:`~sgbot.observe.learned.refine_train.add_refiner`
        summary) when the recipe has one.

    Raises:
        ValueError: no frames, or a checkpoint of another recipe or other data.
    """
    recipe = recipe or SegmenterRecipe()
    out = Path(out)
    ckpt = out.with_suffix(".ckpt")
    data_hash = records_hash(records, manifest)
    with torch_threads(threads, name="threads"):
        t0 = time.perf_counter()
        cache = build_cache(records, recipe.net)
        cache_seconds = time.perf_counter() - t0
        if log is not None:
            log(f"cached {len(cache)} frames ({cache.nbytes / 1e6:.0f} MB) in {cache_seconds:.0f} s")
        torch.manual_seed(recipe.train.seed)
        net = SegmenterNet(recipe.net).to(memory_format=torch.channels_last).train()
        opt = torch.optim.AdamW(net.parameters(), lr=recipe.train.lr, weight_decay=recipe.train.weight_decay)
        state: dict[str, Any] = {"step": 0, "history": [], "seconds_before": 0.0}
        if ckpt.is_file() and not restart:
            state["step"], state["history"] = _resume(ckpt, recipe, data_hash, net, opt)
            state["seconds_before"] = float(load_file(ckpt, argument="checkpoint").get("seconds", 0.0))
        first = state["step"]
        t1 = time.perf_counter()

        def save() -> None:
            seconds = state["seconds_before"] + time.perf_counter() - t1
            save_file(ckpt, _checkpoint(net, opt, recipe, data_hash, state, seconds))

        _run_steps(net, opt, cache, recipe, state, save, log)
        seconds = state["seconds_before"] + time.perf_counter() - t1
    focal_px = cache.focal_px
    meta: dict[str, Any] = {
        "frames": len(cache),
        "steps": state["step"],
        "seconds": round(seconds, 1),
        "cache_seconds": round(cache_seconds, 1),
        "final_loss": state["history"][-1][1] if state["history"] else None,
        "final_terms": state.get("final_terms", {}),
        "data_hash": data_hash,
        "code_version": code_version(),
        "recipe": recipe.to_dict(),
    }
    del cache  # the second pass cuts its own crops
    # the scale the frames were learnt at (the recipe's focal length rounded to a whole shrink factor)
    config = replace(recipe.net, focal_px=round(focal_px, 4))
    save_file(out, {"config": config.to_dict(), "model": _state(net), "meta": meta})
    if recipe.refiner is not None:  # the second pass, on this first pass's outputs
        refiner = add_refiner(records, out, recipe.refiner, threads=threads, log=log)
        meta["refiner"] = refiner
    return {
        **meta,
        "path": str(out),
        "checkpoint": str(ckpt),
        "steps_run": state["step"] - first,
        "bytes": out.stat().st_size,
    }


def _state(net: SegmenterNet) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone().contiguous() for k, v in net.state_dict().items()}


def _checkpoint(
    net: SegmenterNet,
    opt: Any,
    recipe: SegmenterRecipe,
    data_hash: str,
    state: Mapping[str, Any],
    seconds: float,
) -> dict[str, Any]:
    return {
        "config": recipe.net.to_dict(),
        "model": _state(net),
        "optimiser": opt.state_dict(),
        "step": int(state["step"]),
        "history": state["history"],
        "recipe": recipe.to_dict(),
        "data_hash": data_hash,
        "seconds": float(seconds),
        "code_version": code_version(),
    }
