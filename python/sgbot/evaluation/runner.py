"""The benchmark loop: one result file per (method, scene), resumable, seeded, in parallel or on Ray.

:func:`run_benchmark` calls ``evaluate(scene_id, seed) -> SceneResult`` for every scene that has no
record yet and writes each record atomically to ``out/<method>/<scene_id>.json``
(:func:`sgbot.evaluation.results.result_path`), so a killed run resumes where it stopped and a
finished one is a no-op.  Every scene gets its own seed (:func:`scene_seed`: from the run's seed and
the scene id, not from the order or the worker), so a scene's numbers do not depend on which other
scenes ran, or where.  A scene whose evaluation raises is recorded with ``status: "error"`` and the
message (and skipped on resume unless ``retry_errors``); the run goes on.

:func:`scene_result_from_run` turns what the pipeline produced for one scene — the dataset record
(the truth), :class:`sgbot.pipeline.RunResult` (predicted moves, moves, timings) and the world after
execution (final poses and boxes) — into the :class:`~sgbot.evaluation.results.SceneResult`.

``evaluate`` must be picklable (a module-level function or a ``functools.partial`` of one) for
``workers > 1`` (spawned processes) and for Ray; the records are sent back and written here.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.evaluation.results import SceneResult, load_scene_result, result_path, save_scene_result

__all__ = ["scene_seed", "BenchmarkSummary", "run_benchmark", "scene_result_from_run"]

SceneFn = Callable[[str, int], SceneResult]


def scene_seed(seed: int, scene_id: str) -> int:
    """The seed of one scene: a 32-bit draw from ``SeedSequence([seed, crc32(scene_id)])``."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: expected an int >= 0, got {seed!r}")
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
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: expected an int >= 1, got {workers!r}")
    root = Path(out)
    paths = {s: result_path(root, method, s) for s in ids}  # checks the names
    seeds = {s: scene_seed(seed, s) for s in ids}
    t0 = time.perf_counter()
    summary = BenchmarkSummary(root, method, len(ids))
    todo = [s for s in ids if not resume or _needs_run(paths[s], retry_errors)]
    summary.skipped = [s for s in ids if s not in set(todo)]
    jobs = [(evaluate, method, s, seeds[s]) for s in todo]

    from tqdm import tqdm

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
        if use_ray or ray_address is not None:
            _run_ray(jobs, ray_address, finished)
        elif workers == 1 or len(jobs) <= 1:
            for job in jobs:
                finished(_one(job))
        else:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
                for r in pool.imap_unordered(_one, jobs, chunksize=1):
                    finished(r)
    finally:
        bar.close()
    summary.seconds = time.perf_counter() - t0
    return summary


def _run_ray(
    jobs: Sequence[tuple[SceneFn, str, str, int]],
    address: str | None,
    finished: Callable[[SceneResult], None],
) -> None:
    try:
        import ray
    except ImportError:
        raise ValueError(
            "ray: running on Ray needs Ray (pip install 'sgbot[ray]' or pip install ray)"
        ) from None
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {
            "include_dashboard": False,
            "log_to_driver": False,
            "ignore_reinit_error": True,
        }
        if address:
            kwargs["address"] = address
        ray.init(**kwargs)
        started = True
    try:
        task = ray.remote(_one)
        limit = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))  # bound the records held in memory
        queue, pending = list(jobs), {}
        while queue or pending:
            while queue and len(pending) < limit:
                job = queue.pop(0)
                pending[task.remote(job)] = job
            ready, _ = ray.wait(list(pending), num_returns=1)
            job = pending.pop(ready[0])
            try:
                r = ray.get(ready[0])
            except Exception as exc:  # the worker itself died
                r = _error_record(job[2], job[1], job[3], exc, 0.0)
            finished(r)
    finally:
        if started:
            ray.shutdown()


# ----------------------------------------------------------------------------- from a pipeline run


def _get(obj: Any, name: str, where: str) -> Any:
    if not hasattr(obj, name):
        raise ValueError(f"{where}: expected an attribute {name!r} ({type(obj).__name__} has none)")
    return getattr(obj, name)


