"""``sgbot baseline-train structformer``: train the StructFormer-style baseline on a dataset.

    sgbot baseline-train structformer --data DIR [--out FILE] [--epochs N] [--threads 1]

The training split's initial views are observed once (ground-truth masks, as the pipeline sees
them) and cached beside the checkpoint (``FILE.samples.npz``; a rerun on the same data reuses
it); then the model trains and the checkpoint (weights, config, history) is written to ``FILE``
(default ``sgbot-models/structformer.pt``, where ``StructFormerBaseline()`` looks).
``--size tiny`` trains a tiny model for a few epochs (a smoke test of the command).

Exit codes: 0 success, 2 bad input (no dataset, bad numbers).
"""

# The training (torch) loads inside the handler, so that `sgbot baseline-train --help` loads no torch; the
# help's defaults come from sgbot.baselines.structformer.config.

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any

from sgbot.baselines.structformer.config import (
    DEFAULT_CHECKPOINT,
    TRAIN_THREADS,
    StructFormerConfig,
    StructFormerTrainConfig,
)
from sgbot.cli.common import (
    add_data,
    add_out,
    add_progress,
    add_seed,
    add_size,
    add_threads,
    default_of,
    progress,
)

__all__ = ["register"]

#: ``--size tiny``: a tiny model and few epochs (smoke tests).
TINY_MODEL = dict(d_model=16, heads=2, layers=1, feedforward=32, point_widths=(16, 32), points=64)
TINY_EPOCHS = 3


def _run(args: argparse.Namespace) -> int:
    if args.threads < 1:  # before any work (the training sets the threads itself)
        raise ValueError(f"--threads: expected an int >= 1, got {args.threads}")
    from sgbot.baselines.structformer.recipe import train_structformer_on_dataset  # deferred: loads torch

    if args.size == "tiny":
        cfg = StructFormerConfig(**TINY_MODEL)
        tc = StructFormerTrainConfig(epochs=TINY_EPOCHS)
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
        progress=progress(args),
        log=None if args.quiet else print,
        num_threads=args.threads,
    )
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


def _add_structformer(p: argparse.ArgumentParser) -> None:
    add_data(p, "dataset folder (sgbot dataset generate ...); its train split is used")
    add_out(p, "checkpoint file", default=DEFAULT_CHECKPOINT, metavar="FILE")
    train = StructFormerTrainConfig
    p.add_argument(
        "--epochs", type=int, help=f"epochs (default {default_of(train, 'epochs')}; tiny: {TINY_EPOCHS})"
    )
    p.add_argument(
        "--batch-size", type=int, help=f"scenes per step (default {default_of(train, 'batch_size')})"
    )
    p.add_argument("--lr", type=float, help=f"Adam learning rate (default {default_of(train, 'lr'):g})")
    add_seed(p, default_of(train, "seed"), "training seed")
    add_threads(
        p,
        TRAIN_THREADS,
        "torch threads (this small model is fastest on one; more are slower on a busy machine)",
    )
    p.add_argument("--cache", help="observed-sample cache (default OUT.samples.npz)")
    p.add_argument(
        "--all-goals",
        action="store_true",
        help="train on every scene, not only those whose goal graph is the commonsense one",
    )
    p.add_argument("--max-scenes", type=int, help="use only the first N training scenes")
    add_size(p)
    add_progress(p)
    p.set_defaults(func=_run)


def register(parser: argparse.ArgumentParser) -> None:
    """Add the baselines of ``sgbot baseline-train`` (``structformer``)."""
    sub = parser.add_subparsers(dest="baseline", metavar="BASELINE", required=True)
    h = "the StructFormer-style baseline (a transformer regressing goal poses from observed clouds)"
    p = sub.add_parser(
        "structformer", help=h, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    _add_structformer(p)
