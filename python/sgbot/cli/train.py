"""``sgbot train ...``: train the imagination models on a dataset.

    sgbot train atlas --data DIR [--out DIR]    AtlasNet A on the canonical object clouds
    sgbot train prior --data DIR [--out DIR]    AtlasNet B on the initial partial clouds
    sgbot train graph --data DIR [--out DIR]    Graph-to-3D with (and without) shape priors; needs A and B
    sgbot train all   --data DIR [--out DIR]    the whole recipe (A, B, graph, dummy) and the export
    sgbot train evaluate --data DIR [--out DIR] quality on the test split (writes OUT/eval.json)
    sgbot train benchmark [--threads N]         step times and the projected time of the recipe
    sgbot train segmenter --data DIR [--out FILE] the learned instance segmenter (sgbot.observe.learned)
    sgbot train classifier --data DIR [--out FILE] the instance classifier (sgbot.observe.classify)

Every command resumes from the checkpoints in ``--out`` (a killed run continues where its last
checkpoint was; a finished stage is not retrained), ends by writing the inference files of the
finished stages to ``OUT/weights/`` and, with ``--install``, copies them into the package
(``sgbot/weights``) so that ``Imaginer()`` uses them.  ``--toy N`` trains on N synthetic toy
scenes instead of a dataset (a smoke test of the commands; use with ``--size tiny``).
``--workers 2`` trains A beside B and the dummy beside Graph-to-3D in two processes (the same
weights as ``--workers 1``).

Exit codes: 0 success, 2 bad input (no dataset, a checkpoint of another run ...).
"""

# The training and the measuring (torch) load inside the handlers, so that `sgbot train --help` loads no
# torch; the help's defaults come from sgbot.imagine.train.config.

from __future__ import annotations

import argparse
import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

from sgbot.base.files import read_json, update_json
from sgbot.base.threads import torch_threads
from sgbot.cli import train_benchmark, train_seeing
from sgbot.cli.common import (
    add_data,
    add_out,
    add_progress,
    add_seed,
    add_size,
    add_threads,
    add_workers,
    default_of,
    progress,
)
from sgbot.data.loaders import load_records
from sgbot.imagine.nets.atlas_config import AtlasConfig
from sgbot.imagine.nets.graph_config import GraphConfig
from sgbot.imagine.train.config import (
    EVALUATE_NOVEL_PER_CLASS,
    EVALUATE_SEED,
    RECIPE_THREADS,
    RECIPE_WORKERS,
    PartialSettings,
    Recipe,
    TrainConfig,
)
from sgbot.imagine.train.toy import toy_records

__all__ = ["register", "tiny_recipe"]

#: The training folder of ``sgbot train`` (checkpoints, and the exported weights in ``weights/``).
TRAIN_OUT = "sgbot-models"
#: torch threads of ``sgbot train evaluate``.
EVALUATE_THREADS = 2

_STAGES = {"atlas": ("atlas",), "prior": ("prior",), "all": ("atlas", "prior", "graph", "dummy")}
_VARIANTS = {"sgbot": ("graph",), "dummy": ("dummy",), "both": ("graph", "dummy")}
_HELPS = {
    "atlas": "AtlasNet A (shape codes alpha, decoder A_D) on canonical object clouds",
    "prior": "AtlasNet B (shape priors beta) on initial partial clouds",
    "graph": "Graph-to-3D with shape priors and the dummy variant (needs A and B in --out)",
    "all": "the whole recipe: A, B, Graph-to-3D, dummy; then export",
}


def tiny_recipe() -> Recipe:
    """A recipe with tiny sizes and few epochs (smoke tests: seconds, not minutes)."""
    a = AtlasConfig(
        input_points=128,
        encoder_widths=(16, 32, 64),
        code_dim=16,
        patches=4,
        decoder_widths=(32, 16),
        train_points_per_patch=16,
    )
    return Recipe(
        shape=a,
        prior=a,
        graph=GraphConfig(embed_dim=16, hidden_dim=32, layers=2, latent_dim=8, code_dim=16),
        shape_train=TrainConfig(epochs=10, batch_size=8, checkpoint_every=20),
        prior_train=TrainConfig(epochs=2, batch_size=8, checkpoint_every=20),
        graph_train=TrainConfig(epochs=10, batch_size=4, lr=1e-3, grad_clip=5.0, checkpoint_every=20),
        partial=PartialSettings(min_points=10),
    )


