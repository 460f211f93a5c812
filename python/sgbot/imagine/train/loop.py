"""The training loop shared by A, B and Graph-to-3D: seeded, resumable, with a progress bar.

Every loop runs for a fixed number of optimiser *steps* (``epochs * ceil(items / batch)``) and
is a pure function of ``(data, configs, seed)``:

* epoch ``e`` visits the items in ``numpy.random.default_rng([seed, e]).permutation``;
* step ``s`` takes its random numbers (point subsets, AtlasNet's 2-D samples, the VAE noise)
  from generators seeded with ``(seed, s)``;

so a run killed at any time and restarted from its last checkpoint (written every
``checkpoint_every`` steps and at the end, atomically) ends with exactly the parameters of an
uninterrupted run.  A checkpoint that belongs to another config or other data is refused with a
message (pass ``restart=True`` / ``--restart`` to start over); a complete one is loaded instead
of retraining.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sgbot.base.hashing import stable_seed
from sgbot.imagine.checkpoints import CheckpointError, load_checkpoint, save_checkpoint
from sgbot.imagine.hints import hint
from sgbot.imagine.train.config import TrainConfig

__all__ = [
    "TrainResult",
    "generator",
    "train_loop",
]


@dataclass
class TrainResult:
    """What a training run returns: the model (eval mode), the checkpoint's path, the loss
    history ``[[step, mean loss over the steps since the last entry], ...]``, the steps run in
    this call (0 when a complete checkpoint was loaded), seconds spent, and ``extra`` (final
    metrics)."""

    model: torch.nn.Module
    path: Path | None
    history: list[list[float]]
    steps_run: int
    seconds: float
    extra: dict[str, Any]


def generator(*parts: Any) -> torch.Generator:
    """A torch generator seeded with :func:`~sgbot.base.hashing.stable_seed` of ``parts``."""
    return torch.Generator().manual_seed(stable_seed(*parts))


def _resume(
    path: Path,
    kind: str,
    model: torch.nn.Module,
    opt: torch.optim.Optimizer,
    model_config: Mapping[str, Any],
    train: TrainConfig,
    data_hash: str,
) -> dict[str, Any]:
    """Load the checkpoint at ``path`` into the model and optimiser; refuse one of another run."""
    ck = load_checkpoint(path, kind)
    problems = []
    if ck["model_config"] != dict(model_config):
        problems.append(f"model config {ck['model_config']} != {dict(model_config)}")
    ident = {k: v for k, v in ck["train_config"].items() if k != "checkpoint_every"}
    if ident != train.identity():
        problems.append(f"training config {ident} != {train.identity()}")
    if ck["data_hash"] != data_hash:
        problems.append(f"data hash {ck['data_hash'][:12]} != {data_hash[:12]} (other data)")
    if problems:
        raise CheckpointError(
            f"checkpoint {str(path)!r} belongs to another run: {'; '.join(problems)}. Delete it or "
            f"restart ({hint(kind)} --restart)"
        )
    try:
        model.load_state_dict(ck["model"])
        if ck.get("optimizer") is not None:
            opt.load_state_dict(ck["optimizer"])
    except (RuntimeError, ValueError, KeyError) as exc:
        raise CheckpointError(
            f"checkpoint {str(path)!r} does not fit the model ({exc}); delete it or "
            f"restart ({hint(kind)} --restart)"
        ) from None
    return ck


def _optimiser_step(
    model: torch.nn.Module,
    opt: torch.optim.Optimizer,
    train: TrainConfig,
    step_fn: Callable[[np.ndarray, int, int], tuple[torch.Tensor, dict[str, float]]],
    step: int,
    per_epoch: int,
    n_items: int,
    desc: str,
) -> tuple[torch.Tensor, dict[str, float]]:
    """Optimiser step ``step``: its batch of the epoch's seeded permutation, the epoch's learning
    rate, ``step_fn``'s loss (which must be finite), the gradient (clipped) and Adam's update."""
    epoch, j = divmod(step, per_epoch)
    order = np.random.default_rng([train.seed, epoch]).permutation(n_items)
    idx = order[j * train.batch_size : (j + 1) * train.batch_size]
    for group in opt.param_groups:
        group["lr"] = train.lr_at(epoch)
    loss, terms = step_fn(idx, epoch, step)
    if not torch.isfinite(loss):
        raise FloatingPointError(
            f"{desc}: the loss became {float(loss)} at step {step}; lower the learning rate or check the data"
        )
    opt.zero_grad(set_to_none=True)
    loss.backward()
    if train.grad_clip > 0:
        torch.nn.utils.clip_grad_norm_(model.parameters(), train.grad_clip)
    opt.step()
    return loss, terms


def train_loop(
    *,
    kind: str,
    model: torch.nn.Module,
    model_config: Mapping[str, Any],
    train: TrainConfig,
    n_items: int,
    step_fn: Callable[[np.ndarray, int, int], tuple[torch.Tensor, dict[str, float]]],
    path: Path | None,
    data_hash: str,
    progress: bool,
    restart: bool,
    desc: str,
    finish: Callable[[], dict[str, Any]] | None = None,
    stop_after: int | None = None,
    extra: Mapping[str, Any] | None = None,
    position: int = 0,
) -> TrainResult:
    """Run ``step_fn(batch indices, epoch, step) -> (loss, terms)`` for ``train.epochs`` epochs
    with Adam, resuming from and checkpointing to ``path`` (see the module docstring); ``finish``
    gives the final metrics of a complete run."""
    from tqdm import tqdm  # deferred: tqdm only for a run

    t0 = time.perf_counter()
    if n_items < 1:
        raise ValueError(f"{desc}: no training items")
    per_epoch = -(-n_items // train.batch_size)
    total = train.epochs * per_epoch
    opt = torch.optim.Adam(model.parameters(), lr=train.lr, foreach=True)
    step = 0
    history: list[list[float]] = []
    if path is not None and path.exists() and not restart:
        ck = _resume(path, kind, model, opt, model_config, train, data_hash)
        step = int(ck["step"])
        history = [list(h) for h in ck.get("history", [])]
        if ck.get("complete") and step >= total:
            model.eval()
            return TrainResult(model, path, history, 0, time.perf_counter() - t0, dict(ck.get("extra", {})))

    def save(complete: bool, more: Mapping[str, Any] | None = None) -> None:
        if path is None:
            return
        save_checkpoint(
            path,
            kind=kind,
            model=model,
            model_config=model_config,
            train_config=train.to_dict(),
            optimizer=opt,
            step=step,
            total_steps=total,
            complete=complete,
            data_hash=data_hash,
            history=history,
            extra={**dict(extra or {}), **dict(more or {})},
        )

    start = step
    model.train()
    window: list[float] = []
    log_every = max(1, min(per_epoch, 50))
    bar = tqdm(
        total=total,
        initial=step,
        desc=desc,
        disable=not progress,
        unit="step",
        dynamic_ncols=True,
        position=position,
    )
    try:
        while step < total:
            if stop_after is not None and step - start >= stop_after:
                break
            loss, terms = _optimiser_step(model, opt, train, step_fn, step, per_epoch, n_items, desc)
            step += 1
            window.append(float(loss.detach()))
            if step % log_every == 0 or step == total:
                history.append([float(step), float(np.mean(window))])
                window = []
            bar.update(1)
            bar.set_postfix({k: f"{v:.4g}" for k, v in terms.items()}, refresh=False)
            if step % train.checkpoint_every == 0 and step < total:
                save(False)
    finally:
        bar.close()
    model.eval()
    done = step >= total
    more: dict[str, Any] = {}
    if done and finish is not None:
        more = finish()
    save(done, more)
    if done:
        more = {**dict(extra or {}), **more}
    return TrainResult(model, path, history, step - start, time.perf_counter() - t0, more)
