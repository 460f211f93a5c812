"""The dataset: generation, the on-disk format, typed records and loaders.

    from sgbot.data import load_dataset
    ds = load_dataset(DIR)                         # ours (manifest.json) or the authors' layout (raw/)
    rec = ds.scene(ds.scene_ids("train")[0])       # SceneRecord
    rec.initial.views[0].frame()                   # a Frame (rgb, depth, seg, camera) for observation (sgbot.observe)

* Generation: :func:`generate_dataset` (``sgbot dataset generate``; :mod:`sgbot.data.build`)
  writes a dataset of :func:`generate_scene` scenes (:mod:`sgbot.data.generate`, with
  :mod:`~sgbot.data.sampling` and :mod:`~sgbot.data.goal_state`); :func:`record_of` turns an
  in-memory :class:`~sgbot.data.generate.GeneratedScene` into the same records.
* The format: :mod:`sgbot.data.format` (layout and constants), :mod:`~sgbot.data.writer`,
  :mod:`~sgbot.data.reader`, :mod:`~sgbot.data.manifest`, PNG and EXR codecs, and
  ``docs/dataset.md``; the authors' released layout: :mod:`~sgbot.data.authors`.
* Records: :class:`SceneRecord`, :class:`ObjectRecord`, :class:`StateRecord`,
  :class:`ViewRecord` (:mod:`sgbot.data.records`); :func:`load_records` (one split, read on
  access, :mod:`sgbot.data.loaders`) is what training, the baselines and the evaluation read.

May import :mod:`sgbot.base`, :mod:`sgbot.native`, :mod:`sgbot.scene`, :mod:`sgbot.graph` and
:mod:`sgbot.sim`.  Names load on first use, so importing this package does not import PyBullet
or matplotlib.
"""

from __future__ import annotations

from sgbot.base.lazy import lazy_exports

_EXPORTS = {
    "load_dataset": "dataset",
    "Dataset": "dataset",
    "load_records": "loaders",
    "RecordList": "loaders",
    "SceneRecord": "records",
    "ObjectRecord": "records",
    "StateRecord": "records",
    "ViewRecord": "records",
    "compare_records": "records",
    "DEPTH_SCALE": "records",
    "record_of": "reader",
    "read_scene": "reader",
    "write_scene": "writer",
    "encode_scene": "writer",
    "commit_scene": "writer",
    "instance_points": "writer",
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

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
