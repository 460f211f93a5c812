"""Instance segmentation measured: overlap precision, recall and F-measure after Hungarian matching
(the UOIS protocol), mask IoU, class accuracy, the objects found per class, time per frame.

The protocol is the overlap measure of Xiang et al., "Learning RGB-D Feature Embeddings for Unseen
Object Instance Segmentation" (CoRL 2020) as their code computes it (``multilabel_metrics``,
``lib/utils/evaluation.py`` of NVlabs/UnseenObjectClustering, after Dave et al. 2019).  One frame,
predicted masks ``A_p``, ground-truth masks ``G_g`` (objects only: no background, no table):

* ``F_pg = 2 |A_p ∩ G_g| / (|A_p| + |G_g|)`` (the F-measure of ``P_pg = |A_p ∩ G_g| / |A_p|`` and
  ``R_pg = |A_p ∩ G_g| / |G_g|``); the Hungarian assignment maximises the sum of ``F`` (``min(P, G)``
  pairs; a pair that does not overlap counts as unmatched);
* ``precision = sum_matched |A_p ∩ G_g| / sum_p |A_p|``, ``recall = sum_matched |A_p ∩ G_g| /
  sum_g |G_g|``, ``overlap_f = 2 precision recall / (precision + recall)`` (0 when both are 0); no
  prediction and some objects score (1, 0, 0), predictions and no object (0, 1, 0), neither (1, 1,
  1), as in their code.  Their label images cannot overlap: a pixel two predictions claim goes to
  the larger id, as :func:`sgbot.observe.observe` reads it, so the sums are theirs.

From the same matching: ``mask_iou``, each object's IoU with its matched prediction (0 unmatched),
averaged over the objects; ``class_accuracy``, the share of matched pairs whose predicted class is
the object's; ``found_per_class``, per class the share of its objects matched with IoU >=
:data:`FOUND_IOU` (whatever the predicted class), ``found_cutlery`` the same over the four cutlery
classes.  Over a dataset ``precision``, ``recall`` and ``overlap_f`` are means over frames (as UOIS
reports them); the others are pooled over the objects (or pairs) of all frames.  ``ms_per_frame``
is the segmenter's own time (``segment(frame)``), after one untimed warm-up call.

Ground truth (:func:`frame_ground_truth`): the seg image (``node + 1``) and the scene's classes; the
objects on the table (obstacles too; the table is not).  Objects off it (a goal state's obstacles
on the floor) and objects with fewer than ``min_pixels`` pixels in view are *ignored*: a prediction
with at least :data:`IGNORE_SHARE` of its pixels on them is dropped, neither right nor wrong.

    from sgbot.evaluation.segmentation import evaluate_segmenter
    res = evaluate_segmenter("/work/data/sgbot", "learned", split="test")   # or sgbot segment evaluate
    res["overlap_f"], res["class_accuracy"], res["found_per_class"]["fork"], res["ms_per_frame"]
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.checks import as_int, as_int_or_none
from sgbot.data.loaders import load_records
from sgbot.sim.camera import Frame

__all__ = [
    "FOUND_IOU",
    "IGNORE_SHARE",
    "InstanceMatch",
    "FrameScore",
    "match_instances",
    "score_frame",
    "aggregate_scores",
    "prediction_masks",
    "frame_ground_truth",
    "evaluate_segmenter",
]

#: IoU at which a ground-truth object counts as found.
FOUND_IOU = 0.5
#: Share of a prediction's pixels on ignored objects above which the prediction is dropped.
IGNORE_SHARE = 0.5

_CUTLERY = frozenset(vocab.CUTLERY)


@dataclass(frozen=True)
class InstanceMatch:
    """The Hungarian matching of ``P`` predicted to ``G`` ground-truth masks (module docstring).

    Attributes:
        intersection: (P, G) int64 pixels of ``A_p ∩ G_g``; pred_area, gt_area: (P,), (G,) pixels.
        pairs: the matched ``(p, g)`` index pairs that overlap, by ``g``.
        precision, recall, overlap_f: the frame's overlap measures.
        gt_iou: (G,) IoU of each ground-truth mask with its matched prediction, 0 when unmatched.
    """

    intersection: np.ndarray
    pred_area: np.ndarray
    gt_area: np.ndarray
    pairs: tuple[tuple[int, int], ...]
    precision: float
    recall: float
    overlap_f: float
    gt_iou: np.ndarray


def _overlap_prf(
    inter: np.ndarray, pairs: Sequence[tuple[int, int]], pred_area: np.ndarray, gt_area: np.ndarray
) -> tuple[float, float, float]:
    """(precision, recall, F) of matched pixel counts, with the UOIS code's empty-frame values."""
    P, G = inter.shape
    if P == 0 or G == 0:
        return (1.0, 1.0, 1.0) if P == G else (1.0, 0.0, 0.0) if P == 0 else (0.0, 1.0, 0.0)
    tp = float(sum(int(inter[p, g]) for p, g in pairs))
    precision, recall = tp / max(int(pred_area.sum()), 1), tp / max(int(gt_area.sum()), 1)
    f = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    return precision, recall, f


