"""Perception: segmenters and the assembly of per-object observations.

    from sgbot.observe import GroundTruthSegmenter, observe
    obs = observe(frames, GroundTruthSegmenter({1: "plate", 2: "fork"}), table=table)
    obs.objects[2].points      # (N, 3) world-frame points of the fork, views fused
    obs.objects[2].box         # [l, w, h, cx, cy, cz, yaw]

Any object with ``segment(frame) -> {node: (mask, cls)}`` is a :class:`Segmenter`.
"""

from __future__ import annotations

from sgbot.observe.observation import (
    ObjectObservation,
    Observation,
    box_from_points,
    min_area_rectangle,
    observe,
)
from sgbot.observe.segmenters import GroundTruthSegmenter, Segmenter

__all__ = [
    "Segmenter",
    "GroundTruthSegmenter",
    "ObjectObservation",
    "Observation",
    "observe",
    "box_from_points",
    "min_area_rectangle",
]
