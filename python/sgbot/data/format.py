"""The on-disk dataset format (version :data:`FORMAT_VERSION`; ``docs/dataset.md`` is the long form).

::

    DIR/
      manifest.json                       format, version, seed, config, counts, splits, checksums
      classes.txt  relationships.txt      the vocabulary (ids = line numbers from 0)
      relationships_{train,test}.json     3DSSG-style graphs of every state ({"scenes": [...]}, the key
                                          the authors' graphto3d loader reads)
      obj_boxes_{train,test}.json         {state id: {node: {"param6": [...], "8points": [...]}}}
      objects/<instance>/                 once per object instance, shared by the scenes:
          model.json                      class, size, colour, dynamics, shape parameters
          mesh.obj                        visual mesh, canonical frame (metres)
          points.npy                      (N, 3) float64 dense surface cloud, canonical frame
      scenes/<scene_id>/
          scene.json                      objects, states (poses, boxes, graphs, cameras), goal graph
          {initial,goal}_view-{1,2}_rgb.png     8-bit RGB
          {initial,goal}_view-{1,2}_depth.png   16-bit grey, depth = value * depth_scale metres (0 = none)
          {initial,goal}_view-{1,2}_seg.png     8-bit (16-bit if needed) grey: 0 background, node + 1

A scene folder appears whole or not at all: it is written into ``scenes/.tmp-*`` and renamed
(:func:`commit_scene`).  Every file is a pure function of the config and the scene index (no
times, no host names), so the same seed gives the same bytes.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import uuid
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.files import atomic_write_bytes
from sgbot.base.version import __version__
from sgbot.data.png import encode_png, read_png
from sgbot.data.records import (
    DEPTH_SCALE,
    ObjectRecord,
    SceneRecord,
    StateRecord,
    ViewRecord,
    dequantise_depth,
    quantise_depth,
)
from sgbot.graph import SceneGraph, graph_from_dict, graph_to_dict
from sgbot.graph.io import format_json
from sgbot.sim.camera import camera_from_dict
from sgbot.sim.meshes import obj_text
from sgbot.sim.objects import ObjectModel

__all__ = [
    "FORMAT_VERSION",
    "STATES",
    "encode_scene",
    "commit_scene",
    "write_scene",
    "read_scene",
    "scene_is_complete",
    "record_of",
    "instance_points",
    "finalize",
    "write_manifest_stub",
    "read_manifest",
    "sha256",
    "view_file",
]

FORMAT_VERSION = 1
#: zlib level of the dataset's PNGs: level 1 is 3-4x faster than 6 on noisy 640x480 images and
#: 1.5-3 % larger (measured: RGB 33 ms / 572 KB vs 100 ms / 556 KB).
PNG_LEVEL = 1
STATES = ("initial", "goal")
_SCENE_FORMAT = "sgbot-scene"
_DATASET_FORMAT = "sgbot-dataset"
_POINTS_CACHE: dict[tuple[str, int], np.ndarray] = {}


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def view_file(state: str, view: int, kind: str) -> str:
    """File name of one image: ``initial_view-1_rgb.png`` (``view`` 0-based, names 1-based)."""
    return f"{state}_view-{int(view) + 1}_{kind}.png"


def _jsonable(x: Any) -> Any:
    """Plain JSON values (numpy scalars and arrays, tuples) for deterministic dumps."""
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        if not np.isfinite(v):
            raise ValueError(f"value: cannot store the non-finite number {v!r}")
        return v
    return x


def _json_bytes(obj: Any) -> bytes:
    return format_json(_jsonable(obj), indent=1).encode("utf-8")


def _graph_doc(g: SceneGraph) -> dict[str, Any]:
    return _jsonable(graph_to_dict(g))


def _normalised_graph(g: SceneGraph) -> SceneGraph:
    """The graph as it reads back from JSON (tuples in meta become lists, ...)."""
    return graph_from_dict(json.loads(json.dumps(_graph_doc(g))))


# ----------------------------------------------------------------------------- instances


def instance_points(model: ObjectModel, count: int) -> np.ndarray:
    """The dense canonical cloud of an instance: ``count`` surface points, (count, 3) float64,
    seeded by the mesh digest (the same mesh always gives the same points)."""
    digest = model.mesh.digest()
    key = (digest, int(count))
    if key not in _POINTS_CACHE:
        rng = np.random.default_rng([0x5047, int(digest[:15], 16), int(count)])
        pts = np.ascontiguousarray(model.sample_surface(int(count), rng), dtype=np.float64)
        pts.setflags(write=False)
        _POINTS_CACHE[key] = pts
    return _POINTS_CACHE[key]


def _npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(a), allow_pickle=False)
    return buf.getvalue()


def _instance_files(model: ObjectModel, count: int) -> dict[str, bytes]:
    base = f"objects/{model.key}"
    info = model.describe()
    info.update(
        {
            "mesh": f"{base}/mesh.obj",
            "points": f"{base}/points.npy",
            "point_count": int(count),
            "mesh_digest": model.mesh.digest(),
            "vertices": int(len(model.mesh.vertices)),
            "faces": int(len(model.mesh.faces)),
        }
    )
    return {
        f"{base}/model.json": _json_bytes(info),
        f"{base}/mesh.obj": obj_text(model.mesh, name=model.key).encode("ascii"),
        f"{base}/points.npy": _npy_bytes(instance_points(model, count)),
    }


# ----------------------------------------------------------------------------- scenes


def encode_scene(generated: Any, *, points: int = 5625) -> dict[str, bytes]:
    """Every file of a generated scene (:class:`sgbot.data.generate.GeneratedScene`), as
    ``{path relative to the dataset root: bytes}``: the scene folder and its instances."""
    g = generated
    sid = g.scene_id
    files: dict[str, bytes] = {}
    for model in g.objects.values():
        files.update(_instance_files(model, points))
    scene_files: dict[str, bytes] = {}
    for name in STATES:
        for k, frame in enumerate(getattr(g, name).frames):
            seg = np.asarray(frame.seg)
            if seg.size and seg.min() < 0:
                raise ValueError(f"scene {sid}: negative segmentation ids cannot be stored")
            seg = seg.astype(np.uint8) if seg.max() < 256 else seg.astype(np.uint16)
            rgb = np.asarray(frame.rgb, dtype=np.uint8)
            scene_files[view_file(name, k, "rgb")] = encode_png(rgb, level=PNG_LEVEL)
            scene_files[view_file(name, k, "depth")] = encode_png(
                quantise_depth(frame.depth, DEPTH_SCALE), level=PNG_LEVEL
            )
            scene_files[view_file(name, k, "seg")] = encode_png(seg, level=PNG_LEVEL)
    doc = {
        "format": _SCENE_FORMAT,
        "version": FORMAT_VERSION,
        **_scene_doc_only(g),
        "files": {
            name: {"bytes": len(data), "sha256": sha256(data)} for name, data in sorted(scene_files.items())
        },
    }
    scene_files["scene.json"] = _json_bytes(doc)
    for name, data in scene_files.items():
        files[f"scenes/{sid}/{name}"] = data
    return files


def commit_scene(root: str | os.PathLike[str], files: Mapping[str, bytes]) -> Path:
    """Write the files of :func:`encode_scene` under ``root``: instance files that are missing
    (each atomically), then the scene folder as a whole (a temporary folder renamed into place,
    replacing an older one).  Returns the scene folder."""
    root = Path(root)
    scene_parts: dict[str, dict[str, bytes]] = {}
    for rel, data in files.items():
        parts = rel.split("/")
        if parts[0] == "scenes" and len(parts) == 3:
            scene_parts.setdefault(parts[1], {})[parts[2]] = data
        elif parts[0] == "objects":
            p = root / rel
            if not p.exists() or p.stat().st_size != len(data):
                atomic_write_bytes(p, data)
        else:
            raise ValueError(f"files: unexpected path {rel!r}")
    if len(scene_parts) != 1:
        raise ValueError(f"files: expected the files of one scene, got {sorted(scene_parts)}")
    ((sid, content),) = scene_parts.items()
    scenes = root / "scenes"
    scenes.mkdir(parents=True, exist_ok=True)
    tmp = scenes / f".tmp-{sid}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        for name in sorted(content):
            with open(tmp / name, "wb") as fh:
                fh.write(content[name])
        final = scenes / sid
        if final.exists():
            old = scenes / f".old-{sid}-{uuid.uuid4().hex[:8]}"
            os.replace(final, old)
            shutil.rmtree(old, ignore_errors=True)
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


def write_scene(generated: Any, root: str | os.PathLike[str], *, points: int = 5625) -> Path:
    """:func:`encode_scene` + :func:`commit_scene`."""
    return commit_scene(root, encode_scene(generated, points=points))


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"path: cannot read {str(path)!r}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"path: {str(path)!r} is not valid JSON ({exc})") from None


def scene_is_complete(folder: str | os.PathLike[str], *, verify: bool = False) -> bool:
    """True when ``folder`` holds a readable ``scene.json`` and every image it lists with the
    recorded size (and, with ``verify``, the recorded SHA-256)."""
    folder = Path(folder)
    try:
        doc = _read_json(folder / "scene.json")
    except ValueError:
        return False
    if (
        not isinstance(doc, dict)
        or doc.get("format") != _SCENE_FORMAT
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
    doc = _read_json(folder / "scene.json")
    if not isinstance(doc, dict) or doc.get("format") != _SCENE_FORMAT:
        raise ValueError(
            f"folder: {str(folder)!r} is not an sgbot scene (scene.json lacks format {_SCENE_FORMAT!r})"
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
    doc = json.loads(_json_bytes(_scene_doc_only(g)))

    def points_of(o: Mapping[str, Any]) -> Any:
        model = models[o["instance"]]
        return lambda: instance_points(model, points)

    return _scene_from_doc(doc, folder=None, root=None, points_of=points_of, arrays=arrays)


def _scene_doc_only(g: Any) -> dict[str, Any]:
    """scene.json's content without encoding images (for :func:`record_of`)."""
    states: dict[str, Any] = {}
    for name in STATES:
        st = getattr(g, name)
        views = [
            {
                "index": k,
                "camera": f.camera.to_dict(),
                "depth_scale": DEPTH_SCALE,
                **{kind: view_file(name, k, kind) for kind in ("rgb", "depth", "seg")},
            }
            for k, f in enumerate(st.frames)
        ]
        states[name] = {
            "poses": st.poses,
            "boxes": st.boxes,
            "param6": st.param6,
            "on_table": {n: bool(v) for n, v in st.on_table.items()},
            "graph": _graph_doc(st.graph),
            "views": views,
        }
    objects = {
        n: {
            "class": m.cls,
            "instance": m.key,
            "mesh": f"objects/{m.key}/mesh.obj",
            "points": f"objects/{m.key}/points.npy",
            "size": m.size,
            "colour": m.colour,
            "mass": m.physics.mass,
            "lateral_friction": m.physics.lateral_friction,
            "restitution": m.physics.restitution,
            "source": m.source,
        }
        for n, m in sorted(g.objects.items())
    }
    return {
        "scene_id": g.scene_id,
        "index": int(g.index),
        "split": g.split,
        "tag": g.tag,
        "goal_source": str(g.goal_spec.meta.get("source", "commonsense")),
        "objects": objects,
        "goal_spec": _graph_doc(g.goal_spec),
        "states": states,
        "report": {k: v for k, v in dict(g.report).items() if k != "seconds"},
    }


