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
from dataclasses import replace
from pathlib import Path
from typing import Any

from sgbot.base.files import atomic_write_bytes
from sgbot.base.hashing import hash_json
from sgbot.base.version import code_version
from sgbot.data.loaders import manifest_table, records_hash, table_of
from sgbot.imagine.checkpoints import CheckpointError, export_inference, load_atlas, load_checkpoint
from sgbot.imagine.imaginer import WEIGHT_FILES
from sgbot.imagine.train.config import RECIPE_THREADS, RECIPE_WORKERS, Recipe
from sgbot.imagine.train.samples import PartialSet, canonical_instances, collect_partials, graph_sample
from sgbot.imagine.train.training import encode_clouds, train_atlas, train_graph
from sgbot.imagine.train.workers import Runner, summary_of

__all__ = [
    "STAGES",
    "CHECKPOINTS",
    "run_recipe",
]

STAGES = ("atlas", "prior", "graph", "dummy")
CHECKPOINTS = {
    "atlas": "atlas_shape.ckpt",
    "prior": "atlas_prior.ckpt",
    "graph": "graph.ckpt",
    "dummy": "graph_dummy.ckpt",
}
_KIND = {"atlas": "atlas-shape", "prior": "atlas-prior", "graph": "graph", "dummy": "graph-dummy"}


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
    workers: int = RECIPE_WORKERS,
    threads: int = RECIPE_THREADS,
    log: Callable[[str], None] | None = print,
) -> dict[str, Any]:
    """Run the recipe's ``stages`` on training ``records`` (SceneRecord-like) into ``out``.

    With ``workers=2`` (the default) the independent stages run side by side, each in its own process with
    ``threads`` torch threads: A in a worker while the main process cuts the partial clouds and
    trains B, then the dummy in a worker while the main process trains Graph-to-3D.  The small
    graph models gain little from a second thread, so two 1-thread processes use 2 cores far
    better than one 2-thread process.  Results are the same as with ``workers=1`` (every stage is a
    pure function of its data and seed).

    Args:
        records: training scenes.
        manifest: the dataset manifest (for the data hash and the table), if any.
        table: the table of records without ``record.table`` (default: the manifest's, else the
            world's default).
        restart: ignore existing checkpoints of the stages run.
        export: write ``out/weights`` at the end.
        workers: 1 or 2 processes.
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
    if workers not in (1, 2):
        raise ValueError(f"workers: expected 1 or 2, got {workers!r}")
    if not records:
        raise ValueError("records: no training scenes")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data_hash = records_hash(records, manifest)
    summary: dict[str, Any] = {}
    t_all = time.perf_counter()
    run = _Run(records, rc, out, data_hash, progress=progress, restart=restart, log=log)
    with Runner(workers, threads) as runner:
        run.autoencoders(runner, stages, summary)
        graph_stages = [s for s in ("graph", "dummy") if s in stages]
        if graph_stages:
            default_table = table if table is not None else manifest_table(manifest)
            run.graphs(runner, graph_stages, default_table, summary)
    summary["seconds"] = round(time.perf_counter() - t_all, 1)
    summary["jobs"] = workers  # "jobs": the field name recipe.json files (the shipped one too) have
    if export:
        summary["exported"] = export_weights(out, recipe=rc, data_hash=data_hash, summary=summary, log=log)
    return summary


class _Run:
    """The data of one :func:`run_recipe` call and its two phases: the auto-encoders (A, B),
    then the graph models (Graph-to-3D, the dummy) on their codes."""

    def __init__(
        self,
        records: Sequence[Any],
        rc: Recipe,
        out: Path,
        data_hash: str,
        *,
        progress: bool,
        restart: bool,
        log: Callable[[str], None] | None,
    ) -> None:
        self.records, self.rc, self.out, self.data_hash = records, rc, out, data_hash
        self.progress, self.restart, self.log = progress, restart, log
        self.instances = canonical_instances(records)
        self.keys = list(self.instances)
        self._partials: PartialSet | None = None

    def partials(self) -> PartialSet:
        """The initial-state partial clouds of the records, cut once and cached on disk."""
        if self._partials is None:
            key = hash_json([self.data_hash, self.rc.partial.to_dict()])
            cache = self.out / "cache" / "partials.npz"
            self._partials = PartialSet.load(cache, key=key)
            if self._partials is None:
                t = time.perf_counter()
                self._partials = collect_partials(self.records, self.rc.partial, progress=self.progress)
                self._partials.save(cache, key=key)
                _say(
                    self.log,
                    f"[prior] {len(self._partials)} partial clouds from the initial views in "
                    f"{time.perf_counter() - t:.0f} s (cached in {cache})",
                )
        return self._partials

    def autoencoders(self, runner: Runner, stages: Sequence[str], summary: dict[str, Any]) -> None:
        """A (beside, in a worker with ``workers=2``) and B (here)."""
        rc, out, log = self.rc, self.out, self.log
        pending = None
        if "atlas" in stages:
            _say(
                log,
                f"[atlas] A on {len(self.keys)} canonical instance clouds -> {out / CHECKPOINTS['atlas']}",
            )
            pending = runner.side(
                "atlas",
                dict(
                    clouds=[self.instances[k][1] for k in self.keys],
                    kind="atlas-shape",
                    config=rc.shape,
                    train=rc.shape_train,
                    path=out / CHECKPOINTS["atlas"],
                    data_hash=hash_json([self.data_hash, self.keys]),
                    progress=self.progress,
                    restart=self.restart,
                    extra={"instances": len(self.keys)},
                ),
            )
        if "prior" in stages:
            ps = self.partials()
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
                data_hash=hash_json([self.data_hash, rc.partial.to_dict()]),
                progress=self.progress,
                restart=self.restart,
                extra={"clouds": len(ps)},
            )
            summary["prior"] = summary_of(res)
        if pending is not None:
            summary["atlas"] = pending.result()

    def graph_samples(
        self, default_table: Any
    ) -> tuple[list[dict[str, Any]], dict[str, Any], tuple[int, int]]:
        """The Graph-to-3D samples of the records (alpha from A, beta from B), the ids of the A and
        B checkpoints they come from, and ``(objects, objects with an observed prior)``."""
        out, rc = self.out, self.rc
        a_path, b_path = out / CHECKPOINTS["atlas"], out / CHECKPOINTS["prior"]
        ids = {"atlas": _header_id(a_path, "atlas-shape"), "prior": _header_id(b_path, "atlas-prior")}
        A, _ = load_atlas(a_path, "atlas-shape")
        B, _ = load_atlas(b_path, "atlas-prior")
        t = time.perf_counter()
        codes, _ = encode_clouds(A, [self.instances[k][1] for k in self.keys], kind="atlas-shape", seed=0)
        alpha = {k: codes[i] for i, k in enumerate(self.keys)}
        ps = self.partials()
        fused = ps.select(fused=True)
        bcodes, scales = encode_clouds(B, [ps.cloud(i) for i in fused], kind="atlas-prior", seed=0)
        beta = {
            (ps.entries[i][0], ps.entries[i][1]): (bcodes[k], float(scales[k])) for k, i in enumerate(fused)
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
            for r in self.records
        ]
        n_obj = int(sum(s["obj_mask"].sum() for s in samples))
        n_prior = int(sum((s["obj_mask"] & s["has_prior"]).sum() for s in samples))
        _say(
            self.log,
            f"[graph] {len(samples)} goal graphs, {n_obj} objects ({n_prior} with an observed prior); "
            f"alpha/beta in {time.perf_counter() - t:.0f} s",
        )
        return samples, ids, (n_obj, n_prior)

    def graphs(
        self, runner: Runner, graph_stages: Sequence[str], default_table: Any, summary: dict[str, Any]
    ) -> None:
        """Graph-to-3D (here) and the dummy (beside, in a worker with ``workers=2``)."""
        rc, out = self.rc, self.out
        samples, ids, (n_obj, n_prior) = self.graph_samples(default_table)
        ghash = hash_json([self.data_hash, ids])

        def kwargs(stage: str) -> dict[str, Any]:
            return dict(
                samples=samples,
                config=replace(rc.graph, use_prior=(stage == "graph")),
                train=rc.graph_train,
                path=out / CHECKPOINTS[stage],
                data_hash=ghash,
                progress=self.progress,
                restart=self.restart,
                extra={"scenes": len(samples), "objects": n_obj, "with_prior": n_prior},
            )

        for stage in graph_stages:
            _say(
                self.log,
                f"[{stage}] Graph-to-3D{' (dummy, no beta)' if stage == 'dummy' else ''} -> "
                f"{out / CHECKPOINTS[stage]}",
            )
        pending = runner.side("graph", kwargs("dummy")) if "dummy" in graph_stages else None
        if "graph" in graph_stages:
            summary["graph"] = summary_of(train_graph(**kwargs("graph")))
        if pending is not None:
            summary["dummy"] = pending.result()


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
        atomic_write_bytes(
            dest / "recipe.json", json.dumps(info, indent=2, default=str).encode(), durable=True
        )
        written.append(str(dest / "recipe.json"))
        _say(
            log,
            f"[export] {len(written) - 1} inference file(s) in {dest}; copy them to python/sgbot/weights/ to ship",
        )
    return written
