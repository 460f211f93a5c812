"""Observe a table from saved RGB-D frames: objects, classes, boxes, an overlay and the goal graph.

    sgbot observe --rgb rgb.png --depth depth.png --intrinsics K.json --out obs/
    sgbot observe --rgb a.png --rgb b.png --depth a.npy --depth b.npy --intrinsics K.json \
        --extrinsics Ta.json --extrinsics Tb.json --segmenter geometric --out obs/

One ``--rgb``/``--depth`` pair per view (same order); ``--intrinsics`` once (all views) or once per
view; ``--extrinsics`` (``{"T_world_camera": 4x4}``) once per view, or never: then a single view's
table frame is found from its depth (the dominant plane: z up, origin at the visible table top's
centre, x to the viewer's right). Depth PNGs and integer ``.npy`` are scaled by ``--depth-scale``
(default 0.001: millimetres); float ``.npy`` and ``.exr`` are metres. Writes ``observation.json``,
``observation.npz`` (points per node), ``overlay.png`` and ``goal_graph.png`` (+ ``.json``, the
commonsense goal graph of what was seen) to ``--out``. Exit codes: 0 objects found, 1 none found,
2 bad input.
"""

from __future__ import annotations

import argparse

from sgbot.base import vocab
from sgbot.cli.common import add_frame_files, add_out, add_threads

__all__ = ["register"]

#: the segmenters that work from files (ground truth needs the simulator's masks)
FILE_SEGMENTERS = tuple(s for s in vocab.SEGMENTERS if s != "ground-truth")


def register(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``sgbot observe``."""
    add_frame_files(p, required=True)
    p.add_argument(
        "--segmenter",
        choices=FILE_SEGMENTERS,
        default="geometric",
        help="how objects are found (default: geometric: the C++/PCL clusters, classes from the crop classifier)",
    )
    p.add_argument(
        "--weights",
        default=None,
        metavar="FILE",
        help="learned segmenter weights (default: the shipped ones)",
    )
    add_threads(p, 1, "threads of the segmenter")
    add_out(
        p,
        "folder for observation.json, observation.npz, overlay.png, goal_graph.png",
        required=True,
        metavar="DIR",
    )
    p.set_defaults(func=_run)


def _per_view(values: list[str] | None, views: int, flag: str) -> list[str | None]:
    if not values:
        return [None] * views
    if len(values) == 1:
        return values * views
    if len(values) != views:
        raise ValueError(f"{flag}: give it once or once per view ({views} views), got {len(values)}")
    return values


def _run(args: argparse.Namespace) -> int:
    from sgbot.observe.export import write_observation  # deferred: loads the compiled core
    from sgbot.observe.files import load_frame  # deferred: loads OpenCV
    from sgbot.observe.observation import observe  # deferred: loads the compiled core
    from sgbot.observe.registry import make_segmenter  # deferred: loads the compiled core
    from sgbot.observe.table_frame import table_of_frames  # deferred: loads the compiled core

    views = len(args.rgb)
    if len(args.depth) != views:
        raise ValueError(f"--depth: one per --rgb ({views}), got {len(args.depth)}")
    if args.extrinsics and len(args.extrinsics) != views:
        raise ValueError(f"--extrinsics: one per view ({views}) or none, got {len(args.extrinsics)}")
    Ks = _per_view(args.intrinsics, views, "--intrinsics")
    Ts = _per_view(args.extrinsics, views, "--extrinsics")
    frames = [
        load_frame(rgb, depth, K, T, depth_scale=args.depth_scale)
        for rgb, depth, K, T in zip(args.rgb, args.depth, Ks, Ts)
    ]
    frames, table, info = table_of_frames(frames)
    segmenter = make_segmenter(args.segmenter, weights=args.weights, num_threads=args.threads)
    observation = observe(frames, segmenter, table=table, num_threads=args.threads)
    files = write_observation(observation, args.out, extra={"table": info, "segmenter": args.segmenter})
    where = "the table frame found in the depth" if info["frame"] == "table" else "the given world frame"
    print(f"table {table.length:.2f} x {table.width:.2f} m at z {table.height:.3f} ({where})")
    for node, o in sorted(observation.objects.items()):
        l, w, h = o.box[:3]
        print(
            f"  {node:>2} {o.cls:<10} {o.confidence:4.2f}  {100 * l:5.1f} x {100 * w:5.1f} x {100 * h:5.1f} cm  {len(o.points)} points"
        )
    if not observation.objects:
        print("no objects found on the table")
    print(f"wrote {', '.join(str(p) for p in files.values())}")
    return 0 if observation.objects else 1
