"""Training instances for the classifier: every object of every view cut out once and cached, and
augmented inputs drawn from them.

:func:`build_patches` reads each view of both states of the given scenes (``seg`` = node + 1, the
classes from ``scene.json``), and keeps each object with at least ``min_pixels`` pixels as a
:class:`~sgbot.observe.classify.patches.Patch` with some extra room (for the augmentation's
dilations and turns) in a :class:`PatchSet`: ragged arrays, about 50 kB an instance (1 GB for the v2 dataset's train
split).
:func:`cached_patches` stores a dataset split's set once as ``.npz`` under the cache folder
(:func:`sgbot.base.files.cache_dir` ``("classifier")``), named by the data's hash and the patch
geometry.

:func:`sample` turns one cached instance into an augmented input: a mask that looks like a real
segmenter's (eroded or dilated by 1-3 frame pixels, a strip cut off one side, or rebuilt from half
resolution), a shifted, turned and scaled view, then colours a segmenter's training never shows in
this class (the object recoloured with its shading kept, the whole patch's hue turned, grey or its
channels shuffled, contrast and brightness), and sometimes no depth at all.  The class must come
from the shape: real tableware comes in any colour.
"""

from __future__ import annotations

import colorsys
import hashlib
import json
import math
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from sgbot.base.files import atomic_write, cache_dir
from sgbot.observe.classify.config import PatchConfig, TrainSettings
from sgbot.observe.classify.patches import Patch, extract_patch, opencv_threads
from sgbot.observe.classify.views import SCALARS, net_input, render

__all__ = ["PatchSet", "PATCH_FORMAT", "build_patches", "cached_patches", "frame_instances", "sample"]

#: Bump when what :func:`build_patches` stores changes (old cache files are then not read).
PATCH_FORMAT = 2
_DEPTH_UNITS_PER_M = 1e4  # cached depth in 0.1 mm (uint16: up to 6.5 m)
_ARRAYS = (
    "rgb",
    "depth",
    "mask",
    "shapes",
    "starts",
    "intrinsics",
    "reduction",
    "inside",
    "at_border",
    "labels",
    "frames",
)


@dataclass
class PatchSet:
    """N cached instances; the pixels of all of them flattened into ``rgb``, ``depth`` and ``mask``.

    Attributes:
        rgb: (P, 3) uint8.  depth: (P,) uint16 in 0.1 mm (0 = none).  mask: (P,) uint8 (255 = in).
        shapes: (N, 2) int32 (h, w) of each patch.  starts: (N,) int64 its first pixel.
        intrinsics: (N, 4) float64 (fx, fy, cx, cy) of each patch's grid.
        reduction: (N,) float32.  inside: (N, 4) int16 (y0, y1, x0, x1).  at_border: (N,) bool.
        labels: (N,) int64 index into the head's classes.  frames: (N,) int32 the frame it came from.
        classes: the head's classes the labels index.
    """

    rgb: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    shapes: np.ndarray
    starts: np.ndarray
    intrinsics: np.ndarray
    reduction: np.ndarray
    inside: np.ndarray
    at_border: np.ndarray
    labels: np.ndarray
    frames: np.ndarray
    classes: tuple[str, ...]

    def __len__(self) -> int:
        return int(len(self.labels))

    @property
    def nbytes(self) -> int:
        return int(sum(getattr(self, name).nbytes for name in _ARRAYS))

    def patch(self, i: int) -> Patch:
        """Instance ``i`` as a :class:`~sgbot.observe.classify.patches.Patch`."""
        h, w = (int(v) for v in self.shapes[i])
        a, b = int(self.starts[i]), int(self.starts[i]) + h * w
        fx, fy, cx, cy = (float(v) for v in self.intrinsics[i])
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        rgb = self.rgb[a:b].reshape(h, w, 3).astype(np.float32)
        geometry = np.empty((h, w, 3), dtype=np.float32)
        geometry[..., 0] = self.depth[a:b].reshape(h, w) * np.float32(1.0 / _DEPTH_UNITS_PER_M)
        geometry[..., 1] = geometry[..., 0] > 0
        geometry[..., 2] = self.mask[a:b].reshape(h, w) * np.float32(1.0 / 255.0)
        inside = tuple(int(v) for v in self.inside[i])
        return Patch(rgb, geometry, K, float(self.reduction[i]), inside, bool(self.at_border[i]))  # type: ignore[arg-type]

    def counts(self) -> dict[str, int]:
        """Instances per class."""
        n = np.bincount(self.labels, minlength=len(self.classes))
        return {c: int(k) for c, k in zip(self.classes, n)}

    def save(self, path: str | Path) -> Path:
        """Write the set as one uncompressed ``.npz`` (atomically)."""
        arrays = {name: getattr(self, name) for name in _ARRAYS}
        arrays["classes"] = np.array(self.classes)
        arrays["format"] = np.array(PATCH_FORMAT)
        return atomic_write(path, lambda fh: np.savez(fh, **arrays))

    @classmethod
    def load(cls, path: str | Path) -> PatchSet:
        """Read a set :meth:`save` wrote (ValueError for another format)."""
        with np.load(path, allow_pickle=False) as doc:
            if int(doc["format"]) != PATCH_FORMAT:
                raise ValueError(
                    f"patches: {str(path)!r} has format {int(doc['format'])}, expected {PATCH_FORMAT}"
                )
            return cls(**{name: doc[name] for name in _ARRAYS}, classes=tuple(str(c) for c in doc["classes"]))