def _stack(masks: Sequence[np.ndarray], what: str) -> np.ndarray:
    """(K, H*W) float32 rows of ``K`` (H, W) bool masks of one shape."""
    arrays = [np.asarray(m) for m in masks]
    shapes = {a.shape for a in arrays}
    if len(shapes) > 1 or any(a.ndim != 2 or a.dtype != np.bool_ for a in arrays):
        raise ValueError(f"{what}: expected (H, W) bool masks of one shape, got {sorted(map(str, shapes))}")
    return (
        np.stack([a.reshape(-1) for a in arrays]).astype(np.float32)
        if arrays
        else np.zeros((0, 0), np.float32)
    )


def match_instances(pred_masks: Sequence[np.ndarray], gt_masks: Sequence[np.ndarray]) -> InstanceMatch:
    """Match predicted to ground-truth masks by the Hungarian assignment on their pairwise
    F-measure (module docstring).

    Args:
        pred_masks, gt_masks: (H, W) bool masks, all of one shape (either list may be empty).

    Raises:
        ValueError: masks that are not (H, W) bool or differ in shape.
    """
    from scipy.optimize import linear_sum_assignment  # deferred: scipy loads when frames are scored

    A, B = _stack(pred_masks, "pred_masks"), _stack(gt_masks, "gt_masks")
    if len(A) and len(B) and A.shape[1] != B.shape[1]:
        raise ValueError(f"pred_masks, gt_masks: different image sizes ({A.shape[1]}, {B.shape[1]} pixels)")
    # a float32 product counts exactly up to 2**24 pixels (a 4096 x 4096 image)
    inter = (A @ B.T).astype(np.int64) if len(A) and len(B) else np.zeros((len(A), len(B)), np.int64)
    pred_area, gt_area = A.sum(axis=1).astype(np.int64), B.sum(axis=1).astype(np.int64)
    sums = pred_area[:, None] + gt_area[None, :]  # F = 2PR / (P + R) = 2 |A ∩ G| / (|A| + |G|)
    f = np.divide(2.0 * inter, sums, out=np.zeros(inter.shape), where=sums > 0)
    pairs: list[tuple[int, int]] = []
    if inter.size:
        rows, cols = linear_sum_assignment(f, maximize=True)
        pairs = sorted(((int(p), int(g)) for p, g in zip(rows, cols) if inter[p, g] > 0), key=lambda t: t[1])
    gt_iou = np.zeros(len(B))
    for p, g in pairs:
        gt_iou[g] = inter[p, g] / (pred_area[p] + gt_area[g] - inter[p, g])
    precision, recall, overlap_f = _overlap_prf(inter, pairs, pred_area, gt_area)
    return InstanceMatch(inter, pred_area, gt_area, tuple(pairs), precision, recall, overlap_f, gt_iou)


