"""The segmenters by name, for the command line and the API's ``segmenter=`` arguments.

=================  ==========================================================================
``ground-truth``   :class:`~sgbot.observe.segmenters.GroundTruthSegmenter`: the simulator's
                   masks (needs ``classes`` {node: cls}; frames with a ``seg`` image)
``geometric``      :class:`~sgbot.observe.geometric.GeometricSegmenter`: table plane + clusters
                   (C++/PCL), classes from the learned model's class map
``learned``        :class:`~sgbot.observe.learned.segmenter.LearnedSegmenter`: the shipped
                   PyTorch instance segmenter
=================  ==========================================================================
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sgbot.base import vocab
from sgbot.observe.geometric import GeometricSegmenter
from sgbot.observe.segmenters import GroundTruthSegmenter

__all__ = ["SEGMENTERS", "DEFAULT_SEGMENTER", "make_segmenter"]

SEGMENTERS: tuple[str, ...] = vocab.SEGMENTERS
#: What the simulated commands use unless told otherwise.
DEFAULT_SEGMENTER: str = "ground-truth"


def make_segmenter(
    name: str,
    *,
    classes: Mapping[int, str] | None = None,
    weights: str | None = None,
    num_threads: int = 1,
) -> Any:
    """A segmenter by name (one of :data:`SEGMENTERS`).

    Args:
        name: ``ground-truth``, ``geometric`` or ``learned``.
        classes: ``{node: class}`` of the objects (``ground-truth`` only: it reports these nodes).
        weights: the learned model's weights file (``None``: the shipped
            ``python/sgbot/weights/segmenter.pt``); used by ``learned`` and ``geometric``.
        num_threads: threads of the learned model and the native kernels.
    """
    if name == "ground-truth":
        if classes is None:
            raise ValueError("segmenter 'ground-truth': needs classes {node: cls} (a simulated table)")
        return GroundTruthSegmenter(classes)
    if name not in SEGMENTERS:
        raise ValueError(f"segmenter: expected one of {', '.join(SEGMENTERS)}, got {name!r}")
    from sgbot.observe.learned.segmenter import LearnedSegmenter  # deferred: loads torch

    learned = LearnedSegmenter(weights, num_threads=num_threads)
    if name == "learned":
        return learned
    return GeometricSegmenter(classifier=learned, num_threads=num_threads)
