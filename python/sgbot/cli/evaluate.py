"""``sgbot evaluate ...`` and ``sgbot report ...``: run methods on a dataset split, then tables and plots.

:func:`register` adds both commands to the main CLI (``sgbot evaluate``, ``sgbot report``);
``python -m sgbot.evaluation evaluate|report ...`` runs them on their own.

    sgbot evaluate --data DIR --split test --method oracle-goal --method graph-placement --out RESULTS/
    sgbot ambiguity --data DIR --split test --out RESULTS/ambiguity.json
    sgbot report RESULTS/ [--ambiguity RESULTS/ambiguity.json]

Exit codes: 0 success (``evaluate``: also when some scenes were recorded with ``status: "error"``;
the summary counts them); 2 bad input (an unknown method, a folder that is not a dataset, a split
with no scenes, missing weights or checkpoint, no results, a file that breaks the schema).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

__all__ = ["register", "build_parser", "main"]


def _report(args: argparse.Namespace) -> int:
    from sgbot.evaluation.report import write_report

    try:
        res = write_report(
            args.results_dir, args.out, by=args.by, plots=not args.no_plots, ambiguity=args.ambiguity
        )
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if res.markdown is None:
        sys.stdout.write(res.text)
    else:
        n = sum(s.scenes for s in res.summaries)
        print(
            f"wrote {res.markdown} ({len(res.summaries)} method(s), {n} scene record(s))"
            + "".join(f"\nwrote {p}" for p in res.plots)
        )
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from sgbot.evaluation.evaluate import MethodUnavailable, run_evaluation

    split = None if args.split == "all" else args.split
    use_ray = args.ray is not None
    address = args.ray or None  # "--ray" alone: start or join a local Ray
    methods = [m for ms in args.method for m in ms.split(",") if m] if args.method else []
    try:
        run = run_evaluation(
            args.data,
            methods,
            args.out,
            split=split,
            scenes=args.scenes,
            seed=args.seed,
            workers=args.workers,
            use_ray=use_ray,
            ray_address=address,
            executor=args.executor,
            weights=args.weights,
            structformer=args.structformer,
            first_observation=args.first_observation,
            lift=args.lift,
            max_moves=args.max_moves,
            images=args.images,
            resume=not args.restart,
            retry_errors=args.retry_errors,
            progress=not args.no_progress,
            log=print,
        )
    except (MethodUnavailable, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(
        f"results: {run.out} ({len(run.scene_ids)} scene(s) of {args.split} x {len(run.benchmarks)} method(s)); "
        f"table and plots: sgbot report {run.out}"
    )
    return 0


def _add_evaluate(subparsers: Any) -> None:
    from sgbot.evaluation.evaluate import EXECUTORS, FIRST_OBSERVATIONS, METHODS

    p = subparsers.add_parser(
        "evaluate",
        help="run methods on a dataset split: one JSON result per (method, scene), resumable",
        description="Rebuild each scene's initial table in the simulator, run the method (goal scene + the same "
        "execution loop and executor for every method), and measure the result against the scene's true "
        "goal. Writes OUT/<method>/<scene_id>.json; scenes with a record are skipped (resume). "
        f"Methods: {', '.join(METHODS)}.",
    )
    p.add_argument("--data", required=True, metavar="DIR", help="dataset folder (sgbot dataset generate)")
    p.add_argument(
        "--split", choices=("test", "train", "all"), default="test", help="scenes to run (default test)"
    )
    p.add_argument(
        "--method",
        action="append",
        metavar="M",
        required=True,
        help=f"a method ({', '.join(METHODS)}); repeat or separate with commas for several",
    )
    p.add_argument("--out", required=True, metavar="RESULTS", help="results folder")
    p.add_argument(
        "--scenes", type=int, metavar="N", help="only the first N scenes of the split (index order)"
    )
    p.add_argument("--workers", type=int, default=1, metavar="W", help="local worker processes (default 1)")
    p.add_argument(
        "--ray",
        nargs="?",
        const="",
        default=None,
        metavar="ADDRESS",
        help="one Ray task per scene; ADDRESS of a cluster (e.g. auto), none: start or join a local Ray. "
        "Every worker must see --data at the same path",
    )
    p.add_argument(
        "--seed", type=int, default=0, help="the run's seed (each scene's comes from it; default 0)"
    )
    p.add_argument(
        "--executor", choices=EXECUTORS, default="oracle", help="how moves are carried out (default oracle)"
    )
    p.add_argument(
        "--weights",
        metavar="DIR",
        help="imagination weights folder for sgbot / sgbot-dummy (default: the package's shipped weights)",
    )
    p.add_argument(
        "--structformer",
        metavar="FILE",
        help="StructFormer checkpoint (default: the baseline's default, sgbot-models/structformer.pt)",
    )
    p.add_argument(
        "--first-observation",
        choices=FIRST_OBSERVATIONS,
        default="stored",
        help="first observation from the dataset's stored frames (default) or a fresh render",
    )
    p.add_argument(
        "--lift", type=float, metavar="M", help="oracle executor drop height, metres (default 0.05)"
    )
    p.add_argument("--max-moves", type=int, default=40, help="bound on the moves per scene (default 40)")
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
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_evaluate)


def _ambiguity(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from sgbot.evaluation.ambiguity import layout_ambiguity
    from sgbot.graph.io import atomic_write_text
    from sgbot.imagine.train.data import load_records, manifest_table

    try:
        split = None if args.split == "all" else args.split
        records, manifest = load_records(args.data, split)
        if args.scenes is not None:
            records = records[: args.scenes]
        out = Path(args.out)
        if not out.parent.is_dir():
            raise ValueError(f"out: folder {str(out.parent)!r} does not exist")
        res = layout_ambiguity(
            records,
            table=manifest_table(manifest),
            draws=args.draws,
            seed=args.seed,
            progress=not args.no_progress,
        )
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    res["data"], res["split"] = str(args.data), args.split
    atomic_write_text(out, json.dumps(res, indent=1) + "\n")
    print(f"wrote {out}; add it to the results table with `sgbot report RESULTS --ambiguity {out}`")
    return 0


def _add_ambiguity(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "ambiguity",
        help="how far apart the goal layouts a goal graph admits are: the floor under t_e / t_f",
        description="Re-run the dataset generator's layout solver for every scene's goal graph with the true sizes "
        "and anchor and other seeds, and compare the draws (and their mean) with the true goal: how much "
        "of a method's position error no method that does not know the generator's draw can avoid.",
    )
    p.add_argument("--data", required=True, metavar="DIR", help="dataset folder (sgbot dataset generate)")
    p.add_argument("--split", choices=("test", "train", "all"), default="test", help="scenes (default test)")
    p.add_argument("--scenes", type=int, metavar="N", help="only the first N scenes of the split")
    p.add_argument("--draws", type=int, default=8, help="solver draws per scene (default 8)")
    p.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    p.add_argument("--out", required=True, metavar="FILE", help="JSON file to write")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_ambiguity)


def register(subparsers: Any) -> None:
    """Add the ``evaluate``, ``ambiguity`` and ``report`` commands to an argparse sub-parsers object."""
    _add_evaluate(subparsers)
    _add_ambiguity(subparsers)
    p = subparsers.add_parser(
        "report",
        help="Markdown results table (like the paper's Table I) and plots from per-scene JSON",
        description="Read every per-scene result file under RESULTS_DIR (recursively) and write a Markdown "
        "table like the paper's Table I, a per-class table, and plots (error distributions, "
        "success against the IoU threshold) beside it.",
    )
    p.add_argument("results_dir", metavar="RESULTS_DIR", help="folder of per-scene result JSON files")
    p.add_argument(
        "--out",
        default=None,
        metavar="FILE",
        help="Markdown file to write (default RESULTS_DIR/report.md; '-' prints it, no plots)",
    )
    p.add_argument(
        "--by",
        choices=("scene", "object"),
        default="scene",
        help="aggregation: mean over each scene's objects then over scenes (default), or all objects pooled",
    )
    p.add_argument("--no-plots", action="store_true", help="write no PNG plots")
    p.add_argument(
        "--ambiguity",
        metavar="FILE",
        default=None,
        help="a `sgbot ambiguity` JSON file: its table goes under the results (the floor under t_e / t_f)",
    )
    p.set_defaults(func=_report)


def build_parser(prog: str = "python -m sgbot.evaluation") -> argparse.ArgumentParser:
    """A stand-alone parser with the evaluation commands."""
    parser = argparse.ArgumentParser(prog=prog, description="sgbot evaluation tools")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run an evaluation command, e.g. ``main(["report", "RESULTS/"])``."""
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    return int(args.func(args))
