"""The StructFormer-style goal source: ``StructFormerBaseline(observation, graph=None) -> GoalScene``.

The anchor keeps its observed pose; every other object's observed cloud is turned by the predicted
turn about its box centre and carried to the predicted centre (clamped ``table.margin`` inside the
table edges), its box bottom set on the table: the goal cloud is the observed partial cloud moved
rigidly, as in ``graph-placement`` (:mod:`sgbot.baselines.structformer`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sgbot.base import vocab
from sgbot.base.checks import as_int
from sgbot.base.threads import torch_threads
from sgbot.base.transforms import wrap_angle
from sgbot.baselines.common import (
    clamp_to_table,
    goal_inputs,
    move_cloud,
    nothing_stays,
    observation_goal_graph,
    observed_anchor,
)
from sgbot.baselines.structformer.checkpoint import load_structformer
from sgbot.baselines.structformer.config import (
    DEFAULT_CHECKPOINT,
    POS_SCALE,
    SHIPPED_CHECKPOINT,
    rotation_order,
)
from sgbot.baselines.structformer.net import decode_heading, placement_features
from sgbot.baselines.structformer.samples import object_tokens
from sgbot.observe.observation import observed_objects
from sgbot.scene.goal import GoalObject, GoalScene

__all__ = ["StructFormerBaseline"]


class StructFormerBaseline:
    """The StructFormer-style goal source: ``(observation, graph=None) -> GoalScene`` (module docstring).

    Args:
        checkpoint: a file of :func:`~sgbot.baselines.save_structformer` (default :data:`DEFAULT_CHECKPOINT` when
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
        torch_threads(num_threads)  # checks the value
        self.num_threads = num_threads
        self.seed = as_int(seed, "seed")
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
        objs = observed_objects(observation)
        table = observation.table
        seed = self.seed if seed is None else int(seed)
        cfg = self.model.config
        rng = np.random.default_rng([seed, 0x5F0])
        tok = object_tokens(objs, list(nodes), anchor, table, cfg.points, rng)
        with torch.no_grad(), torch_threads(self.num_threads):
            feats = placement_features(
                torch.from_numpy(tok["base"])[None], torch.from_numpy(tok["yaw"])[None]
            )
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
        psi = decode_heading(torch.from_numpy(out), torch.tensor(orders)).numpy()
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
        objs, g, kept, removed = goal_inputs(observation, graph, self)
        if not kept:
            return nothing_stays(removed, g, self.name, seed)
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
