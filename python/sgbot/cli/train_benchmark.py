"""``sgbot train benchmark``: the step times of the imagination models and the recipe's projected time.

:func:`benchmark` times one training step of A, B, Graph-to-3D and the dummy at the shipped
sizes on synthetic inputs of the real shapes; :func:`run` prints them with the projected minutes
of ``sgbot train all``.
"""

# The timing (torch, sgbot.imagine.train.step_times) loads inside benchmark, so that `sgbot train --help`
# loads no torch.

from __future__ import annotations

import argparse
from typing import Any

from sgbot.base.checks import as_int
from sgbot.imagine.train.config import Recipe

__all__ = ["benchmark", "run"]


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
    from sgbot.imagine.train.step_times import step_times  # deferred: loads torch

    rc = Recipe()
    out: dict[str, Any] = {"threads": threads}
    out.update(step_times(rc, threads=threads, steps=steps, seed=seed))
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


def run(args: argparse.Namespace) -> int:
    """``sgbot train benchmark``: print the step times and the projection."""
    for flag in ("threads", "steps", "scenes"):
        as_int(getattr(args, flag), f"--{flag}", minimum=1)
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
        f"  --workers 2 (A beside B, the dummy beside Graph-to-3D): "
        f"{max(p['atlas']['minutes'], p['prior']['minutes']) + max(p['graph']['minutes'], p['dummy']['minutes']):.1f}"
        " min, if each process keeps these step times (time two benchmarks at once to check)"
    )
    print("  plus cutting the partial clouds (about 0.1 s per scene) and encoding alpha and beta")
    return 0
