"""Result files: where a run keeps each record, writing them atomically, and reading them back.

One file per (method, scene), ``root/<method>/<scene_id>.json`` (:func:`result_path`), written
atomically (:func:`save_scene_result`; readers and a killed run never see half a file) and
checked before it is written; :func:`load_results` reads every ``*.json`` under a folder
(recursively) whose ``"schema"`` is one of ours and ignores other JSON files.  The records and
their JSON schema are :mod:`sgbot.evaluation.records`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sgbot.base.files import atomic_write_text
from sgbot.evaluation.records import FIDELITY_SCHEMA, SCENE_SCHEMA, FidelityRecord, SceneResult

__all__ = [
    "result_path",
    "save_scene_result",
    "load_scene_result",
    "save_fidelity",
    "LoadedResults",
    "load_results",
]


def result_path(root: str | os.PathLike[str], method: str, scene_id: str) -> Path:
    """Where a run keeps one record: ``root/<method>/<scene_id>.json``."""
    for name, v in (("method", method), ("scene_id", scene_id)):
        if not v or "/" in v or "\\" in v or v in (".", ".."):
            raise ValueError(f"{name}: expected a plain file name part, got {v!r}")
    return Path(root) / method / f"{scene_id}.json"


def save_scene_result(result: SceneResult, path: str | os.PathLike[str]) -> Path:
    """Write a record atomically (a temporary file, then ``os.replace``); creates the folder."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    SceneResult.from_dict(result.to_dict(), where=str(p))  # never write what cannot be read back
    return atomic_write_text(p, result.to_json(), make_parents=False)


def save_fidelity(record: FidelityRecord, path: str | os.PathLike[str]) -> Path:
    """Write a fidelity record atomically; creates the folder."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(p, record.to_json(), make_parents=False)


def _read_json(path: Path) -> Any:
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON: {exc}") from None


def load_scene_result(path: str | os.PathLike[str]) -> SceneResult:
    """Read one scene record (``ValueError`` naming the file if it breaks the schema)."""
    p = Path(path)
    return SceneResult.from_dict(_read_json(p), where=str(p))


@dataclass
class LoadedResults:
    """Everything :func:`load_results` found: scene records (sorted by method, scene) and
    fidelity records by method."""

    scenes: list[SceneResult]
    fidelity: dict[str, FidelityRecord]
    files: int

    @property
    def methods(self) -> list[str]:
        return sorted({r.method for r in self.scenes} | set(self.fidelity))


def load_results(root: str | os.PathLike[str]) -> LoadedResults:
    """Read every scene and fidelity record under ``root`` (recursively; other JSON is skipped).

    Raises ``ValueError`` when ``root`` is not a folder, when it holds no scene record, when a
    file breaks the schema, or when two files hold the same (method, scene_id).
    """
    base = Path(root)
    if not base.is_dir():
        raise ValueError(f"RESULTS_DIR: {str(base)!r} is not a folder")
    scenes: dict[tuple[str, str], tuple[Path, SceneResult]] = {}
    fidelity: dict[str, FidelityRecord] = {}
    files = 0
    for p in sorted(base.rglob("*.json")):
        if not p.is_file():
            continue
        data = _read_json(p)
        schema = data.get("schema") if isinstance(data, Mapping) else None
        if schema == SCENE_SCHEMA:
            r = SceneResult.from_dict(data, where=str(p))
            key = (r.method, r.scene_id)
            if key in scenes:
                raise ValueError(f"{p}: method {r.method!r} scene {r.scene_id!r} is also in {scenes[key][0]}")
            scenes[key] = (p, r)
            files += 1
        elif schema == FIDELITY_SCHEMA:
            f = FidelityRecord.from_dict(data, where=str(p))
            if f.method in fidelity:
                raise ValueError(f"{p}: a second fidelity record for method {f.method!r}")
            fidelity[f.method] = f
            files += 1
    if not scenes:
        raise ValueError(
            f'RESULTS_DIR: no scene result files (JSON with "schema": {SCENE_SCHEMA!r}) under {str(base)!r}'
        )
    return LoadedResults([scenes[k][1] for k in sorted(scenes)], fidelity, files)
