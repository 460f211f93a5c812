"""Reading a dataset folder: :func:`load_dataset` and :class:`Dataset`."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base.files import read_json
from sgbot.data.authors import load_authors_dataset
from sgbot.data.format import sha256
from sgbot.data.manifest import read_manifest
from sgbot.data.reader import read_scene, scene_is_complete
from sgbot.data.records import SceneRecord

__all__ = ["Dataset", "load_dataset"]

_SPLITS = ("train", "test")


class Dataset:
    """A generated dataset on disk (see :mod:`sgbot.data.format`).

    Attributes:
        root: the dataset folder.
        manifest: ``manifest.json`` (version, seed, config, counts, splits, checksums).
    """

    def __init__(
        self, root: str | os.PathLike[str], manifest: dict[str, Any], splits: dict[str, list[str]]
    ) -> None:
        self.root = Path(root)
        self.manifest = manifest
        self._splits = splits
        self._points: dict[str, np.ndarray] = {}
        self._split_of = {sid: s for s, ids in splits.items() for sid in ids}

    def scene_ids(self, split: str | None = None) -> list[str]:
        """Scene ids in index order, of one split (``"train"`` / ``"test"``) or all (``None``)."""
        if split is None:
            return sorted(self._split_of)
        if split not in self._splits and split not in _SPLITS:
            raise ValueError(f"split: expected 'train', 'test' or None, got {split!r}")
        return sorted(self._splits.get(split, []))

    def scene(self, scene_id: str) -> SceneRecord:
        """The record of one scene (images and point clouds load on first use)."""
        if scene_id not in self._split_of:
            raise ValueError(
                f"scene_id: {scene_id!r} is not in the dataset {str(self.root)!r} "
                f"({len(self._split_of)} scenes, e.g. {self.scene_ids()[:3]})"
            )
        return read_scene(self.root / "scenes" / scene_id, root=self.root, points_cache=self._points)

    def scenes(self, split: str | None = None) -> Iterator[SceneRecord]:
        for sid in self.scene_ids(split):
            yield self.scene(sid)

    def __len__(self) -> int:
        return len(self._split_of)

    def __iter__(self) -> Iterator[SceneRecord]:
        return self.scenes()

    def __contains__(self, scene_id: object) -> bool:
        return scene_id in self._split_of

    def verify(self) -> list[str]:
        """Problems found by checking every file against the manifest's SHA-256 sums (empty when
        the dataset is intact)."""
        problems = []
        for rel, want in self.manifest.get("checksums", {}).items():
            p = self.root / rel
            try:
                got = sha256(p.read_bytes())
            except OSError as exc:
                problems.append(f"{rel}: cannot read ({exc.strerror or exc})")
                continue
            if got != want:
                problems.append(f"{rel}: checksum differs from the manifest")
        return problems

    def __repr__(self) -> str:
        counts = {s: len(v) for s, v in self._splits.items()}
        return f"Dataset({str(self.root)!r}, {counts})"


def load_dataset(path: str | os.PathLike[str], *, allow_incomplete: bool = False) -> Dataset:
    """Open a dataset folder: one written by ``sgbot dataset generate`` (``manifest.json``), or
    the authors' released SG-Bot layout (a ``raw/`` folder; :mod:`sgbot.data.authors`).

    Args:
        allow_incomplete: open an interrupted generation too (only its finished scenes).

    Raises:
        ValueError: naming ``path`` when it is not a dataset (or is incomplete).
    """
    root = Path(path)
    if not root.is_dir():
        raise ValueError(f"path: {str(root)!r} is not a folder")
    if not (root / "manifest.json").exists() and (root / "raw").is_dir():
        return load_authors_dataset(root)
    manifest = read_manifest(root)
    if manifest.get("complete"):
        splits = {s: list(v) for s, v in manifest.get("splits", {}).items()}
        return Dataset(root, manifest, splits)
    if not allow_incomplete:
        raise ValueError(
            f"path: the dataset in {str(root)!r} is incomplete (its generation was interrupted); "
            "run the same `sgbot dataset generate` again to resume it, or pass allow_incomplete=True"
        )
    splits = {s: [] for s in _SPLITS}
    scenes = root / "scenes"
    for folder in sorted(scenes.iterdir()) if scenes.is_dir() else []:
        if folder.name.startswith(".") or not scene_is_complete(folder):
            continue
        doc = read_json(folder / "scene.json")
        splits.setdefault(doc["split"], []).append(doc["scene_id"])
    return Dataset(root, manifest, splits)
