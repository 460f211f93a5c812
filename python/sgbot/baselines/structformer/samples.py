"""Training samples of the StructFormer baseline: dataset records observed, one token per object.

:func:`observe_record` makes a record's observation as the pipeline does (ground-truth masks);
:func:`object_tokens` turns observed objects into the model's inputs (also at inference);
:func:`structformer_samples` adds the targets from each object's true motion and pads the scenes
into :class:`StructFormerSamples`, which can be cached on disk (:meth:`StructFormerSamples.save`).
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.files import atomic_write_bytes
from sgbot.baselines.common import observed_anchor
from sgbot.baselines.structformer.config import (
    CLOUD_SCALE,
    N_BASE,
    POS_SCALE,
    SAMPLES_VERSION,
    rotation_order,
)
from sgbot.data.loaders import records_hash
from sgbot.imagine.nets.atlasnet import resample_points
from sgbot.observe import GroundTruthSegmenter, observe
from sgbot.scene.table import DEFAULT_TABLE

__all__ = ["object_tokens", "observe_record", "StructFormerSamples", "samples_key", "structformer_samples"]


def object_tokens(
    objs: Mapping[int, Any],
    nodes: Sequence[int],
    anchor: int,
    table: Any,
    points: int,
    rng: np.random.Generator,
) -> dict[str, np.ndarray]:
    """Model inputs of one scene's objects ``nodes`` (in that order): ``clouds (M, points, 3)``,
    ``classes (M,)``, ``base (M, 8)`` placement features without the heading, ``yaw (M,)`` the
    observed heading, ``centre (M, 3)`` the observed box centres (metres)."""
    ab = np.asarray(objs[anchor].box, dtype=np.float64)
    M = len(nodes)
    clouds = np.zeros((M, points, 3), np.float32)
    classes = np.zeros(M, np.int64)
    base = np.zeros((M, N_BASE), np.float32)
    yaw = np.zeros(M, np.float64)
    centre = np.zeros((M, 3), np.float64)
    hx, hy = table.length / 2, table.width / 2
    for i, n in enumerate(nodes):
        o = objs[n]
        b = np.asarray(o.box, dtype=np.float64).reshape(7)
        P = np.asarray(o.points, dtype=np.float64)
        q = resample_points(P, points, rng) - b[3:6]
        c, sn = math.cos(b[6]), math.sin(b[6])  # into the observed box's frame: x along its long side
        clouds[i] = (
            np.stack([c * q[:, 0] + sn * q[:, 1], -sn * q[:, 0] + c * q[:, 1], q[:, 2]], axis=1) / CLOUD_SCALE
        )
        classes[i] = vocab.class_id(vocab.normalise_class(o.cls))
        base[i] = [
            (b[3] - ab[3]) / POS_SCALE,
            (b[4] - ab[4]) / POS_SCALE,
            (b[3] - table.cx) / hx,
            (b[4] - table.cy) / hy,
            b[0] / CLOUD_SCALE,
            b[1] / CLOUD_SCALE,
            b[2] / CLOUD_SCALE,
            1.0 if n == anchor else 0.0,
        ]
        yaw[i] = b[6]
        centre[i] = b[3:6]
    return {"clouds": clouds, "classes": classes, "base": base, "yaw": yaw, "centre": centre}


def observe_record(record: Any, *, table: Any = None, state: str = "initial", **observe_options: Any) -> Any:
    """The observation of a dataset (or :func:`sgbot.data.record_of`) record's state, as the
    pipeline makes it: its views back-projected through the ground-truth masks
    (:func:`sgbot.observe.observe` with a :class:`~sgbot.observe.GroundTruthSegmenter`).

    ``table``: the table (default: the world's default table)."""
    st = record.state(state) if hasattr(record, "state") else getattr(record, state)
    frames = [v.frame() if hasattr(v, "frame") else v for v in st.views]
    classes = {n: o.cls for n, o in record.objects.items()}
    return observe(frames, GroundTruthSegmenter(classes), table=table, **observe_options)


@dataclass
class StructFormerSamples:
    """Training scenes as padded arrays (``S`` scenes, ``M`` object slots, ``P`` stored points).

    Attributes:
        scene_ids: ``(S,)`` str. mask: ``(S, M)`` bool. clouds: ``(S, M, P, 3)`` float32.
        classes: ``(S, M)`` int64. base: ``(S, M, 8)`` float32. yaw: ``(S, M)`` observed headings.
        delta: ``(S, M)`` true turns (radians). order: ``(S, M)`` rotation orders (:func:`rotation_order`).
        target_xy: ``(S, M, 2)`` goal centres relative to the anchor (/ POS_SCALE).
        key: what the samples were made from (a hash), for the cache.
    """

    scene_ids: np.ndarray
    mask: np.ndarray
    clouds: np.ndarray
    classes: np.ndarray
    base: np.ndarray
    yaw: np.ndarray
    delta: np.ndarray
    order: np.ndarray
    target_xy: np.ndarray
    key: str = ""
    stats: dict[str, Any] = field(default_factory=dict)

    _ARRAYS = ("scene_ids", "mask", "clouds", "classes", "base", "yaw", "delta", "order", "target_xy")

    def __len__(self) -> int:
        return int(self.mask.shape[0])

    def subset(self, idx: Any) -> StructFormerSamples:
        idx = np.asarray(idx, dtype=np.int64)
        return StructFormerSamples(
            *(getattr(self, a)[idx] for a in self._ARRAYS), key=self.key, stats=dict(self.stats)
        )

    def save(self, path: str | os.PathLike[str]) -> None:
        buf = io.BytesIO()
        np.savez(
            buf,
            key=np.asarray(self.key),
            stats=np.asarray(json.dumps(self.stats)),
            **{a: getattr(self, a) for a in self._ARRAYS},
        )
        atomic_write_bytes(Path(path), buf.getvalue(), durable=True)

    @classmethod
    def load(cls, path: str | os.PathLike[str], key: str | None = None) -> StructFormerSamples | None:
        """The saved samples, or ``None`` when absent, unreadable or made from other data (``key``)."""
        p = Path(path)
        if not p.is_file():
            return None
        try:
            with np.load(p, allow_pickle=False) as z:
                if key is not None and str(z["key"]) != key:
                    return None
                return cls(*(z[a] for a in cls._ARRAYS), key=str(z["key"]), stats=json.loads(str(z["stats"])))
        except (OSError, ValueError, KeyError):
            return None


def samples_key(
    records: Sequence[Any],
    points: int,
    seed: int,
    goal_sources: Sequence[str],
    table: Any,
    manifest: Mapping[str, Any] | None,
) -> str:
    """What samples are made from, as a hash (the cache key of :meth:`StructFormerSamples.load`)."""
    h = hashlib.sha256(records_hash(records, manifest).encode())
    h.update(
        json.dumps(
            {
                "points": int(points),
                "seed": int(seed),
                "goal_sources": list(goal_sources),
                "table": table.to_dict(),
                "samples_version": SAMPLES_VERSION,
            },
            sort_keys=True,
        ).encode()
    )
    return h.hexdigest()


Row = tuple[str, list[int], dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray]


def _targets(
    r: Any, objs: Mapping[int, Any], seen: Sequence[int], anchor: int, centres: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(delta, target_xy, order)`` of one scene's objects from their true motion (module docstring)."""
    ab = np.asarray(objs[anchor].box, dtype=np.float64)
    delta = np.zeros(len(seen))
    txy = np.zeros((len(seen), 2))
    order = np.zeros(len(seen), np.int64)
    for i, n in enumerate(seen):
        T = np.asarray(r.goal.poses[n], dtype=np.float64) @ np.linalg.inv(
            np.asarray(r.initial.poses[n], dtype=np.float64)
        )
        c = T[:3, :3] @ centres[i] + T[:3, 3]
        delta[i] = math.atan2(T[1, 0], T[0, 0])
        txy[i] = (c[:2] - ab[3:5]) / POS_SCALE
        order[i] = rotation_order(objs[n].cls)
    return delta, txy, order


def _padded(rows: Sequence[Row], points: int, key: str, stats: dict[str, Any]) -> StructFormerSamples:
    """The scenes' rows padded into arrays (``M``: the most objects of a scene)."""
    S, M = len(rows), max(len(x[1]) for x in rows)
    out = StructFormerSamples(
        scene_ids=np.asarray([x[0] for x in rows], dtype=str),
        mask=np.zeros((S, M), bool),
        clouds=np.zeros((S, M, points, 3), np.float32),
        classes=np.zeros((S, M), np.int64),
        base=np.zeros((S, M, N_BASE), np.float32),
        yaw=np.zeros((S, M)),
        delta=np.zeros((S, M)),
        order=np.zeros((S, M), np.int64),
        target_xy=np.zeros((S, M, 2), np.float32),
        key=key,
        stats=stats,
    )
    for s, (_, seen, tok, delta, txy, order) in enumerate(rows):
        m = len(seen)
        out.mask[s, :m] = True
        out.clouds[s, :m] = tok["clouds"]
        out.classes[s, :m] = tok["classes"]
        out.base[s, :m] = tok["base"]
        out.yaw[s, :m] = tok["yaw"]
        out.delta[s, :m] = delta
        out.order[s, :m] = order
        out.target_xy[s, :m] = txy
    return out


def structformer_samples(
    records: Sequence[Any],
    *,
    table: Any = None,
    points: int = 384,
    seed: int = 0,
    goal_sources: Sequence[str] = ("commonsense",),
    progress: bool = False,
    manifest: Mapping[str, Any] | None = None,
    observe_options: Mapping[str, Any] | None = None,
) -> StructFormerSamples:
    """Training samples of dataset records: the observation of each initial state
    (:func:`observe_record`), one token per observed object of the goal graph, and the targets
    from the true motion (module docstring).

    Args:
        records: scene records (``objects``, ``initial``/``goal`` with ``poses`` and views, ``goal_spec``).
        table: the table (default: the world's default table).
        points: points stored per object (resampled from the observed cloud, seeded).
        goal_sources: keep records whose ``goal_source`` is one of these (``()``: all).
        manifest: the dataset manifest (for the cache key only).

    Scenes whose anchor was not observed, or with no object left, are skipped (counted in
    ``stats``).
    """
    from tqdm import tqdm  # deferred: tqdm loads when samples are made

    table = DEFAULT_TABLE if table is None else table
    keep_sources = tuple(goal_sources)
    rows: list[Row] = []
    stats = {
        "records": len(records),
        "other_goal_source": 0,
        "anchor_unseen": 0,
        "empty": 0,
        "objects": 0,
        "unobserved_objects": 0,
    }
    for r in tqdm(records, desc="observing", unit="scene", disable=not progress):
        if keep_sources and str(getattr(r, "goal_source", "")) not in keep_sources:
            stats["other_goal_source"] += 1
            continue
        obs = observe_record(r, table=table, **dict(observe_options or {}))
        objs = obs.objects
        spec = r.goal_spec
        nodes = sorted(n for n, c in spec.classes.items() if c != vocab.SUPPORT_CLASS)
        seen = [n for n in nodes if n in objs]
        stats["unobserved_objects"] += len(nodes) - len(seen)
        if not seen:
            stats["empty"] += 1
            continue
        anchor = observed_anchor(spec, objs)
        if anchor is None or anchor not in objs:
            stats["anchor_unseen"] += 1
            continue
        rng = np.random.default_rng([int(seed), int(getattr(r, "index", 0)), 0x5F])
        tok = object_tokens(objs, seen, anchor, table, points, rng)
        stats["objects"] += len(seen)
        rows.append((str(r.scene_id), seen, tok, *_targets(r, objs, seen, anchor, tok["centre"])))
    if not rows:
        raise ValueError(
            f"records: no usable training scene among {len(records)} (goal sources kept: "
            f"{list(keep_sources) or 'all'}; {stats})"
        )
    out = _padded(rows, points, samples_key(records, points, seed, keep_sources, table, manifest), stats)
    out.stats["scenes"] = len(rows)
    return out
