"""Training frames for the learned segmenter: the dataset's renders cached in RAM, and augmented crops.

:func:`build_cache` reads every view of both states of the given scenes once (952 train scenes x 4
frames: 1.75 GB) into a :class:`FrameCache`: RGB and depth at the working scale
(:func:`~sgbot.observe.learned.features.resize_frame`, 320 x 240 for the dataset), and the
full-resolution instance labels inside the box that holds the objects, so the semantic targets can
be the *area fractions* of each class in a working pixel (sub-pixel boundaries: the upsampled logits
then put an edge where the full-resolution one is).

:func:`sample_batch` turns frame indices into an augmented batch: a crop (mostly centred near an
object), a left-right flip, a random colour per object (the class must come from shape: real
tableware comes in any colour), a hue rotation, greyscale or channel shuffle of the whole crop, and
sometimes no depth at all; then the targets: semantic fractions, the centre heatmap (a Gaussian at
each instance's centroid) and the offsets from each instance pixel to its centroid.
"""

from __future__ import annotations

import colorsys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from sgbot.base import vocab
from sgbot.observe.learned.config import NetConfig, TrainSettings
from sgbot.observe.learned.features import input_features, resize_frame

__all__ = [
    "FrameCache",
    "MAX_INSTANCES",
    "build_cache",
    "frames_of",
    "sample_batch",
    "random_colour",
    "hue_matrix",
]

_MAX_LABELS = 255
#: Objects of one crop that the instance-class loss sees (the dataset has at most 8 a scene).
MAX_INSTANCES = 16