@dataclass(frozen=True)
class FrameScore:
    """The scores of one frame: the overlap measures, and per ground-truth object its class and
    matched IoU, per matched pair ``(true class, predicted class)``."""

    precision: float
    recall: float
    overlap_f: float
    gt_classes: tuple[str, ...]
    gt_iou: tuple[float, ...]
    pair_classes: tuple[tuple[str, str], ...]
    predictions: int
    ignored: int = 0
    ms: float | None = None

    def row(self) -> dict[str, Any]:
        """The JSON row of the frame (without its place, which the caller adds)."""
        return {
            "precision": self.precision,
            "recall": self.recall,
            "overlap_f": self.overlap_f,
            "objects": len(self.gt_classes),
            "predictions": self.predictions,
            "ignored_predictions": self.ignored,
            "found": sum(v >= FOUND_IOU for v in self.gt_iou),
            "class_correct": sum(t == p for t, p in self.pair_classes),
            "matched": len(self.pair_classes),
            "ms": self.ms,
        }


def score_frame(
    pred: Sequence[tuple[np.ndarray, str]],
    gt: Sequence[tuple[np.ndarray, str]],
    *,
    ignore: np.ndarray | None = None,
    ms: float | None = None,
) -> FrameScore:
    """Score one frame's predicted ``(mask, class)`` pairs against its ground-truth ones.

    Args:
        pred, gt: (H, W) bool masks and class names; predictions should not overlap
            (:func:`prediction_masks` makes a segmenter's answer so).
        ignore: (H, W) bool pixels of ignored objects; a prediction with at least
            :data:`IGNORE_SHARE` of its pixels there is dropped.  Empty predictions are dropped.
        ms: the segmenter's time on the frame, kept in the score.
    """
    kept, dropped = [], 0
    for mask, cls in pred:
        area = int(np.count_nonzero(mask))
        if area == 0:
            continue
        if ignore is not None and np.count_nonzero(mask & ignore) >= IGNORE_SHARE * area:
            dropped += 1
            continue
        kept.append((mask, cls))
    m = match_instances([k[0] for k in kept], [g[0] for g in gt])
    return FrameScore(
        precision=m.precision,
        recall=m.recall,
        overlap_f=m.overlap_f,
        gt_classes=tuple(str(g[1]) for g in gt),
        gt_iou=tuple(float(v) for v in m.gt_iou),
        pair_classes=tuple((str(gt[g][1]), str(kept[p][1])) for p, g in m.pairs),
        predictions=len(kept),
        ignored=dropped,
        ms=ms,
    )


def aggregate_scores(scores: Sequence[FrameScore]) -> dict[str, Any]:
    """The dataset measures of frame scores (module docstring): ``precision``, ``recall``, ``overlap_f``,
    ``mask_iou``, ``class_accuracy``, ``found_per_class`` ``{cls: share}`` (vocabulary order),
    ``found_cutlery``, ``found``, ``ms_per_frame`` (mean, and ``_median``), ``counts``; ``None`` for
    a share of nothing."""
    if not scores:
        raise ValueError("scores: no frames")
    ious = np.array([v for s in scores for v in s.gt_iou])
    classes = [c for s in scores for c in s.gt_classes]
    pairs = [p for s in scores for p in s.pair_classes]
    found = ious >= FOUND_IOU
    per_class = {}
    for cls in vocab.OBJECT_CLASSES:
        of = [i for i, c in enumerate(classes) if c == cls]
        if of:
            per_class[cls] = float(found[of].mean())
    cutlery = [i for i, c in enumerate(classes) if c in _CUTLERY]
    times = [s.ms for s in scores if s.ms is not None]
    correct = sum(t == p for t, p in pairs)
    return {
        "precision": float(np.mean([s.precision for s in scores])),
        "recall": float(np.mean([s.recall for s in scores])),
        "overlap_f": float(np.mean([s.overlap_f for s in scores])),
        "mask_iou": float(ious.mean()) if len(ious) else None,
        "class_accuracy": correct / len(pairs) if pairs else None,
        "found_per_class": per_class,
        "found_cutlery": float(found[cutlery].mean()) if cutlery else None,
        "found": float(found.mean()) if len(found) else None,
        "ms_per_frame": float(np.mean(times)) if times else None,
        "ms_per_frame_median": float(np.median(times)) if times else None,
        "counts": {
            "frames": len(scores),
            "objects": len(classes),
            "objects_per_class": {c: classes.count(c) for c in per_class},
            "predictions": sum(s.predictions for s in scores),
            "ignored_predictions": sum(s.ignored for s in scores),
            "matched": len(pairs),
            "class_correct": correct,
            "found": int(found.sum()),
        },
    }