def _recipe(args: argparse.Namespace) -> Recipe:
    """The recipe of the command line: sizes, epochs and seed."""
    recipe = tiny_recipe() if args.size == "tiny" else Recipe()
    own = args.stage if args.stage in ("atlas", "prior", "graph") else None
    ep = {"atlas": args.atlas_epochs, "prior": args.prior_epochs, "graph": args.graph_epochs}
    if args.epochs is not None:
        if own is None:
            raise ValueError(
                "--epochs applies to one stage; with 'all' use --atlas-epochs, --prior-epochs, --graph-epochs"
            )
        ep[own] = args.epochs
    for k, v in ep.items():
        if v is not None and v < 1:
            raise ValueError(f"--{k}-epochs: expected an int >= 1, got {v}")
    recipe = recipe.with_epochs(atlas=ep["atlas"], prior=ep["prior"], graph=ep["graph"])
    if args.seed is not None:
        recipe = replace(
            recipe,
            shape_train=replace(recipe.shape_train, seed=args.seed),
            prior_train=replace(recipe.prior_train, seed=args.seed),
            graph_train=replace(recipe.graph_train, seed=args.seed),
        )
    return recipe


def _train(args: argparse.Namespace) -> int:
    from sgbot.imagine.imaginer import shipped_weights_dir  # deferred: loads torch
    from sgbot.imagine.train.recipe import run_recipe  # deferred: loads torch

    with torch_threads(args.threads, name="--threads"):
        stages = _STAGES.get(args.stage) or _VARIANTS[args.variant]
        recipe = _recipe(args)
        if args.toy is not None:
            if args.toy < 1:
                raise ValueError(f"--toy: expected a number of scenes >= 1, got {args.toy}")
            records, manifest = toy_records(args.toy, seed=0, views=2), None
        elif args.data is None:
            raise ValueError("--data DIR is required (or --toy N for a smoke test)")
        else:
            records, manifest = load_records(args.data, "train", allow_incomplete=args.allow_incomplete)
        summary = run_recipe(
            records,
            args.out,
            recipe=recipe,
            stages=stages,
            manifest=manifest,
            progress=progress(args),
            restart=args.restart,
            workers=args.workers,
            threads=args.threads,
            log=None if args.quiet else print,
        )
    for stage in stages:
        s = summary.get(stage, {})
        note = "loaded (already complete)" if s.get("steps_run") == 0 else f"{s.get('steps_run')} steps"
        print(f"{stage}: {note}, {s.get('seconds')} s -> {s.get('path')}")
    print(f"total {summary['seconds']} s")
    if args.install:
        dest = shipped_weights_dir()
        dest.mkdir(parents=True, exist_ok=True)
        for f in summary.get("exported", []):
            if Path(f).name == "recipe.json":
                # the shipped recipe.json also holds the segmenter's and the classifier's entries:
                # replace imagination's keys only
                update_json(dest / "recipe.json", read_json(f, argument="recipe"), argument="recipe")
            else:
                shutil.copy2(f, dest / Path(f).name)
        print(f"installed {len(summary.get('exported', []))} file(s) into {dest}")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from sgbot.imagine.train.measure import evaluate, format_report  # deferred: loads torch

    options: dict[str, Any] = dict(
        max_scenes=args.max_scenes,
        novel_per_class=args.novel,
        progress=progress(args),
        seed=args.seed,
        log=None if args.quiet else print,
    )
    with torch_threads(args.threads, name="--threads"):
        if args.toy is not None:
            recs = toy_records(args.toy, seed=0, views=2, test_every=3)
            res = evaluate(
                None,
                args.out,
                train_records=[r for r in recs if r.split == "train"],
                test_records=[r for r in recs if r.split == "test"],
                **options,
            )
        elif args.data is None:
            raise ValueError("--data DIR is required (or --toy N)")
        else:
            res = evaluate(args.data, args.out, allow_incomplete=args.allow_incomplete, **options)
    print(format_report(res))
    print(f"written {Path(args.out) / 'eval.json'}")
    return 0


