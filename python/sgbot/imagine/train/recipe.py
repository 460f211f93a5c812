"""The training recipe: A, then B, then Graph-to-3D (with and without shape priors), exported.

:func:`run_recipe` is what ``sgbot train ...`` runs.  Stages and the files they write in
``out`` (each resumable; a complete checkpoint is loaded instead of retrained):

========  ===========================  ==================================================
stage     checkpoint                   data
========  ===========================  ==================================================
atlas     ``atlas_shape.ckpt`` (A)     canonical clouds of the training instances
prior     ``atlas_prior.ckpt`` (B)     initial-state partial clouds (``cache/partials.npz``)
graph     ``graph.ckpt``               goal graphs + goal boxes, alpha from A, beta from B
dummy     ``graph_dummy.ckpt``         the same without beta (SG-Bot-dummy)
========  ===========================  ==================================================

After the stages, the inference files of every complete checkpoint are written to
``out/weights/`` (:data:`sgbot.imagine.imaginer.WEIGHT_FILES`) with ``recipe.json`` (configs, data
hash, code version, steps, seconds, final losses): copy that folder to ``python/sgbot/weights/``
to ship it.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from sgbot.base.version import code_version
from sgbot.imagine.checkpoints import (
    CheckpointError,
    export_inference,
    hash_json,
    load_atlas,
    load_checkpoint,
)
from sgbot.imagine.nets.atlasnet import AtlasConfig
from sgbot.imagine.nets.graph2box import GraphConfig
from sgbot.imagine.train.data import (
    PartialSet,
    PartialSettings,
    canonical_instances,
    collect_partials,
    graph_sample,
    manifest_table,
    records_hash,
    table_of,
)
from sgbot.imagine.train.training import (
    GRAPH_TRAIN,
    PRIOR_TRAIN,
    SHAPE_TRAIN,
    TrainConfig,
    encode_clouds,
    train_atlas,
    train_graph,
)

__all__ = ["Recipe", "STAGES", "CHECKPOINTS", "run_recipe", "DEFAULT_SHAPE", "DEFAULT_PRIOR", "DEFAULT_GRAPH"]

STAGES = ("atlas", "prior", "graph", "dummy")
CHECKPOINTS = {
    "atlas": "atlas_shape.ckpt",
    "prior": "atlas_prior.ckpt",
    "graph": "graph.ckpt",
    "dummy": "graph_dummy.ckpt",
}
_KIND = {"atlas": "atlas-shape", "prior": "atlas-prior", "graph": "graph", "dummy": "graph-dummy"}

#: Shipped sizes (docs/models.md explains each change from the authors').
DEFAULT_SHAPE = AtlasConfig(
    input_points=512,
    encoder_widths=(64, 128, 1024),
    code_dim=128,
    patches=25,
    decoder_widths=(130, 65, 32),
    train_points_per_patch=20,
)
DEFAULT_PRIOR = DEFAULT_SHAPE
DEFAULT_GRAPH = GraphConfig(frame="centroid")


@dataclass(frozen=True)
class Recipe:
    """Every setting of a training run."""

    shape: AtlasConfig = DEFAULT_SHAPE
    shape_train: TrainConfig = SHAPE_TRAIN
    prior: AtlasConfig = DEFAULT_PRIOR
    prior_train: TrainConfig = PRIOR_TRAIN
    graph: GraphConfig = DEFAULT_GRAPH
    graph_train: TrainConfig = GRAPH_TRAIN
    partial: PartialSettings = field(default_factory=PartialSettings)

    def with_epochs(
        self, atlas: int | None = None, prior: int | None = None, graph: int | None = None
    ) -> Recipe:
        """A copy with other epoch counts (the lr decay epoch scaled along)."""

        def scaled(t: TrainConfig, e: int | None) -> TrainConfig:
            if e is None:
                return t
            dec = None if t.lr_decay_epoch is None else int(round(t.lr_decay_epoch * e / t.epochs))
            return replace(t, epochs=int(e), lr_decay_epoch=dec)

        return replace(
            self,
            shape_train=scaled(self.shape_train, atlas),
            prior_train=scaled(self.prior_train, prior),
            graph_train=scaled(self.graph_train, graph),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "shape": self.shape.to_dict(),
            "shape_train": self.shape_train.to_dict(),
            "prior": self.prior.to_dict(),
            "prior_train": self.prior_train.to_dict(),
            "graph": self.graph.to_dict(),
            "graph_train": self.graph_train.to_dict(),
            "partial": self.partial.to_dict(),
        }


def _say(log: Callable[[str], None] | None, msg: str) -> None:
    if log is not None:
        log(msg)


def _header_id(path: Path, kind: str) -> dict[str, Any]:
    ck = load_checkpoint(path, kind)
    if not ck.get("complete"):
        raise CheckpointError(
            f"checkpoint {str(path)!r} is not complete (step {ck['step']} of {ck['total_steps']}); "
            f"finish it with `sgbot train {'atlas' if kind == 'atlas-shape' else 'prior'} ...`"
        )
    return {"data_hash": ck["data_hash"], "step": ck["step"], "config": ck["model_config"]}


def _summary(res: Any) -> dict[str, Any]:
    return {"path": str(res.path), "steps_run": res.steps_run, "seconds": round(res.seconds, 1), **res.extra}


def _train(name: str, kwargs: dict[str, Any]) -> dict[str, Any]:
    return _summary((train_atlas if name == "atlas" else train_graph)(**kwargs))


def _child(name: str, kwargs: dict[str, Any], threads: int) -> dict[str, Any]:
    """A training stage in a worker process (returns the summary, not the model)."""
    import torch

    torch.set_num_threads(threads)
    return _train(name, kwargs)


class _Done:
    def __init__(self, value: dict[str, Any]) -> None:
        self.value = value

    def result(self) -> dict[str, Any]:
        return self.value


class _Runner:
    """Runs one job in the main process while (``jobs=2``) another runs in a worker process."""

    def __init__(self, jobs: int, threads: int) -> None:
        self.jobs, self.threads = jobs, threads
        self.pool: Any = None

    def __enter__(self) -> _Runner:
        if self.jobs > 1:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            self.pool = ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"))
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)

    def side(self, name: str, kwargs: dict[str, Any]) -> Any:
        """Start training stage ``name`` ("atlas" or "graph" function) beside the main process
        (or run it now when ``jobs == 1``); returns something with ``.result()``."""
        if self.pool is None:
            return _Done(_train(name, kwargs))
        return self.pool.submit(_child, name, dict(kwargs, position=1), self.threads)


def run_recipe(
    records: Sequence[Any],
    out: str | Path,
    *,
    recipe: Recipe | None = None,
    stages: Sequence[str] = STAGES,
    manifest: Mapping[str, Any] | None = None,
    table: Any = None,
    progress: bool = True,
    restart: bool = False,
    export: bool = True,
    jobs: int = 1,
    threads: int = 1,
    log: Callable[[str], None] | None = print,
) -> dict[str, Any]:
    """Run the recipe's ``stages`` on training ``records`` (SceneRecord-like) into ``out``.

    With ``jobs=2`` the independent stages run side by side, each in its own process with
    ``threads`` torch threads: A in a worker while the main process cuts the partial clouds and
    trains B, then the dummy in a worker while the main process trains Graph-to-3D.  The small
    graph models gain little from a second thread, so two 1-thread processes use 2 cores far
    better than one 2-thread process.  Results are the same as with ``jobs=1`` (every stage is a
    pure function of its data and seed).

    Args:
        records: training scenes.
        manifest: the dataset manifest (for the data hash and the table), if any.
        table: the table of records without ``record.table`` (default: the manifest's, else the
            world's default).
        restart: ignore existing checkpoints of the stages run.
        export: write ``out/weights`` at the end.
        jobs: 1 or 2 processes.
        threads: torch threads of the worker process (the caller sets its own).

    Returns:
        A summary ``{stage: {"path", "steps_run", "seconds", ...}}``, also in ``recipe.json``.

    Raises:
        CheckpointError: a later stage needs an earlier one's complete checkpoint.
    """
    rc = recipe or Recipe()
    bad = [s for s in stages if s not in STAGES]
    if bad:
        raise ValueError(f"stages: unknown {bad}; known: {list(STAGES)}")
    if jobs not in (1, 2):
        raise ValueError(f"jobs: expected 1 or 2, got {jobs!r}")
    if not records:
        raise ValueError("records: no training scenes")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    default_table = table if table is not None else manifest_table(manifest)
    data_hash = records_hash(records, manifest)
    summary: dict[str, Any] = {}
    t_all = time.perf_counter()

    instances = canonical_instances(records)
    keys = list(instances)
    partials: PartialSet | None = None

    def get_partials() -> PartialSet:
        nonlocal partials
        if partials is None:
            key = hash_json([data_hash, rc.partial.to_dict()])
            cache = out / "cache" / "partials.npz"
            partials = PartialSet.load(cache, key=key)
            if partials is None:
                t = time.perf_counter()
                partials = collect_partials(records, rc.partial, progress=progress)
                partials.save(cache, key=key)
                _say(
                    log,
                    f"[prior] {len(partials)} partial clouds from the initial views in "
                    f"{time.perf_counter() - t:.0f} s (cached in {cache})",
                )
        return partials

    with _Runner(jobs, threads) as run:
        pending = None
        if "atlas" in stages:
            _say(log, f"[atlas] A on {len(keys)} canonical instance clouds -> {out / CHECKPOINTS['atlas']}")
            pending = run.side(
                "atlas",
                dict(
                    clouds=[instances[k][1] for k in keys],
                    kind="atlas-shape",
                    config=rc.shape,
                    train=rc.shape_train,
                    path=out / CHECKPOINTS["atlas"],
                    data_hash=hash_json([data_hash, keys]),
                    progress=progress,
                    restart=restart,
                    extra={"instances": len(keys)},
                ),
            )
        if "prior" in stages:
            ps = get_partials()
            _say(
                log,
                f"[prior] B on {len(ps)} partial clouds (per view and fused) -> {out / CHECKPOINTS['prior']}",
            )
            res = train_atlas(
                [ps.cloud(i) for i in range(len(ps))],
                kind="atlas-prior",
                config=rc.prior,
                train=rc.prior_train,
                path=out / CHECKPOINTS["prior"],
                data_hash=hash_json([data_hash, rc.partial.to_dict()]),
                progress=progress,
                restart=restart,
                extra={"clouds": len(ps)},
            )
            summary["prior"] = _summary(res)
        if pending is not None:
            summary["atlas"] = pending.result()

        graph_stages = [s for s in ("graph", "dummy") if s in stages]
        if graph_stages:
            a_path, b_path = out / CHECKPOINTS["atlas"], out / CHECKPOINTS["prior"]
            ids = {"atlas": _header_id(a_path, "atlas-shape"), "prior": _header_id(b_path, "atlas-prior")}
            A, _ = load_atlas(a_path, "atlas-shape")
            B, _ = load_atlas(b_path, "atlas-prior")
            t = time.perf_counter()
            codes, _ = encode_clouds(A, [instances[k][1] for k in keys], kind="atlas-shape", seed=0)
            alpha = {k: codes[i] for i, k in enumerate(keys)}
            ps = get_partials()
            fused = ps.select(fused=True)
            bcodes, scales = encode_clouds(B, [ps.cloud(i) for i in fused], kind="atlas-prior", seed=0)
            beta = {
                (ps.entries[i][0], ps.entries[i][1]): (bcodes[k], float(scales[k]))
                for k, i in enumerate(fused)
            }
            samples = [
                graph_sample(
                    r,
                    alpha=alpha,
                    beta=beta,
                    table=table_of(r, default_table),
                    code_dim=rc.graph.code_dim,
                    frame=rc.graph.frame,
                )
                for r in records
            ]
            n_obj = int(sum(s["obj_mask"].sum() for s in samples))
            n_prior = int(sum((s["obj_mask"] & s["has_prior"]).sum() for s in samples))
            _say(
                log,
                f"[graph] {len(samples)} goal graphs, {n_obj} objects ({n_prior} with an observed prior); "
                f"alpha/beta in {time.perf_counter() - t:.0f} s",
            )
            ghash = hash_json([data_hash, ids])

            def kwargs(stage: str) -> dict[str, Any]:
                return dict(
                    samples=samples,
                    config=replace(rc.graph, use_prior=(stage == "graph")),
                    train=rc.graph_train,
                    path=out / CHECKPOINTS[stage],
                    data_hash=ghash,
                    progress=progress,
                    restart=restart,
                    extra={"scenes": len(samples), "objects": n_obj, "with_prior": n_prior},
                )

            for stage in graph_stages:
                _say(
                    log,
                    f"[{stage}] Graph-to-3D{' (dummy, no beta)' if stage == 'dummy' else ''} -> "
                    f"{out / CHECKPOINTS[stage]}",
                )
            pending = run.side("graph", kwargs("dummy")) if "dummy" in graph_stages else None
            if "graph" in graph_stages:
                summary["graph"] = _summary(train_graph(**kwargs("graph")))
            if pending is not None:
                summary["dummy"] = pending.result()

    summary["seconds"] = round(time.perf_counter() - t_all, 1)
    summary["jobs"] = jobs
    if export:
        summary["exported"] = export_weights(out, recipe=rc, data_hash=data_hash, summary=summary, log=log)
    return summary


def export_weights(
    out: str | Path,
    *,
    recipe: Recipe | None = None,
    data_hash: str = "",
    summary: Mapping[str, Any] | None = None,
    log: Callable[[str], None] | None = print,
) -> list[str]:
    """Write the inference files of the complete checkpoints in ``out`` to ``out/weights`` and
    ``recipe.json``; returns the files written."""
    from sgbot.imagine.imaginer import WEIGHT_FILES

    out = Path(out)
    dest = out / "weights"
    written = []
    info: dict[str, Any] = {
        "code_version": code_version(),
        "data_hash": data_hash,
        "recipe": (recipe or Recipe()).to_dict(),
        "files": {},
    }
    for stage, name in CHECKPOINTS.items():
        p = out / name
        if not p.exists():
            continue
        ck = load_checkpoint(p, _KIND[stage])
        if not ck.get("complete"):
            _say(log, f"[export] skip {p}: not complete (step {ck['step']} of {ck['total_steps']})")
            continue
        f = export_inference(ck, dest / WEIGHT_FILES[_KIND[stage]])
        written.append(str(f))
        info["files"][f.name] = {
            "kind": ck["kind"],
            "step": ck["step"],
            "data_hash": ck["data_hash"],
            "bytes": f.stat().st_size,
            "extra": ck.get("extra", {}),
            "final_loss": ck["history"][-1][1] if ck.get("history") else None,
        }
    if summary is not None:
        info["summary"] = {k: v for k, v in summary.items() if k != "exported"}
    if written:
        from sgbot.imagine.checkpoints import _atomic_bytes

        _atomic_bytes(json.dumps(info, indent=2, default=str).encode(), dest / "recipe.json")
        written.append(str(dest / "recipe.json"))
        _say(
            log,
            f"[export] {len(written) - 1} inference file(s) in {dest}; copy them to python/sgbot/weights/ to ship",
        )
    return written
