"""The benchmark loop: one result file per (method, scene), resumable, seeded, in parallel or on Ray
(:func:`sgbot.base.parallel.ray_map`).

:func:`run_benchmark` calls ``evaluate(scene_id, seed) -> SceneResult`` for every scene that has no
record yet and writes each record atomically to ``out/<method>/<scene_id>.json``
(:func:`sgbot.evaluation.results.result_path`), so a killed run resumes where it stopped and a
finished one is a no-op.  Every scene gets its own seed (:func:`scene_seed`: from the run's seed and
the scene id, not from the order or the worker), so a scene's numbers do not depend on which other
scenes ran, or where.  A scene whose evaluation raises is recorded with ``status: "error"`` and the
message (and skipped on resume unless ``retry_errors``); the run goes on.

``evaluate`` must be picklable (a module-level function or a ``functools.partial`` of one) for
``workers > 1`` (spawned processes) and for Ray; the records are sent back and written here.
"""

from __future__ import annotations

import multiprocessing as mp
import time
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sgbot.base.checks import as_int
from sgbot.base.parallel import ray_map
from sgbot.evaluation.records import SceneResult
from sgbot.evaluation.results import load_scene_result, result_path, save_scene_result

__all__ = ["scene_seed", "BenchmarkSummary", "run_benchmark"]

SceneFn = Callable[[str, int], SceneResult]


def scene_seed(seed: int, scene_id: str) -> int:
    """The seed of one scene: a 32-bit draw from ``SeedSequence([seed, crc32(scene_id)])``."""
    as_int(seed, "seed", minimum=0)
    return int(np.random.SeedSequence([int(seed), zlib.crc32(scene_id.encode("utf-8"))]).generate_state(1)[0])


@dataclass
class BenchmarkSummary:
    """What :func:`run_benchmark` did.

    Attributes:
        out: the results folder. method: the method's name. total: scenes asked for.
        written: records written now. skipped: records that were already there.
        errors: scene ids recorded with ``status: "error"`` now. seconds: wall time.
    """

    out: Path
    method: str
    total: int
    written: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    seconds: float = 0.0


def _error_record(scene_id: str, method: str, seed: int, exc: BaseException, seconds: float) -> SceneResult:
    return SceneResult(
        scene_id=scene_id,
        method=method,
        seed=seed,
        status="error",
        error=f"{type(exc).__name__}: {exc}",
        timings={"total": seconds},
    )


def _one(job: tuple[SceneFn, str, str, int]) -> SceneResult:
    """Evaluate one scene; any exception becomes an error record (runs in workers too)."""
    evaluate, method, scene_id, seed = job
    t0 = time.perf_counter()
    try:
        r = evaluate(scene_id, seed)
        if not isinstance(r, SceneResult):
            raise TypeError(f"evaluate returned {type(r).__name__}, expected a SceneResult")
        if r.scene_id != scene_id or r.method != method:
            raise ValueError(
                f"evaluate returned the record of ({r.method!r}, {r.scene_id!r}), "
                f"expected ({method!r}, {scene_id!r})"
            )
    except Exception as exc:  # recorded, and the run goes on
        return _error_record(scene_id, method, seed, exc, time.perf_counter() - t0)
    if r.seed is None:
        r.seed = seed
    r.timings.setdefault("total", time.perf_counter() - t0)
    return r


def _ray_record(
    job: tuple[SceneFn, str, str, int], r: SceneResult | None, exc: Exception | None
) -> SceneResult:
    """What a Ray task returned, or an error record when its worker itself died."""
    if exc is not None:
        return _error_record(job[2], job[1], job[3], exc, 0.0)
    assert r is not None
    return r


def _needs_run(path: Path, retry_errors: bool) -> bool:
    if not path.is_file():
        return True
    try:
        old = load_scene_result(path)
    except ValueError:
        return True  # unreadable (not written by us, or a foreign edit): evaluate again
    return retry_errors and old.status == "error"


def run_benchmark(
    scene_ids: Iterable[str],
    evaluate: SceneFn,
    out: str | Path,
    *,
    method: str,
    seed: int = 0,
    resume: bool = True,
    retry_errors: bool = False,
    workers: int = 1,
    progress: bool = True,
    use_ray: bool = False,
    ray_address: str | None = None,
) -> BenchmarkSummary:
    """Evaluate ``method`` on every scene and write one record per scene.

    Args:
        scene_ids: the scenes (e.g. ``load_dataset(DIR).scene_ids("test")``).
        evaluate: ``(scene_id, seed) -> SceneResult`` with ``method`` and ``scene_id`` set.
        out: the results folder (created).
        method: the method's name (the records' sub-folder).
        seed: the run's seed; each scene gets :func:`scene_seed`.
        resume: skip scenes that already have a readable record (else evaluate them all again).
        retry_errors: on resume, evaluate again the scenes recorded with ``status: "error"``.
        workers: local processes (>= 1; 1 runs here).
        progress: a tqdm progress bar on standard error.
        use_ray, ray_address: one Ray task per scene (``ray_address`` None starts or joins a local
            Ray; e.g. ``"auto"``); needs ``pip install 'sgbot[ray]'``.
    """
    ids = list(scene_ids)
    if len(set(ids)) != len(ids):
        raise ValueError("scene_ids: the same scene appears twice")
    if not callable(evaluate):
        raise ValueError(f"evaluate: expected a callable (scene_id, seed) -> SceneResult, got {evaluate!r}")
    workers = as_int(workers, "workers", minimum=1)
    root = Path(out)
    paths = {s: result_path(root, method, s) for s in ids}  # checks the names
    seeds = {s: scene_seed(seed, s) for s in ids}
    t0 = time.perf_counter()
    summary = BenchmarkSummary(root, method, len(ids))
    todo = [s for s in ids if not resume or _needs_run(paths[s], retry_errors)]
    summary.skipped = [s for s in ids if s not in set(todo)]
    jobs = [(evaluate, method, s, seeds[s]) for s in todo]

    from tqdm import tqdm  # deferred: tqdm loads when a run starts

    bar = tqdm(
        total=len(ids),
        initial=len(summary.skipped),
        unit="scene",
        desc=method,
        disable=not progress,
        dynamic_ncols=True,
        smoothing=0.1,
    )

    def finished(r: SceneResult) -> None:
        save_scene_result(r, paths[r.scene_id])
        summary.written.append(r.scene_id)
        if r.status == "error":
            summary.errors.append(r.scene_id)
        bar.update(1)

    try:
        _run_jobs(
            jobs, finished, workers=workers, use_ray=use_ray or ray_address is not None, address=ray_address
        )
    finally:
        bar.close()
    summary.seconds = time.perf_counter() - t0
    return summary


def _run_jobs(
    jobs: list[tuple[SceneFn, str, str, int]],
    finished: Callable[[SceneResult], None],
    *,
    workers: int,
    use_ray: bool,
    address: str | None,
) -> None:
    """Evaluate the jobs here, in local worker processes or as Ray tasks; ``finished`` gets each
    record here as it comes."""
    if use_ray:
        ray_map(
            _one,
            [(job,) for job in jobs],
            lambda a, r, exc: finished(_ray_record(a[0], r, exc)),
            address=address,
        )
    elif workers == 1 or len(jobs) <= 1:
        for job in jobs:
            finished(_one(job))
    else:
        with mp.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
            for r in pool.imap_unordered(_one, jobs, chunksize=1):
                finished(r)
