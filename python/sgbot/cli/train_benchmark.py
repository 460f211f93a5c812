"""``sgbot train benchmark``: the step times of the imagination models and the recipe's projected time.

:func:`benchmark` times one training step of A, B, Graph-to-3D and the dummy at the shipped
sizes on synthetic inputs of the real shapes; :func:`run` prints them with the projected minutes
of ``sgbot train all``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from typing import Any

import numpy as np
import torch

from sgbot.base.checks import as_int
from sgbot.graph import commonsense_graph
from sgbot.imagine.nets.atlasnet import AtlasNet, chamfer_distance
from sgbot.imagine.nets.graph2box import Graph2Box
from sgbot.imagine.nets.graph_data import GraphBatch, mirror_sample
from sgbot.imagine.train.recipe import Recipe
from sgbot.imagine.train.training import batch_points as _batch_points

__all__ = ["benchmark", "run"]


#: Object classes of the benchmark's synthetic goal graphs.
_POOL = ("plate", "fork", "knife", "bowl", "tablespoon", "cup", "teaspoon", "teapot", "pitcher", "can", "box")


def _median(ts: list[float]) -> float:
    return float(sorted(ts)[len(ts) // 2])


def _time_atlas(rc: Recipe, rng: np.random.Generator, steps: int, seed: int) -> dict[str, float]:
    """Median step time of A and of B (AtlasNet) on random 3000-point clouds."""
    out = {}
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
        out[name] = _median(ts[2:])
    return out


def _graph_samples(rng: np.random.Generator, count: int = 64) -> list[dict[str, Any]]:
    """Training samples of commonsense goal graphs of 3-8 random objects with random targets."""
    samples = []
    for _ in range(count):
        n = int(rng.integers(3, 9))
        cls = {0: "support_table", **{i + 1: str(c) for i, c in enumerate(rng.choice(list(_POOL), n))}}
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
    return samples


def _time_graph(rc: Recipe, samples: list[dict[str, Any]], steps: int) -> dict[str, float]:
    """Median step time of Graph-to-3D with shape priors (``graph``) and without (``dummy``)."""
    out = {}
    for name, use_prior in (("graph", True), ("dummy", False)):
        g = Graph2Box(replace(rc.graph, use_prior=use_prior))
        opt = torch.optim.Adam(g.parameters(), lr=rc.graph_train.lr, foreach=True)
        bs = rc.graph_train.batch_size
        ts = []
        for k in range(steps + 2):
            t = time.perf_counter()
            b = GraphBatch.collate(
                [
                    mirror_sample(samples[(k * bs + i) % len(samples)], x=bool(i % 2), y=False)
                    for i in range(bs)
                ]
            )
            o = g(b, generator=torch.Generator().manual_seed(k))
            loss, _ = g.loss(b, o)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(g.parameters(), rc.graph_train.grad_clip)
            opt.step()
            ts.append(time.perf_counter() - t)
        out[name] = _median(ts[2:])
    return out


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
    torch.set_num_threads(threads)
    rc = Recipe()
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {"threads": threads}
    torch.manual_seed(seed)
    out.update(_time_atlas(rc, rng, steps, seed))
    out.update(_time_graph(rc, _graph_samples(rng), steps))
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
