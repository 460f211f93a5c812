"""``sgbot train segmenter`` and ``sgbot train classifier``: the learned models of the observation stage.

    sgbot train segmenter  --data DIR [--out FILE] [--install]   the learned instance segmenter
    sgbot train classifier --data DIR [--out FILE] [--install]   the instance classifier (crops -> class)

Both train on the dataset's train split (every view of both states). ``--install`` copies the weights
into the package (``sgbot/weights``) and sets the model's entry in ``sgbot/weights/recipe.json``,
keeping the others. The classifier is what names the geometric segmenter's clusters (and the learned
segmenter's instances); ``--measure`` adds its accuracy on the test split's ground-truth masks to the
entry. Torch loads inside the handlers (``sgbot train --help`` loads none).
"""

from __future__ import annotations

import argparse
import shutil
from dataclasses import replace
from typing import Any

from sgbot.cli.common import add_data, add_out, add_quiet, add_seed, add_size, add_threads
from sgbot.data.loaders import load_records

__all__ = ["register"]

#: torch threads of ``sgbot train segmenter``.
SEGMENTER_THREADS = 2
#: cores of ``sgbot train classifier`` (one makes the batches, the rest run torch).
CLASSIFIER_THREADS = 2


def _train_segmenter(args: argparse.Namespace) -> int:
    # deferred: sgbot.observe loads the compiled core, and the training torch
    from sgbot.observe.learned.config import SegmenterRecipe, tiny_recipe  # deferred: the core
    from sgbot.observe.learned.train import train_segmenter  # deferred: loads torch
    from sgbot.observe.learned.weights import shipped_weights, write_recipe_entry  # deferred: loads torch

    recipe = tiny_recipe() if args.size == "tiny" else SegmenterRecipe()
    if args.epochs is not None:
        if args.epochs < 1:
            raise ValueError(f"--epochs: expected an int >= 1, got {args.epochs}")
        recipe = replace(recipe, train=replace(recipe.train, epochs=args.epochs))
    if args.seed is not None:
        recipe = replace(recipe, train=replace(recipe.train, seed=args.seed))
    records, manifest = load_records(args.data, "train", allow_incomplete=args.allow_incomplete)
    if args.refine_only:
        return _refine_only(args, records, recipe)
    summary = train_segmenter(
        records,
        args.out,
        recipe=recipe,
        manifest=manifest,
        threads=args.threads,
        restart=args.restart,
        log=None if args.quiet else print,
    )
    print(
        f"segmenter: {summary['steps_run']} steps, {summary['seconds']} s (+{summary['cache_seconds']} s "
        f"reading {summary['frames']} frames) -> {summary['path']} ({summary['bytes']} bytes)"
    )
    if args.install:
        dest = shipped_weights()
        shutil.copy2(summary["path"], dest)
        keys = ("recipe", "data_hash", "code_version", "frames", "steps", "seconds", "cache_seconds")
        entry = {k: summary[k] for k in (*keys, "final_loss", "final_terms", "bytes") if k in summary}
        if "refiner" in summary:
            entry["refiner"] = summary["refiner"]
        write_recipe_entry(dest.parent / "recipe.json", {**entry, "threads": args.threads})
        print(f"installed {dest} (and its entry in {dest.parent / 'recipe.json'})")
    return 0


def _refine_only(args: argparse.Namespace, records: Any, recipe: Any) -> int:
    """``--refine-only``: (re)train the second pass on the first pass of OUT, in place."""
    from sgbot.observe.learned.refine_train import add_refiner  # deferred: loads torch
    from sgbot.observe.learned.weights import shipped_weights, update_recipe_entry  # deferred: loads torch

    if recipe.refiner is None:
        raise ValueError("--refine-only: the recipe has no second pass")
    summary = add_refiner(
        records, args.out, recipe.refiner, threads=args.threads, log=None if args.quiet else print
    )
    print(
        f"refiner: {summary['steps']} steps, {summary['seconds']} s (+{summary['crop_seconds']} s of crops) -> {args.out}"
    )
    if args.install:
        dest = shipped_weights()
        shutil.copy2(args.out, dest)
        entry = {**summary, "recipe": recipe.refiner.to_dict(), "threads": args.threads}
        update_recipe_entry(dest.parent / "recipe.json", {"refiner": entry})
        print(f"installed {dest} (and the refiner in {dest.parent / 'recipe.json'})")
    return 0


