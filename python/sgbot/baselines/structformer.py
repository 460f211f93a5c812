"""A StructFormer-style baseline: a transformer over per-object observed clouds that regresses goal poses.

StructFormer (Liu et al., ICRA 2022; ``wliu88/StructFormer``) encodes each object's partial point
cloud, runs a transformer over the object tokens and a language instruction, and regresses each
object's goal pose.  Here there is no instruction: the "structure" is the tidy arrangement the
dataset's goals follow, so the model is conditioned on nothing but the observation and learns
the dataset's goal poses (by default only from the scenes whose goal graph is the commonsense one:
the other 30 % change relations in ways an unconditioned model cannot know, and a regressor
trained on them would average, e.g., a fork left and right of the plate onto the plate).

Model (:class:`StructFormerNet`, sizes in :class:`StructFormerConfig`), one token per object:

* a PointNet embedding (shared per-point MLP ``3 -> 32 -> 64 -> 128``, max-pool) of the object's
  observed cloud in its observed box frame (centred on the box, turned so that x runs along the
  box's long side, divided by :data:`CLOUD_SCALE` metres; size kept);
* a class embedding;
* an MLP of its observed placement: centre relative to the anchor (/ :data:`POS_SCALE`), centre
  relative to the table (/ half extents), box ``l, w, h`` (/ :data:`CLOUD_SCALE`), an anchor
  flag and the long side's heading ``phi`` as ``sin 2 phi, cos 2 phi``;
* summed, then a transformer encoder (no positional encoding: the output is permutation
  equivariant over objects) and a head giving, per object, the goal ``x, y`` of its observed box
  centre relative to the anchor's observed centre (/ :data:`POS_SCALE`) and the goal heading
  ``psi`` of its long side twice: as an axis (``sin 2 psi, cos 2 psi``) and as a direction
  (``sin psi, cos psi``).  The axis is decoded first and the direction only picks its end: a
  regressed ``sin, cos`` pair averages two opposite answers into noise, and which end of a fork
  is its handle is much harder to see than how it lies (measured on 295 training scenes: axis
  errors of 2-7 degrees for cutlery on held-out scenes, the direction near chance).

Targets come from the true motion of each object, ``T = T_world_goal T_world_initial^-1``: the
goal of the observed box centre ``c`` is ``T c``; ``psi = phi + Delta`` with ``Delta`` the yaw
of ``T``.  Boxes (the same turned by pi) have no direction target, bodies of revolution
(plates, bowls, cans; :data:`sgbot.scene.boxes.SYMMETRY`) no rotation target at all (their
turn cannot be seen and they are not turned).  Loss: mean squared error of the position (scaled
units) plus ``rotation_weight`` times those of the axis and direction pairs, over the objects
that stay on the table (obstacles are not tokens).  Augmentation (non-anchor objects): random
point subsets and jitter, a random observed heading (the goal heading does not depend on it),
and the box frame turned by pi (cloud and goal heading turned with it).

At inference (:class:`StructFormerBaseline`) the anchor keeps its observed pose (``keep_anchor``),
every other object's observed cloud is turned by ``Delta = psi - phi`` about its box centre and
carried to the predicted centre (clamped to lie ``table.margin`` inside the table edges), its box
bottom set on the table (``z = table height + h / 2``):
the goal cloud is the observed partial cloud moved rigidly, as in ``graph-placement``.

Training (:func:`train_structformer`, ``sgbot baseline-train structformer --data DIR --out FILE``):
the observed clouds of the training split are the back-projected initial views
(:func:`sgbot.observe.observe` with ground-truth masks, :func:`observe_record`), computed once
and cached next to the checkpoint; Adam with a cosine learning-rate decay, seeded (point
subsets, the per-object turn augmentation, the validation split and the initial weights).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.baselines.common import (
    check_graph_against_observation,
    clamp_to_table,
    move_cloud,
    observation_goal_graph,
    observation_objects,
    observed_anchor,
    wrap_angle,
)
from sgbot.scene.goal import GoalObject, GoalScene

__all__ = [
    "StructFormerConfig",
    "StructFormerTrainConfig",
    "StructFormerNet",
    "StructFormerSamples",
    "StructFormerBaseline",
    "StructFormerUnavailable",
    "observe_record",
    "structformer_samples",
    "train_structformer",
    "train_structformer_on_dataset",
    "evaluate_samples",
    "save_structformer",
    "load_structformer",
    "rotation_order",
    "DEFAULT_CHECKPOINT",
    "TRAIN_COMMAND",
    "POS_SCALE",
    "CLOUD_SCALE",
    "FORMAT",
    "FORMAT_VERSION",
]

#: Metres per unit of the relative positions the model sees and predicts.
POS_SCALE = 0.3
#: Metres per unit of the object clouds and box extents the model sees.
CLOUD_SCALE = 0.15
#: Where the checkpoint is looked for by default (as ``sgbot train``'s default ``--out`` folder).
DEFAULT_CHECKPOINT = "sgbot-models/structformer.pt"
#: The checkpoint shipped with the package (trained by the recipe in docs/evaluation.md); used when
#: :data:`DEFAULT_CHECKPOINT` does not exist in the working folder.
SHIPPED_CHECKPOINT = Path(__file__).resolve().parent.parent / "weights" / "structformer.pt"
#: The command that makes the checkpoint.
TRAIN_COMMAND = "sgbot baseline-train structformer --data DIR --out FILE"
FORMAT = "sgbot-baseline"
FORMAT_VERSION = 1
KIND = "structformer"
SAMPLES_VERSION = 2  # the layout of the cached samples (clouds in the observed box frame)
_N_BASE = 8  # placement features besides the heading pair
N_FEATURES = _N_BASE + 2
N_OUTPUTS = 6


class StructFormerUnavailable(FileNotFoundError):
    """The StructFormer checkpoint is missing or is not a StructFormer checkpoint."""


@dataclass(frozen=True)
class StructFormerConfig:
    """Model sizes (scaled down from StructFormer's d_model 256, 8 + 8 layers, to train on 2 CPU cores).

    Attributes:
        d_model: token width. heads: attention heads. layers: encoder layers.
        feedforward: width of each layer's feed-forward block. dropout: in the encoder.
        point_widths: the PointNet per-point MLP widths (the last is the pooled feature).
        points: points per object cloud given to the PointNet (the PointNet is most of a
            step's time, which grows with the points).
    """

    d_model: int = 64
    heads: int = 4
    layers: int = 3
    feedforward: int = 128
    dropout: float = 0.0
    point_widths: tuple[int, ...] = (32, 64, 128)
    points: int = 128

    def __post_init__(self) -> None:
        for name in ("d_model", "heads", "layers", "feedforward", "points"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"StructFormerConfig.{name}: expected an int >= 1, got {v!r}")
        if self.d_model % self.heads:
            raise ValueError(
                f"StructFormerConfig.heads: must divide d_model ({self.d_model}), got {self.heads}"
            )
        if not (0.0 <= self.dropout < 1.0):
            raise ValueError(f"StructFormerConfig.dropout: expected a number in [0, 1), got {self.dropout!r}")
        w = tuple(self.point_widths)
        if not w or any(isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < 1 for x in w):
            raise ValueError(
                f"StructFormerConfig.point_widths: expected ints >= 1, got {self.point_widths!r}"
            )
        object.__setattr__(self, "point_widths", tuple(int(x) for x in w))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["point_widths"] = list(self.point_widths)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> StructFormerConfig:
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"config: unknown StructFormerConfig keys {sorted(unknown)}")
        kw = dict(d)
        if "point_widths" in kw:
            kw["point_widths"] = tuple(kw["point_widths"])
        return cls(**kw)


@dataclass(frozen=True)
class StructFormerTrainConfig:
    """Training settings.

    Attributes:
        epochs: passes over the training scenes. batch_size: scenes per step.
        lr: Adam learning rate (cosine decay to ``lr * 0.05`` over the run). weight_decay: Adam's.
        rotation_weight: weight of the rotation term of the loss.
        yaw_augment: probability that a non-anchor object's observed heading feature is replaced
            by a random one (its goal heading does not depend on where it pointed before).
        flip: probability that a non-anchor object's box frame is turned by pi (its cloud turns
            by pi in that frame and its goal heading by pi).
        jitter: standard deviation of the noise added to the cloud points, metres.
        grad_clip: gradient norm clip (0: none).
        val_fraction: share of the training scenes held out to report a validation loss.
        goal_sources: the scenes' ``goal_source`` values trained on (``()``: all).
        seed: seed of everything random in training.
    """

    epochs: int = 60
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 1e-4
    rotation_weight: float = 1.0
    yaw_augment: float = 0.5
    flip: float = 0.5
    jitter: float = 0.001
    grad_clip: float = 1.0
    val_fraction: float = 0.05
    goal_sources: tuple[str, ...] = ("commonsense",)
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"StructFormerTrainConfig.{name}: expected an int >= 1, got {v!r}")
        for name in ("lr", "weight_decay", "rotation_weight", "jitter", "grad_clip"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"StructFormerTrainConfig.{name}: expected a finite number >= 0, got {v!r}")
        for name in ("yaw_augment", "flip"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ValueError(
                    f"StructFormerTrainConfig.{name}: expected a probability in [0, 1], got {v!r}"
                )
        if not (isinstance(self.val_fraction, (int, float)) and 0.0 <= self.val_fraction < 1.0):
            raise ValueError(
                f"StructFormerTrainConfig.val_fraction: expected a share in [0, 1), got {self.val_fraction!r}"
            )
        object.__setattr__(self, "goal_sources", tuple(str(s) for s in self.goal_sources))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["goal_sources"] = list(self.goal_sources)
        return d


def rotation_order(cls: str) -> int:
    """How a class's turn is encoded: 0 no rotation target (a body of revolution), 2 for boxes
    (the same turned by pi), 1 otherwise (:data:`sgbot.scene.boxes.SYMMETRY`)."""
    from sgbot.scene.boxes import symmetry_of

    kind = symmetry_of(vocab.normalise_class(cls))
    return {"z": 0, "d2": 2}.get(kind, 1)


# ---------------------------------------------------------------------------------------------
# the network
def _torch() -> Any:
    import torch

    return torch


class _threads:
    """Run a block with ``torch.set_num_threads(n)`` and restore the previous count (``None``: unchanged).

    A model this small runs fastest on one thread; more threads on a busy machine are much slower."""

    def __init__(self, n: int | None) -> None:
        if n is not None and (isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1):
            raise ValueError(f"num_threads: expected an int >= 1 or None, got {n!r}")
        self.n = None if n is None else int(n)
        self.before: int | None = None

    def __enter__(self) -> _threads:
        if self.n is not None:
            torch = _torch()
            self.before = torch.get_num_threads()
            if self.before != self.n:
                torch.set_num_threads(self.n)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.n is not None and self.before is not None and self.before != self.n:
            _torch().set_num_threads(self.before)


def _make_net_class() -> Any:
    torch = _torch()
    nn = torch.nn

    class _Net(nn.Module):
        """:class:`StructFormerNet` (built lazily so that importing this module needs no torch)."""

        def __init__(self, config: StructFormerConfig) -> None:
            super().__init__()
            self.config = config
            d = config.d_model
            widths = (3,) + tuple(config.point_widths)
            layers: list[Any] = []
            for a, b in zip(widths[:-1], widths[1:]):
                layers += [nn.Linear(a, b), nn.ReLU()]
            self.point_mlp = nn.Sequential(*layers[:-1])  # no ReLU before the max-pool
            self.point_out = nn.Linear(widths[-1], d)
            self.class_embedding = nn.Embedding(vocab.NUM_CLASSES, d)
            self.placement = nn.Sequential(nn.Linear(N_FEATURES, d), nn.ReLU(), nn.Linear(d, d))
            layer = nn.TransformerEncoderLayer(
                d, config.heads, config.feedforward, config.dropout, batch_first=True, norm_first=True
            )
            self.encoder = nn.TransformerEncoder(layer, config.layers, enable_nested_tensor=False)
            self.norm = nn.LayerNorm(d)
            self.head = nn.Sequential(nn.Linear(d, d), nn.ReLU(), nn.Linear(d, N_OUTPUTS))

        def forward(self, clouds: Any, classes: Any, features: Any, mask: Any) -> Any:
            """Goal poses of the object tokens.

            Args:
                clouds: ``(B, M, P, 3)`` float32 normalised object clouds.
                classes: ``(B, M)`` int64 class ids (:mod:`sgbot.base.vocab`).
                features: ``(B, M, N_FEATURES)`` float32 placement features.
                mask: ``(B, M)`` bool, True for real objects (False: padding).

            Returns:
                ``(B, M, 6)``: goal ``x, y`` relative to the anchor (/ POS_SCALE), the goal
                heading ``psi`` of the long side as an axis ``sin 2 psi, cos 2 psi`` and as a
                direction ``sin psi, cos psi`` (padding rows are meaningless).
            """
            if clouds.dim() != 4 or clouds.shape[-1] != 3:
                raise ValueError(f"clouds: expected (B, M, P, 3), got {tuple(clouds.shape)}")
            B, M = clouds.shape[:2]
            if (
                tuple(classes.shape) != (B, M)
                or tuple(mask.shape) != (B, M)
                or tuple(features.shape) != (B, M, N_FEATURES)
            ):
                raise ValueError(
                    f"classes, mask: expected ({B}, {M}), features ({B}, {M}, {N_FEATURES}); got "
                    f"{tuple(classes.shape)}, {tuple(mask.shape)}, {tuple(features.shape)}"
                )
            pooled = self.point_mlp(clouds).amax(dim=2)
            tokens = self.point_out(pooled) + self.class_embedding(classes) + self.placement(features)
            out = self.encoder(tokens, src_key_padding_mask=~mask)
            return self.head(self.norm(out))

    return _Net


_NET_CLASS: Any = None


def StructFormerNet(config: StructFormerConfig | None = None) -> Any:
    """A fresh :class:`torch.nn.Module` of the model (see the module docstring; ``forward(clouds,
    classes, features, mask) -> (B, M, 6)``).  Seed it with ``torch.manual_seed`` before."""
    global _NET_CLASS
    if _NET_CLASS is None:
        _NET_CLASS = _make_net_class()
    cfg = StructFormerConfig() if config is None else config
    if not isinstance(cfg, StructFormerConfig):
        raise ValueError(f"config: expected a StructFormerConfig, got {type(cfg).__name__}")
    return _NET_CLASS(cfg)


# ---------------------------------------------------------------------------------------------
# tokens
def _heading_pair(yaw: np.ndarray) -> np.ndarray:
    return np.stack([np.sin(2 * yaw), np.cos(2 * yaw)], axis=-1)


def _tokens(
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
    from sgbot.imagine.nets.atlasnet import resample_points

    ab = np.asarray(objs[anchor].box, dtype=np.float64)
    M = len(nodes)
    clouds = np.zeros((M, points, 3), np.float32)
    classes = np.zeros(M, np.int64)
    base = np.zeros((M, _N_BASE), np.float32)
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
    from sgbot.observe import GroundTruthSegmenter, observe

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
        import io

        buf = io.BytesIO()
        np.savez(
            buf,
            key=np.asarray(self.key),
            stats=np.asarray(json.dumps(self.stats)),
            **{a: getattr(self, a) for a in self._ARRAYS},
        )
        _atomic_write(buf.getvalue(), Path(path))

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


def _samples_key(
    records: Sequence[Any],
    points: int,
    seed: int,
    goal_sources: Sequence[str],
    table: Any,
    manifest: Mapping[str, Any] | None,
) -> str:
    import hashlib

    from sgbot.imagine.train.data import records_hash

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
    from tqdm import tqdm

    from sgbot.scene.table import DEFAULT_TABLE

    table = DEFAULT_TABLE if table is None else table
    keep_sources = tuple(goal_sources)
    rows: list[tuple[str, list[int], dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray]] = []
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
        tok = _tokens(objs, seen, anchor, table, points, rng)
        ab = np.asarray(objs[anchor].box, dtype=np.float64)
        delta = np.zeros(len(seen))
        txy = np.zeros((len(seen), 2))
        order = np.zeros(len(seen), np.int64)
        for i, n in enumerate(seen):
            T = np.asarray(r.goal.poses[n], dtype=np.float64) @ np.linalg.inv(
                np.asarray(r.initial.poses[n], dtype=np.float64)
            )
            c = T[:3, :3] @ tok["centre"][i] + T[:3, 3]
            delta[i] = math.atan2(T[1, 0], T[0, 0])
            txy[i] = (c[:2] - ab[3:5]) / POS_SCALE
            order[i] = rotation_order(objs[n].cls)
        stats["objects"] += len(seen)
        rows.append((str(r.scene_id), seen, tok, delta, txy, order))
    if not rows:
        raise ValueError(
            f"records: no usable training scene among {len(records)} (goal sources kept: "
            f"{list(keep_sources) or 'all'}; {stats})"
        )
    S, M = len(rows), max(len(x[1]) for x in rows)
    out = StructFormerSamples(
        scene_ids=np.asarray([x[0] for x in rows], dtype=str),
        mask=np.zeros((S, M), bool),
        clouds=np.zeros((S, M, points, 3), np.float32),
        classes=np.zeros((S, M), np.int64),
        base=np.zeros((S, M, _N_BASE), np.float32),
        yaw=np.zeros((S, M)),
        delta=np.zeros((S, M)),
        order=np.zeros((S, M), np.int64),
        target_xy=np.zeros((S, M, 2), np.float32),
        key=_samples_key(records, points, seed, keep_sources, table, manifest),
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
    out.stats["scenes"] = S
    return out


# ---------------------------------------------------------------------------------------------
# training
def _features(base: Any, yaw: Any) -> Any:
    torch = _torch()
    return torch.cat([base, torch.sin(2 * yaw)[..., None], torch.cos(2 * yaw)[..., None]], dim=-1).float()


def _batch(
    s: StructFormerSamples,
    idx: np.ndarray,
    cfg: StructFormerConfig,
    train: StructFormerTrainConfig | None,
    gen: Any,
) -> dict[str, Any]:
    """Tensors of the scenes ``idx``; with ``train`` (and a torch Generator ``gen``): random point
    subsets, jitter and turn augmentation; without: the first ``cfg.points`` stored points."""
    torch = _torch()
    mask = torch.from_numpy(s.mask[idx])
    clouds = torch.from_numpy(s.clouds[idx])
    P = clouds.shape[2]
    if cfg.points > P:
        raise ValueError(f"config.points: {cfg.points} points per object asked, the samples store {P}")
    base = torch.from_numpy(s.base[idx]).clone()
    yaw = torch.from_numpy(s.yaw[idx]).clone()
    heading = torch.from_numpy(s.yaw[idx] + s.delta[idx])  # goal heading of the observed long side
    order = torch.from_numpy(s.order[idx])
    if train is not None:
        B, M = mask.shape
        sel = torch.argsort(torch.rand(B, M, P, generator=gen), dim=-1)[..., : cfg.points]
        clouds = torch.gather(clouds, 2, sel[..., None].expand(B, M, cfg.points, 3))
        if train.jitter > 0:
            clouds = clouds + torch.randn(clouds.shape, generator=gen) * (train.jitter / CLOUD_SCALE)
        free = base[..., 7] < 0.5  # not the anchor
        if train.yaw_augment > 0:  # another initial heading: the goal heading stays
            turn = (torch.rand(B, M, generator=gen, dtype=torch.float64) * 2 - 1) * math.pi
            use = (torch.rand(B, M, generator=gen) < train.yaw_augment) & free
            yaw = yaw + torch.where(use, turn, torch.zeros_like(turn))
        if train.flip > 0:  # the box frame turned by pi: the cloud turns in it, the goal heading too
            use = (torch.rand(B, M, generator=gen) < train.flip) & free
            sign = torch.where(use, -1.0, 1.0)[..., None, None]
            clouds = torch.cat([clouds[..., :2] * sign, clouds[..., 2:]], dim=-1)
            heading = heading + torch.where(use, math.pi, 0.0).double()
    else:
        clouds = clouds[:, :, : cfg.points]
    target = torch.cat(
        [
            torch.from_numpy(s.target_xy[idx]),
            torch.stack(
                [torch.sin(2 * heading), torch.cos(2 * heading), torch.sin(heading), torch.cos(heading)],
                dim=-1,
            ).float(),
        ],
        dim=-1,
    )
    return {
        "clouds": clouds.contiguous().float(),
        "classes": torch.from_numpy(s.classes[idx]),
        "features": _features(base, yaw),
        "mask": mask,
        "target": target,
        "axis_mask": (order > 0) & mask,
        "dir_mask": (order == 1) & mask,
        "order": order,
        "heading": heading,
    }


def _loss(pred: Any, b: Mapping[str, Any], rotation_weight: float) -> tuple[Any, dict[str, float]]:
    torch = _torch()
    m = b["mask"].float()
    ra = b["axis_mask"].float()
    rd = b["dir_mask"].float()
    t = b["target"]
    pos = ((pred[..., :2] - t[..., :2]) ** 2).sum(-1)
    axis = ((pred[..., 2:4] - t[..., 2:4]) ** 2).sum(-1)
    direction = ((pred[..., 4:6] - t[..., 4:6]) ** 2).sum(-1)
    n = m.sum().clamp_min(1.0)
    loss_pos = (pos * m).sum() / n
    loss_axis = (axis * ra).sum() / ra.sum().clamp_min(1.0)
    loss_dir = (direction * rd).sum() / rd.sum().clamp_min(1.0)
    loss = loss_pos + rotation_weight * (loss_axis + loss_dir)
    with torch.no_grad():
        err = torch.sqrt(pos) * POS_SCALE
        psi = _decode_heading(pred.double(), b["order"])
        k = b["order"].double().clamp_min(1.0)
        dd = torch.remainder(psi - b["heading"] + math.pi / k, 2 * math.pi / k) - math.pi / k
        da = torch.remainder(psi - b["heading"] + math.pi / 2, math.pi) - math.pi / 2
        na = ra.sum().clamp_min(1.0)
        stats = {
            "loss": float(loss),
            "pos": float(loss_pos),
            "axis": float(loss_axis),
            "dir": float(loss_dir),
            "pos_err_cm": float((err * m).sum() / n * 100),
            "yaw_err_deg": float((dd.abs() * ra).sum() / na * 180 / math.pi),
            "axis_err_deg": float((da.abs() * ra).sum() / na * 180 / math.pi),
        }
    return loss, stats


def _decode_heading(pred: Any, order: Any) -> Any:
    """The goal heading ``psi`` (radians) from the outputs: the axis from ``sin 2 psi, cos 2 psi``;
    for order 1 the end of the axis that agrees with the direction output."""
    torch = _torch()
    a = torch.atan2(pred[..., 2], pred[..., 3]) / 2
    agree = torch.cos(a) * pred[..., 5] + torch.sin(a) * pred[..., 4]
    flip = (order == 1) & (agree < 0)
    return torch.where(flip, a + math.pi, a)


def train_structformer(
    samples: StructFormerSamples,
    *,
    config: StructFormerConfig | None = None,
    train: StructFormerTrainConfig | None = None,
    progress: bool = False,
    max_steps: int | None = None,
    log: Any = None,
    log_every: int = 1,
    num_threads: int | None = 1,
) -> tuple[Any, dict[str, Any]]:
    """Train a fresh model on ``samples`` (see the module docstring).

    Args:
        samples: from :func:`structformer_samples`.
        config, train: model sizes and training settings (defaults: the shipped recipe).
        max_steps: stop after this many optimiser steps (tests; ``None``: all epochs).
        log: a callable taking a line of text every ``log_every`` epochs and after the last
            (e.g. ``print``), or ``None``.
        num_threads: torch threads while training (restored after; ``None``: leave as is).
            One thread is the default: with this small model two threads on a busy 2-core
            machine were measured 10x slower per step (3.7 s vs 0.29 s at batch 32).

    Returns:
        ``(model in eval mode, info)``; ``info`` holds ``history`` (per epoch: train and
        validation loss, position error cm, yaw error degrees), ``steps``, ``seconds``,
        ``seconds_per_step``, the ``train``/``val`` scene ids and the sample ``stats``.
    """
    cfg = StructFormerConfig() if config is None else config
    tc = StructFormerTrainConfig() if train is None else train
    if not isinstance(samples, StructFormerSamples) or len(samples) == 0:
        raise ValueError("samples: expected non-empty StructFormerSamples (structformer_samples(records))")
    with _threads(num_threads):
        return _train(samples, cfg, tc, progress, max_steps, log, log_every)


def _train(
    samples: StructFormerSamples,
    cfg: StructFormerConfig,
    tc: StructFormerTrainConfig,
    progress: bool,
    max_steps: int | None,
    log: Any,
    log_every: int,
) -> tuple[Any, dict[str, Any]]:
    torch = _torch()
    rng = np.random.default_rng([tc.seed, 0x57F])
    S = len(samples)
    perm = rng.permutation(S)
    n_val = int(round(S * tc.val_fraction)) if S > 1 else 0
    n_val = min(n_val, S - 1)
    val_idx, train_idx = np.sort(perm[:n_val]), np.sort(perm[n_val:])
    torch.manual_seed(tc.seed)
    model = StructFormerNet(cfg)
    gen = torch.Generator().manual_seed(tc.seed)
    opt = torch.optim.Adam(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    per_epoch = -(-len(train_idx) // tc.batch_size)
    total = per_epoch * tc.epochs if max_steps is None else min(per_epoch * tc.epochs, int(max_steps))
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda step: 0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(step, total) / max(total, 1)))
    )
    history: list[dict[str, Any]] = []
    steps = 0
    t0 = time.perf_counter()
    from tqdm import tqdm

    bar = tqdm(total=total, unit="step", desc="structformer", disable=not progress)
    for epoch in range(tc.epochs):
        if steps >= total:
            break
        model.train()
        order = rng.permutation(train_idx)
        acc: dict[str, float] = {}
        nb = 0
        for j in range(0, len(order), tc.batch_size):
            if steps >= total:
                break
            b = _batch(samples, order[j : j + tc.batch_size], cfg, tc, gen)
            pred = model(b["clouds"], b["classes"], b["features"], b["mask"])
            loss, st = _loss(pred, b, tc.rotation_weight)
            opt.zero_grad()
            loss.backward()
            if tc.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), tc.grad_clip)
            opt.step()
            sched.step()
            steps += 1
            nb += 1
            for k_, v in st.items():
                acc[k_] = acc.get(k_, 0.0) + v
            bar.update(1)
        row: dict[str, Any] = {
            "epoch": epoch + 1,
            "steps": steps,
            **{f"train_{k_}": round(v / max(nb, 1), 5) for k_, v in acc.items()},
        }
        if len(val_idx):
            row.update(
                {
                    f"val_{k_}": round(v, 5)
                    for k_, v in _evaluate(
                        model, samples.subset(val_idx), cfg, tc.rotation_weight, 64
                    ).items()
                }
            )
        history.append(row)
        if log is not None and (
            (epoch + 1) % max(1, log_every) == 0 or epoch + 1 == tc.epochs or steps >= total
        ):
            log(_epoch_line(row, tc.epochs))
    bar.close()
    seconds = time.perf_counter() - t0
    model.eval()
    info = {
        "history": history,
        "steps": steps,
        "seconds": round(seconds, 2),
        "seconds_per_step": round(seconds / max(steps, 1), 4),
        "train_scenes": [str(x) for x in samples.scene_ids[train_idx]],
        "val_scenes": [str(x) for x in samples.scene_ids[val_idx]],
        "stats": dict(samples.stats),
    }
    return model, info


def _epoch_line(row: Mapping[str, Any], epochs: int) -> str:
    line = (
        f"epoch {row['epoch']}/{epochs} step {row['steps']}: train loss {row.get('train_loss', float('nan')):.4f} "
        f"pos {row.get('train_pos_err_cm', float('nan')):.1f} cm"
    )
    if "val_loss" in row:
        line += (
            f" | val loss {row['val_loss']:.4f} pos {row['val_pos_err_cm']:.1f} cm "
            f"axis {row['val_axis_err_deg']:.1f} deg yaw {row['val_yaw_err_deg']:.1f} deg"
        )
    return line


def evaluate_samples(
    model: Any,
    samples: StructFormerSamples,
    config: StructFormerConfig | None = None,
    rotation_weight: float = 1.0,
    batch_size: int = 64,
    num_threads: int | None = 1,
) -> dict[str, float]:
    """Loss, position error (cm) and yaw error (degrees, modulo the class's rotation order) of
    ``model`` on ``samples`` (no augmentation; the first ``points`` stored points; torch on
    ``num_threads`` threads, restored after)."""
    with _threads(num_threads):
        return _evaluate(model, samples, config, rotation_weight, batch_size)


def _evaluate(
    model: Any,
    samples: StructFormerSamples,
    config: StructFormerConfig | None,
    rotation_weight: float,
    batch_size: int,
) -> dict[str, float]:
    torch = _torch()
    cfg = model.config if config is None else config
    was = model.training
    model.eval()
    tot: dict[str, float] = {}
    w_sum = 0.0
    with torch.no_grad():
        for j in range(0, len(samples), batch_size):
            idx = np.arange(j, min(j + batch_size, len(samples)))
            b = _batch(samples, idx, cfg, None, None)
            pred = model(b["clouds"], b["classes"], b["features"], b["mask"])
            _, st = _loss(pred, b, rotation_weight)
            w = float(b["mask"].sum())
            w_sum += w
            for k, v in st.items():
                tot[k] = tot.get(k, 0.0) + v * w
    model.train(was)
    return {k: v / max(w_sum, 1.0) for k, v in tot.items()}


# ---------------------------------------------------------------------------------------------
# checkpoints
def _atomic_write(data: bytes, path: Path) -> None:
    from sgbot.base.files import atomic_write_bytes

    atomic_write_bytes(path, data, durable=True)


def save_structformer(
    path: str | os.PathLike[str],
    model: Any,
    *,
    train: StructFormerTrainConfig | None = None,
    info: Mapping[str, Any] | None = None,
    data: Mapping[str, Any] | None = None,
) -> Path:
    """Write a checkpoint (atomically): the model config and weights, the training config, the
    training history and what data it saw.  Returns the path."""
    import io

    torch = _torch()
    from sgbot.base.version import code_version

    info = dict(info or {})
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "kind": KIND,
        "code_version": code_version(),
        "config": model.config.to_dict(),
        "train": (train or StructFormerTrainConfig()).to_dict(),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "history": json.loads(json.dumps(info.get("history", []))),
        "summary": json.loads(
            json.dumps(
                {
                    k: info[k]
                    for k in ("steps", "seconds", "seconds_per_step", "stats", "val_scenes")
                    if k in info
                }
            )
        ),
        "data": json.loads(json.dumps(dict(data or {}))),
    }
    buf = io.BytesIO()
    torch.save(payload, buf)
    p = Path(path)
    _atomic_write(buf.getvalue(), p)
    return p


def load_structformer(path: str | os.PathLike[str]) -> tuple[Any, dict[str, Any]]:
    """``(model in eval mode, header)`` of a checkpoint written by :func:`save_structformer`.

    Raises:
        StructFormerUnavailable: the file is missing or is not a StructFormer checkpoint; the
            message names the file and the command that makes it (:data:`TRAIN_COMMAND`).
    """
    torch = _torch()
    p = Path(path)
    if not p.is_file():
        raise StructFormerUnavailable(
            f"StructFormer checkpoint not found: {str(p)!r}. Train it with `{TRAIN_COMMAND}` "
            f"(e.g. `sgbot baseline-train structformer --data DIR --out {p}`), or pass checkpoint=PATH"
        )
    try:
        payload = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # a truncated or foreign file
        raise StructFormerUnavailable(
            f"StructFormer checkpoint {str(p)!r} cannot be read ({type(exc).__name__}: "
            f"{exc}); retrain it with `{TRAIN_COMMAND}`"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT or payload.get("kind") != KIND:
        raise StructFormerUnavailable(
            f"{str(p)!r} is not a StructFormer checkpoint (format "
            f"{payload.get('format') if isinstance(payload, dict) else type(payload).__name__!r}); "
            f"make one with `{TRAIN_COMMAND}`"
        )
    if payload.get("format_version") != FORMAT_VERSION:
        raise StructFormerUnavailable(
            f"{str(p)!r} has format_version {payload.get('format_version')!r}, this sgbot "
            f"reads {FORMAT_VERSION}; retrain it with `{TRAIN_COMMAND}`"
        )
    try:
        cfg = StructFormerConfig.from_dict(payload["config"])
        model = StructFormerNet(cfg)
        model.load_state_dict(payload["state_dict"])
    except (KeyError, ValueError, RuntimeError) as exc:  # a config or weights of another layout
        raise StructFormerUnavailable(
            f"StructFormer checkpoint {str(p)!r} does not match this sgbot's model "
            f"({type(exc).__name__}: {str(exc)[:300]}); retrain it with `{TRAIN_COMMAND}`"
        ) from None
    model.eval()
    header = {k: v for k, v in payload.items() if k != "state_dict"}
    return model, header


# ---------------------------------------------------------------------------------------------
# the goal source
class StructFormerBaseline:
    """The StructFormer-style goal source: ``(observation, graph=None) -> GoalScene`` (module docstring).

    Args:
        checkpoint: a file of :func:`save_structformer` (default :data:`DEFAULT_CHECKPOINT` when
            it exists, else the shipped :data:`SHIPPED_CHECKPOINT`); loaded at construction.
        model: an in-memory model instead of a checkpoint (e.g. a fresh one in tests).
        seed: seed of the point subsets fed to the model.
        rules: commonsense rules for ``graph=None`` (which objects stay, and the anchor).
        keep_anchor: the anchor keeps its observed pose (the authors' plate anchoring); False:
            it moves as predicted too.
        num_threads: torch threads of a prediction (set for the call, then restored; ``None``:
            leave as is).

    Raises:
        StructFormerUnavailable: the checkpoint is missing or unreadable (the message says what to run).
    """

    name = "structformer"

    def __init__(
        self,
        checkpoint: str | os.PathLike[str] | None = None,
        *,
        model: Any = None,
        seed: int = 0,
        rules: Any = None,
        keep_anchor: bool = True,
        num_threads: int | None = 1,
    ) -> None:
        _threads(num_threads)  # checks the value
        self.num_threads = num_threads
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed: expected an int, got {seed!r}")
        self.seed = int(seed)
        self.rules = rules
        self.keep_anchor = bool(keep_anchor)
        if model is not None:
            if not hasattr(model, "config") or not callable(model):
                raise ValueError(f"model: expected a StructFormerNet, got {type(model).__name__}")
            self.model, self.header, self.checkpoint = model, {}, None
        else:
            if checkpoint is None:
                checkpoint = DEFAULT_CHECKPOINT if Path(DEFAULT_CHECKPOINT).exists() else SHIPPED_CHECKPOINT
            self.checkpoint = Path(checkpoint)
            self.model, self.header = load_structformer(self.checkpoint)
        self.model.eval()

    def __repr__(self) -> str:
        return f"StructFormerBaseline(checkpoint={str(self.checkpoint) if self.checkpoint else None!r}, seed={self.seed})"

    def goal_graph(self, observation: Any) -> Any:
        """The commonsense goal graph of the observation (which objects stay, and the anchor)."""
        return observation_goal_graph(observation, rules=self.rules)

    def predict(
        self, observation: Any, nodes: Sequence[int], anchor: int, *, seed: int | None = None
    ) -> dict[int, tuple[np.ndarray, float]]:
        """``{node: (goal box centre (3,) metres, turn Delta radians)}`` for the observed ``nodes``."""
        torch = _torch()
        objs = observation_objects(observation)
        table = observation.table
        seed = self.seed if seed is None else int(seed)
        cfg = self.model.config
        rng = np.random.default_rng([seed, 0x5F0])
        tok = _tokens(objs, list(nodes), anchor, table, cfg.points, rng)
        with torch.no_grad(), _threads(self.num_threads):
            feats = _features(torch.from_numpy(tok["base"])[None], torch.from_numpy(tok["yaw"])[None])
            out = (
                self.model(
                    torch.from_numpy(tok["clouds"])[None],
                    torch.from_numpy(tok["classes"])[None],
                    feats,
                    torch.ones(1, len(nodes), dtype=torch.bool),
                )[0]
                .double()
                .numpy()
            )
        ab = np.asarray(objs[anchor].box, dtype=np.float64)
        orders = [rotation_order(objs[n].cls) for n in nodes]
        psi = _decode_heading(torch.from_numpy(out), torch.tensor(orders)).numpy()
        res: dict[int, tuple[np.ndarray, float]] = {}
        for i, n in enumerate(nodes):
            b = np.asarray(objs[n].box, dtype=np.float64)
            k = orders[i]
            if k == 0:
                delta = 0.0
            else:  # the predicted goal heading of the long side, less the observed one
                delta = wrap_angle(float(psi[i]) - b[6])
                if k == 2:  # a box: the smaller of the two equivalent turns
                    delta = wrap_angle(2 * delta) / 2
            xy = ab[3:5] + POS_SCALE * out[i, :2]
            gb = np.array([b[0], b[1], b[2], xy[0], xy[1], 0.0, b[6] + delta])
            x, y = clamp_to_table(gb, table)  # a goal on the table, table.margin inside its edges
            res[n] = (np.array([x, y, table.height + b[2] / 2]), delta)
        return res

    def __call__(self, observation: Any, graph: Any = None, *, seed: int | None = None) -> GoalScene:
        """The goal scene of an observation.

        Args:
            observation: an :class:`~sgbot.observe.Observation`.
            graph: a goal graph: only which objects stay (its objects) and the anchor are taken
                from it (the model is not conditioned on relations); ``None``: the commonsense graph.
            seed: overrides the source's seed for this call.

        Returns:
            A :class:`GoalScene` (source ``"structformer"``); ``meta`` holds the seed, the
            anchor, the predicted turns and the time (ms).
        """
        t0 = time.perf_counter()
        seed = self.seed if seed is None else int(seed)
        objs = observation_objects(observation)
        g = self.goal_graph(observation) if graph is None else graph
        kept, removed = check_graph_against_observation(g, objs)
        if not kept:
            return GoalScene(
                {}, removed, g, self.name, {"seed": seed, "note": "no object stays on the table"}
            )
        anchor = observed_anchor(g, objs)
        if anchor is None:  # pragma: no cover - a graph with objects always has one
            anchor = kept[0]
        pred = self.predict(observation, kept, anchor, seed=seed)
        objects: dict[int, GoalObject] = {}
        turns: dict[str, float] = {}
        for n in kept:
            ob = np.asarray(objs[n].box, dtype=np.float64)
            centre, delta = pred[n]
            if n == anchor and self.keep_anchor:
                centre, delta = np.array([ob[3], ob[4], centre[2]]), 0.0
            pts, _ = move_cloud(objs[n].points, ob[3:6], centre, delta)
            box = np.array(
                [ob[0], ob[1], ob[2], centre[0], centre[1], centre[2], wrap_angle(float(ob[6]) + delta)]
            )
            objects[n] = GoalObject(n, vocab.normalise_class(objs[n].cls), box, pts)
            turns[str(n)] = round(float(delta), 5)
        meta = {
            "seed": seed,
            "anchor": anchor,
            "keep_anchor": self.keep_anchor,
            "graph_source": "commonsense" if graph is None else "given",
            "turns": turns,
            "goal_points": "observed partial cloud moved rigidly to the predicted pose",
            "checkpoint": None if self.checkpoint is None else str(self.checkpoint),
            "ms": {"total": round((time.perf_counter() - t0) * 1e3, 2)},
        }
        return GoalScene(objects, removed, g, self.name, meta)


# ---------------------------------------------------------------------------------------------
# from a dataset folder to a checkpoint
def train_structformer_on_dataset(
    data: str | os.PathLike[str],
    out: str | os.PathLike[str] = DEFAULT_CHECKPOINT,
    *,
    config: StructFormerConfig | None = None,
    train: StructFormerTrainConfig | None = None,
    cache: str | os.PathLike[str] | None = None,
    max_scenes: int | None = None,
    store_points: int = 384,
    progress: bool = False,
    log: Any = None,
    num_threads: int | None = 1,
) -> dict[str, Any]:
    """Observe the train split of the dataset at ``data`` (cached in ``cache``, default
    ``OUT.samples.npz``), train, and write the checkpoint ``out``.

    Returns a summary: ``checkpoint``, ``cache``, ``cache_hit``, ``observe_seconds``, the
    training ``info`` of :func:`train_structformer` and the final validation numbers.
    """
    from sgbot.imagine.train.data import load_records, manifest_table
    from sgbot.scene.table import DEFAULT_TABLE

    cfg = StructFormerConfig() if config is None else config
    tc = StructFormerTrainConfig() if train is None else train
    if store_points < cfg.points:
        raise ValueError(
            f"store_points: expected at least config.points ({cfg.points}), got {store_points!r}"
        )
    records, manifest = load_records(data, "train")
    if max_scenes is not None:
        if isinstance(max_scenes, bool) or not isinstance(max_scenes, int) or max_scenes < 1:
            raise ValueError(f"max_scenes: expected an int >= 1, got {max_scenes!r}")
        records = records[:max_scenes]
    table = manifest_table(manifest) or DEFAULT_TABLE
    out_p = Path(out)
    cache_p = Path(cache) if cache is not None else out_p.with_name(out_p.name + ".samples.npz")
    key = _samples_key(records, store_points, tc.seed, tc.goal_sources, table, manifest)
    t0 = time.perf_counter()
    samples = StructFormerSamples.load(cache_p, key)
    hit = samples is not None
    if samples is None:
        samples = structformer_samples(
            records,
            table=table,
            points=store_points,
            seed=tc.seed,
            goal_sources=tc.goal_sources,
            progress=progress,
            manifest=manifest,
        )
        samples.save(cache_p)
    t_obs = time.perf_counter() - t0
    if log is not None:
        log(
            f"samples: {len(samples)} scenes, {int(samples.mask.sum())} objects ({'cache' if hit else 'observed'}, "
            f"{t_obs:.1f} s) {samples.stats}"
        )
    model, info = train_structformer(
        samples,
        config=cfg,
        train=tc,
        progress=progress,
        log=log,
        log_every=max(1, tc.epochs // 10),
        num_threads=num_threads,
    )
    save_structformer(
        out_p,
        model,
        train=tc,
        info=info,
        data={
            "dataset": str(data),
            "key": key,
            "scenes": len(samples),
            "goal_sources": list(tc.goal_sources),
            "max_scenes": max_scenes,
        },
    )
    last = info["history"][-1] if info["history"] else {}
    return {
        "checkpoint": str(out_p),
        "cache": str(cache_p),
        "cache_hit": hit,
        "observe_seconds": round(t_obs, 2),
        "info": info,
        "final": last,
    }
