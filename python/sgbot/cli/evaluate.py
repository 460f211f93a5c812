"""``sgbot evaluate``: run methods on a dataset split, one JSON result per (method, scene), resumable.

    sgbot evaluate --data DIR --split test --method oracle-goal --method graph-placement --out RESULTS/
    sgbot evaluate --data DIR --split test --method rules-placement,oracle-goal --out RESULTS/  # the references

Rebuild each scene's initial table in the simulator, run the method (goal scene + the same
execution loop and executor for every method), and measure the result against the scene's true
goal. Writes RESULTS/<method>/<scene_id>.json; scenes with a record are skipped (resume).
``sgbot report RESULTS/`` makes the table and plots.

Exit codes: 0 success (also when some scenes were recorded with ``status: "error"``; the summary
counts them); 2 bad input (an unknown method, a folder that is not a dataset, a split with no
scenes, missing weights or checkpoint).
"""

from __future__ import annotations

import argparse

from sgbot.baselines import DEFAULT_CHECKPOINT
from sgbot.cli.common import (
    add_data,
    add_executor,
    add_lift,
    add_max_moves,
    add_out,
    add_progress,
    add_ray,
    add_seed,
    add_segmenter,
    add_split,
    add_weights,
    add_workers,
    default_of,
    progress,
    ray_of,
    split_of,
)
from sgbot.evaluation import METHODS, EvaluationSettings
from sgbot.evaluation.methods import FIRST_OBSERVATIONS, REFERENCES, images_folder
from sgbot.execute import EXECUTORS, OracleExecutor

__all__ = ["register"]


def _run(args: argparse.Namespace) -> int:
    from sgbot.evaluation import run_evaluation  # deferred: loads the compiled core

    use_ray, address = ray_of(args)
    methods = [m for ms in args.method for m in ms.split(",") if m] if args.method else []
    settings = EvaluationSettings(
        executor=args.executor,
        weights=args.weights,
        structformer=args.structformer,
        first_observation=args.first_observation,
        segmenter=args.segmenter,
        lift=args.lift,
        max_moves=args.max_moves,
        images=images_folder(args.out) if args.images else None,
        split=split_of(args),
        scenes=args.scenes,
        seed=args.seed,
        workers=args.workers,
        use_ray=use_ray,
        ray_address=address,
        resume=not args.restart,
        retry_errors=args.retry_errors,
        progress=progress(args),
    )
    run = run_evaluation(args.data, methods, args.out, settings, log=None if args.quiet else print)
    print(
        f"results: {run.out} ({len(run.scene_ids)} scene(s) of {args.split} x {len(run.benchmarks)} method(s)); "
        f"table and plots: sgbot report {run.out}"
    )
    return 0


def register(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``sgbot evaluate``."""
    settings = EvaluationSettings
    add_data(p, "dataset folder (sgbot dataset generate)")
    add_split(p, default_of(settings, "split"), "scenes to run")
    p.add_argument(
        "--method",
        action="append",
        metavar="M",
        required=True,
        help=f"a method ({', '.join(METHODS)}; {' and '.join(REFERENCES)} are references: the ceilings "
        "of imagination and of execution); repeat or separate with commas for several",
    )
    add_out(p, "results folder", required=True, metavar="RESULTS")
    p.add_argument(
        "--scenes", type=int, metavar="N", help="only the first N scenes of the split (index order)"
    )
    add_workers(p, default_of(settings, "workers"))
    add_ray(
        p,
        "one Ray task per scene; ADDRESS of a cluster (e.g. auto), none: start or join a local Ray. "
        "Every worker must see --data at the same path",
    )
    add_seed(p, default_of(settings, "seed"), "the run's seed (each scene's comes from it)")
    add_executor(p, EXECUTORS, default_of(settings, "executor"), "how moves are carried out")
    add_segmenter(
        p, "how objects are found in the frames (learned, geometric: without the simulator's masks)"
    )
    add_weights(p, "imagination weights folder for sgbot / sgbot-dummy")
    p.add_argument(
        "--structformer",
        metavar="FILE",
        help=f"StructFormer checkpoint (default: the baseline's default, {DEFAULT_CHECKPOINT})",
    )
    p.add_argument(
        "--first-observation",
        choices=FIRST_OBSERVATIONS,
        default=default_of(settings, "first_observation"),
        help="first observation from the dataset's stored frames (default) or a fresh render",
    )
    add_lift(
        p,
        default_of(settings, "lift"),
        default_of(OracleExecutor, "lift"),
        "oracle executor drop height, metres",
    )
    add_max_moves(p, default_of(settings, "max_moves"), "bound on the moves per scene")
    p.add_argument(
        "--images",
        action="store_true",
        help="also write fixed-view renders for FID: RESULTS/images/<method>/ (final tables) and "
        "RESULTS/images/goal/ (true goals)",
    )
    p.add_argument(
        "--restart", action="store_true", help="evaluate every scene again (ignore existing records)"
    )
    p.add_argument("--retry-errors", action="store_true", help="evaluate again the scenes recorded as errors")
    add_progress(p)
    p.set_defaults(func=_run)