def _room(aspect: float) -> float:
    """Extra room of a training patch whose mask box has this aspect (short / long side): more for
    square boxes (round masks, whose axis an erosion can turn)."""
    return 0.05 + 0.25 * aspect


def frame_instances(
    seg: np.ndarray, classes: dict[int, str], head: Sequence[str], min_pixels: int
) -> list[tuple[int, np.ndarray]]:
    """``[(head class index, mask (H, W) bool)]`` of a view's objects with ``min_pixels`` or more
    (``seg`` = node + 1; classes not in ``head``, such as the table, are left out)."""
    out = []
    counts = np.bincount(
        np.asarray(seg, dtype=np.int64).ravel().clip(0), minlength=max(classes, default=0) + 2
    )
    for node in sorted(classes):
        cls = classes[node]
        if cls not in head or node + 1 >= len(counts) or counts[node + 1] < min_pixels:
            continue
        out.append((list(head).index(cls), seg == node + 1))
    return out


def _frame_patches(
    view: Any, classes: dict[int, str], head: Sequence[str], config: PatchConfig
) -> list[tuple]:
    rgb, depth, seg, K = view.rgb, view.depth, view.seg, np.asarray(view.K, dtype=np.float64)
    out = []
    for label, mask in frame_instances(seg, classes, head, config.min_pixels):
        x0, y0, bw, bh = cv2.boundingRect(mask.view(np.uint8))
        ratio = min(bw, bh) / max(bw, bh)
        patch = extract_patch(rgb, depth, K, mask, config, room=_room(ratio))
        if patch is not None:
            out.append((label, patch))
    return out


