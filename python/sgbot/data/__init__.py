"""Datasets: generation, the on-disk format, typed records and loaders.

    from sgbot.data import load_dataset
    ds = load_dataset(DIR)                         # ours (manifest.json) or the authors' layout (raw/)
    rec = ds.scene(ds.scene_ids("train")[0])       # SceneRecord
    rec.initial.views[0].frame()                   # a Frame (rgb, depth, seg, camera) for perception

* :func:`generate_dataset` (``sgbot dataset generate``) writes a dataset; :func:`record_of`
  turns an in-memory :class:`~sgbot.data.generate.GeneratedScene` into the same records.
* Records: :class:`SceneRecord`, :class:`ObjectRecord`, :class:`StateRecord`,
  :class:`ViewRecord` (:mod:`sgbot.data.records`); the format: :mod:`sgbot.data.format` and
  ``docs/dataset.md``.

Names load on first use, so importing this package does not import PyBullet or matplotlib.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "load_dataset": "dataset",
    "Dataset": "dataset",
    "SceneRecord": "records",
    "ObjectRecord": "records",
    "StateRecord": "records",
    "ViewRecord": "records",
    "compare_records": "records",
    "DEPTH_SCALE": "records",
    "record_of": "format",
    "write_scene": "format",
    "read_scene": "format",
    "encode_scene": "format",
    "commit_scene": "format",
    "instance_points": "format",
    "FORMAT_VERSION": "format",
    "GenerationConfig": "generate",
    "GeneratedScene": "generate",
    "GeneratedState": "generate",
    "generate_scene": "generate",
    "scene_name": "generate",
    "generate_dataset": "build",
    "GenerationSummary": "build",
    "load_authors_dataset": "authors",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
