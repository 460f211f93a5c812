"""The table a command works on, as ``sgbot gui`` and ``sgbot plan`` take it: a dataset scene
(``--data DIR --scene ID``, or ``--scene DIR/scenes/ID``) or RGB-D files (``--rgb``, ``--depth``,
``--intrinsics``, optional ``--extrinsics`` and ``--depth-scale``), observed with ``--segmenter``."""

from __future__ import annotations

import argparse
from typing import Any

from sgbot.base import vocab
from sgbot.cli.common import add_data, add_frame_files

__all__ = ["add_table_source", "table_of"]


def add_table_source(p: argparse.ArgumentParser) -> None:
    """``--scene``/``--data`` or the frame files, and ``--segmenter`` (default by source)."""
    p.add_argument("--scene", default=None, help="scene id (with --data) or a scene folder")
    add_data(p, required=False)
    add_frame_files(p, required=False)
    p.add_argument(
        "--segmenter",
        choices=vocab.SEGMENTERS,
        default=None,
        help="how objects are found (default: ground-truth for a dataset scene, geometric for files)",
    )


def table_of(args: argparse.Namespace) -> Any:
    """The observed :class:`~sgbot.gui.scene.TableScene` the arguments name (``args.seed`` seeds the
    simulator's sensor noise, ``args.threads`` the segmenter).

    Raises:
        ValueError: naming the flag: both sources or neither, ``--depth-scale`` without files, the
            simulator's masks for files.
    """
    from sgbot.gui.scene import dataset_scene, file_scene  # deferred: loads the compiled core

    files = [args.rgb, args.depth, args.intrinsics]
    if args.scene is not None:
        if any(files) or args.extrinsics:
            raise ValueError("--scene: give a dataset scene or --rgb/--depth/--intrinsics files, not both")
        if args.depth_scale is not None:
            raise ValueError("--depth-scale: only for --depth files")
        return dataset_scene(
            args.data, args.scene, segmenter=args.segmenter or "ground-truth", seed=args.seed
        )
    if not all(files):
        raise ValueError("--scene (with --data) or --rgb, --depth and --intrinsics: which table")
    if args.segmenter == "ground-truth":
        raise ValueError(
            "--segmenter: ground-truth needs the simulator's masks (a dataset scene); use learned or geometric"
        )
    return file_scene(
        args.rgb,
        args.depth,
        args.intrinsics,
        args.extrinsics,
        depth_scale=args.depth_scale,
        segmenter=args.segmenter or "geometric",
        threads=args.threads,
    )
