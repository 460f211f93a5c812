"""``LearnedSegmenter``: instance masks and classes from one RGB-D frame, by the trained network.

A frame of any resolution is resized to the network's focal length (the dataset's 640 x 480 renders
to 320 x 240), turned into features (:mod:`~sgbot.observe.learned.features`) and run through
:class:`~sgbot.observe.learned.net.SegmenterNet` (the first pass).  Where the weights hold a second
pass (:mod:`~sgbot.observe.learned.refine`, the shipped ones do), it decides the object pixels at
the frame's resolution from the frame's colour and relief and the first pass's upsampled object
probability: the thin handles of cutlery that the first pass loses at 320 x 240.  Then:

1. object pixels (working resolution) are those whose background probability is below one half,
   and those under a refined object pixel (a handle joins its head);
2. instance centres are the local maxima (5 x 5) of the centre heatmap above ``centre_threshold``
   on object pixels;
3. each connected group of object pixels with two or more centres is split by giving each pixel to
   the centre nearest to where its offset points (touching objects), a centre that would win fewer
   than 12 pixels giving way; a group with one centre or none is one instance; with a second pass,
   the pieces of an instance whose pixels say cutlery where the rest says tableware (or the other
   way round) are cut off (:func:`split_by_class`: a fork lying against a plate);
4. the class of an instance is the arg-max of its pixels' mean object-class logits, its confidence
   that class's softmax probability times the instance's mean object probability.

The masks come back at the frame's resolution: the refined object pixels, each with the instance
that reaches it first growing through them (:func:`~sgbot.observe.learned.refine.assign_to_instances`);
without a second pass, the upsampled background probability below ``edge_threshold``, each pixel
with the instance of its working pixel (or a neighbouring one).  With ``split_full`` an instance
whose full-resolution pixels fall apart is cut into its pieces (two spoons 2 working pixels apart),
each classed by the working pixels under it (step 4).  ``flip_test`` also runs the mirror image and
averages the first pass's outputs.  Measured on the test split: README of ``python/sgbot/weights``.
Instances smaller than ``min_pixels`` or less confident than ``score_threshold`` are dropped; ids
are 1..K per frame, most confident first, masks disjoint.
"""

from __future__ import annotations

import os
from typing import Any

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from sgbot.base import vocab
from sgbot.base.checks import as_int
from sgbot.base.threads import torch_threads
from sgbot.observe.learned.features import frame_arrays, input_features, pad_to, resize_frame, working_size
from sgbot.observe.learned.net import fuse_for_inference
from sgbot.observe.learned.refine import (
    assign_to_instances,
    load_refiner,
    object_logit,
    refine_boxes,
    refine_features,
)
from sgbot.observe.learned.weights import load_file, load_net, shipped_weights

__all__ = ["LearnedSegmenter"]

_PEAK_WINDOW = 5
_MAX_CENTRES = 64
#: A centre must win this many working pixels of its connected group to make an instance of its own.
_MIN_PART = 12


