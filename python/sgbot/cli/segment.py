"""Instance segmentation: measure a segmenter on a dataset split.

    sgbot segment evaluate --data DIR --split test --segmenter learned --json seg.json

Every view of both states of every scene of the split goes through the segmenter; its masks are
matched to the true ones (the seg images) by the Hungarian assignment on their F-measure, the UOIS
protocol: overlap precision, recall and F-measure, mean mask IoU, class accuracy of the matched
pairs, the share of objects found (IoU >= 0.5) per class and for the cutlery, and the segmenter's
time per frame.  The definitions: ``sgbot.evaluation.segmentation``.

Exit codes: 0 success, 2 bad input (not a dataset, an empty split, an unknown segmenter, bad numbers).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from sgbot.base.files import atomic_write_text
from sgbot.cli.common import (
    add_data,
    add_progress,
    add_segmenter,
    add_split,
    add_threads,
    default_of,
    progress,
    split_of,
)
from sgbot.evaluation.segmentation import evaluate_segmenter

__all__ = ["register", "format_table"]


def _value(v: Any, scale: float = 1.0, digits: int = 3) -> str:
    return "-" if v is None else f"{v * scale:.{digits}f}"


def format_table(res: dict[str, Any]) -> str:
    """The plain-text table of :func:`~sgbot.evaluation.segmentation.evaluate_segmenter`'s result."""
    counts = res["counts"]
    lines = [
        f"segmenter {res['segmenter']} on {res['data']} ({res['split']}: {res['scenes']} scenes, "
        f"{counts['frames']} frames, {counts['objects']} objects, {counts['predictions']} predictions)",
        f"  overlap precision   {_value(res['precision'])}",
        f"  overlap recall      {_value(res['recall'])}",
        f"  overlap F           {_value(res['overlap_f'])}",
        f"  mask IoU            {_value(res['mask_iou'])}",
        f"  class accuracy      {_value(res['class_accuracy'])}  ({counts['class_correct']} of "
        f"{counts['matched']} matched)",
        f"  found (IoU >= 0.5)  {_value(res['found'])}  (cutlery {_value(res['found_cutlery'])})",
        f"  ms per frame        {_value(res['ms_per_frame'], digits=1)}  "
        f"(median {_value(res['ms_per_frame_median'], digits=1)})",
        "  found per class:",
    ]
    per_class = counts["objects_per_class"]
    lines += [f"    {cls:<11} {_value(v)}  of {per_class[cls]}" for cls, v in res["found_per_class"].items()]
    return "\n".join(lines)


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Run the measurement, print the table, write the JSON."""
    out = Path(args.json) if args.json else None
    if out is not None and not out.parent.is_dir():
        raise ValueError(f"json: folder {str(out.parent)!r} does not exist")
    res = evaluate_segmenter(
        args.data,
        args.segmenter,
        split=split_of(args),
        states=tuple(args.states),
        limit=args.limit,
        weights=args.weights,
        num_threads=args.threads,
        min_pixels=args.min_pixels,
        progress=progress(args),
    )
    print(format_table(res), flush=True)
    if out is not None:
        atomic_write_text(out, json.dumps(res, indent=1) + "\n", make_parents=False)
        if not args.quiet:
            print(f"wrote {out}", file=sys.stderr)
    return 0


def register(parser: argparse.ArgumentParser) -> None:
    """Add the sub-commands of ``sgbot segment``."""
    sub = parser.add_subparsers(dest="segment_command", metavar="COMMAND", required=True)
    p = sub.add_parser(
        "evaluate",
        help="measure a segmenter on a dataset split (UOIS overlap P/R/F, IoU, classes, time)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_data(p, "dataset folder (sgbot dataset generate)")
    add_split(p, "test", "scenes")
    add_segmenter(p, "the segmenter to measure")
    p.add_argument("--json", default=None, metavar="FILE", help="write the measures (and every frame's) here")
    p.add_argument("--limit", type=int, default=None, metavar="N", help="the first N scenes of the split")
    states = default_of(evaluate_segmenter, "states")
    p.add_argument(
        "--states",
        nargs="+",
        choices=("initial", "goal"),
        default=list(states),
        help=f"which states' views (default {' '.join(states)})",
    )
    pixels = default_of(evaluate_segmenter, "min_pixels")
    p.add_argument(
        "--min-pixels",
        type=int,
        default=pixels,
        metavar="N",
        help=f"objects with fewer visible pixels in a view are ignored there (default {pixels})",
    )
    add_threads(p, default_of(evaluate_segmenter, "num_threads"), "threads of the segmenter")
    p.add_argument(
        "--weights",
        default=None,
        metavar="FILE",
        help="the learned segmenter's weights (learned, geometric; default: the shipped ones)",
    )
    add_progress(p)
    p.set_defaults(func=cmd_evaluate)
