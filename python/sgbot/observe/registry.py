"""The segmenters by name, for the command line and the API's ``segmenter=`` arguments.

=================  ==========================================================================
``ground-truth``   :class:`~sgbot.observe.segmenters.GroundTruthSegmenter`: the simulator's
                   masks (needs ``classes`` {node: cls}; frames with a ``seg`` image)
``geometric``      :class:`~sgbot.observe.geometric.GeometricSegmenter`: table plane + clusters
                   (C++/PCL), classes from the instance classifier
``learned``        :class:`~sgbot.observe.learned.segmenter.LearnedSegmenter`: the shipped
                   PyTorch instance segmenter (two passes), classes from it and the instance classifier
=================  ==========================================================================

Classes come from :class:`~sgbot.observe.classify.classifier.InstanceClassifier` (a small CNN on each
instance's full-resolution crop, ``python/sgbot/weights/classifier.pt``) when its weights exist (for
``learned``, combined with the learned segmenter's own class distribution:
:class:`~sgbot.observe.segmenters.ReclassifiedSegmenter`), else from the learned segmenter's own class map.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sgbot.base import vocab
from sgbot.observe.geometric import GeometricSegmenter
from sgbot.observe.segmenters import GroundTruthSegmenter, ReclassifiedSegmenter

__all__ = ["SEGMENTERS", "DEFAULT_SEGMENTER", "make_segmenter"]

SEGMENTERS: tuple[str, ...] = vocab.SEGMENTERS
#: What the simulated commands use unless told otherwise.
DEFAULT_SEGMENTER: str = "ground-truth"


def make_segmenter(
    name: str,
    *,
    classes: Mapping[int, str] | None = None,
    weights: str | None = None,
    classifier: str | bool | None = None,
    num_threads: int = 1,
) -> Any:
    """A segmenter by name (one of :data:`SEGMENTERS`).

    Args:
        name: ``ground-truth``, ``geometric`` or ``learned``.
        classes: ``{node: class}`` of the objects (``ground-truth`` only: it reports these nodes).
        weights: the learned segmenter's weights file (``None``: the shipped
            ``python/sgbot/weights/segmenter.pt``).
        classifier: the instance classifier's weights file (``None``: the shipped
            ``python/sgbot/weights/classifier.pt`` if it exists; ``False``: none, the class map).
        num_threads: threads of the learned models and the native kernels.
    """
    if name == "ground-truth":
        if classes is None:
            raise ValueError("segmenter 'ground-truth': needs classes {node: cls} (a simulated table)")
        return GroundTruthSegmenter(classes)
    if name not in SEGMENTERS:
        raise ValueError(f"segmenter: expected one of {', '.join(SEGMENTERS)}, got {name!r}")
    from sgbot.observe.classify.classifier import InstanceClassifier  # deferred: loads torch
    from sgbot.observe.classify.weights import shipped_weights

    crops = None
    if classifier is not False and (classifier is not None or shipped_weights().is_file()):
        crops = InstanceClassifier(None if classifier is None else str(classifier), num_threads=num_threads)
    if name == "geometric" and crops is not None:
        return GeometricSegmenter(classifier=crops, num_threads=num_threads)
    from sgbot.observe.learned.segmenter import LearnedSegmenter  # deferred: loads torch

    learned = LearnedSegmenter(weights, num_threads=num_threads)
    if name == "geometric":
        return GeometricSegmenter(classifier=learned, num_threads=num_threads)
    return learned if crops is None else ReclassifiedSegmenter(learned, crops)
