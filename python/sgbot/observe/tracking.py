"""Identities over time: an object keeps its node id after it is moved, whatever the segmenter.

A learned or geometric segmenter numbers the objects of every observation afresh; the execution loop
needs the ids of its goal graph. :class:`Tracker` keeps, for every node, its class and where it
should be now: its last observed centroid, moved by the motion the loop commanded (:meth:`expect`).
A new observation is matched to those expectations by the Hungarian method on the distance between
centroids, plus ``class_penalty`` metres where the classes differ (a class the segmenter flickers on
should not swap two neighbours, but a true match is not refused for it); pairs farther than ``gate``
stay apart. Matched objects take the node's id and keep its first class (the graph's); the rest get
new ids above every id seen so far. A node not seen keeps its expectation for later observations.

The first observation names the nodes: as they come (ids 1..N), or by ``names`` (e.g. the
simulator's ids, found by mask overlap, so that a dataset's goal graph applies: :func:`names_by_overlap`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from sgbot.observe.observation import Observation

__all__ = ["Tracker", "names_by_overlap"]


class Tracker:
    """Node ids across observations (see the module docstring).

    Args:
        gate: the farthest an object may be from where it was expected and keep its id, metres.
        class_penalty: metres added to the distance of a pair whose classes differ.
    """

    def __init__(self, *, gate: float = 0.08, class_penalty: float = 0.05) -> None:
        if not (gate > 0 and np.isfinite(gate)):
            raise ValueError(f"gate: expected metres > 0, got {gate!r}")
        if not (class_penalty >= 0 and np.isfinite(class_penalty)):
            raise ValueError(f"class_penalty: expected metres >= 0, got {class_penalty!r}")
        self.gate, self.class_penalty = float(gate), float(class_penalty)
        self.expected: dict[int, np.ndarray] = {}
        self.classes: dict[int, str] = {}
        self.next_id = 1

    def __len__(self) -> int:
        return len(self.expected)

    def expect(self, node: int, T_delta: np.ndarray) -> None:
        """Object ``node`` was moved by the world-frame motion ``T_delta`` (4, 4)."""
        node = int(node)
        if node in self.expected:
            T = np.asarray(T_delta, dtype=np.float64)
            if T.shape != (4, 4):
                raise ValueError(f"T_delta: expected a (4, 4) transform, got shape {T.shape}")
            self.expected[node] = T[:3, :3] @ self.expected[node] + T[:3, 3]

    def first(self, observation: Observation, names: Mapping[int, int] | None = None) -> Observation:
        """Start tracking: the observation relabelled by ``names`` {observed id: node} (ids not
        named get new ones above every named node)."""
        self.expected.clear()
        self.classes.clear()
        names = dict(names or {})
        if len(set(names.values())) != len(names):
            raise ValueError("names: two observed objects were given the same node id")
        self.next_id = max([0, *names.values()]) + 1
        mapping = {}
        for oid in sorted(observation.objects):
            mapping[oid] = int(names[oid]) if oid in names else self._new_id()
        return self._relabel(observation, mapping)

    def update(self, observation: Observation) -> Observation:
        """The observation relabelled by the tracked ids (see the module docstring)."""
        if not self.expected:
            return self.first(observation)
        nodes = sorted(self.expected)
        oids = sorted(observation.objects)
        cost = np.full((len(oids), len(nodes)), 1e6)
        for i, oid in enumerate(oids):
            o = observation.objects[oid]
            c = o.points.mean(axis=0)
            for j, n in enumerate(nodes):
                d = float(np.linalg.norm(c[:2] - self.expected[n][:2]))
                d += self.class_penalty if o.cls != self.classes[n] else 0.0
                if d <= self.gate:
                    cost[i, j] = d
        mapping: dict[int, int] = {}
        if cost.size:
            rows, cols = linear_sum_assignment(cost)
            for i, j in zip(rows.tolist(), cols.tolist()):
                if cost[i, j] < 1e6:
                    mapping[oids[i]] = nodes[j]
        for oid in oids:
            if oid not in mapping:
                mapping[oid] = self._new_id()
        return self._relabel(observation, mapping)

    def _new_id(self) -> int:
        self.next_id += 1
        return self.next_id - 1

    def _relabel(self, observation: Observation, mapping: Mapping[int, int]) -> Observation:
        objects = {}
        for oid, node in mapping.items():
            o = observation.objects[oid]
            cls = self.classes.setdefault(node, o.cls)
            objects[node] = replace(o, node=node, cls=cls)
            self.expected[node] = o.points.mean(axis=0)
            self.next_id = max(self.next_id, node + 1)
        meta = dict(observation.meta)
        meta["tracked"] = {int(k): int(v) for k, v in mapping.items()}
        meta["observed_classes"] = {int(mapping[k]): o.cls for k, o in observation.objects.items()}
        return Observation(dict(sorted(objects.items())), observation.frames, observation.table, meta)


def names_by_overlap(
    observation: Observation, frames: Sequence[Any], classes: Mapping[int, str]
) -> dict[int, int]:
    """``{observed id: node}``: each observed object named after the simulator's object its masks
    cover most (``frame.seg == node + 1``), one object per node (Hungarian on the pixel counts).
    Objects that cover no listed node keep no name."""
    nodes = sorted(int(n) for n in classes)
    oids = sorted(observation.objects)
    counts = np.zeros((len(oids), len(nodes)))
    for i, oid in enumerate(oids):
        for view, crop in observation.objects[oid].masks.items():
            seg = getattr(frames[view], "seg", None)
            if seg is None:
                raise ValueError("frames: naming by overlap needs frames with a 'seg' image")
            ids = np.asarray(seg)[crop.full()]
            for j, n in enumerate(nodes):
                counts[i, j] += np.count_nonzero(ids == n + 1)
    names: dict[int, int] = {}
    if counts.size:
        rows, cols = linear_sum_assignment(-counts)
        for i, j in zip(rows.tolist(), cols.tolist()):
            if counts[i, j] > 0:
                names[oids[i]] = nodes[j]
    return names
