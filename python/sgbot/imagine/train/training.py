"""Training loops of A, B and Graph-to-3D: seeded, resumable, with progress bars.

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

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sgbot.imagine.checkpoints import CheckpointError, hint, load_checkpoint, save_checkpoint
from sgbot.imagine.nets.atlasnet import (
    AtlasConfig,
    AtlasNet,
    chamfer_distance,
    normalise_canonical,
    normalise_partial,
    resample_points,
)
from sgbot.imagine.nets.graph2box import Graph2Box, GraphBatch, GraphConfig, mirror_sample
from sgbot.imagine.train.data import stable_seed

__all__ = [
    "TrainConfig",
    "TrainResult",
    "SHAPE_TRAIN",
    "PRIOR_TRAIN",
    "GRAPH_TRAIN",
    "train_atlas",
    "train_graph",
    "encode_clouds",
    "graph_statistics",
]


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings (stored in the checkpoint; a resumed run must use the same).

    Attributes:
        epochs: passes over the training items.
        batch_size: items per step.
        lr: Adam learning rate.
        lr_decay_epoch: from this epoch on the rate is ``lr * lr_decay`` (None: constant).
        lr_decay: the factor.
        grad_clip: gradient-norm clip (0: none).
        seed: seed of the data order and of every random draw.
        checkpoint_every: steps between checkpoints (the last step always writes one).
    """

    epochs: int = 10
    batch_size: int = 16
    lr: float = 1e-3
    lr_decay_epoch: int | None = None
    lr_decay: float = 0.1
    grad_clip: float = 0.0
    seed: int = 0
    checkpoint_every: int = 200

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "checkpoint_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"TrainConfig.{name}: expected an int >= 1, got {v!r}")
        if not (isinstance(self.lr, (int, float)) and math.isfinite(self.lr) and self.lr > 0):
            raise ValueError(f"TrainConfig.lr: expected a finite number > 0, got {self.lr!r}")
        if self.lr_decay_epoch is not None and (
            isinstance(self.lr_decay_epoch, bool) or self.lr_decay_epoch < 0
        ):
            raise ValueError(
                f"TrainConfig.lr_decay_epoch: expected an int >= 0 or None, got {self.lr_decay_epoch!r}"
            )
        if self.grad_clip < 0:
            raise ValueError(f"TrainConfig.grad_clip: expected >= 0, got {self.grad_clip!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def identity(self) -> dict[str, Any]:
        """The settings a resumed run must share (all but ``checkpoint_every``)."""
        d = self.to_dict()
        d.pop("checkpoint_every")
        return d

    def lr_at(self, epoch: int) -> float:
        if self.lr_decay_epoch is not None and epoch >= self.lr_decay_epoch:
            return self.lr * self.lr_decay
        return self.lr


#: Default recipes (the shipped weights; sizes and the time arithmetic in docs/models.md).
SHAPE_TRAIN = TrainConfig(
    epochs=240, batch_size=16, lr=1e-3, lr_decay_epoch=180, seed=0, checkpoint_every=200
)
PRIOR_TRAIN = TrainConfig(epochs=6, batch_size=16, lr=1e-3, lr_decay_epoch=5, seed=0, checkpoint_every=200)
GRAPH_TRAIN = TrainConfig(
    epochs=60, batch_size=8, lr=5e-4, lr_decay_epoch=45, grad_clip=5.0, seed=0, checkpoint_every=500
)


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


def _generator(*parts: Any) -> torch.Generator:
    return torch.Generator().manual_seed(stable_seed(*parts))


def _loop(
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
    from tqdm import tqdm

    t0 = time.perf_counter()
    if n_items < 1:
        raise ValueError(f"{desc}: no training items")
    per_epoch = -(-n_items // train.batch_size)
    total = train.epochs * per_epoch
    opt = torch.optim.Adam(model.parameters(), lr=train.lr, foreach=True)
    step = 0
    history: list[list[float]] = []
    if path is not None and path.exists() and not restart:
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
            epoch, j = divmod(step, per_epoch)
            order = np.random.default_rng([train.seed, epoch]).permutation(n_items)
            idx = order[j * train.batch_size : (j + 1) * train.batch_size]
            for group in opt.param_groups:
                group["lr"] = train.lr_at(epoch)
            loss, terms = step_fn(idx, epoch, step)
            if not torch.isfinite(loss):
                raise FloatingPointError(
                    f"{desc}: the loss became {float(loss)} at step {step}; "
                    f"lower the learning rate or check the data"
                )
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if train.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), train.grad_clip)
            opt.step()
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


# ----------------------------------------------------------------------------- AtlasNet


def _normalised(clouds: Sequence[np.ndarray], kind: str) -> tuple[list[np.ndarray], np.ndarray]:
    norm = normalise_canonical if kind == "atlas-shape" else normalise_partial
    out, scales = [], []
    for c in clouds:
        p, _, s = norm(c)
        out.append(p.astype(np.float32))
        scales.append(s)
    return out, np.asarray(scales)


def _batch_points(clouds: Sequence[np.ndarray], idx: np.ndarray, count: int, *parts: Any) -> torch.Tensor:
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
        x = _batch_points(norm, idx, cfg.input_points, tr.seed, kind, "points", step)
        y = model(x, generator=_generator(tr.seed, kind, "uv", step))
        loss = chamfer_distance(y, x)
        return loss, {"chamfer": float(loss.detach())}

    def finish() -> dict[str, Any]:
        n = min(len(norm), 256)
        vals = []
        with torch.no_grad():
            for start in range(0, n, 64):
                x = _batch_points(
                    norm, np.arange(start, min(start + 64, n)), cfg.input_points, tr.seed, kind, "eval"
                )
                y = model.decode(model.encode(x), cfg.train_points_per_patch)
                vals.append(chamfer_distance(y, x, reduce=False))
        return {"chamfer": float(torch.cat(vals).mean()), "items": len(norm)}

    return _loop(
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
        x = _batch_points(norm, idx, n_pts, seed, kind, "encode")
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
    graph samples (:func:`sgbot.imagine.train.data.graph_sample`); at the end the latent Gaussian is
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
        out = model(b, generator=_generator(tr.seed, kind, "z", step))
        loss, terms = model.loss(b, out)
        return loss, {k: terms[k] for k in ("box", "shape", "yaw_bin", "kl", "relation", "overlap", "prior")}

    def finish() -> dict[str, Any]:
        mus, totals = [], []
        with torch.no_grad():
            for start in range(0, len(samples), 64):
                b = GraphBatch.collate(samples[start : start + 64])
                mu, _ = model.encode(b)
                mus.append(mu[b.obj_mask])
                out = model(b, generator=_generator(tr.seed, kind, "final", start))
                totals.append(model.loss(b, out)[1])
        model.fit_latent(torch.cat(mus, 0))
        return {
            "final_terms": {k: float(np.mean([t[k] for t in totals])) for k in totals[0]},
            "latent_nodes": int(sum(m.shape[0] for m in mus)),
            "items": len(samples),
        }

    return _loop(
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