def _probability(value: Any, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number in [0, 1], got {value!r}") from None
    if not 0.0 <= v <= 1.0:
        raise ValueError(f"{name}: expected a number in [0, 1], got {value!r}")
    return v


class LearnedSegmenter:
    """The learned instance segmenter (module docstring).

    Args:
        weights: a weights file of ``sgbot train segmenter``; ``None``: the shipped
            ``python/sgbot/weights/segmenter.pt``.
        num_threads: torch threads while segmenting (restored after each call).
        min_pixels: smallest instance kept, in pixels of the frame.
        score_threshold: least confidence kept.
        centre_threshold: least centre-heatmap value that makes an instance centre.
        flip_test: also run the mirror image and average the outputs (twice the time).
        edge_threshold: a pixel of the full-resolution mask is an object pixel where the upsampled
            background probability is below this (below one half: training weighs object pixels
            more, which leans the edges outwards).
        split_full: cut instances where their full-resolution pixels are not connected
            (:func:`split_by_components`: thin cutlery lying side by side). Off by default: per frame
            it helped the first pass alone a little, end to end it did not (README, "Seeing").
        refine: run the weights' second pass where they hold one (``False``: the first pass alone).
        refine_threshold: a pixel is an object pixel where the second pass's logit exceeds this.

    Attributes:
        classes: ``("background", <object classes in the head's order>)``.
        stable_ids: ``False``: instances are numbered 1..K per frame (most confident first);
            :func:`sgbot.observe.observe` joins the views in 3-D and the loop's tracker keeps the ids.

    Raises:
        ValueError: naming the argument: a missing or foreign weights file, bad thresholds.
    """

    stable_ids = False

    def __init__(
        self,
        weights: str | os.PathLike[str] | None = None,
        *,
        num_threads: int = 1,
        min_pixels: int = 20,
        score_threshold: float = 0.1,
        centre_threshold: float = 0.3,
        flip_test: bool = False,
        edge_threshold: float = 0.35,
        split_full: bool = False,
        refine: bool = True,
        refine_threshold: float = 0.0,
    ) -> None:
        self.path = shipped_weights() if weights is None else weights
        self.num_threads = as_int(num_threads, "num_threads", minimum=1)
        self.min_pixels = as_int(min_pixels, "min_pixels", minimum=1)
        self.score_threshold = _probability(score_threshold, "score_threshold")
        self.centre_threshold = _probability(centre_threshold, "centre_threshold")
        self.flip_test = bool(flip_test)
        self.edge_threshold = _probability(edge_threshold, "edge_threshold")
        self.split_full = bool(split_full)
        doc = load_file(self.path, argument="weights")
        self.meta: dict[str, Any] = dict(doc.get("meta", {}))
        with torch_threads(self.num_threads):
            net = load_net(doc, argument="weights")
            self.config = net.config
            self.net = fuse_for_inference(net).to(memory_format=torch.channels_last)
            entry = doc.get("refiner") if refine else None
            self.refiner = None if entry is None else load_refiner(entry, argument="weights")
            if self.refiner is not None:
                self.refiner = self.refiner.to(memory_format=torch.channels_last)  # twice as fast
        try:
            self.refine_threshold = float(refine_threshold)
        except (TypeError, ValueError):
            raise ValueError(
                f"refine_threshold: expected a logit (a number), got {refine_threshold!r}"
            ) from None
        self.classes: tuple[str, ...] = tuple(self.config.classes)

    def __repr__(self) -> str:
        return f"LearnedSegmenter({str(self.path)!r}, {len(self.classes) - 1} classes)"

    @torch.no_grad()
    def _outputs(self, rgb: np.ndarray, depth: np.ndarray, K: np.ndarray) -> tuple[torch.Tensor, ...]:
        """The network's (C, h, w) logits, (h, w) heatmap and (2, h, w) offsets of a working image."""
        h, w = depth.shape
        x = torch.from_numpy(input_features(rgb, depth, K))[None]
        x = pad_to(x, self.config.stride).contiguous(memory_format=torch.channels_last)
        semantic, centre, offset = self.net(x)  # float32: under bfloat16 the F falls 1.5 points
        return semantic[0, :, :h, :w], centre[0, 0, :h, :w], offset[0, :, :h, :w]

    def _run(self, frame: Any) -> tuple[torch.Tensor, np.ndarray, np.ndarray, tuple[int, int]]:
        """Class logits (C, h, w), heatmap (h, w), offsets (2, h, w) in working pixels, and the
        frame's (H, W); with ``flip_test`` the mean of the frame's and its mirror image's outputs."""
        rgb, depth, K = frame_arrays(frame)
        H, W = depth.shape
        size = working_size(H, W, K[1, 1], self.config.focal_px)
        small_rgb, small_depth, K_small = resize_frame(rgb, depth, K, size)
        semantic, centre, offset = self._outputs(small_rgb, small_depth, K_small)
        if self.flip_test:
            K_mirror = K_small.copy()
            K_mirror[0, 2] = (size[1] - 1) - K_mirror[0, 2]
            s2, c2, o2 = self._outputs(small_rgb[:, ::-1].copy(), small_depth[:, ::-1].copy(), K_mirror)
            o2 = o2.flip(-1) * torch.tensor([1.0, -1.0]).view(2, 1, 1)  # back to this image: dx changes sign
            semantic, centre, offset = (
                (semantic + s2.flip(-1)) / 2,
                (centre + c2.flip(-1)) / 2,
                (offset + o2) / 2,
            )
        return semantic, centre.numpy(), offset.numpy() * self.config.offset_scale, (H, W)

    def class_probabilities(self, frame: Any) -> np.ndarray:
        """(C, H, W) float32 class probabilities at the frame's resolution (channels :attr:`classes`;
        they sum to 1 at every pixel).

        Raises:
            ValueError: naming the frame's attribute that is missing or malformed.
        """
        with torch_threads(self.num_threads):
            logits, _, _, (H, W) = self._run(frame)
            up = F.interpolate(
                torch.softmax(logits, dim=0)[None], size=(H, W), mode="bilinear", align_corners=False
            )[0]
        return np.ascontiguousarray(up.numpy(), dtype=np.float32)

    def object_probability(self, frame: Any) -> np.ndarray:
        """(H, W) float32: the first pass's object probability (one minus the background's),
        upsampled bilinearly to the frame's resolution (what the refiner starts from).

        Raises:
            ValueError: naming the frame's attribute that is missing or malformed.
        """
        with torch_threads(self.num_threads):
            logits, _, _, (H, W) = self._run(frame)
            return self._upsampled_object(torch.softmax(logits, dim=0), (H, W))

    @staticmethod
    def _upsampled_object(probs: torch.Tensor, size: tuple[int, int]) -> np.ndarray:
        up = F.interpolate(probs[None, :1], size=size, mode="bilinear", align_corners=False)
        return np.ascontiguousarray(1.0 - up[0, 0].numpy(), dtype=np.float32)

    def _foreground(self, frame: Any, object_probability: np.ndarray) -> np.ndarray:
        """(H, W) bool object pixels at the frame's resolution: the refiner's where there is one,
        else the upsampled first pass above ``1 - edge_threshold``."""
        if self.refiner is None:
            return object_probability > 1.0 - self.edge_threshold
        # where boxes overlap, the larger logit: a pixel near one box's edge is inside the other
        best = np.full(object_probability.shape, -np.inf, dtype=np.float32)
        rgb, depth, _ = frame_arrays(frame)
        for y0, y1, x0, x1 in refine_boxes(object_probability):
            x = refine_features(
                rgb[y0:y1, x0:x1], depth[y0:y1, x0:x1], object_logit(object_probability[y0:y1, x0:x1])
            )
            with torch.no_grad():
                x = torch.from_numpy(x)[None].contiguous(memory_format=torch.channels_last)
                refined = self.refiner(x)[0, 0].numpy()
            np.maximum(best[y0:y1, x0:x1], refined, out=best[y0:y1, x0:x1])
        return best > self.refine_threshold

    def segment(self, frame: Any) -> dict[int, tuple[np.ndarray, str, float]]:
        """``{id: (mask (H, W) bool, class, confidence in [0, 1])}``, ids 1..K, masks disjoint.

        Raises:
            ValueError: naming the frame's attribute that is missing or malformed.
        """
        return {
            i: (mask, self.classes[int(np.argmax(p)) + 1], conf)
            for i, (mask, p, conf) in self.segment_with_probabilities(frame).items()
        }

    def segment_with_probabilities(self, frame: Any) -> dict[int, tuple[np.ndarray, np.ndarray, float]]:
        """``{id: (mask (H, W) bool, probabilities (C - 1,) over classes[1:], confidence)}``: what
        :meth:`segment` gives, with each instance's whole class distribution (what an instance
        classifier's can be combined with: :class:`~sgbot.observe.segmenters.ReclassifiedSegmenter`).

        Raises:
            ValueError: naming the frame's attribute that is missing or malformed.
        """
        with torch_threads(self.num_threads):
            logits, heat, offset, (H, W) = self._run(frame)
            probs = torch.softmax(logits, dim=0)
            background = probs[0].numpy()
            fg_full = self._foreground(frame, self._upsampled_object(probs, (H, W)))
            foreground = background < 0.5
            if self.refiner is not None:  # a handle the first pass lost joins its head
                foreground |= (
                    cv2.resize(
                        fg_full.astype(np.float32), foreground.shape[::-1], interpolation=cv2.INTER_AREA
                    )
                    > 0
                )
            instances = _group(foreground, heat, offset, self.centre_threshold)
            if self.refiner is not None:
                instances = split_by_class(instances, logits.numpy(), self.classes)
        filled = np.where(instances > 0, instances, cv2.dilate(instances, np.ones((3, 3), np.uint8)))
        full = cv2.resize(filled, (W, H), interpolation=cv2.INTER_NEAREST)
        if self.refiner is None:
            full[~fg_full] = 0
        else:
            full = assign_to_instances(full, fg_full)
        if self.split_full:
            full = split_by_components(full, fg_full, self.min_pixels)
        return self._describe(full, logits.numpy(), background)

    def _describe(
        self, full: np.ndarray, logits: np.ndarray, background: np.ndarray
    ) -> dict[int, tuple[np.ndarray, np.ndarray, float]]:
        """Full-resolution mask, class probabilities and confidence of every instance of the (H, W)
        id image ``full``; the kept ones, renumbered.

        The class is the arg-max of the mean object-class logits (what training's instance loss
        teaches) of the working pixels under the instance's full-resolution pixels, the confidence
        that class's softmax probability times their mean object probability."""
        found = []
        (H, W), (h, w) = full.shape, logits.shape[1:]
        ys, xs = np.nonzero(full)
        ids = full[ys, xs]
        order = np.argsort(ids, kind="stable")
        ys, xs, ids = ys[order], xs[order], ids[order]
        cuts = np.flatnonzero(np.diff(ids)) + 1
        for y, x in zip(np.split(ys, cuts), np.split(xs, cuts)):
            if len(y) < self.min_pixels:
                continue
            k = int(full[y[0], x[0]])
            wy, wx = (y * h) // H, (x * w) // W
            mean = logits[1:, wy, wx].mean(axis=1)
            p = np.exp(mean - mean.max())
            p /= p.sum()
            cls = int(np.argmax(p)) + 1
            confidence = float(p[cls - 1] * (1.0 - background[wy, wx].mean()))
            if confidence >= self.score_threshold:
                found.append((confidence, k, p.astype(np.float32)))
        found.sort(key=lambda t: (-t[0], t[1]))
        return {i: (full == k, p, conf) for i, (conf, k, p) in enumerate(found, start=1)}


def split_by_components(full: np.ndarray, foreground: np.ndarray, min_pixels: int) -> np.ndarray:
    """The (H, W) instance ids ``full`` cut where the full-resolution ``foreground`` is not connected:
    two pieces of cutlery 2 px apart at the working resolution (one group there) are apart at the
    frame's. Each (instance, 8-connected component) piece of at least ``min_pixels`` becomes an
    instance of its own; smaller pieces stay with their instance's largest piece."""
    _, components = cv2.connectedComponents(foreground.astype(np.uint8), connectivity=8)
    n = int(full.max()) + 1
    ys, xs = np.nonzero(full)  # the instances' pixels only (a few per cent of the frame)
    key = components[ys, xs].astype(np.int64) * n + full[ys, xs]
    pieces, inverse, sizes = np.unique(key, return_inverse=True, return_counts=True)
    owner = pieces % n  # the instance of each piece
    largest = np.zeros(n, dtype=np.int64)  # each instance's largest piece keeps the small ones
    for j in np.argsort(sizes, kind="stable"):
        largest[owner[j]] = j
    own = (sizes >= min_pixels) | (largest[owner] == np.arange(len(pieces)))
    label = np.where(own, np.cumsum(own), 0)
    label = np.where(own, label, label[largest[owner]])
    out = np.zeros(full.shape, dtype=np.int32)
    out[ys, xs] = label[inverse.ravel()]
    return out


def split_by_class(instances: np.ndarray, logits: np.ndarray, classes: tuple[str, ...]) -> np.ndarray:
    """The (h, w) instance ids ``instances`` with the pieces of another family cut off: where the
    pixels of an instance of tableware say cutlery (arg-max of the ``logits`` (C, h, w), channels
    ``classes``), or those of cutlery say tableware, each 8-connected such piece of at least
    ``_MIN_PART`` pixels becomes an instance of its own (a fork lying against a plate, which the
    centre heatmap gave one centre). Classes of one family (a teaspoon's pixels that look like a
    fork's) never split an instance."""
    cutlery = np.array([c in vocab.CUTLERY for c in classes])
    arg = np.argmax(logits, axis=0)
    family = np.where(arg == 0, -1, cutlery[arg].astype(np.int64))  # -1 background, 1 cutlery, 0 other
    out = instances.astype(np.int32)
    next_id = int(out.max()) + 1
    for k in range(1, int(instances.max()) + 1):
        mine = instances == k
        votes = np.bincount(family[mine] + 1, minlength=3)[1:]  # (other, cutlery)
        if votes.min() < _MIN_PART:
            continue
        minority = int(np.argmin(votes))
        count, pieces = cv2.connectedComponents(
            (mine & (family == minority)).astype(np.uint8), connectivity=8
        )
        for j in range(1, count):
            piece = pieces == j
            if int(piece.sum()) >= _MIN_PART:
                out[piece] = next_id
                next_id += 1
    return out.astype(np.uint16)


def _group(foreground: np.ndarray, heat: np.ndarray, offset: np.ndarray, threshold: float) -> np.ndarray:
    """Instance ids (h, w) uint16 (0 = none) of the object pixels (module docstring, steps 2 and 3)."""
    count, components = cv2.connectedComponents(foreground.astype(np.uint8), connectivity=8)
    peaks = (
        (heat >= cv2.dilate(heat, np.ones((_PEAK_WINDOW, _PEAK_WINDOW), np.uint8)))
        & (heat > threshold)
        & foreground
    )
    py, px = np.nonzero(peaks)
    if len(py) > _MAX_CENTRES:
        keep = np.argsort(-heat[py, px], kind="stable")[:_MAX_CENTRES]
        py, px = py[keep], px[keep]
    per_component: dict[int, list[int]] = {}
    for j, c in enumerate(components[py, px].tolist()):
        per_component.setdefault(c, []).append(j)
    out = np.zeros(foreground.shape, dtype=np.uint16)
    next_id = 1
    for c in range(1, count):
        ys, xs = np.nonzero(components == c)
        centres = per_component.get(c, [])
        if len(centres) < 2:
            out[ys, xs] = next_id
            next_id += 1
            continue
        vy, vx = ys + offset[0, ys, xs], xs + offset[1, ys, xs]
        d2 = (vy[:, None] - py[centres][None]) ** 2 + (vx[:, None] - px[centres][None]) ** 2
        nearest = np.argmin(d2, axis=1)
        # a centre that wins only a sliver is a spurious peak inside another object: drop it and
        # give its pixels to the next nearest centre
        won = np.bincount(nearest, minlength=len(centres))
        kept = won >= min(_MIN_PART, won.max())
        if not kept.all():
            d2[:, ~kept] = np.inf
            nearest = np.argmin(d2, axis=1)
        for j in np.nonzero(kept)[0]:
            mine = nearest == j
            if mine.any():
                out[ys[mine], xs[mine]] = next_id
                next_id += 1
    return out