def _add_common(p: argparse.ArgumentParser, out_help: str, what: str) -> None:
    """The arguments of every stage and of ``evaluate``: data, output folder, toy scenes, progress."""
    add_data(p, "dataset folder (sgbot dataset generate ...)", required=False)
    add_out(p, out_help, default=TRAIN_OUT, metavar="DIR")
    p.add_argument("--toy", type=int, metavar="N", help=f"{what} on N synthetic toy scenes (smoke test)")
    p.add_argument(
        "--allow-incomplete",
        action="store_true",
        help="use the finished scenes of a dataset whose generation is still running",
    )
    add_progress(p)


def _add_stage(sub: Any, name: str) -> None:
    p = sub.add_parser(name, help=_HELPS[name], description=_HELPS[name])
    _add_common(p, "checkpoints and exported weights", "train")
    p.add_argument("--epochs", type=int, help="epochs of this stage (not with 'all')")
    p.add_argument("--atlas-epochs", type=int, help="epochs of A")
    p.add_argument("--prior-epochs", type=int, help="epochs of B")
    p.add_argument("--graph-epochs", type=int, help="epochs of each Graph-to-3D variant")
    add_seed(p, None, f"training seed (default {default_of(TrainConfig, 'seed')})")
    add_workers(
        p,
        RECIPE_WORKERS,
        "processes: 2 trains A beside B and the dummy beside Graph-to-3D",
        (1, 2),
    )
    add_threads(p, RECIPE_THREADS, "torch threads per process")
    p.add_argument("--restart", action="store_true", help="ignore existing checkpoints of these stages")
    p.add_argument("--install", action="store_true", help="copy the exported weights into the package")
    add_size(p, "model sizes: the shipped recipe, or tiny ones for smoke tests")
    if name == "graph":
        p.add_argument(
            "--variant",
            choices=tuple(_VARIANTS),
            default="both",
            help="with shape priors (sgbot), without (dummy), or both (default)",
        )
    p.set_defaults(func=_train, stage=name)


def register(parser: argparse.ArgumentParser) -> None:
    """Add the sub-commands of ``sgbot train``."""
    sub = parser.add_subparsers(dest="stage", metavar="STAGE", required=True)
    for name in _HELPS:
        _add_stage(sub, name)

    e = sub.add_parser(
        "evaluate",
        help="measure the trained models on the test split (model-card numbers)",
        description="Quality of A, B and Graph-to-3D (with and without beta) on the test split; "
        "writes OUT/eval.json and prints markdown tables.",
    )
    _add_common(e, "the training folder (checkpoints and weights/)", "evaluate")
    e.add_argument("--max-scenes", type=int, help="evaluate at most N test scenes")
    novel = EVALUATE_NOVEL_PER_CLASS
    e.add_argument(
        "--novel", type=int, default=novel, help=f"novel library instances per class for A (default {novel})"
    )
    add_seed(e, EVALUATE_SEED, "seed")
    add_threads(e, EVALUATE_THREADS, "torch threads")
    e.set_defaults(func=_evaluate, stage="evaluate")

    bm = sub.add_parser(
        "benchmark",
        help="time one training step of each model and project the recipe's time",
        description="Median step times of A, B, Graph-to-3D and the dummy at the shipped sizes "
        "(synthetic inputs) and the projected minutes of `sgbot train all`.",
    )
    bench = train_benchmark.benchmark
    add_threads(bm, default_of(bench, "threads"), "torch threads")
    steps, scenes = default_of(bench, "steps"), default_of(bench, "scenes")
    bm.add_argument("--steps", type=int, default=steps, help=f"timed steps per model (default {steps})")
    bm.add_argument(
        "--scenes", type=int, default=scenes, help=f"training scenes to project for (default {scenes})"
    )
    bm.set_defaults(func=train_benchmark.run, stage="benchmark")

    train_seeing.register(sub, TRAIN_OUT)
