"""How well a segmenter does on a dataset split: the UOIS overlap measures and the class accuracy.

Per frame, the predicted masks are matched to the ground-truth ones (``seg`` = node + 1, classes
from ``scene.json``; the table is not an object) by the Hungarian method on their F-measures (the
UOIS protocol, Xie et al. 2021), then

* overlap precision = matched true-positive pixels / predicted object pixels, recall = the same /
  ground-truth object pixels, F = their harmonic mean (each a mean over frames);
* mask IoU: each ground-truth object's IoU with its match (0 unmatched), the mean over objects;
* an object is *found* when its match has IoU >= 0.5; class accuracy is the share of found objects
  whose predicted class is right; ``found_per_class`` the share of each class's objects found
  (``cutlery`` pools fork, knife, tablespoon and teaspoon);
* ``ms_per_frame``: the mean wall time of ``segment(frame)``.

    PYTHONPATH=python python -m sgbot.observe.learned.measure --data /work/data/sgbot --split test
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from sgbot.base import vocab
from sgbot.data.loaders import load_records
from sgbot.observe.learned.data import frames_of

__all__ = ["match_frame", "evaluate_segmenter", "FOUND_IOU"]

#: IoU from which a matched object counts as found.
FOUND_IOU = 0.5


def _label_image(masks: Mapping[int, tuple], shape: tuple[int, int]) -> tuple[np.ndarray, list[str]]:
    """Predicted masks as one label image (1..K) and the class of each label."""
    labels = np.zeros(shape, dtype=np.int32)
    classes = []
    for k, (_, value) in enumerate(sorted(masks.items()), start=1):
        labels[np.asarray(value[0], dtype=bool)] = k
        classes.append(str(value[1]))
    return labels, classes


def match_frame(pred: np.ndarray, gt: np.ndarray) -> dict[str, Any]:
    """Match the labels of ``pred`` (H, W) to those of ``gt`` (H, W) (0 = background in both).

    Returns ``{"pairs": [(gt label, pred label, iou)], "tp": matched pixels, "pred_pixels",
    "gt_pixels", "gt_labels", "precision", "recall", "f"}``.
    """
    g_ids = np.unique(gt[gt > 0])
    p_ids = np.unique(pred[pred > 0])
    gi = np.searchsorted(g_ids, gt) + 1
    gi[gt == 0] = 0
    pj = np.searchsorted(p_ids, pred) + 1
    pj[pred == 0] = 0
    n_g, n_p = len(g_ids), len(p_ids)
    inter = np.bincount((gi * (n_p + 1) + pj).ravel(), minlength=(n_g + 1) * (n_p + 1)).reshape(
        n_g + 1, n_p + 1
    )
    g_area, p_area = inter.sum(1)[1:], inter.sum(0)[1:]
    inter = inter[1:, 1:].astype(np.float64)
    pairs: list[tuple[int, int, float]] = []
    tp = 0.0
    if n_g and n_p:
        fmeasure = 2 * inter / np.maximum(g_area[:, None] + p_area[None, :], 1)
        rows, cols = linear_sum_assignment(-fmeasure)
        for r, c in zip(rows, cols):
            if inter[r, c] > 0:
                tp += inter[r, c]
                iou = inter[r, c] / (g_area[r] + p_area[c] - inter[r, c])
                pairs.append((int(g_ids[r]), int(p_ids[c]), float(iou)))
    pp, gp = float(p_area.sum()), float(g_area.sum())
    if gp == 0 and pp == 0:
        precision = recall = 1.0
    else:
        precision, recall = (tp / pp if pp else 0.0), (tp / gp if gp else 0.0)
    f = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    return {
        "pairs": pairs,
        "tp": tp,
        "pred_pixels": pp,
        "gt_pixels": gp,
        "gt_labels": g_ids.tolist(),
        "precision": precision,
        "recall": recall,
        "f": f,
    }


def evaluate_segmenter(
    segmenter: Any, records: Iterable[Any], *, max_frames: int | None = None
) -> dict[str, Any]:
    """The measures of the module docstring over every view of both states of ``records``."""
    per_frame, ious, times = [], [], []
    found: dict[str, list[int]] = {}
    right = total_found = 0
    confusion: dict[str, dict[str, int]] = {}
    for n, (view, classes) in enumerate(frames_of(records)):
        if max_frames is not None and n >= max_frames:
            break
        frame = view.frame()
        t = time.perf_counter()
        masks = segmenter.segment(frame)
        times.append(time.perf_counter() - t)
        gt = np.asarray(view.seg).astype(np.int32) - 1  # node ids; -1 background, 0 the table
        gt = np.where(
            (gt >= 1) & np.isin(gt, [k for k, c in classes.items() if c != vocab.SUPPORT_CLASS]), gt, 0
        )
        pred, pred_classes = _label_image(masks, gt.shape)
        m = match_frame(pred, gt)
        per_frame.append((m["precision"], m["recall"], m["f"]))
        matched = {g: (p, iou) for g, p, iou in m["pairs"]}
        for g in m["gt_labels"]:
            p, iou = matched.get(g, (0, 0.0))
            ious.append(iou)
            cls = classes[g]
            hit = iou >= FOUND_IOU
            found.setdefault(cls, []).append(int(hit))
            if hit:
                total_found += 1
                said = pred_classes[p - 1]
                right += int(said == cls)
                confusion.setdefault(cls, {}).setdefault(said, 0)
                confusion[cls][said] += 1
    pr = np.array(per_frame, dtype=np.float64).reshape(-1, 3)
    cutlery = [h for c, hits in found.items() if c in vocab.CUTLERY for h in hits]
    return {
        "frames": len(per_frame),
        "precision": float(pr[:, 0].mean()) if len(pr) else 0.0,
        "recall": float(pr[:, 1].mean()) if len(pr) else 0.0,
        "overlap_f": float(pr[:, 2].mean()) if len(pr) else 0.0,
        "mask_iou": float(np.mean(ious)) if ious else 0.0,
        "class_accuracy": right / total_found if total_found else 0.0,
        "found_per_class": {
            **{c: float(np.mean(h)) for c, h in sorted(found.items())},
            "cutlery": float(np.mean(cutlery)) if cutlery else 0.0,
        },
        "objects": len(ious),
        "ms_per_frame": 1000.0 * float(np.mean(times)) if times else 0.0,
        "confusion": confusion,
    }


def main(argv: list[str] | None = None) -> int:
    """``python -m sgbot.observe.learned.measure --data DIR [--split test] [--weights FILE] [--json FILE]``."""
    from sgbot.observe.learned.segmenter import LearnedSegmenter  # deferred: loads torch

    p = argparse.ArgumentParser(
        prog="python -m sgbot.observe.learned.measure", description=__doc__.splitlines()[0]
    )
    p.add_argument("--data", required=True)
    p.add_argument("--split", default="test")
    p.add_argument("--weights", default=None)
    p.add_argument("--max-scenes", type=int, default=None)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    records, _ = load_records(args.data, args.split)
    if args.max_scenes is not None:
        records = records[: args.max_scenes]
    result = evaluate_segmenter(LearnedSegmenter(args.weights, num_threads=args.threads), records)
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        from sgbot.base.files import atomic_write_text

        atomic_write_text(args.json, text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
