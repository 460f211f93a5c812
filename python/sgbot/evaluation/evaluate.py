"""``sgbot evaluate``: every method on the same dataset scenes, one result record per (method, scene).

:func:`run_evaluation` runs methods (:data:`~sgbot.evaluation.methods.METHODS`) over the scenes of
a split with :func:`sgbot.evaluation.runner.run_benchmark` (resumable: a scene with a record is
skipped; seeded per scene; local processes or Ray), each scene by
:func:`sgbot.evaluation.scene.evaluate_dataset_scene`, and summarises each method
(:func:`sgbot.evaluation.summary.summarise`).  Every method is checked before any scene runs:
missing weights or a missing checkpoint raise
:class:`~sgbot.evaluation.methods.MethodUnavailable` naming the file and the command that makes
it.  How everything is run is one :class:`~sgbot.evaluation.methods.EvaluationSettings`.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from sgbot.data.dataset import load_dataset
from sgbot.evaluation.context import EvaluationContext
from sgbot.evaluation.methods import METHODS, EvaluationSettings, check_method
from sgbot.evaluation.results import load_scene_result, result_path
from sgbot.evaluation.runner import BenchmarkSummary, run_benchmark
from sgbot.evaluation.scene import evaluate_dataset_scene
from sgbot.evaluation.summary import MethodSummary, summarise

__all__ = ["EvaluationRun", "run_evaluation", "summary_line"]


@dataclass
class EvaluationRun:
    """What :func:`run_evaluation` did.

    Attributes:
        out: the results folder. data: the dataset folder. split: the split (``None``: all).
        scene_ids: the scenes evaluated. benchmarks: ``{method: BenchmarkSummary}``.
        summaries: ``{method: MethodSummary}`` over the records of ``scene_ids`` (this run's
            and earlier ones'). lines: one summary line per method.
    """

    out: Path
    data: Path
    split: str | None
    scene_ids: list[str]
    benchmarks: dict[str, BenchmarkSummary] = field(default_factory=dict)
    summaries: dict[str, MethodSummary | None] = field(default_factory=dict)
    lines: dict[str, str] = field(default_factory=dict)


def summary_line(method: str, summary: MethodSummary, bench: BenchmarkSummary | None = None) -> str:
    """One line about a method: scenes, errors, t_f, R_f, success rates, constraint accuracy,
    moves and seconds per scene (a :class:`~sgbot.evaluation.summary.MethodSummary`)."""

    def pct(v: float | None) -> str:
        return "n/a" if v is None else f"{100 * v:.1f} %"

    def num(v: float | None, scale: float = 1.0, unit: str = "", digits: int = 2) -> str:
        return "n/a" if v is None else f"{v * scale:.{digits}f}{unit}"

    s = summary
    head = f"{method}: {s.scenes} scene(s)"
    if bench is not None:
        head += f" ({len(bench.written)} run now, {len(bench.skipped)} resumed)"
    if s.errors:
        head += f", {s.errors} error(s)"
    return (
        f"{head}; t_f {num(s['t_f'], 100, ' cm')}, R_f {num(s['R_f'], 1, ' rad')}, "
        f"IoU>0.25 {pct(s['success_25'])}, IoU>0.5 {pct(s['success_50'])}, "
        f"constraints {pct(s.constraint_accuracy)}, moves {num(s.moves, 1, '', 1)}, "
        f"{num(s.seconds, 1, ' s', 1)}/scene"
    )


def _check_methods(methods: list[str]) -> None:
    if not methods:
        raise ValueError(f"methods: expected at least one of {', '.join(METHODS)}")
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ValueError(
            f"method: unknown method(s) {', '.join(map(repr, bad))}; known: {', '.join(METHODS)}"
        )
    if len(set(methods)) != len(methods):
        raise ValueError(f"methods: each method once, got {methods}")


def _scene_ids(
    data: str | os.PathLike[str], settings: EvaluationSettings, context: EvaluationContext
) -> list[str]:
    """The scenes of the run (the dataset is opened here and kept in ``context``)."""
    try:
        ds = load_dataset(data)
    except ValueError as exc:
        raise ValueError(f"data: {exc}") from None
    context.datasets[os.path.abspath(os.fspath(data))] = ds
    split = settings.split
    ids = ds.scene_ids(split)
    if not ids:
        counts = ", ".join(f"{s}: {len(ds.scene_ids(s))}" for s in ("train", "test"))
        raise ValueError(f"split: the dataset {str(ds.root)!r} has no {split or 'any'} scenes ({counts})")
    return ids if settings.scenes is None else ids[: settings.scenes]


def run_evaluation(
    data: str | os.PathLike[str],
    methods: Sequence[str],
    out: str | os.PathLike[str],
    settings: EvaluationSettings | None = None,
    *,
    log: Callable[[str], None] | None = None,
) -> EvaluationRun:
    """Evaluate ``methods`` on the scenes of ``settings.split`` of the dataset ``data`` into ``out``.

    Records go to ``out/<method>/<scene_id>.json`` (:func:`sgbot.evaluation.results.result_path`);
    a scene that already has a record is skipped (``settings.resume``).  Every method is checked
    before any scene runs.

    Args:
        data: the dataset folder (:func:`sgbot.data.load_dataset`).
        methods: names of :data:`~sgbot.evaluation.methods.METHODS` (each once).
        out: the results folder.
        settings: how every method is run and which scenes (default: ``EvaluationSettings()``);
            its ``method`` is set to each of ``methods`` in turn.  With ``settings.images``
            (e.g. :func:`~sgbot.evaluation.methods.images_folder` of ``out``) the workers write
            the fidelity renders (on Ray, that folder must be on a shared filesystem).
        log: called with each method's summary line (e.g. ``print``).

    Raises:
        ValueError: an unknown or repeated method, a folder that is not a dataset, a split with
            no scenes. MethodUnavailable: a method's weights or checkpoint are missing.
    """
    settings = EvaluationSettings() if settings is None else settings
    if not isinstance(settings, EvaluationSettings):
        raise ValueError(f"settings: expected EvaluationSettings, got {type(settings).__name__}")
    methods = list(methods)
    _check_methods(methods)
    all_settings = [dataclasses.replace(settings, method=m) for m in methods]
    context = EvaluationContext()
    ids = _scene_ids(data, settings, context)
    for s in all_settings:
        check_method(s, context)
    run = EvaluationRun(Path(out), Path(data), settings.split, ids)
    for s in all_settings:
        fn = functools.partial(evaluate_dataset_scene, s, os.fspath(data), context=context)
        bench = run_benchmark(
            ids,
            fn,
            out,
            method=s.method,
            seed=s.seed,
            resume=s.resume,
            retry_errors=s.retry_errors,
            workers=s.workers,
            progress=s.progress,
            use_ray=s.use_ray,
            ray_address=s.ray_address,
        )
        records = [load_scene_result(p) for p in (result_path(out, s.method, i) for i in ids) if p.is_file()]
        summary = summarise(records)[0] if records else None
        run.benchmarks[s.method] = bench
        run.summaries[s.method] = summary
        line = summary_line(s.method, summary, bench) if summary is not None else f"{s.method}: no records"
        run.lines[s.method] = line
        if log is not None:
            log(line)
    return run