def prediction_masks(answer: Any, shape: tuple[int, int]) -> list[tuple[np.ndarray, str]]:
    """A segmenter's answer ``{id: (mask, cls[, confidence])}`` as non-overlapping ``(mask, cls)``
    pairs by id, a pixel claimed twice going to the larger id (as :func:`sgbot.observe.observe` reads
    it).  Raises ValueError for an answer of another form or a mask that is not ``shape`` bool."""
    if not isinstance(answer, Mapping):
        raise ValueError(
            f"segmenter: segment(frame) must return {{id: (mask, cls)}}, not {type(answer).__name__}"
        )
    labels = np.full(shape, -1, dtype=np.int64)
    ids = sorted(answer)
    classes = []
    for k, key in enumerate(ids):
        value = answer[key]
        if not isinstance(value, (tuple, list)) or len(value) not in (2, 3):
            raise ValueError(f"segmenter: id {key}: expected (mask, cls) or (mask, cls, confidence)")
        mask = np.asarray(value[0])
        if mask.shape != tuple(shape) or mask.dtype != np.bool_:
            raise ValueError(
                f"segmenter: id {key}: expected a {tuple(shape)} bool mask, got {mask.shape} {mask.dtype}"
            )
        labels[mask] = k
        classes.append(str(value[1]))
    return [(labels == k, classes[k]) for k in range(len(ids))]


def frame_ground_truth(
    seg: np.ndarray, classes: Mapping[int, str], on_table: Mapping[int, bool], *, min_pixels: int = 1
) -> tuple[list[tuple[np.ndarray, str]], np.ndarray]:
    """``([(mask, cls)] by node, ignore mask)`` of one view: ``seg`` (H, W) int ``node + 1`` (0
    background, 1 the table), ``classes`` ``{node: cls}`` of the objects, ``on_table`` of the state.
    Objects off the table or with fewer than ``min_pixels`` pixels go to the ignore mask."""
    seg = np.asarray(seg)
    ids, counts = np.unique(seg, return_counts=True)
    gt, ignore = [], np.zeros(seg.shape, dtype=bool)
    for sid, count in zip(ids.tolist(), counts.tolist()):
        node = int(sid) - 1
        if node not in classes:
            continue  # background, the table
        mask = seg == sid
        if on_table.get(node, True) and count >= min_pixels:
            gt.append((mask, classes[node]))
        else:
            ignore |= mask
    return gt, ignore


def _segmenter_source(segmenter: Any, weights: Any, num_threads: int) -> tuple[str, Callable[[Any], Any]]:
    """``(name, record -> Segmenter)``: a registry name (``ground-truth`` made per scene from its
    classes, the others once), a factory ``record -> Segmenter``, or a segmenter used for every scene."""
    if isinstance(segmenter, str):
        # deferred: the registry imports the segmenters (the compiled core, torch on first use)
        from sgbot.observe.registry import make_segmenter

        if segmenter == "ground-truth":
            return segmenter, lambda r: make_segmenter(segmenter, classes=r.classes)
        shared = make_segmenter(segmenter, weights=weights, num_threads=num_threads)
        return segmenter, lambda r: shared
    if hasattr(segmenter, "segment"):
        return type(segmenter).__name__, lambda r: segmenter
    if callable(segmenter):
        return getattr(segmenter, "__name__", type(segmenter).__name__), segmenter
    raise ValueError(
        f"segmenter: expected a name, a segmenter or a factory record -> segmenter, got {segmenter!r}"
    )


