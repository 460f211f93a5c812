"""The geometric segmenter: objects are what stands above the table plane, classes from a model.

:class:`GeometricSegmenter` runs :func:`sgbot.native.segment.segment_tabletop` (C++: back-projection,
the table plane by RANSAC (PCL), heights above it, organised clustering with a colour cue for flat
cutlery and colour edges between touching objects) and gives each cluster a class from a classifier's
per-pixel class map (``classifier.class_probabilities(frame)``, the learned segmenter's semantic
head): the class with the largest mean probability over the cluster, whose mean is the confidence.

A cluster whose pixels the class map splits between two object classes, each holding at least
``split_share`` of it as one connected piece, is two touching objects of different classes: it is
split along the class map. A cluster the class map calls background over ``background_share`` of its
pixels is dropped (a bump of the table, a shadow edge).

The camera's pose, where the frame has one, tells the plane fit where "up" is (``axis``); without one
the dominant plane is the table.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sgbot.base.checks import as_int
from sgbot.native.segment import segment_tabletop

__all__ = ["GeometricSegmenter"]


def _components(mask: np.ndarray) -> tuple[int, np.ndarray]:
    import cv2  # deferred: OpenCV loads only where images are processed

    n, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    return int(n), labels


class GeometricSegmenter:
    """Table plane + clusters (C++/PCL) + classes from a class map (see the module docstring).

    Args:
        classifier: an instance classifier, ``classify(frame, masks) -> [(cls, confidence)]`` (e.g.
            :class:`~sgbot.observe.classify.classifier.InstanceClassifier`: each cluster's crop at
            full resolution), or a class map, ``classes`` (``"background"`` first, then object
            classes) and ``class_probabilities(frame) -> (C, H, W)`` (e.g. a
            :class:`~sgbot.observe.learned.segmenter.LearnedSegmenter`: then clusters the map splits
            between two classes are split); ``None`` leaves every cluster class ``"obstacle"`` with
            confidence 0 (class-agnostic use).
        min_pixels: smaller clusters (and split pieces) are dropped.
        split_share: a second class holding this share of a cluster splits it.
        background_share: a cluster the class map calls background over this share is dropped.
        num_threads: threads of the native kernel.
        options: keyword arguments of :func:`~sgbot.native.segment.segment_tabletop`.

    ``stable_ids`` is ``False``: instances are numbered 1..K per frame; :func:`sgbot.observe.observe`
    joins views in 3-D.
    """

    stable_ids = False

    def __init__(
        self,
        classifier: Any = None,
        *,
        min_pixels: int = 20,
        split_share: float = 0.25,
        background_share: float = 0.8,
        num_threads: int = 1,
        **options: Any,
    ) -> None:
        class_map = hasattr(classifier, "class_probabilities") and hasattr(classifier, "classes")
        if classifier is not None and not (hasattr(classifier, "classify") or class_map):
            raise ValueError(
                "classifier: expected an object with classify(frame, masks), or classes and "
                f"class_probabilities(frame), got {type(classifier).__name__}"
            )
        self.classifier = classifier
        self.min_pixels = as_int(min_pixels, "min_pixels", minimum=1)
        for name, share in (("split_share", split_share), ("background_share", background_share)):
            if not 0.0 < share <= 1.0:
                raise ValueError(f"{name}: expected a share in (0, 1], got {share!r}")
        self.split_share, self.background_share = float(split_share), float(background_share)
        self.num_threads = as_int(num_threads, "num_threads", minimum=0)
        self.options = dict(options)
        self.last: Any = None  # the native result of the last frame (the table frame reuses it)

    def __repr__(self) -> str:
        return f"GeometricSegmenter(classifier={type(self.classifier).__name__ if self.classifier else None})"

    def segment(self, frame: Any) -> dict[int, tuple[np.ndarray, str, float]]:
        """``{id: (mask (H, W) bool, cls, confidence)}``, ids 1..K in this frame."""
        options = dict(self.options)
        T = getattr(frame, "T_world_camera", None)
        if T is not None and "axis" not in options and "plane" not in options:
            options["axis"] = np.asarray(T, dtype=np.float64)[:3, :3].T @ np.array([0.0, 0.0, 1.0])
        seg = segment_tabletop(
            frame.depth, frame.K, rgb=getattr(frame, "rgb", None), num_threads=self.num_threads, **options
        )
        self.last = seg
        labels = np.asarray(seg.labels)
        clusters = (
            [labels == k for k in range(int(labels.max()) + 1)] if labels.size and labels.max() >= 0 else []
        )
        if self.classifier is None:
            pieces = [(m, "obstacle", 0.0) for m in clusters if m.sum() >= self.min_pixels]
        elif hasattr(self.classifier, "classify"):
            kept = [m for m in clusters if m.sum() >= self.min_pixels]
            answers = self.classifier.classify(frame, kept) if kept else []
            pieces = [(m, str(c), float(p)) for m, (c, p) in zip(kept, answers)]
        else:
            probs = np.asarray(self.classifier.class_probabilities(frame), dtype=np.float32)
            classes = tuple(self.classifier.classes)
            if probs.shape != (len(classes), *labels.shape):
                raise ValueError(
                    f"classifier: class_probabilities gave shape {probs.shape}, expected {(len(classes), *labels.shape)}"
                )
            pieces = []
            for mask in clusters:
                pieces.extend(self._classified(mask, probs, classes))
        return {i + 1: piece for i, piece in enumerate(pieces)}

    def _classified(
        self, mask: np.ndarray, probs: np.ndarray, classes: tuple[str, ...]
    ) -> list[tuple[np.ndarray, str, float]]:
        """One cluster -> one or more (mask, cls, confidence) pieces (see the module docstring)."""
        count = int(mask.sum())
        if count < self.min_pixels:
            return []
        p = probs[:, mask]  # (C, n)
        if float(p[0].mean()) > self.background_share:
            return []
        objects = p[1:]
        winner = np.argmax(objects, axis=0)
        shares = np.bincount(winner, minlength=len(classes) - 1) / count
        strong = [int(k) for k in np.flatnonzero(shares >= self.split_share)]
        if len(strong) >= 2:
            rows, cols = np.nonzero(mask)
            out = []
            for k in strong:
                part = np.zeros_like(mask)
                part[rows[winner == k], cols[winner == k]] = True
                n, comp = _components(part)
                if n <= 1:
                    continue
                sizes = np.bincount(comp[part], minlength=n)
                piece = comp == int(np.argmax(sizes[1:]) + 1)
                if piece.sum() >= self.min_pixels:
                    out.append((piece, classes[k + 1], float(objects[k, piece[mask]].mean())))
            if len(out) >= 2:
                return out
        mean = objects.mean(axis=1)
        k = int(np.argmax(mean))
        return [(mask, classes[k + 1], float(mean[k] / max(mean.sum(), 1e-9)))]
