"""Training the refiner (:mod:`~sgbot.observe.learned.refine`) on a trained first pass.

:func:`refine_crops` runs the first pass (frozen) on training frames and cuts full-resolution crops
of the refiner's input and the true object mask, half of them centred where the first pass is wrong
(mostly the thin parts of cutlery), half on a random object pixel.  :func:`train_refiner` fits the
refiner to them: augmented by quarter turns and flips (the refiner is local, so any orientation is
fair), a new colour for the objects of a crop (their shading kept) and whole-crop hue rotation,
greyscale, channel shuffle, contrast and brightness, and lost depth; loss: the pixels' binary
cross-entropy, pixels that the first pass gets wrong weighted more.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from sgbot.base import vocab
from sgbot.base.threads import torch_threads
from sgbot.observe.learned.config import RefinerRecipe
from sgbot.observe.learned.data import frames_of, hue_matrix, random_colour
from sgbot.observe.learned.features import frame_arrays
from sgbot.observe.learned.refine import RefinerNet, object_logit, refine_features
from sgbot.observe.learned.segmenter import LearnedSegmenter
from sgbot.observe.learned.weights import load_file, save_file

__all__ = ["refine_crops", "train_refiner", "add_refiner"]


def _object_mask(seg: np.ndarray, classes: Mapping[int, str]) -> np.ndarray:
    """(H, W) bool: pixels of objects (not the table, not the background) of a ``seg`` image
    (node + 1 per pixel)."""
    lookup = np.zeros(int(seg.max()) + 1, dtype=bool)
    for node, cls in classes.items():
        if cls != vocab.SUPPORT_CLASS and node + 1 < lookup.size:
            lookup[node + 1] = True
    return lookup[seg]


def _centres(
    wrong: np.ndarray, target: np.ndarray, n: int, share: float, rng: np.random.Generator
) -> np.ndarray:
    H, W = target.shape
    pools = [np.flatnonzero(wrong), np.flatnonzero(target)]
    out = []
    for _ in range(n):
        pool = pools[0] if (rng.random() < share and pools[0].size) else pools[1]
        j = int(pool[rng.integers(pool.size)]) if pool.size else int(rng.integers(H * W))
        out.append(divmod(j, W))
    return np.array(out)


def refine_crops(
    first_pass: Any,
    frames: Iterable[tuple[Any, Mapping[int, str]]],
    recipe: RefinerRecipe,
    *,
    total: int | None = None,
    log: Callable[[str], None] | None = print,
) -> dict[str, np.ndarray]:
    """Crops for the refiner: ``{"input": (N, 6, c, c) float16, "target": (N, c, c) uint8}``.

    Args:
        first_pass: a :class:`~sgbot.observe.learned.segmenter.LearnedSegmenter` (its
            ``object_probability``).
        frames: ``(view, {node: class})`` pairs (views with rgb, depth, seg and K); every k-th
            is used, k = ``len(frames) // recipe.frames`` (at least 1), at most ``recipe.frames``
            of them (the dataset's 3,808 training frames and 2,000: the first 2,000).
        total: how many ``frames`` there are; given, they are read one at a time (a generator
            will do); ``None``: they are listed first.
    """
    if total is None:
        frames = list(frames)
        total = len(frames)
    if total < 1:
        raise ValueError("frames: no training frames")
    every, wanted = max(1, int(total) // int(recipe.frames)), int(recipe.frames)
    rng = np.random.default_rng(recipe.seed)
    c, inputs, targets = int(recipe.crop), [], []
    t0 = time.perf_counter()
    # one frame at a time: holding every view would keep its images (6 GB for the dataset)
    chosen = (f for n, f in enumerate(frames) if n % every == 0 and n // every < wanted)
    for i, (view, classes) in enumerate(chosen):
        rgb, depth, _ = frame_arrays(view)
        target = _object_mask(np.asarray(view.seg), classes)
        logit = object_logit(first_pass.object_probability(view))
        x = refine_features(rgb, depth, logit)
        H, W = target.shape
        if H < c or W < c:
            raise ValueError(f"frames: a {H} x {W} frame is smaller than the {c} px crop")
        for cy, cx in _centres(
            target != (logit > 0), target, recipe.crops_per_frame, recipe.error_share, rng
        ):
            y0, x0 = int(np.clip(cy - c // 2, 0, H - c)), int(np.clip(cx - c // 2, 0, W - c))
            inputs.append(x[:, y0 : y0 + c, x0 : x0 + c].astype(np.float16))
            targets.append(target[y0 : y0 + c, x0 : x0 + c].astype(np.uint8))
        if log is not None and (i + 1) % 200 == 0:
            log(
                f"refiner crops: {i + 1}/{min(wanted, -(-int(total) // every))} frames, {time.perf_counter() - t0:.0f} s"
            )
    if not inputs:
        raise ValueError("frames: no training frames")
    return {"input": np.stack(inputs), "target": np.stack(targets)}


def _augment(x: np.ndarray, t: np.ndarray, recipe: RefinerRecipe, rng: np.random.Generator) -> tuple:
    """One crop (6, c, c) float32 and its target (c, c): turned, flipped, recoloured."""
    k = int(rng.integers(4))
    x, t = np.rot90(x, k, axes=(1, 2)), np.rot90(t, k)
    if rng.random() < 0.5:
        x, t = x[:, :, ::-1], t[:, ::-1]
    x, t = np.ascontiguousarray(x), np.ascontiguousarray(t)
    rgb = (x[:3] * 0.25 + 0.45).transpose(1, 2, 0) * 255.0  # back to 0..255
    on = t > 0
    if on.any() and rng.random() < recipe.recolour_share:
        mean = rgb[on].mean(axis=0)
        rgb[on] = rgb[on] * (random_colour(rng) / np.maximum(mean, 8.0))
    if rng.random() < recipe.hue_share:
        rgb = rgb @ hue_matrix(rng.uniform(0, 2 * np.pi)).T
    if rng.random() < recipe.grey_share:
        rgb = np.repeat(rgb.mean(axis=2, keepdims=True), 3, axis=2)
    if rng.random() < recipe.shuffle_share:
        rgb = rgb[..., rng.permutation(3)]
    mean = rgb.mean()
    rgb = (rgb - mean) * rng.uniform(0.75, 1.25) + mean * rng.uniform(0.8, 1.2)
    x[:3] = (np.clip(rgb, 0, 255).transpose(2, 0, 1) / 255.0 - 0.45) / 0.25
    if rng.random() < recipe.no_depth_share:
        x[3], x[4] = -1.0, 0.0
    return x, t


def train_refiner(
    crops: Mapping[str, np.ndarray],
    recipe: RefinerRecipe,
    *,
    log: Callable[[str], None] | None = print,
) -> tuple[RefinerNet, dict[str, Any]]:
    """Fit a refiner to ``crops`` (:func:`refine_crops`); returns it (train mode) and a summary
    (``steps``, ``seconds``, ``final_loss``, ``crops``)."""
    inputs, targets = crops["input"], crops["target"]
    n = len(inputs)
    torch.manual_seed(recipe.seed)
    rng = np.random.default_rng(recipe.seed + 1)
    net = RefinerNet(recipe.config).train()
    opt = torch.optim.AdamW(net.parameters(), lr=recipe.lr, weight_decay=recipe.weight_decay)
    t0, history = time.perf_counter(), []
    for step in range(int(recipe.steps)):
        lr = recipe.lr / 50 + (recipe.lr - recipe.lr / 50) * 0.5 * (1 + np.cos(np.pi * step / recipe.steps))
        for group in opt.param_groups:
            group["lr"] = lr
        pairs = [
            _augment(inputs[j].astype(np.float32), targets[j], recipe, rng)
            for j in rng.integers(n, size=recipe.batch_size)
        ]
        x = torch.from_numpy(np.stack([p[0] for p in pairs]))
        t = torch.from_numpy(np.stack([p[1] for p in pairs]).astype(np.float32))[:, None]
        wrong = ((x[:, -1:] > 0).float() != t).float()
        weight = 1.0 + recipe.error_weight * wrong + recipe.object_weight * t
        logit = net(x)
        loss = (F.binary_cross_entropy_with_logits(logit, t, reduction="none") * weight).sum() / weight.sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        history.append(float(loss.detach()))
        if log is not None and ((step + 1) % 100 == 0 or step + 1 == recipe.steps):
            log(
                f"refiner step {step + 1}/{recipe.steps}  loss {np.mean(history[-100:]):.4f}  "
                f"{time.perf_counter() - t0:.0f} s"
            )
    summary = {
        "steps": int(recipe.steps),
        "seconds": round(time.perf_counter() - t0, 1),
        "final_loss": float(np.mean(history[-100:])),
        "crops": int(n),
    }
    return net, summary


def add_refiner(
    records: Sequence[Any],
    weights: str | os.PathLike[str],
    recipe: RefinerRecipe,
    *,
    threads: int | None = 2,
    log: Callable[[str], None] | None = print,
) -> dict[str, Any]:
    """Train a refiner on the first pass of the weights file ``weights`` (every frame of
    ``records`` is a candidate) and write it into that file (key ``"refiner"``, replacing one
    that is there). Returns the summary of :func:`train_refiner` plus ``crop_seconds``.

    Raises:
        ValueError: naming ``weights`` when it is not a segmenter file.
    """
    doc = load_file(weights, argument="weights")
    with torch_threads(threads, name="threads"):
        first_pass = LearnedSegmenter(weights, num_threads=threads or 1, refine=False)
        t0 = time.perf_counter()
        total = sum(1 for _ in frames_of(records))  # the views load their images lazily
        crops = refine_crops(first_pass, frames_of(records), recipe, total=total, log=log)
        crop_seconds = round(time.perf_counter() - t0, 1)
        if log is not None:
            log(f"refiner: {len(crops['input'])} crops of {recipe.crop} px in {crop_seconds:.0f} s")
        net, summary = train_refiner(crops, recipe, log=log)
    state = {k: v.detach().clone().contiguous() for k, v in net.state_dict().items()}
    summary = {**summary, "crop_seconds": crop_seconds}
    doc["refiner"] = {
        "config": recipe.config.to_dict(),
        "model": state,
        "recipe": recipe.to_dict(),
        **summary,
    }
    save_file(weights, {k: v for k, v in doc.items() if k not in ("format", "kind", "format_version")})
    return summary