def _scene_scores(
    record: Any, segmenter: Any, states: Sequence[str], show_seg: bool, min_pixels: int, warm_up: bool
) -> list[tuple[dict[str, Any], FrameScore]]:
    """``(place, score)`` of every view of ``states`` of one scene; ``warm_up``: call the segmenter
    once untimed first (the first call may load weights or build caches)."""
    out = []
    for state_name in states:
        state = record.state(state_name)
        for view in state.views:
            seg = view.seg
            frame = Frame(view.rgb, view.depth, seg if show_seg else None, view.camera)
            if warm_up:
                segmenter.segment(frame)
                warm_up = False
            t = time.perf_counter()
            answer = segmenter.segment(frame)
            ms = (time.perf_counter() - t) * 1e3
            gt, ignore = frame_ground_truth(seg, record.classes, state.on_table, min_pixels=min_pixels)
            score = score_frame(prediction_masks(answer, seg.shape), gt, ignore=ignore, ms=ms)
            out.append(({"scene_id": record.scene_id, "state": state_name, "view": view.index}, score))
    return out


def evaluate_segmenter(
    dataset_dir: Any,
    segmenter: Any,
    *,
    split: str | None = "test",
    states: Sequence[str] = ("initial", "goal"),
    limit: int | None = None,
    weights: Any = None,
    num_threads: int = 1,
    min_pixels: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """Measure a segmenter on every view of the chosen states of a dataset split (module docstring).

    Args:
        dataset_dir: a dataset folder (``sgbot dataset generate``).
        segmenter: a name of :data:`sgbot.observe.registry.SEGMENTERS` (``weights``, ``num_threads``
            go to :func:`~sgbot.observe.registry.make_segmenter`; ``ground-truth`` is made per scene
            from its classes), a factory ``record -> Segmenter`` called per scene, or a segmenter;
            only ``ground-truth``, factories and segmenters see the frames' seg image.
        split: ``"test"``, ``"train"`` or ``None`` (every scene).
        states: which states' views.  limit: the first ``limit`` scenes of the split.
        min_pixels: objects with fewer visible pixels are ignored in that view.
        progress: a progress bar on standard error.

    Returns:
        :func:`aggregate_scores`'s measures plus ``segmenter``, ``data``, ``split``, ``states``,
        ``scenes``, ``settings``, ``seconds`` and ``per_frame`` (``scene_id``, ``state``, ``view``
        and :meth:`FrameScore.row` per frame).

    Raises:
        ValueError: not a dataset, an empty split, an unknown segmenter or state, a bad answer.
    """
    from tqdm import tqdm  # deferred: tqdm loads when a run starts

    if not states or any(s not in ("initial", "goal") for s in states):
        raise ValueError(f"states: expected 'initial' and/or 'goal', got {tuple(states)!r}")
    limit = as_int_or_none(limit, "limit", minimum=1)
    as_int(min_pixels, "min_pixels", minimum=1)
    t0 = time.perf_counter()
    records = load_records(dataset_dir, split)[0][: limit or None]
    name, factory = _segmenter_source(segmenter, weights, as_int(num_threads, "num_threads", minimum=1))
    # the frames carry the seg image for the simulator's segmenter (and fakes), not the real ones
    show_seg = not isinstance(segmenter, str) or name == "ground-truth"
    scores: list[FrameScore] = []
    rows: list[dict[str, Any]] = []
    for record in tqdm(records, desc=f"segment evaluate ({name})", disable=not progress, unit="scene"):
        for where, score in _scene_scores(record, factory(record), states, show_seg, min_pixels, not scores):
            scores.append(score)
            rows.append({**where, **score.row()})
    out = aggregate_scores(scores)
    out.update(
        segmenter=name,
        data=str(dataset_dir),
        split=split or "all",
        states=list(states),
        scenes=len(records),
        settings={
            "found_iou": FOUND_IOU,
            "ignore_share": IGNORE_SHARE,
            "min_pixels": min_pixels,
            "num_threads": num_threads,
            "weights": None if weights is None else str(weights),
            "with_seg": show_seg,
        },
        seconds=time.perf_counter() - t0,
        per_frame=rows,
    )
    return out
