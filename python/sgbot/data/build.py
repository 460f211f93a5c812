"""Generating a whole dataset: :func:`generate_dataset` (local processes or Ray tasks).

One scene per task; a scene depends only on ``(config, index)``, so the result does not depend
on the number of workers, on the order the scenes finish or on interruptions: a killed run is
resumed by running it again with the same settings (finished scene folders are kept, the rest
are made), and the files come out byte-identical to an uninterrupted run.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sgbot.base.checks import as_int, as_int_or_none
from sgbot.base.parallel import ray_map
from sgbot.data.generate import GenerationConfig, generate_scene, make_library, scene_name, split_of
from sgbot.data.manifest import finalize, read_manifest, write_manifest_stub
from sgbot.data.reader import scene_is_complete
from sgbot.data.writer import commit_scene, encode_scene

__all__ = ["GenerationSummary", "generate_dataset", "prepare_output"]

_OURS = {
    "manifest.json",
    "scenes",
    "objects",
    "classes.txt",
    "relationships.txt",
    "relationships_train.json",
    "relationships_test.json",
    "obj_boxes_train.json",
    "obj_boxes_test.json",
}
_LIBRARIES: dict[tuple[Any, ...], Any] = {}


@dataclass(frozen=True)
class GenerationSummary:
    """What :func:`generate_dataset` did.

    Attributes:
        root: the dataset folder.
        total: scenes in the dataset; generated: scenes made by this run; skipped: scenes found
            finished on disk; complete: every scene is on disk and the manifest is final.
        seconds: wall-clock time of this run (never written into the dataset).
    """

    root: Path
    total: int
    generated: int
    skipped: int
    complete: bool
    seconds: float

    @property
    def rate(self) -> float:
        """Scenes generated per second by this run."""
        return self.generated / self.seconds if self.seconds > 0 else 0.0


def _library(config: GenerationConfig) -> Any:
    key = (
        config.instances,
        config.library_seed,
        config.objects,
        config.prefer_external,
        config.vhacd_resolution,
        config.colours,
    )
    if key not in _LIBRARIES:
        _LIBRARIES[key] = make_library(config)
    return _LIBRARIES[key]


def _make_files(config_dict: Mapping[str, Any], index: int, split: str) -> dict[str, bytes]:
    config = GenerationConfig.from_dict(config_dict)
    g = generate_scene(config, index, library=_library(config), split=split)
    return encode_scene(g, points=config.points)


def _local_task(job: tuple[dict[str, Any], int, str, str]) -> tuple[int, str | None]:
    """Worker process: make one scene and write it; returns (index, error message or None)."""
    config_dict, index, split, root = job
    try:
        commit_scene(root, _make_files(config_dict, index, split))
    except Exception as exc:  # reported by the parent with the scene's name
        return index, f"{type(exc).__name__}: {exc}"
    return index, None


def prepare_output(out: str | os.PathLike[str], config: GenerationConfig) -> tuple[Path, bool]:
    """Check that ``out`` can hold this dataset: a new or empty folder, or an earlier
    (possibly interrupted) generation with the same config.  Returns ``(root, complete)``.

    Raises:
        ValueError: naming ``out`` when it cannot be written, holds other files, or holds a
            dataset made with other settings.
    """
    root = Path(out)
    try:
        root.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=root)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ValueError(f"out: cannot write into {str(root)!r}: {exc.strerror or exc}") from None
    if not (root / "manifest.json").exists():
        foreign = sorted(p.name for p in root.iterdir() if p.name not in _OURS and not p.name.startswith("."))
        if foreign:
            raise ValueError(
                f"out: {str(root)!r} is not empty and holds no sgbot dataset "
                f"(found {', '.join(foreign[:5])}); choose a new or empty folder"
            )
        return root, False
    manifest = read_manifest(root)
    old = dict(manifest.get("config", {}))
    try:  # settings added after a dataset was written take their defaults
        old = GenerationConfig.from_dict(old).to_dict()
    except (ValueError, TypeError):
        pass
    new = config.to_dict()
    if old != new:
        diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        detail = ", ".join(f"{k}: {old.get(k)!r} on disk, {new.get(k)!r} now" for k in diff[:6])
        raise ValueError(
            f"out: {str(root)!r} holds a dataset generated with other settings ({detail}); "
            "use the same settings to resume it, or choose another folder"
        )
    return root, bool(manifest.get("complete"))


def generate_dataset(
    out: str | os.PathLike[str],
    config: GenerationConfig,
    *,
    workers: int = 1,
    progress: bool = True,
    ray_address: str | None = None,
    use_ray: bool = False,
    stop_after: int | None = None,
    verify: bool = False,
    on_scene: Callable[[int], None] | None = None,
) -> GenerationSummary:
    """Generate (or resume) the dataset ``config`` describes into the folder ``out``.

    Args:
        workers: local worker processes (>= 1; 1 runs in this process).
        progress: show a tqdm progress bar on standard error.
        use_ray, ray_address: run one Ray task per scene instead (``ray_address`` None starts or
            joins a local Ray instance; otherwise e.g. ``"auto"`` or ``"ray://host:10001"``);
            the scenes are sent back and written here.
        stop_after: stop after this many new scenes (a staged run; the dataset stays
            incomplete and resumable).
        verify: re-check the SHA-256 of every finished scene's images before skipping it
            (otherwise sizes are checked).
        on_scene: called with each finished scene index (in this process).

    Raises:
        ValueError: for bad arguments or an unusable ``out`` (see :func:`prepare_output`).
        RuntimeError: naming the scene, when a scene cannot be generated.
    """
    if not isinstance(config, GenerationConfig):
        raise ValueError(f"config: expected a GenerationConfig, got {type(config).__name__}")
    as_int(workers, "workers", minimum=1)
    as_int_or_none(stop_after, "stop_after", minimum=0)
    t0 = time.perf_counter()
    root, complete = prepare_output(out, config)
    if config.objects is not None:
        _library(config)  # load the external manifest here: its errors come before any worker starts
    scenes_dir = root / "scenes"
    ids = [scene_name(i) for i in range(config.scenes)]
    if complete and all(scene_is_complete(scenes_dir / s, verify=verify) for s in ids):
        return GenerationSummary(root, config.scenes, 0, config.scenes, True, time.perf_counter() - t0)
    todo = _start(root, config, ids, verify)
    skipped = config.scenes - len(todo)
    if stop_after is not None:
        todo = todo[:stop_after]
    splits = split_of(config)
    cfg = config.to_dict()

    from tqdm import tqdm  # deferred: tqdm only for a run

    bar = tqdm(
        total=config.scenes,
        initial=skipped,
        unit="scene",
        desc="scenes",
        disable=not progress,
        dynamic_ncols=True,
        smoothing=0.1,
    )
    done = 0
    try:

        def finished(index: int) -> None:
            nonlocal done
            done += 1
            bar.update(1)
            if on_scene is not None:
                on_scene(index)

        if use_ray or ray_address is not None:
            _run_ray(root, cfg, todo, splits, ray_address, finished)
        else:
            _run_local(root, cfg, todo, splits, workers, finished)
    finally:
        bar.close()
    complete = (
        all(scene_is_complete(scenes_dir / s) for s in ids) if done + skipped >= config.scenes else False
    )
    if complete:
        finalize(root, config, ids)
    return GenerationSummary(root, config.scenes, done, skipped, complete, time.perf_counter() - t0)


def _start(root: Path, config: GenerationConfig, ids: list[str], verify: bool) -> list[int]:
    """Mark the dataset as being generated, clear what a killed run left and return the indices
    of the scenes still to make."""
    scenes_dir = root / "scenes"
    write_manifest_stub(root, config)
    scenes_dir.mkdir(exist_ok=True)
    for leftover in scenes_dir.glob(".*"):  # temporary folders of a killed run
        shutil.rmtree(leftover, ignore_errors=True) if leftover.is_dir() else leftover.unlink(missing_ok=True)
    return [i for i, s in enumerate(ids) if not scene_is_complete(scenes_dir / s, verify=verify)]


def _check(result: tuple[int, str | None]) -> None:
    index, error = result
    if error is not None:
        raise RuntimeError(f"scene {scene_name(index)} (index {index}) failed: {error}")


def _ray_scene(config_dict: Mapping[str, Any], index: int, split: str) -> dict[str, bytes]:
    return _make_files(config_dict, index, split)


def _run_ray(
    root: Path,
    cfg: dict[str, Any],
    todo: list[int],
    splits: Mapping[int, str],
    address: str | None,
    finished: Callable[[int], None],
) -> None:
    """One Ray task per scene (:func:`sgbot.base.parallel.ray_map`); the files come back and are
    written here."""

    def done(args: tuple[Any, ...], files: Any, error: Exception | None) -> None:
        index = args[1]
        if error is not None:
            raise RuntimeError(f"scene {scene_name(index)} (index {index}) failed in Ray: {error}")
        commit_scene(root, files)
        finished(index)

    calls = [(cfg, i, splits[i]) for i in todo]
    ray_map(_ray_scene, calls, done, address=address, needed_by="the --ray option")


def _run_local(
    root: Path,
    cfg: dict[str, Any],
    todo: list[int],
    splits: Mapping[int, str],
    workers: int,
    finished: Callable[[int], None],
) -> None:
    """The scenes in this process (``workers == 1``) or in a pool of spawned worker processes."""
    if workers == 1 or len(todo) <= 1:
        for i in todo:
            _check(_local_task((cfg, i, splits[i], str(root))))
            finished(i)
        return
    ctx = mp.get_context("spawn")
    with ctx.Pool(min(workers, len(todo))) as pool:
        jobs = [(cfg, i, splits[i], str(root)) for i in todo]
        for index, error in pool.imap_unordered(_local_task, jobs, chunksize=1):
            _check((index, error))
            finished(index)