# ----------------------------------------------------------------------------- dataset level


def read_manifest(root: str | os.PathLike[str]) -> dict[str, Any]:
    """``manifest.json`` of a dataset folder.

    Raises:
        ValueError: naming the folder when it holds no sgbot dataset manifest.
    """
    root = Path(root)
    path = root / "manifest.json"
    if not path.is_file():
        raise ValueError(f"path: {str(root)!r} is not an sgbot dataset (no manifest.json)")
    doc = _read_json(path)
    if not isinstance(doc, dict) or doc.get("format") != _DATASET_FORMAT:
        raise ValueError(f"path: {str(path)!r} is not an sgbot dataset manifest (format {_DATASET_FORMAT!r})")
    return doc


def _manifest_head(config: Any) -> dict[str, Any]:

    return {
        "format": _DATASET_FORMAT,
        "version": FORMAT_VERSION,
        "sgbot_version": __version__,
        "seed": int(config.seed),
        "config": config.to_dict(),
    }


def write_manifest_stub(root: str | os.PathLike[str], config: Any) -> Path:
    """The manifest of a dataset being generated (``complete: false``, no counts yet)."""
    doc = {**_manifest_head(config), "complete": False}
    return atomic_write_bytes(Path(root) / "manifest.json", _json_bytes(doc))