def build_patches(
    records: Iterable[Any],
    config: PatchConfig,
    head: Sequence[str],
    *,
    threads: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> PatchSet:
    """Every object of every view of both states of ``records`` as a :class:`PatchSet`.

    ``progress(done, total)`` is called every 100 frames (and at the end).

    Raises:
        ValueError: no instances at all.
    """
    views = [
        (view, dict(rec.classes))
        for rec in records
        for state in (rec.initial, rec.goal)
        for view in state.views
    ]
    parts: list[list[tuple]] = [[] for _ in views]

    def one(i: int) -> None:
        view, classes = views[i]
        parts[i] = _frame_patches(view, classes, head, config)

    with opencv_threads(1), ThreadPoolExecutor(max_workers=max(1, int(threads))) as pool:
        for done, _ in enumerate(pool.map(one, range(len(views))), start=1):
            if progress is not None and (done % 100 == 0 or done == len(views)):
                progress(done, len(views))
    items = [(f, label, p) for f, part in enumerate(parts) for label, p in part]
    if not items:
        raise ValueError("records: no object with enough pixels in any view")
    sizes = np.array([p.mask.size for _, _, p in items], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    return PatchSet(
        rgb=np.concatenate([np.round(p.rgb).reshape(-1, 3).astype(np.uint8) for _, _, p in items]),
        depth=np.concatenate(
            [
                np.clip(np.round(p.depth.ravel() * _DEPTH_UNITS_PER_M), 0, 65535).astype(np.uint16)
                for _, _, p in items
            ]
        ),
        mask=np.concatenate([np.round(p.mask.ravel() * 255).astype(np.uint8) for _, _, p in items]),
        shapes=np.array([p.mask.shape for _, _, p in items], dtype=np.int32),
        starts=starts,
        intrinsics=np.array([[p.K[0, 0], p.K[1, 1], p.K[0, 2], p.K[1, 2]] for _, _, p in items]),
        reduction=np.array([p.reduction for _, _, p in items], dtype=np.float32),
        inside=np.array([p.inside for _, _, p in items], dtype=np.int16),
        at_border=np.array([p.at_border for _, _, p in items], dtype=bool),
        labels=np.array([label for _, label, _ in items], dtype=np.int64),
        frames=np.array([f for f, _, _ in items], dtype=np.int32),
        classes=tuple(head),
    )


def cached_patches(
    records: Sequence[Any],
    data_hash: str,
    config: PatchConfig,
    head: Sequence[str],
    *,
    threads: int = 1,
    progress: Callable[[int, int], None] | None = None,
    folder: str | Path | None = None,
) -> tuple[PatchSet, Path, bool]:
    """:func:`build_patches` of ``records``, stored once under ``folder`` (default the cache
    folder's ``classifier/``) by ``data_hash`` and the patch geometry: ``(set, path, was cached)``."""
    key = json.dumps(
        {"data": data_hash, "patch": config.to_dict(), "head": list(head), "format": PATCH_FORMAT},
        sort_keys=True,
    )
    name = f"patches-{hashlib.sha256(key.encode()).hexdigest()[:20]}.npz"
    path = Path(folder) / name if folder is not None else cache_dir("classifier") / name
    if path.is_file():
        try:
            return PatchSet.load(path), path, True
        except (OSError, ValueError, KeyError):
            pass  # a stale or broken cache file is rebuilt
    patches = build_patches(records, config, head, threads=threads, progress=progress)
    path.parent.mkdir(parents=True, exist_ok=True)
    patches.save(path)
    return patches, path, False


# ----------------------------------------------------------------------------- augmentation


def _disk(radius: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))


def _augmented_mask(patch: Patch, rng: np.random.Generator, s: TrainSettings) -> np.ndarray:
    """The patch's mask as a real segmenter might give it (module docstring)."""
    original = patch.mask >= 0.5
    mask = original.astype(np.uint8)
    k = patch.reduction
    if rng.random() < s.coarse_share and k < 1.6:  # a mask made at half the frame's resolution
        h, w = mask.shape
        f = 2.0 / k
        small = cv2.resize(
            np.ascontiguousarray(patch.mask),
            (max(1, round(w / f)), max(1, round(h / f))),
            interpolation=cv2.INTER_AREA,
        )
        mask = (cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR) >= rng.uniform(0.35, 0.65)).astype(
            np.uint8
        )
    if rng.random() < s.erode_share and s.erode_px > 0:
        radius = int(round(rng.integers(1, s.erode_px + 1) / k))
        if radius > 0:
            op = cv2.erode if rng.random() < 0.5 else cv2.dilate
            mask = op(mask, _disk(radius))
    if rng.random() < s.cut_share:
        ys, xs = np.nonzero(mask)
        if len(xs):
            angle = rng.uniform(0, 2 * math.pi)
            along = xs * math.cos(angle) + ys * math.sin(angle)
            top = along.max()
            cut = along > top - rng.uniform(0, s.cut_fraction) * (top - along.min())
            mask[ys[cut], xs[cut]] = 0
    kept = mask.astype(bool)
    return kept if kept.sum() >= 0.2 * original.sum() and kept.any() else original


