"""Records for the later stages: the scenes of one split, read on access, and what goes with them.

:func:`load_records` opens a dataset (:func:`~sgbot.data.dataset.load_dataset`) and returns one
split as a :class:`RecordList` plus the manifest; training, the baselines, the evaluation and the
imagination's measurements all read their scenes through it.  :func:`table_of` and
:func:`manifest_table` say which table a record stands on; :func:`records_hash` identifies the
data a model was trained on.

Everything here works on *SceneRecord-like* objects (duck-typed: ``scene_id``, ``objects``,
``goal.boxes``, optionally ``table``), so records made in memory (:func:`sgbot.data.record_of`)
or built by hand (:mod:`sgbot.imagine.train.toy`) work as well as the ones read from disk.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sgbot.base.hashing import hash_json
from sgbot.data.dataset import load_dataset
from sgbot.scene.table import DEFAULT_TABLE, TableSpec

__all__ = ["RecordList", "load_records", "records_hash", "table_of", "manifest_table"]


class RecordList(Sequence):
    """The records of some scenes of a dataset, read on access and not kept: ``records[i]``
    reads scene ``scene_ids[i]`` afresh, so a pass over all scenes (whose images load lazily)
    holds one scene's images at a time, not the whole dataset's."""

    def __init__(self, dataset: Any, scene_ids: Sequence[str]) -> None:
        self.dataset = dataset
        self.scene_ids = list(scene_ids)

    def __len__(self) -> int:
        return len(self.scene_ids)

    def __getitem__(self, i: Any) -> Any:  # type: ignore[override]
        if isinstance(i, slice):
            return RecordList(self.dataset, self.scene_ids[i])
        return self.dataset.scene(self.scene_ids[i])

    def __iter__(self) -> Any:
        for sid in self.scene_ids:
            yield self.dataset.scene(sid)


def load_records(
    data_dir: str | os.PathLike[str], split: str | None = "train", *, allow_incomplete: bool = False
) -> tuple[RecordList, dict[str, Any]]:
    """The records of one split of the dataset at ``data_dir`` (a :class:`RecordList`) and its
    manifest.

    Raises:
        ValueError: naming ``data_dir`` when it is not a dataset or the split is empty.
    """
    ds = load_dataset(data_dir, allow_incomplete=allow_incomplete)
    ids = ds.scene_ids(split=split)
    if not ids:
        raise ValueError(f"data: the dataset {str(data_dir)!r} has no {split!r} scenes")
    return RecordList(ds, ids), dict(ds.manifest)


def _scene_ids(records: Sequence[Any]) -> list[str]:
    ids = getattr(records, "scene_ids", None)
    if isinstance(ids, list):
        return [str(i) for i in ids]
    return [str(r.scene_id) for r in records]


def records_hash(records: Sequence[Any], manifest: Mapping[str, Any] | None = None) -> str:
    """A hash of the training data: of the manifest (its checksums identify the files) and the
    scene ids used; without a manifest, of the scene ids, instances and goal boxes."""
    h = hashlib.sha256()
    if manifest:
        h.update(hash_json({k: v for k, v in manifest.items() if k != "complete"}).encode())
        h.update(",".join(_scene_ids(records)).encode())
    else:
        for r in records:
            h.update(str(r.scene_id).encode())
            for n in sorted(r.objects):
                h.update(f"{n}:{r.objects[n].instance};".encode())
            for n in sorted(r.goal.boxes):
                h.update(np.round(np.asarray(r.goal.boxes[n], dtype=np.float64), 6).tobytes())
    return h.hexdigest()


def table_of(record: Any, default: Any = None) -> Any:
    """The record's table (``record.table``), else ``default``, else the world's default table."""
    t = getattr(record, "table", None)
    if t is not None:
        return t
    if default is not None:
        return default
    return DEFAULT_TABLE


def manifest_table(manifest: Mapping[str, Any] | None) -> Any:
    """The TableSpec of a dataset manifest (``config.table``), or ``None``."""
    if not manifest:
        return None
    cfg = manifest.get("config", {})
    t = cfg.get("table") if isinstance(cfg, Mapping) else None
    return TableSpec.from_dict(t) if isinstance(t, Mapping) else None