def _add_segmenter(sub: Any, train_out: str) -> None:
    text = "the learned instance segmenter (semantic + centre + offset heads) on the train split's renders"
    p = sub.add_parser("segmenter", help=text, description=text + "; resumes from OUT's .ckpt beside it")
    add_data(p, "dataset folder (sgbot dataset generate ...)")
    add_out(
        p,
        "the weights file (its checkpoint: the same name with .ckpt)",
        default=f"{train_out}/segmenter.pt",
        metavar="FILE",
    )
    p.add_argument("--epochs", type=int, help="passes over the frames (default: the recipe's)")
    add_seed(p, None, "training seed (default: the recipe's)")
    add_threads(p, SEGMENTER_THREADS, "torch threads")
    p.add_argument("--restart", action="store_true", help="ignore an existing checkpoint")
    p.add_argument(
        "--install", action="store_true", help="copy the weights into the package (and recipe.json)"
    )
    p.add_argument(
        "--refine-only",
        action="store_true",
        help="train only the second pass (full-resolution masks) on the first pass already in OUT",
    )
    p.add_argument(
        "--allow-incomplete",
        action="store_true",
        help="use the finished scenes of a dataset whose generation is still running",
    )
    add_size(p, "network size: the shipped recipe, or a tiny one for smoke tests")
    add_quiet(p, "no progress lines")
    p.set_defaults(func=_train_segmenter, stage="segmenter")


def _train_classifier(args: argparse.Namespace) -> int:
    # deferred: the classifier's training loads torch and the compiled core
    from sgbot.observe.classify.config import tiny_recipe  # deferred: the core
    from sgbot.observe.classify.train import train_classifier  # deferred: loads torch
    from sgbot.observe.classify.weights import recipe_entry, shipped_weights, write_recipe_entry

    report = train_classifier(
        args.data,
        args.out,
        epochs=args.epochs,
        threads=args.threads,
        seed=args.seed,
        progress=None if args.quiet else print,
        recipe=tiny_recipe() if args.size == "tiny" else None,
        max_scenes=args.max_scenes,
    )
    print(
        f"classifier: {report['instances']} instances, {report['steps']} steps, {report['seconds']:.0f} s "
        f"(+{report['cache_seconds']:.0f} s cutting out) -> {report['path']} ({report['bytes']} bytes)"
    )
    measured = None
    if args.measure:
        from sgbot.observe.classify.classifier import InstanceClassifier  # deferred: loads torch
        from sgbot.observe.classify.measure import evaluate_classifier

        test, _ = load_records(args.data, "test")
        result = evaluate_classifier(InstanceClassifier(report["path"], num_threads=args.threads), test)
        measured = {"test_accuracy": round(result["accuracy"], 4), "test_objects": result["objects"]}
        print(
            f"test split, ground-truth masks: accuracy {result['accuracy']:.4f} over {result['objects']} objects"
        )
    if args.install:
        dest = shipped_weights()
        shutil.copy2(report["path"], dest)
        write_recipe_entry(
            dest.parent / "recipe.json", {**recipe_entry(report, measured), "threads": args.threads}
        )
        print(f"installed {dest} (and its entry in {dest.parent / 'recipe.json'})")
    return 0


def _add_classifier(sub: Any, train_out: str) -> None:
    text = "the instance classifier (a small CNN on each instance's crop and metric size) on the train split"
    p = sub.add_parser("classifier", help=text, description=text + "; the instances are cut out once, cached")
    add_data(p, "dataset folder (sgbot dataset generate ...)")
    add_out(p, "the weights file", default=f"{train_out}/classifier.pt", metavar="FILE")
    p.add_argument("--epochs", type=int, help="passes over the instances (default: the recipe's)")
    add_seed(p, None, "training seed (default: the recipe's)")
    add_threads(p, CLASSIFIER_THREADS, "cores: one makes the batches, the others run torch")
    p.add_argument("--max-scenes", type=int, help="use only the first N train scenes (quick runs)")
    p.add_argument("--measure", action="store_true", help="measure on the test split's ground-truth masks")
    p.add_argument(
        "--install", action="store_true", help="copy the weights into the package (and recipe.json)"
    )
    add_size(p, "network size: the shipped recipe, or a tiny one for smoke tests")
    add_quiet(p, "no progress lines")
    p.set_defaults(func=_train_classifier, stage="classifier")


def register(sub: Any, train_out: str) -> None:
    """Add ``segmenter`` and ``classifier`` to ``sgbot train``'s subcommands (``train_out``: the
    default training folder)."""
    _add_segmenter(sub, train_out)
    _add_classifier(sub, train_out)
