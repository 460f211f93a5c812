"""Training samples of the models, from dataset records (``sgbot.data`` SceneRecord objects).

Everything here works on *SceneRecord-like* objects as :mod:`sgbot.data` defines them
(duck-typed: only the attributes below are read), so records read from disk
(:func:`sgbot.data.loaders.load_records`), made in memory (``sgbot.data.record_of``) or built by hand
(:mod:`sgbot.imagine.train.toy`) all work:

* ``record.scene_id``, ``record.split``, ``record.objects {node: ObjectRecord}`` with ``cls``,
  ``instance`` (library key) and ``points (N, 3)`` (dense canonical cloud, object frame);
* ``record.initial.views`` (``K``, ``T_world_camera``, ``depth``, ``seg``; seg is node + 1);
* ``record.goal.boxes {node: (7,)}`` and ``record.goal_spec`` (the goal
  :class:`~sgbot.graph.SceneGraph`);
* optionally ``record.table`` (a :class:`~sgbot.graph.TableSpec`); else the dataset's table.

What each model learns from:

* **A**: the canonical cloud of every object instance of the training scenes, normalised with
  :func:`~sgbot.imagine.nets.atlasnet.normalise_canonical` (:func:`canonical_instances`).
* **B**: the partial clouds of the objects in the *initial* state, back-projected from every
  view's depth with the segmentation masks (:func:`partial_clouds`), in the world frame.  Each
  object gives one cloud per view and one fused over the views (what observation, :mod:`sgbot.observe`,
  hands the imagination stage); all are normalised with
  :func:`~sgbot.imagine.nets.atlasnet.normalise_partial` at training time.
* **Graph-to-3D**: per training scene the goal graph, the goal boxes and yaw of its objects,
  alpha = A's encoder on the instance's canonical cloud and beta = B's encoder on the object's
  fused initial partial cloud (:func:`graph_sample`).
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.files import atomic_write_bytes
from sgbot.base.hashing import stable_seed
from sgbot.imagine.nets.graph_config import FRAMES
from sgbot.imagine.train.config import PartialSettings
from sgbot.native.geometry import backproject, remove_statistical_outliers, voxel_downsample

__all__ = [
    "PartialSet",
    "canonical_instances",
    "partial_clouds",
    "collect_partials",
    "graph_sample",
]


def canonical_instances(records: Iterable[Any]) -> dict[str, tuple[str, np.ndarray]]:
    """``{instance key: (class, canonical points (N, 3) float32)}`` over the records' objects,
    sorted by key (one entry per instance; obstacles included: A learns every class)."""
    out: dict[str, tuple[str, np.ndarray]] = {}
    for r in records:
        for node in sorted(r.objects):
            o = r.objects[node]
            key = str(o.instance)
            if key in out:
                continue
            pts = np.asarray(o.points, dtype=np.float32)
            if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] == 0:
                raise ValueError(
                    f"records: scene {r.scene_id} node {node} ({key}): points must be a "
                    f"non-empty (N, 3) array, got shape {pts.shape}"
                )
            out[key] = (vocab.normalise_class(o.cls), pts)
    return dict(sorted(out.items()))


def _clean(points: np.ndarray, s: PartialSettings) -> np.ndarray:
    if points.shape[0] > s.outlier_k and s.outlier_k > 0:
        points, _ = remove_statistical_outliers(points, k=s.outlier_k, std_ratio=s.outlier_std)
    return points


def partial_clouds(
    record: Any,
    settings: PartialSettings | None = None,
    *,
    state: str = "initial",
    nodes: Iterable[int] | None = None,
) -> dict[int, dict[str, Any]]:
    """Observed partial clouds of a record's objects in one state, world frame (metres).

    Every view is back-projected with its segmentation (label = node + 1), eroded (unless that
    would keep less than ``keep_fraction`` of the object) and cleaned of outliers; the views of
    an object are then fused and voxel-downsampled.

    Returns:
        ``{node: {"views": [(N_v, 3) float64 per view where seen], "fused": (N, 3) float64}}``
        for the objects seen with at least ``settings.min_points`` points.
    """
    s = settings or PartialSettings()
    st = getattr(record, state)
    want = sorted(record.objects) if nodes is None else sorted(int(n) for n in nodes)
    labels = {n + 1: n for n in want}
    per: dict[int, list[np.ndarray]] = {n: [] for n in want}
    for view in st.views:
        args = dict(
            T_world_camera=np.asarray(view.T_world_camera),
            depth_range=tuple(s.depth_range),
            labels=np.asarray(view.seg),
        )
        depth, K = np.asarray(view.depth), np.asarray(view.K)
        full = backproject(depth, K, **args)
        eroded = backproject(depth, K, erode_pixels=s.erode_pixels, **args) if s.erode_pixels else full
        for label, all_pts in full.items():
            node = labels.get(int(label))
            if node is None:
                continue
            pts = eroded.get(label, all_pts[:0])
            if pts.shape[0] < s.keep_fraction * all_pts.shape[0]:
                pts = all_pts  # a thin object: erosion would eat it
            if pts.shape[0] < s.min_points:
                continue
            pts = _clean(np.ascontiguousarray(pts, dtype=np.float64), s)
            if pts.shape[0] >= s.min_points:
                per[node].append(pts)
    out: dict[int, dict[str, Any]] = {}
    for n, views in per.items():
        if not views:
            continue
        fused = np.concatenate(views, axis=0)
        if s.voxel > 0:
            fused = voxel_downsample(fused, s.voxel)
        if fused.shape[0] >= s.min_points:
            out[n] = {"views": views, "fused": fused}
    return out


class PartialSet:
    """Many partial clouds in one float32 array with an index (``npz`` on disk).

    ``entries``: list of ``(scene_id, node, view)`` where ``view`` is the view index or -1 for
    the fused cloud; ``cloud(i)`` the ``(N_i, 3)`` float32 points of entry ``i``.
    """

    def __init__(self, entries: list[tuple[str, int, int]], points: np.ndarray, offsets: np.ndarray) -> None:
        if len(offsets) != len(entries) + 1:
            raise ValueError("offsets: expected len(entries) + 1 values")
        self.entries = entries
        self.points = np.asarray(points, dtype=np.float32)
        self.offsets = np.asarray(offsets, dtype=np.int64)
        self._index = {e: i for i, e in enumerate(entries)}

    def __len__(self) -> int:
        return len(self.entries)

    def cloud(self, i: int) -> np.ndarray:
        return self.points[self.offsets[i] : self.offsets[i + 1]]

    def get(self, scene_id: str, node: int, view: int = -1) -> np.ndarray | None:
        i = self._index.get((str(scene_id), int(node), int(view)))
        return None if i is None else self.cloud(i)

    def select(self, *, fused: bool | None = None) -> list[int]:
        """Entry indices: fused only (True), single views only (False) or all (None)."""
        return [i for i, e in enumerate(self.entries) if fused is None or (e[2] == -1) == fused]

    @classmethod
    def build(cls, items: Iterable[tuple[tuple[str, int, int], np.ndarray]]) -> PartialSet:
        entries, chunks, offsets = [], [], [0]
        for key, pts in items:
            entries.append((str(key[0]), int(key[1]), int(key[2])))
            chunks.append(np.asarray(pts, dtype=np.float32).reshape(-1, 3))
            offsets.append(offsets[-1] + chunks[-1].shape[0])
        pts = np.concatenate(chunks, axis=0) if chunks else np.zeros((0, 3), np.float32)
        return cls(entries, pts, np.asarray(offsets))

    def save(self, path: str | os.PathLike[str], *, key: str) -> None:
        buf = io.BytesIO()
        np.savez(
            buf,
            points=self.points,
            offsets=self.offsets,
            scenes=np.asarray([e[0] for e in self.entries], dtype=str),
            nodes=np.asarray([e[1] for e in self.entries], dtype=np.int64),
            views=np.asarray([e[2] for e in self.entries], dtype=np.int64),
            key=np.asarray(key),
        )
        atomic_write_bytes(Path(path), buf.getvalue(), durable=True)

    @classmethod
    def load(cls, path: str | os.PathLike[str], *, key: str) -> PartialSet | None:
        """The saved set, or ``None`` when absent, unreadable or made from other data (``key``)."""
        p = Path(path)
        if not p.is_file():
            return None
        try:
            with np.load(p, allow_pickle=False) as z:
                if str(z["key"]) != key:
                    return None
                entries = list(zip(z["scenes"].tolist(), z["nodes"].tolist(), z["views"].tolist()))
                return cls(entries, z["points"], z["offsets"])
        except (OSError, ValueError, KeyError):
            return None


def collect_partials(
    records: Sequence[Any],
    settings: PartialSettings | None = None,
    *,
    progress: bool = False,
    desc: str = "partial clouds",
) -> PartialSet:
    """:func:`partial_clouds` of the initial state of every record, as one :class:`PartialSet`
    (per view and fused), each cloud cut to at most ``settings.max_points`` points."""
    from tqdm import tqdm  # deferred: tqdm only for this pass

    s = settings or PartialSettings()
    items: list[tuple[tuple[str, int, int], np.ndarray]] = []

    def capped(pts: np.ndarray, *key: Any) -> np.ndarray:
        if pts.shape[0] <= s.max_points:
            return pts
        rng = np.random.default_rng(stable_seed("partial", *key))
        return pts[np.sort(rng.choice(pts.shape[0], s.max_points, replace=False))]

    for r in tqdm(records, desc=desc, disable=not progress, unit="scene"):
        pcs = partial_clouds(r, s)
        for node, d in pcs.items():
            items.append(((r.scene_id, node, -1), capped(d["fused"], r.scene_id, node, -1)))
            for v, pts in enumerate(d["views"]):
                items.append(((r.scene_id, node, v), capped(pts, r.scene_id, node, v)))
    return PartialSet.build(items)


def _graph_arrays(graph: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = graph.to_tensors(add_root=True)
    return t.node_ids, t.classes, t.triples


def graph_sample(
    record: Any,
    *,
    alpha: Mapping[str, np.ndarray],
    beta: Mapping[tuple[str, int], tuple[np.ndarray, float]],
    table: Any,
    code_dim: int,
    frame: str = "table",
) -> dict[str, np.ndarray]:
    """One Graph-to-3D training sample (the mapping
    :meth:`~sgbot.imagine.nets.graph_data.GraphBatch.collate` takes) from a record: the goal graph
    with the ``_scene_`` root, table-relative goal boxes and yaw of the object nodes, alpha per
    instance key and ``beta[(scene_id, node)] = (beta, scale)`` (missing: not observed,
    ``has_prior`` False).

    ``frame`` (:attr:`~sgbot.imagine.nets.graph_config.GraphConfig.frame`): ``"table"`` measures box
    centres ``(cx, cy)`` from the table centre, ``"centroid"`` from the mean ``(cx, cy)`` of the
    scene's object goal boxes (the table node's box moves with them); ``cz`` is always measured
    from the table top.

    Raises:
        ValueError: naming the scene when a goal-graph object has no goal box or no alpha, or
            an unknown ``frame``.
    """
    if frame not in FRAMES:
        raise ValueError(f"frame: expected one of {FRAMES}, got {frame!r}")
    spec = record.goal_spec
    ids, classes, triples = _graph_arrays(spec)
    n = len(ids)
    obj_mask = np.zeros(n, bool)
    boxes = np.zeros((n, 6), np.float32)
    yaw = np.zeros(n, np.float32)
    a = np.zeros((n, code_dim), np.float32)
    b = np.zeros((n, code_dim), np.float32)
    log_scale = np.zeros(n, np.float32)
    has_prior = np.zeros(n, bool)
    off = np.array([0, 0, 0, table.cx, table.cy, table.height])
    tb = np.asarray(table.box(), dtype=np.float64)
    for i, (nid, cid) in enumerate(zip(ids.tolist(), classes.tolist())):
        if cid == vocab.SCENE_CLASS_ID:
            continue
        if cid == vocab.class_id(vocab.SUPPORT_CLASS):
            boxes[i] = tb[:6] - off
            continue
        if nid not in record.objects:
            raise ValueError(f"record {record.scene_id}: goal-graph node {nid} is not an object of the scene")
        gb = record.goal.boxes.get(nid) if hasattr(record.goal.boxes, "get") else None
        if gb is None:
            raise ValueError(f"record {record.scene_id}: no goal box for node {nid}")
        gb = np.asarray(gb, dtype=np.float64).reshape(-1)
        boxes[i] = gb[:6] - off
        yaw[i] = math.remainder(float(gb[6]), 2 * math.pi)
        key = str(record.objects[nid].instance)
        if key not in alpha:
            raise ValueError(
                f"record {record.scene_id}: no shape code alpha for instance {key!r} (node {nid})"
            )
        a[i] = alpha[key]
        pr = beta.get((str(record.scene_id), int(nid)))
        if pr is not None:
            b[i] = pr[0]
            log_scale[i] = math.log(max(float(pr[1]), 1e-6))
            has_prior[i] = True
        obj_mask[i] = True
    if frame == "centroid" and obj_mask.any():
        centre = boxes[obj_mask, 3:5].astype(np.float64).mean(0)
        placed = classes != vocab.SCENE_CLASS_ID  # objects and the table node alike (the root has no box)
        boxes[placed, 3:5] -= centre.astype(np.float32)
    return {
        "classes": classes,
        "triples": triples,
        "obj_mask": obj_mask,
        "boxes": boxes,
        "yaw": yaw,
        "alpha": a,
        "beta": b,
        "log_scale": log_scale,
        "has_prior": has_prior,
        "node_ids": ids,
    }
