"""The step times of the imagination models (what ``sgbot train benchmark`` projects from).

:func:`step_times` times one training step of A, B, Graph-to-3D and the dummy at a recipe's sizes
on synthetic inputs of the real shapes (the command line in :mod:`sgbot.cli.train_benchmark`).
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np
import torch

from sgbot.graph import commonsense_graph
from sgbot.imagine.nets.atlasnet import AtlasNet, chamfer_distance
from sgbot.imagine.nets.graph2box import Graph2Box
from sgbot.imagine.nets.graph_data import GraphBatch, mirror_sample
from sgbot.imagine.train.config import Recipe
from sgbot.imagine.train.training import batch_points as _batch_points

__all__ = ["step_times"]


def step_times(rc: Recipe, *, threads: int, steps: int, seed: int) -> dict[str, float]:
    """Median wall time of one training step of A (``atlas``), B (``prior``), Graph-to-3D
    (``graph``) and the dummy (``dummy``) at the sizes of ``rc``, over ``steps`` steps after two
    warm-up steps.  Sets ``torch.set_num_threads(threads)`` and ``torch.manual_seed(seed)``."""
    torch.set_num_threads(threads)
    rng = np.random.default_rng(seed)
    out: dict[str, float] = {}
    torch.manual_seed(seed)
    out.update(_time_atlas(rc, rng, steps, seed))
    out.update(_time_graph(rc, _graph_samples(rng), steps))
    return out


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
