"""``sgbot train ...``: train the imagination models on a dataset.

    sgbot train atlas --data DIR [--out DIR]    AtlasNet A on the canonical object clouds
    sgbot train prior --data DIR [--out DIR]    AtlasNet B on the initial partial clouds
    sgbot train graph --data DIR [--out DIR]    Graph-to-3D with (and without) shape priors; needs A and B
    sgbot train all   --data DIR [--out DIR]    the whole recipe (A, B, graph, dummy) and the export
    sgbot train evaluate --data DIR [--out DIR] quality on the test split (writes OUT/eval.json)
    sgbot train benchmark [--threads N]         step times and the projected time of the recipe

Every command resumes from the checkpoints in ``--out`` (a killed run continues where its last
checkpoint was; a finished stage is not retrained), ends by writing the inference files of the
finished stages to ``OUT/weights/`` and, with ``--install``, copies them into the package
(``sgbot/weights``) so that ``Imaginer()`` uses them.  ``--toy N`` trains on N synthetic toy
scenes instead of a dataset (a smoke test of the commands; use with ``--size tiny``).

Exit codes: 0 success, 2 bad input (no dataset, a checkpoint of another run ...).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

__all__ = ["register", "build_parser", "main", "TINY", "benchmark"]

_STAGES = {"atlas": ("atlas",), "prior": ("prior",), "all": ("atlas", "prior", "graph", "dummy")}


def TINY() -> Any:
    """A recipe with tiny sizes and few epochs (smoke tests: seconds, not minutes)."""
    from sgbot.imagine.nets.atlasnet import AtlasConfig
    from sgbot.imagine.nets.graph2box import GraphConfig
    from sgbot.imagine.train.data import PartialSettings
    from sgbot.imagine.train.recipe import Recipe
    from sgbot.imagine.train.training import TrainConfig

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


def _run(args: argparse.Namespace) -> int:
    import torch

    from sgbot.imagine.checkpoints import CheckpointError
    from sgbot.imagine.train.recipe import Recipe, run_recipe

    if args.threads is not None:
        if args.threads < 1:
            print(f"error: --threads: expected an int >= 1, got {args.threads}", file=sys.stderr)
            return 2
        torch.set_num_threads(args.threads)
    stages = _STAGES.get(args.stage)
    if stages is None:  # graph
        stages = {"sgbot": ("graph",), "dummy": ("dummy",), "both": ("graph", "dummy")}[args.variant]
    recipe = TINY() if args.size == "tiny" else Recipe()
    own = {"atlas": "atlas", "prior": "prior", "graph": "graph"}.get(args.stage)
    ep = {"atlas": args.atlas_epochs, "prior": args.prior_epochs, "graph": args.graph_epochs}
    if args.epochs is not None:
        if own is None:
            print(
                "error: --epochs applies to one stage; with 'all' use --atlas-epochs, --prior-epochs, "
                "--graph-epochs",
                file=sys.stderr,
            )
            return 2
        ep[own] = args.epochs
    for k, v in ep.items():
        if v is not None and v < 1:
            print(f"error: --{k}-epochs: expected an int >= 1, got {v}", file=sys.stderr)
            return 2
    recipe = recipe.with_epochs(atlas=ep["atlas"], prior=ep["prior"], graph=ep["graph"])
    if args.seed is not None:
        recipe = replace(
            recipe,
            shape_train=replace(recipe.shape_train, seed=args.seed),
            prior_train=replace(recipe.prior_train, seed=args.seed),
            graph_train=replace(recipe.graph_train, seed=args.seed),
        )
    try:
        if args.toy is not None:
            from sgbot.imagine.train.toy import toy_records

            if args.toy < 1:
                print(f"error: --toy: expected a number of scenes >= 1, got {args.toy}", file=sys.stderr)
                return 2
            records, manifest = toy_records(args.toy, seed=0, views=2), None
        elif args.data is None:
            print("error: --data DIR is required (or --toy N for a smoke test)", file=sys.stderr)
            return 2
        else:
            from sgbot.imagine.train.data import load_records

            records, manifest = load_records(args.data, "train", allow_incomplete=args.allow_incomplete)
        summary = run_recipe(
            records,
            args.out,
            recipe=recipe,
            stages=stages,
            manifest=manifest,
            progress=not args.no_progress,
            restart=args.restart,
            jobs=args.jobs,
            threads=args.threads,
        )
    except (CheckpointError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for stage in stages:
        s = summary.get(stage, {})
        note = "loaded (already complete)" if s.get("steps_run") == 0 else f"{s.get('steps_run')} steps"
        print(f"{stage}: {note}, {s.get('seconds')} s -> {s.get('path')}")
    print(f"total {summary['seconds']} s")
    if args.install:
        from sgbot.imagine.imaginer import shipped_weights_dir

        dest = shipped_weights_dir()
        dest.mkdir(parents=True, exist_ok=True)
        for f in summary.get("exported", []):
            shutil.copy2(f, dest / Path(f).name)
        print(f"installed {len(summary.get('exported', []))} file(s) into {dest}")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    import torch

    from sgbot.imagine.checkpoints import CheckpointError
    from sgbot.imagine.train.measure import evaluate, format_report

    if args.threads is not None and args.threads >= 1:
        torch.set_num_threads(args.threads)
    try:
        if args.toy is not None:
            from sgbot.imagine.train.toy import toy_records

            recs = toy_records(args.toy, seed=0, views=2, test_every=3)
            res = evaluate(
                None,
                args.out,
                train_records=[r for r in recs if r.split == "train"],
                test_records=[r for r in recs if r.split == "test"],
                max_scenes=args.max_scenes,
                novel_per_class=args.novel,
                progress=not args.no_progress,
                seed=args.seed or 0,
            )
        elif args.data is None:
            print("error: --data DIR is required (or --toy N)", file=sys.stderr)
            return 2
        else:
            res = evaluate(
                args.data,
                args.out,
                max_scenes=args.max_scenes,
                novel_per_class=args.novel,
                progress=not args.no_progress,
                seed=args.seed or 0,
                allow_incomplete=args.allow_incomplete,
            )
    except (CheckpointError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(format_report(res))
    print(f"written {Path(args.out) / 'eval.json'}")
    return 0


def benchmark(
    *,
    threads: int = 2,
    steps: int = 20,
    scenes: int = 952,
    instances: int = 384,
    clouds_per_object: float = 3.0,
    objects_per_scene: float = 5.5,
    seed: int = 0,
) -> dict[str, Any]:
    """Median wall time of one training step of A, B and each Graph-to-3D variant at the
    recipe's sizes (synthetic inputs of the real shapes: 512-point clouds, commonsense goal
    graphs of 3-8 objects), and the recipe's projected minutes for a dataset of ``scenes``
    training scenes.  Sets ``torch.set_num_threads(threads)``."""
    import time

    import numpy as np
    import torch

    from sgbot.graph import commonsense_graph
    from sgbot.imagine.nets.atlasnet import AtlasNet, chamfer_distance
    from sgbot.imagine.nets.graph2box import Graph2Box, GraphBatch, mirror_sample
    from sgbot.imagine.train.recipe import Recipe
    from sgbot.imagine.train.training import _batch_points

    torch.set_num_threads(threads)
    rc = Recipe()
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {"threads": threads}

    def med(ts: list[float]) -> float:
        return float(sorted(ts)[len(ts) // 2])

    torch.manual_seed(seed)
    for name, cfg, tr in (("atlas", rc.shape, rc.shape_train), ("prior", rc.prior, rc.prior_train)):
        m = AtlasNet(cfg)
        opt = torch.optim.Adam(m.parameters(), lr=tr.lr, foreach=True)
        clouds = [rng.normal(size=(3000, 3)) for _ in range(tr.batch_size)]
        ts = []
        for k in range(steps + 2):
            t = time.perf_counter()
            x = _batch_points(clouds, np.arange(tr.batch_size), cfg.input_points, seed, name, k)
            loss = chamfer_distance(m(x, generator=torch.Generator().manual_seed(k)), x)
            opt.zero_grad()
            loss.backward()
            opt.step()
            ts.append(time.perf_counter() - t)
        out[name] = med(ts[2:])
    pool = [
        "plate",
        "fork",
        "knife",
        "bowl",
        "tablespoon",
        "cup",
        "teaspoon",
        "teapot",
        "pitcher",
        "can",
        "box",
    ]
    samples = []
    for _ in range(64):
        n = int(rng.integers(3, 9))
        cls = {0: "support_table", **{i + 1: str(c) for i, c in enumerate(rng.choice(pool, n))}}
        t = commonsense_graph(cls).to_tensors()
        N = len(t.node_ids)
        mask = np.array([c not in (0, 13) for c in t.classes.tolist()])
        samples.append(
            {
                "classes": t.classes,
                "triples": t.triples,
                "obj_mask": mask,
                "boxes": np.abs(rng.normal(0.1, 0.05, (N, 6))).astype(np.float32),
                "yaw": rng.uniform(-3, 3, N).astype(np.float32),
                "alpha": rng.normal(size=(N, 128)).astype(np.float32),
                "beta": rng.normal(size=(N, 128)).astype(np.float32),
                "log_scale": rng.normal(-2, 0.3, N).astype(np.float32),
                "has_prior": mask,
            }
        )
    for name, use_prior in (("graph", True), ("dummy", False)):
        from dataclasses import replace

        cfg = replace(rc.graph, use_prior=use_prior)
        g = Graph2Box(cfg)
        opt = torch.optim.Adam(g.parameters(), lr=rc.graph_train.lr, foreach=True)
        bs = rc.graph_train.batch_size
        ts = []
        for k in range(steps + 2):
            t = time.perf_counter()
            b = GraphBatch.collate(
                [mirror_sample(samples[(k * bs + i) % 64], x=bool(i % 2), y=False) for i in range(bs)]
            )
            o = g(b, generator=torch.Generator().manual_seed(k))
            loss, _ = g.loss(b, o)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(g.parameters(), rc.graph_train.grad_clip)
            opt.step()
            ts.append(time.perf_counter() - t)
        out[name] = med(ts[2:])
    n_clouds = int(scenes * objects_per_scene * clouds_per_object)
    plan = {
        "atlas": (instances, rc.shape_train),
        "prior": (n_clouds, rc.prior_train),
        "graph": (scenes, rc.graph_train),
        "dummy": (scenes, rc.graph_train),
    }
    out["plan"] = {}
    total = 0.0
    for name, (items, tr) in plan.items():
        n_steps = tr.epochs * -(-items // tr.batch_size)
        minutes = n_steps * out[name] / 60
        total += minutes
        out["plan"][name] = {
            "items": items,
            "epochs": tr.epochs,
            "steps": n_steps,
            "ms_per_step": out[name] * 1e3,
            "minutes": minutes,
        }
    out["training_minutes"] = total
    return out


def _benchmark(args: argparse.Namespace) -> int:
    r = benchmark(threads=args.threads, steps=args.steps, scenes=args.scenes)
    print(f"training step times with {r['threads']} torch thread(s) (median of {args.steps}):")
    print(f"  {'stage':<7} {'items':>7} {'epochs':>6} {'steps':>7} {'ms/step':>8} {'minutes':>8}")
    for name, p in r["plan"].items():
        print(
            f"  {name:<7} {p['items']:>7} {p['epochs']:>6} {p['steps']:>7} {p['ms_per_step']:>8.1f} {p['minutes']:>8.1f}"
        )
    p = r["plan"]
    print(f"  one process: {r['training_minutes']:.1f} min of training for {args.scenes} training scenes")
    print(
        f"  --jobs 2 (A beside B, the dummy beside Graph-to-3D): "
        f"{max(p['atlas']['minutes'], p['prior']['minutes']) + max(p['graph']['minutes'], p['dummy']['minutes']):.1f}"
        " min, if each process keeps these step times (time two benchmarks at once to check)"
    )
    print("  plus cutting the partial clouds (about 0.1 s per scene) and encoding alpha and beta")
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``train`` with its sub-commands to an ``argparse`` sub-parser set."""
    train = subparsers.add_parser(
        "train",
        help="train the imagination models (AtlasNet A, B, Graph-to-3D)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = train.add_subparsers(dest="stage", metavar="STAGE")
    sub.required = True
    helps = {
        "atlas": "AtlasNet A (shape codes alpha, decoder A_D) on canonical object clouds",
        "prior": "AtlasNet B (shape priors beta) on initial partial clouds",
        "graph": "Graph-to-3D with shape priors and the dummy variant (needs A and B in --out)",
        "all": "the whole recipe: A, B, Graph-to-3D, dummy; then export",
    }
    for name, h in helps.items():
        p = sub.add_parser(name, help=h, description=h)
        p.add_argument("--data", help="dataset folder (sgbot generate ...)")
        p.add_argument(
            "--out", default="sgbot-models", help="checkpoints and exported weights (default ./sgbot-models)"
        )
        p.add_argument("--epochs", type=int, help="epochs of this stage (not with 'all')")
        p.add_argument("--atlas-epochs", type=int, help="epochs of A")
        p.add_argument("--prior-epochs", type=int, help="epochs of B")
        p.add_argument("--graph-epochs", type=int, help="epochs of each Graph-to-3D variant")
        p.add_argument("--seed", type=int, help="training seed (default 0)")
        p.add_argument(
            "--jobs",
            type=int,
            choices=(1, 2),
            default=2,
            help="processes: 2 trains A beside B and the dummy beside Graph-to-3D (default 2)",
        )
        p.add_argument("--threads", type=int, default=1, help="torch threads per process (default 1)")
        p.add_argument("--restart", action="store_true", help="ignore existing checkpoints of these stages")
        p.add_argument("--no-progress", action="store_true", help="no progress bars")
        p.add_argument("--install", action="store_true", help="copy the exported weights into the package")
        p.add_argument(
            "--size",
            choices=("default", "tiny"),
            default="default",
            help="model sizes: the shipped recipe, or tiny ones for smoke tests",
        )
        p.add_argument("--toy", type=int, metavar="N", help="train on N synthetic toy scenes (smoke test)")
        p.add_argument(
            "--allow-incomplete",
            action="store_true",
            help="use the finished scenes of a dataset whose generation is still running",
        )
        if name == "graph":
            p.add_argument(
                "--variant",
                choices=("both", "sgbot", "dummy"),
                default="both",
                help="with shape priors (sgbot), without (dummy), or both (default)",
            )
        p.set_defaults(func=_run, stage=name)
    e = sub.add_parser(
        "evaluate",
        help="measure the trained models on the test split (model-card numbers)",
        description="Quality of A, B and Graph-to-3D (with and without beta) on the test split; "
        "writes OUT/eval.json and prints markdown tables.",
    )
    e.add_argument("--data", help="dataset folder")
    e.add_argument("--out", default="sgbot-models", help="the training folder (checkpoints and weights/)")
    e.add_argument("--max-scenes", type=int, help="evaluate at most N test scenes")
    e.add_argument("--novel", type=int, default=3, help="novel library instances per class for A (default 3)")
    e.add_argument("--seed", type=int, help="seed (default 0)")
    e.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    e.add_argument("--no-progress", action="store_true", help="no progress bars")
    e.add_argument("--toy", type=int, metavar="N", help="evaluate on N synthetic toy scenes (smoke test)")
    e.add_argument(
        "--allow-incomplete", action="store_true", help="use the finished scenes of a running generation"
    )
    e.set_defaults(func=_evaluate, stage="evaluate")
    bm = sub.add_parser(
        "benchmark",
        help="time one training step of each model and project the recipe's time",
        description="Median step times of A, B, Graph-to-3D and the dummy at the shipped sizes "
        "(synthetic inputs) and the projected minutes of `sgbot train all`.",
    )
    bm.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    bm.add_argument("--steps", type=int, default=20, help="timed steps per model (default 20)")
    bm.add_argument("--scenes", type=int, default=952, help="training scenes to project for (default 952)")
    bm.set_defaults(func=_benchmark, stage="benchmark")
    return train


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sgbot")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``sgbot train ...`` on its own (``argv`` without the program name, starting with ``train``)."""
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
