"""The observation stage: RGB-D frames of one table state -> per-object clouds and boxes.

    from sgbot.observe import GroundTruthSegmenter, observe
    obs = observe(frames, GroundTruthSegmenter({1: "plate", 2: "fork"}), table=table)
    obs.objects[2].points      # (N, 3) world-frame points of the fork, views fused
    obs.objects[2].box         # [l, w, h, cx, cy, cz, yaw]

* :mod:`~sgbot.observe.segmenters` -- any object with ``segment(frame) -> {node: (mask, cls)}``
  is a :class:`Segmenter`; :class:`GroundTruthSegmenter` reads the simulator's masks.
* :mod:`~sgbot.observe.observation` -- :func:`observe` (segment, back-project, fuse, filter, fit
  a box), :class:`Observation`, :func:`observed_objects` (the checked contract the imagination
  and the baselines read).

May import :mod:`sgbot.base`, :mod:`sgbot.native`, :mod:`sgbot.scene`, :mod:`sgbot.graph`,
:mod:`sgbot.sim` and :mod:`sgbot.data`.
"""

from __future__ import annotations

from sgbot.observe.observation import (
    ObjectObservation,
    Observation,
    box_from_points,
    min_area_rectangle,
    observe,
    observed_objects,
)
from sgbot.observe.segmenters import GroundTruthSegmenter, Segmenter

__all__ = [
    "Segmenter",
    "GroundTruthSegmenter",
    "ObjectObservation",
    "Observation",
    "observe",
    "observed_objects",
    "box_from_points",
    "min_area_rectangle",
]
