"""``sgbot baseline-train structformer``: train the StructFormer-style baseline on a dataset.

    sgbot baseline-train structformer --data DIR [--out FILE] [--epochs N] [--threads 1]

The training split's initial views are observed once (ground-truth masks, as the pipeline sees
them) and cached beside the checkpoint (``FILE.samples.npz``; a rerun on the same data reuses
it); then the model trains and the checkpoint (weights, config, history) is written to ``FILE``
(default ``sgbot-models/structformer.pt``, where ``StructFormerBaseline()`` looks).
``--size tiny`` trains a tiny model for a few epochs (a smoke test of the command).

Exit codes: 0 success, 2 bad input (no dataset, bad numbers).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

__all__ = ["register", "register_train", "build_parser", "main"]


def _add_arguments(p: argparse.ArgumentParser) -> None:
    from sgbot.baselines.structformer import DEFAULT_CHECKPOINT

    p.add_argument(
        "--data", required=True, help="dataset folder (sgbot dataset generate ...); its train split is used"
    )
    p.add_argument(
        "--out", default=DEFAULT_CHECKPOINT, help=f"checkpoint file (default {DEFAULT_CHECKPOINT})"
    )
    p.add_argument("--epochs", type=int, help="epochs (default 60; tiny: 3)")
    p.add_argument("--batch-size", type=int, help="scenes per step (default 32)")
    p.add_argument("--lr", type=float, help="Adam learning rate (default 1e-3)")
    p.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads (default 1: this small model is fastest on one; more are slower on a busy machine)",
    )
    p.add_argument("--cache", help="observed-sample cache (default OUT.samples.npz)")
    p.add_argument(
        "--all-goals",
        action="store_true",
        help="train on every scene, not only those whose goal graph is the commonsense one",
    )
    p.add_argument("--max-scenes", type=int, help="use only the first N training scenes")
    p.add_argument("--size", choices=("default", "tiny"), default="default", help="model sizes")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from sgbot.baselines.structformer import (
        StructFormerConfig,
        StructFormerTrainConfig,
        train_structformer_on_dataset,
    )

    if args.threads < 1:
        print(f"error: --threads: expected an int >= 1, got {args.threads}", file=sys.stderr)
        return 2
    try:
        if args.size == "tiny":
            cfg = StructFormerConfig(
                d_model=16, heads=2, layers=1, feedforward=32, point_widths=(16, 32), points=64
            )
            tc = StructFormerTrainConfig(epochs=3)
        else:
            cfg, tc = StructFormerConfig(), StructFormerTrainConfig()
        kw: dict[str, Any] = {"seed": args.seed}
        if args.epochs is not None:
            kw["epochs"] = args.epochs
        if args.batch_size is not None:
            kw["batch_size"] = args.batch_size
        if args.lr is not None:
            kw["lr"] = args.lr
        if args.all_goals:
            kw["goal_sources"] = ()
        tc = replace(tc, **kw)
        summary = train_structformer_on_dataset(
            args.data,
            args.out,
            config=cfg,
            train=tc,
            cache=args.cache,
            max_scenes=args.max_scenes,
            progress=not args.no_progress,
            log=print,
            num_threads=args.threads,
        )
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    info = summary["info"]
    fin = summary["final"]
    val = (
        f", validation ({len(info['val_scenes'])} scenes): position error {fin['val_pos_err_cm']:.2f} cm, "
        f"axis error {fin['val_axis_err_deg']:.1f} deg, heading error {fin['val_yaw_err_deg']:.1f} deg"
        if "val_pos_err_cm" in fin
        else ""
    )
    print(
        f"structformer: {info['steps']} steps in {info['seconds']} s ({info['seconds_per_step'] * 1e3:.0f} ms/step), "
        f"observing {summary['observe_seconds']} s{' (cached)' if summary['cache_hit'] else ''}{val} "
        f"-> {summary['checkpoint']}"
    )
    return 0


def register_train(train_subparsers: Any) -> argparse.ArgumentParser:
    """Add ``structformer`` to the sub-parsers of ``sgbot train`` (``sgbot train structformer``)."""
    h = "the StructFormer-style baseline (a transformer regressing goal poses from observed clouds)"
    p = train_subparsers.add_parser(
        "structformer", help=h, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    _add_arguments(p)
    return p


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``baseline-train`` (with ``structformer``) to an ``argparse`` sub-parser set."""
    bt = subparsers.add_parser(
        "baseline-train",
        help="train the learned baselines of the evaluation (structformer)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = bt.add_subparsers(dest="baseline", metavar="BASELINE")
    sub.required = True
    register_train(sub)
    return bt


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sgbot")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``sgbot baseline-train ...`` on its own (``argv`` starting with ``baseline-train``)."""
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
