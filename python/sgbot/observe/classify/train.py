"""Training the instance classifier: seeded, one progress line per epoch.

:func:`train_classifier` (what ``sgbot train segmenter`` can call after the segmenter) reads a
dataset's train split, cuts its instances out once (:func:`~sgbot.observe.classify.data.cached_patches`)
and runs :func:`fit`: ``epochs * ceil(instances / batch_size)`` AdamW steps on augmented inputs
(:func:`~sgbot.observe.classify.data.sample`), the cross-entropy with label smoothing.

* epoch ``e`` visits the instances in ``numpy.random.default_rng([seed, e]).permutation`` order,
  step ``s`` draws its augmentation from ``default_rng([seed, 1_000_003, s])``, the initial weights
  come from ``torch.manual_seed(seed)``: the same data, recipe and seed give the same weights (on
  one machine and thread count);
* the next batch is made in a worker thread while the network trains on the current one.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from sgbot.base.checks import as_int, as_int_or_none
from sgbot.base.threads import torch_threads
from sgbot.base.version import code_version
from sgbot.data.loaders import load_records, records_hash
from sgbot.observe.classify.config import ClassifierRecipe
from sgbot.observe.classify.data import PatchSet, cached_patches, sample
from sgbot.observe.classify.net import ClassifierNet, bf16_supported
from sgbot.observe.classify.patches import opencv_threads
from sgbot.observe.classify.weights import save_file

__all__ = ["fit", "learning_rate", "save_weights", "train_classifier"]


def learning_rate(step: int, total: int, recipe: ClassifierRecipe) -> float:
    """Linear warm-up over ``warmup_share`` of the steps, then a cosine from ``lr`` to ``lr / 100``."""
    s = recipe.train
    warmup = max(1, int(round(s.warmup_share * total)))
    if step < warmup:
        return s.lr * (step + 1) / warmup
    t = (step - warmup) / max(1, total - warmup)
    return s.lr / 100 + (s.lr - s.lr / 100) * 0.5 * (1 + math.cos(math.pi * min(1.0, t)))


class _Batches:
    """The batch of every step, made one step ahead in a worker thread."""

    def __init__(self, patches: PatchSet, recipe: ClassifierRecipe) -> None:
        self.patches, self.recipe = patches, recipe
        self.per_epoch = math.ceil(len(patches) / recipe.train.batch_size)
        self.orders: dict[int, np.ndarray] = {}
        self.pool = ThreadPoolExecutor(max_workers=1)

    def make(self, step: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        epoch, k = divmod(step, self.per_epoch)
        if epoch not in self.orders:
            self.orders = {
                epoch: np.random.default_rng([self.recipe.train.seed, epoch]).permutation(len(self.patches))
            }
        b = self.recipe.train.batch_size
        indices = self.orders[epoch][k * b : (k + 1) * b]
        rng = np.random.default_rng([self.recipe.train.seed, 1_000_003, step])
        parts = [sample(self.patches, int(i), rng, self.recipe.train, self.recipe.patch) for i in indices]
        x = torch.from_numpy(np.stack([p[0] for p in parts]))
        s = torch.from_numpy(np.stack([p[1] for p in parts]))
        return x, s, torch.from_numpy(self.patches.labels[indices])

    def run(self, total: int) -> Iterator[tuple[int, tuple[torch.Tensor, torch.Tensor, torch.Tensor]]]:
        try:
            pending = self.pool.submit(self.make, 0) if total > 0 else None
            for step in range(total):
                batch = pending.result()  # type: ignore[union-attr]
                pending = self.pool.submit(self.make, step + 1) if step + 1 < total else None
                yield step, batch
        finally:
            self.pool.shutdown(wait=True, cancel_futures=True)


def _steps(
    net: ClassifierNet,
    opt: torch.optim.Optimizer,
    batches: _Batches,
    recipe: ClassifierRecipe,
    use_bf16: bool,
    log: Callable[[str], None] | None,
) -> list[list[float]]:
    """Every step of the run; ``[step, mean loss, training accuracy]`` per epoch."""
    s = recipe.train
    total = batches.per_epoch * s.epochs
    history: list[list[float]] = []
    loss_sum = right = seen = 0.0
    start = time.perf_counter()
    for step, (x, scalars, labels) in batches.run(total):
        for group in opt.param_groups:
            group["lr"] = learning_rate(step, total, recipe)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=use_bf16):
            logits = net(x.contiguous(memory_format=torch.channels_last), scalars)
        loss = F.cross_entropy(logits.float(), labels, label_smoothing=s.label_smoothing)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 5.0)
        opt.step()
        loss_sum += float(loss.detach()) * len(labels)
        right += float((logits.argmax(1) == labels).sum())
        seen += len(labels)
        if (step + 1) % batches.per_epoch == 0:
            history.append([float(step + 1), loss_sum / seen, right / seen])
            if log is not None:
                log(
                    f"epoch {(step + 1) // batches.per_epoch}/{s.epochs}  step {step + 1}/{total}  "
                    f"loss {loss_sum / seen:.4f}  train accuracy {right / seen:.3f}  {time.perf_counter() - start:.0f} s"
                )
            loss_sum = right = seen = 0.0
    return history


def fit(
    patches: PatchSet,
    recipe: ClassifierRecipe,
    *,
    log: Callable[[str], None] | None = print,
) -> tuple[ClassifierNet, dict[str, Any]]:
    """Train a fresh network on ``patches`` (in the caller's torch thread count).

    Returns:
        ``(net in eval mode, facts)`` with ``steps``, ``seconds``, ``history`` ([step, mean loss,
        training accuracy] per epoch), ``final_loss`` and ``bf16`` (whether autocast ran).

    Raises:
        ValueError: the patches' classes are not the network's.
    """
    s = recipe.train
    if tuple(patches.classes) != tuple(recipe.net.classes):
        raise ValueError(f"patches: classes {patches.classes} differ from the network's {recipe.net.classes}")
    torch.manual_seed(s.seed)
    net = ClassifierNet(recipe.net).to(memory_format=torch.channels_last).train()
    opt = torch.optim.AdamW(net.parameters(), lr=s.lr, weight_decay=s.weight_decay)
    batches = _Batches(patches, recipe)
    use_bf16 = bool(s.bf16 and bf16_supported())
    start = time.perf_counter()
    with opencv_threads(1):  # the batches are made in one worker thread beside torch's
        history = _steps(net, opt, batches, recipe, use_bf16, log)
    facts = {
        "steps": batches.per_epoch * s.epochs,
        "seconds": round(time.perf_counter() - start, 1),
        "history": history,
        "final_loss": history[-1][1] if history else None,
        "bf16": use_bf16,
    }
    return net.eval(), facts


def _state(net: ClassifierNet) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone().contiguous() for k, v in net.state_dict().items()}


def save_weights(
    net: ClassifierNet, recipe: ClassifierRecipe, out: str | os.PathLike[str], meta: Mapping[str, Any]
) -> Path:
    """Write a weights file (:mod:`sgbot.observe.classify.weights`) of a trained network."""
    return save_file(
        out,
        {
            "patch": recipe.patch.to_dict(),
            "config": recipe.net.to_dict(),
            "model": _state(net),
            "meta": dict(meta),
        },
    )


def train_classifier(
    data_dir: str | os.PathLike[str],
    out_path: str | os.PathLike[str],
    *,
    epochs: int | None = None,
    threads: int | None = 2,
    seed: int | None = None,
    progress: Callable[[str], None] | None = print,
    recipe: ClassifierRecipe | None = None,
    max_scenes: int | None = None,
    cache_folder: str | os.PathLike[str] | None = None,
) -> dict[str, Any]:
    """Train the classifier on the train split of the dataset at ``data_dir``; write ``out_path``.

    Args:
        data_dir: a dataset (``sgbot dataset generate``); its train split is used, every view of
            both states.
        out_path: the weights file (``.pt``).
        epochs, seed: override the recipe's (default :class:`~sgbot.observe.classify.config.ClassifierRecipe`).
        threads: the cores to use: as many threads cut the instances out, then one makes the
            batches while ``threads - 1`` (at least 1) run torch (``None``: one cutting thread,
            torch's count left as it is).
        progress: where progress lines go (``None``: silent).
        recipe: patch, network and run.
        max_scenes: use only the first scenes of the split (quick runs).
        cache_folder: where the cut-out instances are kept (default the cache folder's ``classifier/``).

    Returns:
        A report: ``path``, ``bytes``, ``instances``, ``per_class``, ``steps``, ``seconds``
        (training), ``cache_seconds``, ``cached`` (the instances came from the cache),
        ``final_loss``, ``history``, ``data_hash``, ``code_version``, ``recipe``.

    Raises:
        ValueError: naming the argument: no dataset or no train split, bad epochs, seed or threads.
    """
    recipe = recipe or ClassifierRecipe()
    as_int_or_none(threads, "threads", minimum=1)
    changes: dict[str, Any] = {}
    if epochs is not None:
        changes["epochs"] = as_int(epochs, "epochs", minimum=1)
    if seed is not None:
        changes["seed"] = as_int(seed, "seed", minimum=0)
    recipe = replace(recipe, train=replace(recipe.train, **changes)) if changes else recipe
    if not Path(data_dir).is_dir():
        raise ValueError(
            f"data_dir: {str(data_dir)!r} is not a folder (a dataset from `sgbot dataset generate`)"
        )
    records, manifest = load_records(data_dir, "train")
    if max_scenes is not None:
        records = records[: as_int(max_scenes, "max_scenes", minimum=1)]
    data_hash = records_hash(records, manifest)
    with torch_threads(None if threads is None else max(1, threads - 1), name="threads"):
        t0 = time.perf_counter()

        def cut(done: int, total: int) -> None:
            if progress is not None:
                progress(f"instances: {done}/{total} frames cut out  {time.perf_counter() - t0:.0f} s")

        patches, cache_path, cached = cached_patches(
            records,
            data_hash,
            recipe.patch,
            recipe.net.classes,
            threads=threads or 1,
            progress=cut,
            folder=cache_folder,
        )
        cache_seconds = time.perf_counter() - t0
        if progress is not None:
            progress(
                f"{len(patches)} instances ({patches.nbytes / 1e6:.0f} MB, {'read from' if cached else 'written to'} "
                f"{cache_path}) in {cache_seconds:.0f} s"
            )
        net, facts = fit(patches, recipe, log=progress)
    meta = {
        "instances": len(patches),
        "per_class": patches.counts(),
        "steps": facts["steps"],
        "seconds": facts["seconds"],
        "cache_seconds": round(cache_seconds, 1),
        "cached": cached,
        "final_loss": facts["final_loss"],
        "history": facts["history"],
        "bf16": facts["bf16"],
        "threads": threads,
        "data_hash": data_hash,
        "code_version": code_version(),
        "recipe": recipe.to_dict(),
    }
    out = save_weights(net, recipe, out_path, meta)
    return {**meta, "path": str(out), "bytes": out.stat().st_size}