def _corners(p6: Iterable[float]) -> list[list[float]]:
    l, w, h, cx, cy, cz = (float(v) for v in p6)
    return [
        [cx + sx * l / 2, cy + sy * w / 2, cz + sz * h / 2]
        for sz in (-1, 1)
        for sy in (-1, 1)
        for sx in (-1, 1)
    ]


def finalize(root: str | os.PathLike[str], config: Any, scene_ids: Iterable[str]) -> dict[str, Any]:
    """Write the dataset-level files (vocabulary, relationships and box files per split,
    ``manifest.json`` with counts and checksums) once every scene is on disk.  Returns the
    manifest."""
    root = Path(root)
    ids = list(scene_ids)
    atomic_write_bytes(root / "classes.txt", ("\n".join(vocab.CLASSES) + "\n").encode())
    atomic_write_bytes(root / "relationships.txt", ("\n".join(vocab.RELATIONS) + "\n").encode())
    splits: dict[str, list[str]] = {"train": [], "test": []}
    scans: dict[str, list[Any]] = {"train": [], "test": []}
    boxes: dict[str, dict[str, Any]] = {"train": {}, "test": {}}
    checksums: dict[str, str] = {}
    counts = {"objects": 0, "views": 0, "commonsense": 0, "variant": 0}
    instances: set[str] = set()
    for sid in ids:
        folder = root / "scenes" / sid
        doc = _read_json(folder / "scene.json")
        split = doc["split"]
        splits.setdefault(split, []).append(sid)
        counts["objects"] += len(doc["objects"])
        counts[doc["goal_source"]] = counts.get(doc["goal_source"], 0) + 1
        instances.update(o["instance"] for o in doc["objects"].values())
        for name in STATES:
            st = doc["states"][name]
            counts["views"] += len(st["views"])
            scans.setdefault(split, []).append(st["graph"])
            state_id = st["graph"].get("scene_id") or (sid if name == "initial" else f"{sid}_{name}")
            boxes.setdefault(split, {})[state_id] = {
                n: {"param6": p6, "8points": _corners(p6)} for n, p6 in st["param6"].items()
            }
        for name, info in sorted(doc["files"].items()):
            checksums[f"scenes/{sid}/{name}"] = info["sha256"]
        checksums[f"scenes/{sid}/scene.json"] = sha256((folder / "scene.json").read_bytes())
    for key in sorted(instances):
        for name in ("model.json", "mesh.obj", "points.npy"):
            rel = f"objects/{key}/{name}"
            checksums[rel] = sha256((root / rel).read_bytes())
    for split in sorted(scans):
        data = json.dumps({"scenes": scans[split]}, allow_nan=False).encode() + b"\n"
        atomic_write_bytes(root / f"relationships_{split}.json", data)
        checksums[f"relationships_{split}.json"] = sha256(data)
        data = json.dumps(boxes[split], allow_nan=False).encode() + b"\n"
        atomic_write_bytes(root / f"obj_boxes_{split}.json", data)
        checksums[f"obj_boxes_{split}.json"] = sha256(data)
    for name in ("classes.txt", "relationships.txt"):
        checksums[name] = sha256((root / name).read_bytes())
    manifest = {
        **_manifest_head(config),
        "complete": True,
        "counts": {
            "scenes": len(ids),
            **{s: len(v) for s, v in sorted(splits.items())},
            "instances": len(instances),
            **counts,
        },
        "splits": {s: v for s, v in sorted(splits.items())},
        "checksums": dict(sorted(checksums.items())),
    }
    atomic_write_bytes(root / "manifest.json", _json_bytes(manifest))
    return manifest
