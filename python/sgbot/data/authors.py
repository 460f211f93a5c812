"""A loader for the authors' released SG-Bot dataset layout, into the same records.

The layout (``dataset.md`` of ymxlzgy/SG-Bot; ``docs/dataset.md`` here)::

    ROOT/raw/<table_id>/<scene><state>.obj                scene mesh: one ``o <name>`` per object, world frame
    ROOT/raw/<table_id>/<scene><state>_view-{1,2}.json    camera_data + objects
    ROOT/raw/<table_id>/<scene><state>_view-{1,2}.png     RGB
    ROOT/raw/<table_id>/<scene><state>_view-{1,2}_depth.pkl   depth (H, W) metres (a pickled array)
    ROOT/raw/<table_id>/<scene><state>_view-{1,2}_seg.exr     masks, channel 0 = the objects' class_id
    ROOT/relationships_{train,validation}.json           {"scenes": [{scene_id, relationships, objects}]}
    ROOT/obj_boxes_{train,validation}.json               {scene_id: {global id: {param6, 8points}}}
    ROOT/train_scenes.txt                                 the training split (scene names)

``<state>`` is empty for the initial scene, ``_mid`` for the middle one and
``_type-<cutlery_rel>_goal`` for the goal; ``<scene>`` is
``<table_id>_<scene_id>_<num_objects>_scene-<bowl|X>-<plate|X>-<cup|X>``.

Conventions taken from the authors' code (``initial.py``, ``graphto3d/dataset``,
``AtlasNet2/auxiliary``): 4x4 matrices are stored transposed (column-major) and
``local_to_world_matrix`` carries the mesh scale (removed with the Frobenius norm / sqrt 3);
``camera_local_to_world_matrix`` is an OpenGL camera (x right, y up, looking down -z) and
``intrinsics`` are OpenCV ``fx, fy, cx, cy``; depth and masks are in image orientation; the
mask value of an object is its ``class_id``.  The relation ids of ``relationships`` are those of
``relationships.txt`` (our vocabulary).  These were read from the code, not checked on the
55 GB release; the fixture in ``tests/data/authors_layout`` follows them.

Mapping to the records: the table (``support_table``) becomes node 0 and the other objects
nodes 1..N in ``global_id`` order (the global id is kept in ``ObjectRecord.info`` and in the
graph's node attributes); the object frame is the object's mesh frame (scale removed) moved to
its bounding-box centre, and ``points`` are sampled on its triangles in the scene mesh;
``goal_source`` is ``"authors"``.  The file formats themselves are read by
:mod:`sgbot.data.authors_files`.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.files import read_json
from sgbot.base.transforms import yaw_of
from sgbot.data.authors_files import (
    column_major_matrix,
    parse_scene_name,
    read_obj_groups,
    safe_unpickle,
    without_scale,
)
from sgbot.data.exr import read_exr
from sgbot.data.png import read_png
from sgbot.data.records import ObjectRecord, SceneRecord, StateRecord, ViewRecord
from sgbot.data.writer import surface_points
from sgbot.graph import SceneGraph
from sgbot.scene.boxes import yawed_box
from sgbot.sim.camera import FixedCamera
from sgbot.sim.meshes import MeshData

__all__ = ["load_authors_dataset", "AuthorsDataset"]


class AuthorsDataset:
    """The authors' layout seen through the :class:`~sgbot.data.dataset.Dataset` interface
    (``manifest``, ``scene_ids``, ``scene``, iteration); see the module docstring.

    Args:
        root: the folder holding ``raw/``.
        points: points sampled per object for ``ObjectRecord.points``.
    """

    def __init__(self, root: str | os.PathLike[str], *, points: int = 5625) -> None:
        self.root = Path(root)
        raw = self.root / "raw"
        if not raw.is_dir():
            raise ValueError(f"path: {str(self.root)!r} holds no raw/ folder (not the authors' layout)")
        self.points = int(points)
        self._states: dict[str, dict[str, Path]] = {}  # prefix -> {state: path stem}
        for view in sorted(raw.glob("*/*_view-*.json")):
            stem = view.name[: view.name.rindex("_view-")]
            parts = parse_scene_name(stem)
            if parts is None:
                continue
            self._states.setdefault(parts["prefix"], {})[parts["state"]] = view.parent / stem
        self._ids = sorted(p for p, st in self._states.items() if "initial" in st)
        if not self._ids:
            raise ValueError(f"path: {str(raw)!r} holds no scene (no <table>/<scene>_view-N.json files)")
        self._graphs: dict[str, dict[str, Any]] = {}
        self._boxes: dict[str, dict[str, Any]] = {}
        self._graph_split: dict[str, str] = {}
        for split, name in (("train", "train"), ("test", "validation"), ("test", "test")):
            rel = self.root / f"relationships_{name}.json"
            if rel.is_file():
                doc = read_json(rel)
                scans = doc.get("scenes", doc.get("scans", [])) if isinstance(doc, dict) else doc
                if isinstance(scans, dict):
                    scans = list(scans.values())
                for s in scans:
                    self._graphs[s["scene_id"]] = s
                    self._graph_split[s["scene_id"]] = split
            box = self.root / f"obj_boxes_{name}.json"
            if box.is_file():
                self._boxes.update(read_json(box))
        train_file = self.root / "train_scenes.txt"
        self._train: set[str] | None = None
        if train_file.is_file():
            self._train = {ln.strip() for ln in train_file.read_text().splitlines() if ln.strip()}
        self.manifest: dict[str, Any] = {
            "format": "sgbot-authors-layout",
            "root": str(self.root),
            "complete": True,
            "counts": {
                "scenes": len(self._ids),
                "train": len(self.scene_ids("train")),
                "test": len(self.scene_ids("test")),
            },
            "splits": {s: self.scene_ids(s) for s in ("train", "test")},
        }

    def _split(self, prefix: str) -> str:
        names = [prefix] + [p.name for p in self._states[prefix].values()]
        if self._train is not None:
            return "train" if any(n in self._train for n in names) else "test"
        for n in names:
            if n in self._graph_split:
                return self._graph_split[n]
        return "train"

    def scene_ids(self, split: str | None = None) -> list[str]:
        if split is None:
            return list(self._ids)
        if split not in ("train", "test"):
            raise ValueError(f"split: expected 'train', 'test' or None, got {split!r}")
        return [s for s in self._ids if self._split(s) == split]

    def __len__(self) -> int:
        return len(self._ids)

    def __contains__(self, scene_id: object) -> bool:
        return scene_id in self._states and "initial" in self._states[scene_id]

    def __iter__(self) -> Any:
        return (self.scene(s) for s in self._ids)

    def scenes(self, split: str | None = None) -> Any:
        return (self.scene(s) for s in self.scene_ids(split))

    def verify(self) -> list[str]:
        return []

    # ------------------------------------------------------------------ one scene
    def scene(self, scene_id: str) -> SceneRecord:
        """The record of one scene (its initial and goal states)."""
        if scene_id not in self:
            raise ValueError(f"scene_id: {scene_id!r} is not in {str(self.root)!r} (e.g. {self._ids[:3]})")
        states = self._states[scene_id]
        if "goal" not in states:
            raise ValueError(f"scene_id: {scene_id!r} has no goal state (no *_goal_view-N.json)")
        parts = parse_scene_name(scene_id)
        assert parts is not None
        first = read_json(Path(f"{states['initial']}_view-1.json"))
        objs = first.get("objects")
        if not isinstance(objs, list) or not objs:
            raise ValueError(f"{states['initial']}_view-1.json: 'objects' must be a non-empty list")
        table = [o for o in objs if o.get("class") == vocab.SUPPORT_CLASS]
        others = sorted(
            (o for o in objs if o.get("class") != vocab.SUPPORT_CLASS), key=lambda o: int(o["global_id"])
        )
        node_of = {int(o["global_id"]): k + 1 for k, o in enumerate(others)}
        for t in table:
            node_of[int(t["global_id"])] = 0
        mesh_of, initial = self._state("initial", states["initial"], node_of)
        _, goal = self._state("goal", states["goal"], node_of)
        objects: dict[int, ObjectRecord] = {}
        for o in others:
            n = node_of[int(o["global_id"])]
            local = mesh_of.get(n)

            def loader(mesh: MeshData | None = local, name: str = o["name"]) -> np.ndarray:
                if mesh is None:
                    raise ValueError(f"object {name!r}: the scene mesh has no 'o {name}' group")
                return surface_points(mesh, self.points)

            size = (
                local.extents
                if local is not None
                else np.asarray(o.get("param6", [0, 0, 0])[:3], dtype=float)
            )
            cls = vocab.normalise_class(o["class"], argument=f"{scene_id}: objects class")
            objects[n] = ObjectRecord(
                n,
                cls,
                str(o["name"]),
                f"models/{cls}/{o['name']}.obj",
                size,
                points_loader=loader,
                info={
                    "global_id": int(o["global_id"]),
                    "colour": o.get("color"),
                    "scale": o.get("scale"),
                    "class_id": o.get("class_id"),
                },
            )
        spec = goal.graph.copy()  # the authors' goal graph is the goal specification
        return SceneRecord(
            scene_id,
            self._ids.index(scene_id),
            self._split(scene_id),
            parts["tag"],
            "authors",
            objects,
            initial,
            goal,
            spec,
            meta={"table": parts["table"], "states": sorted(states), "goal_name": states["goal"].name},
        )

    def _state(
        self, name: str, stem: Path, node_of: Mapping[int, int]
    ) -> tuple[dict[int, MeshData], StateRecord]:
        view_files = sorted(
            stem.parent.glob(f"{stem.name}_view-*.json"),
            key=lambda p: int(re.search(r"_view-(\d+)\.json$", p.name).group(1)),
        )  # type: ignore[union-attr]
        docs = [read_json(p) for p in view_files]
        objs = {int(o["global_id"]): o for o in docs[0]["objects"]}
        meshes = {}
        obj_path = Path(f"{stem}.obj")
        groups = read_obj_groups(obj_path) if obj_path.is_file() else {}
        poses, boxes, param6, on_table = {}, {}, {}, {}
        local_meshes: dict[int, MeshData] = {}
        table_top = None
        for gid, o in objs.items():
            if gid not in node_of:
                continue
            n = node_of[gid]
            if n == 0:
                if "param6" in o:
                    p6 = np.asarray(o["param6"], dtype=np.float64)
                    table_top = p6[5] + p6[2] / 2
                continue
            T = without_scale(
                column_major_matrix(
                    o["local_to_world_matrix"], f"{stem.name}: {o.get('name')}.local_to_world_matrix"
                )
            )
            world = groups.get(str(o["name"]))
            if world is not None:
                meshes[n] = world
                local = world.transformed(np.linalg.inv(T))
                lo, hi = local.bounds
                c = (lo + hi) / 2
                local_meshes[n] = local.translated(-c)
                T = T.copy()
                T[:3, 3] = T[:3, :3] @ c + T[:3, 3]
                boxes[n] = yawed_box(world.vertices, yaw_of(T[:3, :3]))
            poses[n] = T
            p6 = np.asarray(o.get("param6", []), dtype=np.float64)
            if p6.shape == (6,):
                param6[n] = p6
                if n not in boxes:
                    boxes[n] = np.concatenate([p6, [0.0]])
        for n in poses:
            b = param6.get(n, boxes.get(n))
            on_table[n] = bool(
                b is not None and table_top is not None and abs((b[5] - b[2] / 2) - table_top) < 0.02
            )
        graph = self._graph(stem.name, node_of, objs)
        views = []
        for k, (path, doc) in enumerate(zip(view_files, docs)):
            views.append(self._view(k, path, doc, node_of))
        return local_meshes, StateRecord(name, poses, boxes, on_table, graph, views, param6)

    def _graph(self, state_id: str, node_of: Mapping[int, int], objs: Mapping[int, Any]) -> SceneGraph:
        doc = self._graphs.get(state_id)
        if doc is None:
            path = self.root / "raw" / state_id.split("_")[0] / f"{state_id}_scene_graph.json"
            if path.is_file():
                d = read_json(path)
                doc = d.get("scenes", [d])[0] if isinstance(d, dict) and "scenes" in d else d
        if doc is None:
            raise ValueError(
                f"scene {state_id!r}: no scene graph (not in relationships_*.json, no _scene_graph.json)"
            )
        nodes = []
        for gid, cls in doc["objects"].items():
            g = int(gid)
            if g not in node_of:
                continue
            name = objs.get(g, {}).get("name", f"{cls}_{g}")
            nodes.append((node_of[g], vocab.normalise_class(cls), {"global_id": g, "name": name}))
        nodes.sort(key=lambda t: t[0])
        edges = []
        for row in doc.get("relationships", []):
            s, o, rid = int(row[0]), int(row[1]), int(row[2])
            if s in node_of and o in node_of:
                edges.append((node_of[s], rid, node_of[o]))
        return SceneGraph(nodes, edges, scene_id=state_id, meta={"source": "authors"})

    def _view(self, k: int, path: Path, doc: Mapping[str, Any], node_of: Mapping[int, int]) -> ViewRecord:
        cam = doc["camera_data"]
        intr = cam["intrinsics"]
        K = np.array(
            [
                [float(intr["fx"]), 0.0, float(intr["cx"])],
                [0.0, float(intr["fy"]), float(intr["cy"])],
                [0.0, 0.0, 1.0],
            ]
        )
        T_gl = column_major_matrix(
            cam["camera_local_to_world_matrix"], f"{path.name}: camera_local_to_world_matrix"
        )
        camera = FixedCamera(int(cam["width"]), int(cam["height"]), K, T_gl @ np.diag([1.0, -1.0, -1.0, 1.0]))
        base = str(path)[: -len(".json")]
        files = {"rgb": f"{base}.png", "depth": f"{base}_depth.pkl", "seg": f"{base}_seg.exr"}
        seg_map = {
            int(o["class_id"]): node_of[int(o["global_id"])] + 1
            for o in doc["objects"]
            if "class_id" in o and int(o["global_id"]) in node_of
        }
        H, W = camera.height, camera.width

        def rgb() -> np.ndarray:
            a = read_png(files["rgb"])
            if a.ndim == 3 and a.shape[2] == 4:
                a = a[:, :, :3]
            if a.shape[:2] != (H, W):
                raise ValueError(f"{files['rgb']}: image is {a.shape[:2]}, the camera says {(H, W)}")
            return np.ascontiguousarray(a, dtype=np.uint8)

        def depth() -> np.ndarray:
            d = np.asarray(safe_unpickle(files["depth"]), dtype=np.float64)
            if d.shape != (H, W):
                raise ValueError(f"{files['depth']}: depth is {d.shape}, the camera says {(H, W)}")
            d = np.where(np.isfinite(d) & (d > 0), d, 0.0)
            return d.astype(np.float32)

        def seg() -> np.ndarray:
            chans = read_exr(files["seg"])
            first = sorted(chans, key=lambda c: ("RGBA".find(c) if c in "RGBA" else 9, c))[0]
            raw = np.rint(chans[first].astype(np.float64)).astype(np.int64)
            if raw.shape != (H, W):
                raise ValueError(f"{files['seg']}: mask is {raw.shape}, the camera says {(H, W)}")
            out = np.zeros((H, W), dtype=np.int32)
            for value, sid in seg_map.items():
                out[raw == value] = sid
            return out

        return ViewRecord(k, camera, loaders={"rgb": rgb, "depth": depth, "seg": seg}, files=files)


def load_authors_dataset(root: str | os.PathLike[str], *, points: int = 5625) -> AuthorsDataset:
    """Open the authors' released layout (see the module docstring)."""
    return AuthorsDataset(root, points=points)
