"""How well the classifier names objects given their masks: accuracy on a dataset split.

Every view of both states of every scene; each object with at least ``min_pixels`` pixels in the
view (``seg`` = node + 1, classes from ``scene.json``, the table left out) is classified from its
ground-truth mask, optionally eroded (``mask_change`` < 0) or dilated (> 0) by that many pixels
(a disk), as a segmenter's borders would be.  Reported: ``accuracy`` (over objects), ``per_class``
accuracy, ``confusion`` (``{true: {said: count}}``), ``objects``, ``frames``, ``ms_per_frame`` (the
mean wall time of one frame's ``classify``).

    PYTHONPATH=python python -m sgbot.observe.classify.measure --data /work/data/sgbot --split test \\
        --mask-change -2 0 2 [--weights FILE] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Iterable, Sequence
from typing import Any

import cv2
import numpy as np

from sgbot.base.checks import as_int
from sgbot.data.loaders import load_records
from sgbot.observe.classify.data import frame_instances

__all__ = ["changed_mask", "evaluate_classifier"]


def changed_mask(mask: np.ndarray, pixels: int) -> np.ndarray:
    """``mask`` dilated (``pixels`` > 0) or eroded (< 0) by a disk of that radius; an erosion that
    would leave nothing keeps the mask as it is."""
    if pixels == 0:
        return mask
    r = abs(int(pixels))
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    op = cv2.dilate if pixels > 0 else cv2.erode
    out = op(np.ascontiguousarray(mask, dtype=np.uint8), disk).astype(bool)
    return out if out.any() else mask


def evaluate_classifier(
    classifier: Any,
    records: Iterable[Any],
    *,
    mask_change: int = 0,
    min_pixels: int = 30,
) -> dict[str, Any]:
    """The measures of the module docstring over every view of both states of ``records``."""
    as_int(min_pixels, "min_pixels", minimum=1)
    head = tuple(classifier.classes)
    confusion: dict[str, dict[str, int]] = {}
    times: list[float] = []
    right = total = frames = 0
    for rec in records:
        classes = dict(rec.classes)
        for state in (rec.initial, rec.goal):
            for view in state.views:
                found = frame_instances(view.seg, classes, head, min_pixels)
                frames += 1
                if not found:
                    continue
                masks = [changed_mask(m, mask_change) for _, m in found]
                t = time.perf_counter()
                said = classifier.classify(view.frame(), masks)
                times.append(time.perf_counter() - t)
                for (label, _), (cls, _) in zip(found, said):
                    truth = head[label]
                    confusion.setdefault(truth, {}).setdefault(cls, 0)
                    confusion[truth][cls] += 1
                    right += int(cls == truth)
                    total += 1
    per_class = {c: confusion[c].get(c, 0) / sum(confusion[c].values()) for c in head if c in confusion}
    return {
        "accuracy": right / total if total else 0.0,
        "per_class": per_class,
        "confusion": confusion,
        "objects": total,
        "frames": frames,
        "mask_change": int(mask_change),
        "ms_per_frame": 1000.0 * float(np.mean(times)) if times else 0.0,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sgbot.observe.classify.measure --data DIR [--split test] [--mask-change N ...]``."""
    from sgbot.observe.classify.classifier import InstanceClassifier  # deferred: loads torch

    p = argparse.ArgumentParser(
        prog="python -m sgbot.observe.classify.measure", description=__doc__.splitlines()[0]
    )
    p.add_argument("--data", required=True)
    p.add_argument("--split", default="test")
    p.add_argument("--weights", default=None)
    p.add_argument("--mask-change", type=int, nargs="+", default=[0], help="pixels: < 0 erodes, > 0 dilates")
    p.add_argument("--max-scenes", type=int, default=None)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    records, _ = load_records(args.data, args.split)
    if args.max_scenes is not None:
        records = records[: args.max_scenes]
    classifier = InstanceClassifier(args.weights, num_threads=args.threads)
    results = {str(n): evaluate_classifier(classifier, records, mask_change=n) for n in args.mask_change}
    summary = {n: {"accuracy": round(r["accuracy"], 4), "objects": r["objects"]} for n, r in results.items()}
    print(json.dumps({"data": str(args.data), "split": args.split, "results": results}, indent=1))
    print(json.dumps(summary))
    if args.json:
        from sgbot.base.files import atomic_write_text

        atomic_write_text(
            args.json,
            json.dumps({"data": str(args.data), "split": args.split, "results": results}, indent=2) + "\n",
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
