"""Reading scenes: a scene folder (or a generated scene in memory) as a :class:`SceneRecord`.

:func:`read_scene` reads a folder written by :mod:`sgbot.data.writer` (images and point clouds
load lazily, on first use); :func:`record_of` gives the same record of a generated scene without
touching the disk; :func:`scene_is_complete` tells a finished scene folder from an interrupted one.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base.files import read_json
from sgbot.data.format import FORMAT_VERSION, SCENE_FORMAT, STATES, json_bytes, sha256
from sgbot.data.png import read_png
from sgbot.data.records import (
    DEPTH_SCALE,
    ObjectRecord,
    SceneRecord,
    StateRecord,
    ViewRecord,
    dequantise_depth,
    quantise_depth,
)
from sgbot.data.writer import instance_points, scene_doc
from sgbot.graph import graph_from_dict
from sgbot.sim.camera import camera_from_dict

__all__ = ["read_scene", "record_of", "scene_is_complete"]


def scene_is_complete(folder: str | os.PathLike[str], *, verify: bool = False) -> bool:
    """True when ``folder`` holds a readable ``scene.json`` and every image it lists with the
    recorded size (and, with ``verify``, the recorded SHA-256)."""
    folder = Path(folder)
    try:
        doc = read_json(folder / "scene.json")
    except ValueError:
        return False
    if (
        not isinstance(doc, dict)
        or doc.get("format") != SCENE_FORMAT
        or not isinstance(doc.get("files"), dict)
    ):
        return False
    for name, info in doc["files"].items():
        p = folder / name
        try:
            if p.stat().st_size != info["bytes"]:
                return False
            if verify and sha256(p.read_bytes()) != info["sha256"]:
                return False
        except (OSError, KeyError, TypeError):
            return False
    return True


def _int_keys(d: Mapping[str, Any]) -> dict[int, Any]:
    return {int(k): v for k, v in d.items()}


def _view_from_doc(
    v: Mapping[str, Any], folder: Path | None, arrays: Mapping[str, np.ndarray] | None
) -> ViewRecord:
    camera = camera_from_dict(v["camera"])
    if arrays is not None:
        return ViewRecord(
            int(v["index"]), camera, rgb=arrays["rgb"], depth=arrays["depth"], seg=arrays["seg"]
        )
    assert folder is not None
    scale = float(v.get("depth_scale", DEPTH_SCALE))
    paths = {kind: str(folder / v[kind]) for kind in ("rgb", "depth", "seg")}
    loaders = {
        "rgb": lambda: _rgb(read_png(paths["rgb"]), paths["rgb"]),
        "depth": lambda: dequantise_depth(read_png(paths["depth"]), scale),
        "seg": lambda: read_png(paths["seg"]).astype(np.int32),
    }
    return ViewRecord(int(v["index"]), camera, loaders=loaders, files=paths)


def _rgb(a: np.ndarray, where: str) -> np.ndarray:
    if a.ndim == 3 and a.shape[2] == 4:
        a = a[:, :, :3]
    if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
        raise ValueError(f"{where}: expected an 8-bit RGB image, got shape {a.shape} {a.dtype}")
    return np.ascontiguousarray(a)


def _scene_from_doc(
    doc: Mapping[str, Any],
    *,
    folder: Path | None,
    root: Path | None,
    points_of: Any,
    arrays: Mapping[tuple[str, int], Mapping[str, np.ndarray]] | None = None,
) -> SceneRecord:
    objects: dict[int, ObjectRecord] = {}
    for n, o in _int_keys(doc["objects"]).items():
        info = {k: v for k, v in o.items() if k not in ("class", "instance", "mesh", "size", "points")}
        objects[n] = ObjectRecord(
            n, o["class"], o["instance"], o["mesh"], o["size"], points_loader=points_of(o), info=info
        )
    states = {}
    for name in STATES:
        s = doc["states"][name]
        views = [
            _view_from_doc(v, folder, None if arrays is None else arrays[(name, int(v["index"]))])
            for v in s["views"]
        ]
        states[name] = StateRecord(
            name=name,
            poses={n: np.asarray(T, dtype=np.float64) for n, T in _int_keys(s["poses"]).items()},
            boxes={n: np.asarray(b, dtype=np.float64) for n, b in _int_keys(s["boxes"]).items()},
            on_table={n: bool(v) for n, v in _int_keys(s["on_table"]).items()},
            graph=graph_from_dict(s["graph"], where=f"{doc['scene_id']}.{name}.graph"),
            views=views,
            param6={n: np.asarray(b, dtype=np.float64) for n, b in _int_keys(s.get("param6", {})).items()},
        )
    return SceneRecord(
        doc["scene_id"],
        int(doc["index"]),
        doc["split"],
        doc["tag"],
        doc["goal_source"],
        objects,
        states["initial"],
        states["goal"],
        graph_from_dict(doc["goal_spec"], where=f"{doc['scene_id']}.goal_spec"),
        meta=dict(doc.get("report", {})),
    )


def read_scene(
    folder: str | os.PathLike[str],
    *,
    root: str | os.PathLike[str] | None = None,
    points_cache: dict[str, np.ndarray] | None = None,
) -> SceneRecord:
    """The :class:`SceneRecord` of a scene folder (images and points load lazily).

    Raises:
        ValueError: naming the folder when it is not a complete scene of this format.
    """
    folder = Path(folder)
    doc = read_json(folder / "scene.json")
    if not isinstance(doc, dict) or doc.get("format") != SCENE_FORMAT:
        raise ValueError(
            f"folder: {str(folder)!r} is not an sgbot scene (scene.json lacks format {SCENE_FORMAT!r})"
        )
    if int(doc.get("version", -1)) > FORMAT_VERSION:
        raise ValueError(
            f"folder: {str(folder)!r} has format version {doc.get('version')}, newer than this "
            f"sgbot reads ({FORMAT_VERSION})"
        )
    base = Path(root) if root is not None else folder.parent.parent
    cache = points_cache if points_cache is not None else {}

    def points_of(o: Mapping[str, Any]) -> Any:
        rel = o.get("points")
        if not rel:
            return None

        def load() -> np.ndarray:
            if rel not in cache:
                path = base / rel
                try:
                    a = np.load(path, allow_pickle=False)
                except (OSError, ValueError) as exc:
                    raise ValueError(f"path: cannot read the point cloud {str(path)!r}: {exc}") from None
                if a.ndim != 2 or a.shape[1] != 3:
                    raise ValueError(f"path: {str(path)!r} holds shape {a.shape}, expected (N, 3)")
                a = np.ascontiguousarray(a, dtype=np.float64)
                a.setflags(write=False)
                cache[rel] = a
            return cache[rel]

        return load

    try:
        return _scene_from_doc(doc, folder=folder, root=base, points_of=points_of)
    except (KeyError, TypeError) as exc:
        raise ValueError(
            f"folder: {str(folder)!r} has a malformed scene.json (missing or bad {exc})"
        ) from None


def record_of(generated: Any, *, points: int = 5625) -> SceneRecord:
    """The :class:`SceneRecord` of a generated scene, in memory (no disk): the same record as
    writing it and reading it back (depth quantised to the stored 0.1 mm, graphs as JSON)."""
    g = generated
    arrays: dict[tuple[str, int], dict[str, np.ndarray]] = {}
    for name in STATES:
        for k, f in enumerate(getattr(g, name).frames):
            seg = np.asarray(f.seg).astype(np.int32)
            arrays[(name, k)] = {
                "rgb": np.ascontiguousarray(f.rgb, dtype=np.uint8),
                "depth": dequantise_depth(quantise_depth(f.depth)),
                "seg": seg,
            }
    models = {m.key: m for m in g.objects.values()}
    doc = json.loads(json_bytes(scene_doc(g)))

    def points_of(o: Mapping[str, Any]) -> Any:
        model = models[o["instance"]]
        return lambda: instance_points(model, points)

    return _scene_from_doc(doc, folder=None, root=None, points_of=points_of, arrays=arrays)