def scene_result_from_run(
    record: Any,
    run: Any,
    world: Any,
    *,
    method: str,
    seed: int | None = None,
    split: str | None = None,
    initial_poses: Mapping[int, Any] | None = None,
    chamfer_points: int = 2048,
) -> SceneResult:
    """The record of one scene from the truth and what the pipeline did.

    Args:
        record: a dataset :class:`~sgbot.data.SceneRecord` (``objects`` with ``cls``, ``size`` and
            canonical ``points``; ``initial.poses``; ``goal.poses``, ``goal.boxes``,
            ``goal.on_table``; ``goal_spec``), or any object with those attributes.
        run: the :class:`sgbot.pipeline.RunResult`: ``execution.matches[node]["T"]`` (the first
            match on the initial observation: the predicted move ``T_goal_initial``; an object the
            executor judged already in place and never moved predicts the identity, the move it
            chose), ``execution.status``, ``execution.moves``, ``execution.steps`` (which nodes
            moved), ``seconds``.
        world: the world after execution: ``pose(node)`` (4x4), ``scene.box(node)`` (the mesh box)
            and ``table``.
        method: the method's name.
        initial_poses: the poses the run started from (default ``record.initial.poses``).
        chamfer_points: points per object of the chamfer clouds (farthest-point subsampled when
            the record holds more; 0 skips the chamfer distance).

    Objects whose goal is off the table (obstacles) go in ``removed``; ``extra`` keeps whether
    execution completed, its reason, and which removed objects ended parked.
    """
    from sgbot.evaluation.fidelity import chamfer_distance, scene_cloud
    from sgbot.evaluation.metrics import ObjectOutcome, evaluate_scene

    goal = _get(record, "goal", "record")
    initial = (
        initial_poses
        if initial_poses is not None
        else _get(_get(record, "initial", "record"), "poses", "record.initial")
    )
    execution = _get(run, "execution", "run")
    matches = getattr(execution, "matches", {}) or {}
    moved_nodes = {int(s.node) for s in getattr(execution, "steps", [])}
    on_table = getattr(goal, "on_table", {}) or {}
    status = getattr(execution, "status", {}) or {}
    objects = _get(record, "objects", "record")
    outcomes, removed = [], []
    for n in sorted(goal.poses):
        if not on_table.get(n, True):
            removed.append(int(n))
            continue
        obj = objects[n]
        if n not in moved_nodes and getattr(status.get(n), "state", None) == "placed":
            T_pred = np.eye(4)  # judged already in place: the move the method chose is no move
        elif n in matches and matches[n].get("T") is not None:
            T_pred = matches[n]["T"]
        else:
            T_pred = None
        outcomes.append(
            ObjectOutcome(
                node=int(n),
                cls=obj.cls,
                size=obj.size,
                T_world_initial=initial[n],
                T_world_goal=goal.poses[n],
                T_world_final=world.pose(n),
                T_goal_initial_pred=T_pred,
                goal_box=goal.boxes[n] if n in getattr(goal, "boxes", {}) else None,
                final_box=world.scene.box(n) if hasattr(world, "scene") else None,
                moved=n in moved_nodes,
            )
        )
    chamfer = None
    if chamfer_points and outcomes:
        rng_pts = {}
        for o in outcomes:
            pts = np.asarray(objects[o.node].points, dtype=np.float64)
            if len(pts) > chamfer_points:
                from sgbot.native.geometry import farthest_point_sample

                pts = pts[farthest_point_sample(pts, chamfer_points)]
            rng_pts[o.node] = pts
        chamfer = chamfer_distance(
            scene_cloud(rng_pts, {o.node: o.T_world_final for o in outcomes}),
            scene_cloud(rng_pts, {o.node: o.T_world_goal for o in outcomes}),
        )
    parked = [int(n) for n in removed if getattr(status.get(n), "state", None) == "parked"]
    return evaluate_scene(
        str(_get(record, "scene_id", "record")),
        method,
        outcomes,
        goal_graph=getattr(record, "goal_spec", None),
        table=getattr(world, "table", None),
        removed=removed,
        moves=int(getattr(execution, "moves", 0)),
        timings={k: float(v) for k, v in (getattr(run, "seconds", {}) or {}).items()},
        chamfer=chamfer,
        seed=seed,
        split=split if split is not None else getattr(record, "split", None),
        extra={
            "complete": bool(getattr(execution, "complete", False)),
            "reason": str(getattr(execution, "reason", "")),
            "removed_parked": parked,
        },
    )
