"""Segmenters: one interface from an RGB-D frame to per-object instance masks.

A segmenter is any object with ``segment(frame) -> {node: (mask, cls)}`` (:class:`Segmenter`):
``mask`` is an ``(H, W)`` bool image of the object's pixels and ``cls`` its class name from
:mod:`sgbot.base.vocab`. The observation stage (:func:`sgbot.observe.observe`) only sees this
interface, so a geometric segmenter (table plane + clusters + a classifier) or a Mask R-CNN plugs in
without touching the pipeline. Node ids must be stable across frames of the same table (the views
of a state are fused by node id).

:class:`GroundTruthSegmenter` reads the simulator's segmentation buffer: ``frame.seg`` holds
``node + 1`` for every object and the table, 0 for the background (see :mod:`sgbot.sim.camera`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

from sgbot.base import vocab
from sgbot.base.checks import as_int

__all__ = ["Segmenter", "GroundTruthSegmenter", "ReclassifiedSegmenter"]


@runtime_checkable
class Segmenter(Protocol):
    """The segmenter interface.

    ``segment(frame)`` takes a :class:`sgbot.sim.camera.Frame` (``rgb`` (H, W, 3) uint8, ``depth``
    (H, W) float32 metres, ``camera``) and returns ``{node: (mask (H, W) bool, cls str)}`` for every
    object instance it finds (the table is not an object). Masks of different nodes should not
    overlap; where they do, the observation gives the pixel to the larger node id.
    """

    def segment(self, frame: Any) -> dict[int, tuple[np.ndarray, str]]: ...


class GroundTruthSegmenter:
    """Instance masks from the simulator's segmentation ids (``frame.seg == node + 1``).

    Args:
        classes: ``{node: class name}`` of the objects to report (nodes not listed are ignored,
            e.g. the table, node 0, and a robot that has no segmentation id). Class names are
            checked against :mod:`sgbot.base.vocab`.
        ignore: extra node ids to leave out.

    Example:
        >>> seg = GroundTruthSegmenter({1: "plate", 2: "fork"})
        >>> masks = seg.segment(frame)          # {1: (mask, "plate"), 2: (mask, "fork")}

    ``stable_ids`` is ``True``: its ids are the scene's node ids, the same in every view and frame.
    """

    stable_ids = True

    def __init__(self, classes: Mapping[int, str], *, ignore: Iterable[int] = ()) -> None:
        if not isinstance(classes, Mapping):
            raise ValueError(
                f"classes: expected a mapping {{node: class name}}, got {type(classes).__name__}"
            )
        checked: dict[int, str] = {}
        for node, cls in classes.items():
            as_int(node, "classes: a node id", minimum=0)
            name = vocab.normalise_class(cls, argument=f"classes[{node}]")
            if name not in vocab.OBJECT_CLASSES:
                raise ValueError(
                    f"classes[{node}]: {cls!r} is not an object class "
                    f"(known: {', '.join(vocab.OBJECT_CLASSES)})"
                )
            if name == vocab.SUPPORT_CLASS:
                continue  # the table is not an object to observe
            checked[int(node)] = name
        skip = {int(n) for n in ignore}
        self.classes: dict[int, str] = {n: c for n, c in checked.items() if n not in skip}

    def __repr__(self) -> str:
        return f"GroundTruthSegmenter({len(self.classes)} objects)"

    def segment(self, frame: Any) -> dict[int, tuple[np.ndarray, str]]:
        """``{node: (mask, cls)}`` of every listed object with at least one pixel in ``frame.seg``."""
        seg = getattr(frame, "seg", None)
        if seg is None:
            raise ValueError(
                "frame: GroundTruthSegmenter needs a frame with a 'seg' image (node + 1 per pixel)"
            )
        seg = np.asarray(seg)
        if seg.ndim != 2 or seg.dtype.kind not in "iu":
            raise ValueError(
                f"frame.seg: expected an (H, W) integer image, got shape {seg.shape} dtype {seg.dtype}"
            )
        present = np.unique(seg)
        out: dict[int, tuple[np.ndarray, str]] = {}
        for sid in present.tolist():
            node = int(sid) - 1
            if node in self.classes:
                out[node] = (seg == sid, self.classes[node])
        return out


class ReclassifiedSegmenter:
    """A segmenter's masks with classes from an instance classifier.

    Where the segmenter also gives each instance's class distribution
    (``segment_with_probabilities(frame)``, the learned segmenter) and the classifier its own
    (``probabilities(frame, masks)`` with ``classes``), the two are combined as independent evidence:
    each class's probability is the normalised product of both (classes only one of them knows get
    none). The learned segmenter's map and the crop classifier err on different objects (the map on
    thin cutlery, the crops on a cup beside a pitcher): on the test split the product is right for
    99.2 % of the objects found, against 98.5 % and 95.4 % for each alone (README, "Seeing"). Else
    the classifier's class replaces the segmenter's.

    Args:
        segmenter: finds the instances.
        classifier: ``classify(frame, masks) -> [(cls, confidence)]``, one answer per mask.
        combine: combine the class distributions where both give one (``False``: the classifier's).

    ``stable_ids`` is the segmenter's.
    """

    def __init__(self, segmenter: Any, classifier: Any, *, combine: bool = True) -> None:
        if not hasattr(segmenter, "segment"):
            raise ValueError(
                f"segmenter: expected an object with segment(frame), got {type(segmenter).__name__}"
            )
        if not hasattr(classifier, "classify"):
            raise ValueError(
                f"classifier: expected an object with classify(frame, masks), got {type(classifier).__name__}"
            )
        self.segmenter, self.classifier = segmenter, classifier
        self.stable_ids = bool(getattr(segmenter, "stable_ids", True))
        self.combine = bool(combine) and all(
            hasattr(o, name)
            for o, name in ((segmenter, "segment_with_probabilities"), (classifier, "probabilities"))
        )

    def __repr__(self) -> str:
        return f"ReclassifiedSegmenter({self.segmenter!r}, {type(self.classifier).__name__})"

    def segment(self, frame: Any) -> dict[int, tuple[np.ndarray, str, float]]:
        """``{id: (mask, cls, confidence)}``: the segmenter's masks, the classifier's classes (or
        both's, class docstring)."""
        if self.combine:
            return self._combined(frame)
        found = self.segmenter.segment(frame)
        ids = sorted(found)
        answers = self.classifier.classify(frame, [np.asarray(found[i][0]) for i in ids]) if ids else []
        if len(answers) != len(ids):
            raise ValueError(f"classifier: gave {len(answers)} answers for {len(ids)} masks")
        return {i: (np.asarray(found[i][0]), str(c), float(p)) for i, (c, p) in zip(ids, answers)}

    def _combined(self, frame: Any) -> dict[int, tuple[np.ndarray, str, float]]:
        found = self.segmenter.segment_with_probabilities(frame)
        ids = sorted(found)
        if not ids:
            return {}
        masks = [np.asarray(found[i][0]) for i in ids]
        theirs = np.asarray(self.classifier.probabilities(frame, masks), dtype=np.float64)
        names = [str(c) for c in self.classifier.classes]
        own_names = list(self.segmenter.classes)[1:]  # the segmenter's classes[0] is the background
        own = np.array([found[i][1] for i in ids], dtype=np.float64)
        if theirs.shape != (len(ids), len(names)) or own.shape != (len(ids), len(own_names)):
            raise ValueError(
                f"classifier: gave probabilities of shape {theirs.shape} for {len(ids)} masks and {len(names)} classes"
            )
        column = {c: j for j, c in enumerate(own_names)}
        mine = np.stack([own[:, column[c]] if c in column else np.zeros(len(ids)) for c in names], axis=1)
        joint = theirs * mine
        total = joint.sum(axis=1, keepdims=True)
        # no class both find possible (they disagree completely): the classifier decides
        joint = np.where(total > 1e-12, joint / np.maximum(total, 1e-300), theirs)
        best = joint.argmax(axis=1)
        return {i: (masks[n], names[int(best[n])], float(joint[n, best[n]])) for n, i in enumerate(ids)}
