"""From a dataset folder to a StructFormer checkpoint: :func:`train_structformer_on_dataset`
(``sgbot baseline-train structformer --data DIR --out FILE``).

The observed clouds of the training split (:func:`~sgbot.baselines.structformer.samples.structformer_samples`)
are computed once and cached next to the checkpoint (``OUT.samples.npz``, keyed by what they were
made from); then :func:`~sgbot.baselines.structformer.training.train_structformer` and
:func:`~sgbot.baselines.structformer.checkpoint.save_structformer`.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from sgbot.base.checks import as_int
from sgbot.baselines.structformer.checkpoint import save_structformer
from sgbot.baselines.structformer.config import (
    DEFAULT_CHECKPOINT,
    TRAIN_THREADS,
    StructFormerConfig,
    StructFormerTrainConfig,
)
from sgbot.baselines.structformer.samples import StructFormerSamples, samples_key, structformer_samples
from sgbot.baselines.structformer.training import train_structformer
from sgbot.data.loaders import load_records, manifest_table
from sgbot.scene.table import DEFAULT_TABLE

__all__ = ["train_structformer_on_dataset"]


def _cached_samples(
    records: Any,
    manifest: Any,
    table: Any,
    cache: Path,
    key: str,
    points: int,
    tc: StructFormerTrainConfig,
    progress: bool,
) -> tuple[StructFormerSamples, bool]:
    """``(samples, found in the cache)``: the cached samples of ``key``, else made and cached."""
    samples = StructFormerSamples.load(cache, key)
    if samples is not None:
        return samples, True
    samples = structformer_samples(
        records,
        table=table,
        points=points,
        seed=tc.seed,
        goal_sources=tc.goal_sources,
        progress=progress,
        manifest=manifest,
    )
    samples.save(cache)
    return samples, False


def train_structformer_on_dataset(
    data: str | os.PathLike[str],
    out: str | os.PathLike[str] = DEFAULT_CHECKPOINT,
    *,
    config: StructFormerConfig | None = None,
    train: StructFormerTrainConfig | None = None,
    cache: str | os.PathLike[str] | None = None,
    max_scenes: int | None = None,
    store_points: int = 384,
    progress: bool = False,
    log: Any = None,
    num_threads: int | None = TRAIN_THREADS,
) -> dict[str, Any]:
    """Observe the train split of the dataset at ``data`` (cached in ``cache``, default
    ``OUT.samples.npz``), train, and write the checkpoint ``out``.

    Returns a summary: ``checkpoint``, ``cache``, ``cache_hit``, ``observe_seconds``, the
    training ``info`` of :func:`train_structformer` and the final validation numbers.
    """
    cfg = StructFormerConfig() if config is None else config
    tc = StructFormerTrainConfig() if train is None else train
    if store_points < cfg.points:
        raise ValueError(
            f"store_points: expected at least config.points ({cfg.points}), got {store_points!r}"
        )
    records, manifest = load_records(data, "train")
    if max_scenes is not None:
        records = records[: as_int(max_scenes, "max_scenes", minimum=1)]
    table = manifest_table(manifest) or DEFAULT_TABLE
    out_p = Path(out)
    cache_p = Path(cache) if cache is not None else out_p.with_name(out_p.name + ".samples.npz")
    key = samples_key(records, store_points, tc.seed, tc.goal_sources, table, manifest)
    t0 = time.perf_counter()
    samples, hit = _cached_samples(records, manifest, table, cache_p, key, store_points, tc, progress)
    t_obs = time.perf_counter() - t0
    if log is not None:
        log(
            f"samples: {len(samples)} scenes, {int(samples.mask.sum())} objects ({'cache' if hit else 'observed'}, "
            f"{t_obs:.1f} s) {samples.stats}"
        )
    model, info = train_structformer(
        samples,
        config=cfg,
        train=tc,
        progress=progress,
        log=log,
        log_every=max(1, tc.epochs // 10),
        num_threads=num_threads,
    )
    save_structformer(
        out_p,
        model,
        train=tc,
        info=info,
        data={
            "dataset": str(data),
            "key": key,
            "scenes": len(samples),
            "goal_sources": list(tc.goal_sources),
            "max_scenes": max_scenes,
        },
    )
    last = info["history"][-1] if info["history"] else {}
    return {
        "checkpoint": str(out_p),
        "cache": str(cache_p),
        "cache_hit": hit,
        "observe_seconds": round(t_obs, 2),
        "info": info,
        "final": last,
    }