def _hue_matrix(angle: float) -> np.ndarray:
    """(3, 3) rotation of RGB about the grey axis by ``angle`` radians."""
    c, s = math.cos(angle), math.sin(angle)
    k = 1.0 / 3.0
    r = math.sqrt(k)
    return np.array(
        [
            [c + (1 - c) * k, k * (1 - c) - r * s, k * (1 - c) + r * s],
            [k * (1 - c) + r * s, c + k * (1 - c), k * (1 - c) - r * s],
            [k * (1 - c) - r * s, k * (1 - c) + r * s, c + k * (1 - c)],
        ],
        dtype=np.float32,
    )


def _random_colour(rng: np.random.Generator) -> np.ndarray:
    """An RGB colour in 0..255: a third of them whites, greys and metals, the rest any hue."""
    if rng.random() < 0.33:
        return np.full(3, rng.uniform(40, 250), dtype=np.float32) + rng.normal(0, 6, 3).astype(np.float32)
    r, g, b = colorsys.hsv_to_rgb(rng.random(), rng.uniform(0.25, 1.0), rng.uniform(0.2, 1.0))
    return np.array([r, g, b], dtype=np.float32) * 255.0


def _recolour(rgb: np.ndarray, weight: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The object (soft ``weight``) in a random colour, its shading (luminance over its mean) kept."""
    w = weight[..., None]
    total = float(weight.sum())
    if total < 1.0:
        return rgb
    luminance = rgb @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    mean = float((luminance * weight).sum() / total)
    shading = np.clip(luminance / max(mean, 12.0), 0.0, 3.0)[..., None]
    return rgb * (1 - w) + w * np.clip(_random_colour(rng) * shading, 0.0, 255.0)


def _colour_augment(
    rgb: np.ndarray, mask: np.ndarray, rng: np.random.Generator, s: TrainSettings
) -> np.ndarray:
    img = rgb
    if rng.random() < s.recolour_share:
        img = _recolour(img, mask, rng)
    if rng.random() < s.hue_share:
        img = img @ _hue_matrix(rng.uniform(0, 2 * math.pi)).T
    if rng.random() < s.grey_share:
        img = np.repeat((img @ np.array([0.299, 0.587, 0.114], dtype=np.float32))[..., None], 3, axis=2)
    if rng.random() < s.shuffle_share:
        img = img[..., rng.permutation(3)]
    mean = float(img.mean())
    img = (img - mean) * rng.uniform(1 - s.contrast, 1 + s.contrast) + mean * rng.uniform(
        1 - s.brightness, 1 + s.brightness
    )
    return np.clip(img, 0.0, 255.0).astype(np.float32)


def sample(
    patches: PatchSet, i: int, rng: np.random.Generator, settings: TrainSettings, config: PatchConfig
) -> tuple[np.ndarray, np.ndarray]:
    """One augmented input of instance ``i``: ``(input (C, h, w), scalars (len(SCALARS),))`` float32."""
    patch = patches.patch(i)
    mask = _augmented_mask(patch, rng, settings)
    view = render(
        patch,
        config,
        mask=mask,
        turn=math.radians(rng.uniform(-settings.jitter_degrees, settings.jitter_degrees)),
        zoom=math.exp(rng.uniform(-settings.jitter_scale, settings.jitter_scale)),
        shift=tuple(rng.uniform(-settings.jitter_px, settings.jitter_px, 2)),
    )
    if view is None:  # cannot happen: the augmented mask is never empty
        view = render(patch, config)
    assert view is not None
    view.rgb = _colour_augment(view.rgb, view.mask, rng, settings) * view.window[..., None]
    scalars = view.scalars.copy()
    if rng.random() < settings.no_depth_share:
        view.valid[:] = 0.0
        view.depth[:] = 0.0
        view.relief[:] = 0.0
        scalars[: SCALARS.index("depth_share") + 1] = 0.0
    return net_input(view), scalars