@dataclass
class FrameCache:
    """Frames at the working scale (N of them, all one size).

    Attributes:
        rgb: (N, h, w, 3) uint8.  depth: (N, h, w) uint16 in 0.1 mm (0 = none).  K: (N, 3, 3) float32
        of the working images.  factor: full resolution / working resolution (an int).
        boxes: per frame (y0, x0) of the full-resolution label box (multiples of ``factor``) and
        labels: per frame its (Hb, Wb) uint8 labels (0 background and table, 1..k the objects).
        classes: (N, 256) int16: head class index of each label (0 for the background).
        centroids: per frame (k, 2) float32 working-pixel (y, x) centroids of labels 1..k.
        areas: per frame (k,) float32 areas of labels 1..k in working pixels (the whole object,
            not the part a crop holds: small objects weigh more in the loss).
    """

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    factor: int
    boxes: list[tuple[int, int]]
    labels: list[np.ndarray]
    classes: np.ndarray
    centroids: list[np.ndarray]
    areas: list[np.ndarray]

    def __len__(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def focal_px(self) -> float:
        """The mean focal length (fy) of the working images: the scale the network learns at."""
        return float(self.K[:, 1, 1].mean())

    @property
    def nbytes(self) -> int:
        return int(self.rgb.nbytes + self.depth.nbytes + sum(a.nbytes for a in self.labels))


def frames_of(records: Iterable[Any]) -> Iterable[tuple[Any, dict[int, str]]]:
    """Every view of both states of every record: ``(view, {node: class})``."""
    for rec in records:
        classes = dict(rec.classes)
        for state in (rec.initial, rec.goal):
            for view in state.views:
                yield view, classes


def _factor(fy: float, focal_px: float) -> int:
    return max(1, int(round(float(fy) / float(focal_px))))


def _label_frame(
    seg: np.ndarray, classes: dict[int, str], head: tuple[str, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """Full-resolution labels (0 = background and table, 1..k objects in node order) and the head
    class of each label."""
    lookup = np.zeros(_MAX_LABELS + 1, dtype=np.int16)
    labels = np.zeros(seg.shape, dtype=np.uint8)
    nodes = sorted(n for n, c in classes.items() if c != vocab.SUPPORT_CLASS and np.any(seg == n + 1))
    if len(nodes) > _MAX_LABELS:
        raise ValueError(f"seg: a frame with {len(nodes)} objects (at most {_MAX_LABELS})")
    for i, node in enumerate(nodes, start=1):
        labels[seg == node + 1] = i
        lookup[i] = head.index(classes[node])
    return labels, lookup


def _cache_frame(
    view: Any, classes: dict[int, str], net: NetConfig, factor: int, size: tuple[int, int]
) -> tuple:
    """One frame for the cache: working rgb, depth (0.1 mm), K; label box origin and labels; the
    label classes; centroids (k, 2) and areas (k,) in working pixels."""
    f, (h, w) = factor, size
    seg, K = np.asarray(view.seg)[: h * f, : w * f], np.asarray(view.K, dtype=np.float64)
    rgb, depth, K_small = resize_frame(view.rgb[: h * f, : w * f], view.depth[: h * f, : w * f], K, size)
    lab, lookup = _label_frame(seg, classes, net.classes)
    ys, xs = np.nonzero(lab)
    y0, x0 = (int(ys.min()) // f * f, int(xs.min()) // f * f) if ys.size else (0, 0)
    y1, x1 = (int(ys.max()) // f * f + f, int(xs.max()) // f * f + f) if ys.size else (f, f)
    k = int(lab.max())
    owner = lab[ys, xs].astype(np.int64)
    areas = np.bincount(owner, minlength=k + 1)[1:].astype(np.float64)
    sums_y = np.bincount(owner, weights=ys, minlength=k + 1)[1:]
    sums_x = np.bincount(owner, weights=xs, minlength=k + 1)[1:]
    with np.errstate(invalid="ignore", divide="ignore"):
        cents = (np.stack([sums_y, sums_x], 1) / areas[:, None] + 0.5) / f - 0.5
    depth_units = np.clip(np.round(depth * 1e4), 0, 65535).astype(np.uint16)
    label_box = np.ascontiguousarray(lab[y0:y1, x0:x1])
    return (
        rgb,
        depth_units,
        K_small.astype(np.float32),
        (y0, x0),
        label_box,
        lookup,
        cents.astype(np.float32).reshape(k, 2),
        (areas / f**2).astype(np.float32),
    )


def build_cache(
    records: Iterable[Any], net: NetConfig, *, progress: Callable[[int], None] | None = None
) -> FrameCache:
    """Read the frames of ``records`` (both states, every view) into a :class:`FrameCache`.

    Raises:
        ValueError: no frames, frames of different sizes, a class the network's head lacks.
    """
    parts: list[tuple] = []
    size = factor = None
    for count, (view, classes) in enumerate(frames_of(records), start=1):
        H, W = np.asarray(view.seg).shape
        if factor is None:
            factor = _factor(np.asarray(view.K)[1, 1], net.focal_px)
            size = (H // factor, W // factor)
        elif (H // factor, W // factor) != size:
            raise ValueError(
                f"data: frames of different sizes ({H}x{W}, and {size[0] * factor}x{size[1] * factor})"
            )
        for c in classes.values():
            if c != vocab.SUPPORT_CLASS and c not in net.classes:
                raise ValueError(f"data: class {c!r} is not among the network's classes {net.classes}")
        parts.append(_cache_frame(view, classes, net, factor, size))
        if progress is not None:
            progress(count)
    if not parts:
        raise ValueError("data: no frames to train on")
    rgb, depth, K, boxes, labels, lookups, centroids, areas = zip(*parts)
    return FrameCache(
        rgb=np.stack(rgb),
        depth=np.stack(depth),
        K=np.stack(K),
        factor=int(factor),
        boxes=list(boxes),
        labels=list(labels),
        classes=np.stack(lookups),
        centroids=list(centroids),
        areas=list(areas),
    )


def _window(a: np.ndarray, y0: int, x0: int, h: int, w: int) -> np.ndarray:
    """``a[y0 : y0 + h, x0 : x0 + w]`` with zeros where the window leaves ``a``."""
    out = np.zeros((h, w) + a.shape[2:], dtype=a.dtype)
    ya, xa = max(y0, 0), max(x0, 0)
    yb, xb = min(y0 + h, a.shape[0]), min(x0 + w, a.shape[1])
    if yb > ya and xb > xa:
        out[ya - y0 : yb - y0, xa - x0 : xb - x0] = a[ya:yb, xa:xb]
    return out


def _crop_origin(
    cache: FrameCache, i: int, rng: np.random.Generator, settings: TrainSettings
) -> tuple[int, int]:
    """Top-left corner (working pixels) of a crop of frame ``i``: mostly near a random object."""
    h, w = cache.rgb.shape[1:3]
    ch, cw = settings.crop
    cents = cache.centroids[i]
    if len(cents) and rng.random() < settings.object_crop_share:
        cy, cx = cents[rng.integers(len(cents))] + rng.uniform(-0.35, 0.35, 2) * (ch, cw)
    else:
        cy, cx = rng.uniform(0, h), rng.uniform(0, w)
    y0 = int(np.clip(round(cy - ch / 2), min(0, h - ch), max(0, h - ch)))
    x0 = int(np.clip(round(cx - cw / 2), min(0, w - cw), max(0, w - cw)))
    return y0, x0


def random_colour(rng: np.random.Generator) -> np.ndarray:
    """An sRGB colour in 0..255: a grey one time in three, else any hue, saturation and value."""
    if rng.random() < 1 / 3:
        return np.full(3, rng.uniform(40, 245))
    return np.array(colorsys.hsv_to_rgb(rng.random(), rng.uniform(0.15, 1.0), rng.uniform(0.3, 1.0))) * 255.0


def hue_matrix(angle: float) -> np.ndarray:
    """The 3 x 3 rotation of RGB about the grey axis by ``angle`` radians (a hue rotation)."""
    c, s = np.cos(angle), np.sin(angle)
    k = np.full((3, 3), (1 - c) / 3)
    cross = np.sqrt(1 / 3) * s * np.array([[0, -1, 1], [1, 0, -1], [-1, 1, 0]])
    return k + np.eye(3) * c + cross


def _colour_augment(
    rgb: np.ndarray, fractions: np.ndarray, rng: np.random.Generator, settings: TrainSettings
) -> np.ndarray:
    """Recolour objects one by one (``fractions`` (k, h, w): each object's share of a pixel), then
    the whole crop: hue rotation, greyscale, channel shuffle, contrast and brightness."""
    img = rgb.astype(np.float32)
    for alpha in fractions:
        if rng.random() >= settings.recolour_share:
            continue
        ys, xs = np.nonzero(alpha)
        if ys.size == 0:
            continue
        box = (slice(ys.min(), ys.max() + 1), slice(xs.min(), xs.max() + 1))
        a = alpha[box][..., None]
        mean = (img[box] * a).sum((0, 1)) / a.sum()
        ratio = random_colour(rng) / np.maximum(mean, 8.0)
        img[box] *= 1.0 + a * (ratio - 1.0)
    if rng.random() < settings.hue_share:
        img = img @ hue_matrix(rng.uniform(0, 2 * np.pi)).T.astype(np.float32)
    if rng.random() < settings.grey_share:
        img = np.repeat((img @ np.array([0.299, 0.587, 0.114], dtype=np.float32))[..., None], 3, axis=2)
    if rng.random() < settings.shuffle_share:
        img = img[..., rng.permutation(3)]
    mean = img.mean()
    contrast, brightness = settings.contrast, settings.brightness
    img = (img - mean) * rng.uniform(1 - contrast, 1 + contrast) + mean * rng.uniform(
        1 - brightness, 1 + brightness
    )
    return np.clip(img, 0.0, 255.0)


def _pixel_weights(fractions: np.ndarray, areas: np.ndarray, settings: TrainSettings) -> np.ndarray:
    """(1, h, w) weights of the semantic loss: 1 on the background, ``object_weight`` on objects,
    times ``sqrt(small_area / area)`` (at most ``small_boost``) on objects smaller than ``small_area``."""
    boost = np.clip(np.sqrt(settings.small_area / np.maximum(areas, 1.0)), 1.0, settings.small_boost)
    weight = np.ones(fractions.shape[1:], dtype=np.float32)
    for alpha, b in zip(fractions, boost):
        weight += alpha * np.float32(settings.object_weight * b - 1.0)
    return weight[None]


def _targets(
    fractions: np.ndarray, classes: np.ndarray, net: NetConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Semantic fractions (C, h, w), centre heatmap (1, h, w), offsets (2, h, w) and the owner of
    each pixel (1, h, w: 0 background, j + 1 object j) of a crop from its objects' pixel shares
    ``fractions`` (k, h, w) of head classes ``classes`` (k,)."""
    k, h, w = fractions.shape
    semantic = np.zeros((len(net.classes), h, w), dtype=np.float32)
    semantic[0] = 1.0 - fractions.sum(0)
    for alpha, c in zip(fractions, classes):
        semantic[c] += alpha
    owner = np.argmax(np.concatenate([semantic[:1], fractions]), axis=0)  # 0 background, j + 1 object j
    heat = np.zeros((1, h, w), dtype=np.float32)
    offset = np.zeros((2, h, w), dtype=np.float32)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    for j in range(k):
        mine = owner == j + 1
        if not mine.any():
            continue
        weight = fractions[j] * mine
        cy, cx = (weight * yy).sum() / weight.sum(), (weight * xx).sum() / weight.sum()
        g = np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * net.centre_sigma**2))
        np.maximum(heat[0], g, out=heat[0])
        offset[0][mine] = (cy - yy[mine]) / net.offset_scale
        offset[1][mine] = (cx - xx[mine]) / net.offset_scale
    return semantic, heat, offset, owner[None].astype(np.float32)


def _fractions(labels: np.ndarray, f: int) -> tuple[list[int], np.ndarray]:
    """The labels present in a full-resolution crop (ch * f, cw * f) and each one's share of every
    working pixel (k, ch, cw) float32 (one bincount over (pixel, label) codes)."""
    ch, cw = labels.shape[0] // f, labels.shape[1] // f
    present = [int(j) for j in np.nonzero(np.bincount(labels.ravel(), minlength=256))[0] if j > 0]
    k = len(present)
    remap = np.zeros(256, dtype=np.int64)
    remap[present] = np.arange(1, k + 1)
    blocks = labels.reshape(ch, f, cw, f).transpose(0, 2, 1, 3).reshape(ch * cw, f * f)
    codes = np.arange(ch * cw)[:, None] * (k + 1) + remap[blocks]
    counts = np.bincount(codes.ravel(), minlength=ch * cw * (k + 1)).reshape(ch, cw, k + 1)
    return present, np.ascontiguousarray(counts[..., 1:].transpose(2, 0, 1), dtype=np.float32) / (f * f)


def _sample(
    cache: FrameCache,
    i: int,
    rng: np.random.Generator,
    look: np.random.Generator,
    settings: TrainSettings,
    net: NetConfig,
) -> list[np.ndarray]:
    """One augmented crop of frame ``i``: input features, semantic, heat, offset, offset mask.
    ``rng`` draws the geometry (crop, flip), ``look`` the appearance (colours, lost depth)."""
    ch, cw = settings.crop
    f = cache.factor
    y0, x0 = _crop_origin(cache, i, rng, settings)
    rgb = _window(cache.rgb[i], y0, x0, ch, cw)
    depth = _window(cache.depth[i], y0, x0, ch, cw).astype(np.float32) * 1e-4
    by, bx = cache.boxes[i]
    labels = _window(cache.labels[i], y0 * f - by, x0 * f - bx, ch * f, cw * f)
    K = cache.K[i].astype(np.float64).copy()
    K[0, 2] -= x0
    K[1, 2] -= y0
    if rng.random() < settings.flip_share:
        rgb, depth, labels = rgb[:, ::-1], depth[:, ::-1], labels[:, ::-1]
        K[0, 2] = (cw - 1) - K[0, 2]
    present, fractions = _fractions(labels, f)
    rgb = _colour_augment(rgb, fractions, look, settings)
    if look.random() < settings.no_depth_share:
        depth = np.zeros_like(depth)
    classes = cache.classes[i][present]
    semantic, heat, offset, owner = _targets(fractions, classes, net)
    weight = _pixel_weights(fractions, cache.areas[i][np.asarray(present, dtype=np.int64) - 1], settings)
    owner[owner > MAX_INSTANCES] = 0  # more objects than a crop can list: left out of the instance loss
    listed = np.full(MAX_INSTANCES, -1.0, dtype=np.float32)
    listed[: min(len(classes), MAX_INSTANCES)] = classes[:MAX_INSTANCES]
    return [input_features(rgb, depth, K), semantic, heat, offset, owner, listed, weight]


def sample_batch(
    cache: FrameCache,
    indices: Iterable[int],
    rng: np.random.Generator,
    settings: TrainSettings,
    net: NetConfig,
) -> dict[str, torch.Tensor]:
    """An augmented batch of crops of the frames ``indices``: ``input`` (B, 9, h, w) features
    (:func:`~sgbot.observe.learned.features.input_features`), ``semantic`` (B, C, h, w) class
    fractions, ``heat`` (B, 1, h, w), ``offset`` (B, 2, h, w), ``instance`` (B, 1, h, w) the object
    each pixel belongs to (0 none, j + 1 the crop's object j), ``instance_class`` (B, M) the head
    class of object j (-1: none; M = :data:`MAX_INSTANCES`) and ``weight`` (B, 1, h, w), the
    semantic loss's pixel weights."""
    names = ("input", "semantic", "heat", "offset", "instance", "instance_class", "weight")
    # geometry and appearance from two streams: the same rng gives the same crops and targets
    # whatever the colour settings
    geometry, look = (np.random.default_rng(int(seed)) for seed in rng.integers(2**62, size=2))
    parts = [_sample(cache, int(i), geometry, look, settings, net) for i in indices]
    return {
        n: torch.from_numpy(np.ascontiguousarray(np.stack([p[k] for p in parts]), dtype=np.float32))
        for k, n in enumerate(names)
    }
