"""The learned segmenter: a compact encoder-decoder trained from scratch on the dataset's renders.

    from sgbot.observe.learned import LearnedSegmenter
    seg = LearnedSegmenter()                      # the shipped python/sgbot/weights/segmenter.pt
    masks = seg.segment(frame)                    # {1: (mask (H, W) bool, "plate", 0.99), ...}
    probs = seg.class_probabilities(frame)        # (C, H, W) float32, channels seg.classes

* :mod:`~sgbot.observe.learned.config`: the recipe as data (:class:`NetConfig`, :class:`TrainSettings`,
  :class:`SegmenterRecipe`, :data:`HEAD_CLASSES`); no torch.
* :mod:`~sgbot.observe.learned.features`: a frame at the network's scale and its input channels.
* :mod:`~sgbot.observe.learned.net`: :class:`SegmenterNet` (semantic, centre and offset heads).
* :mod:`~sgbot.observe.learned.data`: the training frames cached in RAM and augmented crops.
* :mod:`~sgbot.observe.learned.train`: :func:`train_segmenter` (``sgbot train segmenter``).
* :mod:`~sgbot.observe.learned.weights`: weights files, checkpoints, the ``recipe.json`` entry.
* :mod:`~sgbot.observe.learned.segmenter`: :class:`LearnedSegmenter`.
* :mod:`~sgbot.observe.learned.measure`: UOIS overlap P/R/F, mask IoU, class accuracy on a split.

Floor ``observe``; this package loads torch, so :mod:`sgbot.observe` does not import it (its
registry does, lazily).  Names here load on first use.
"""

from __future__ import annotations

from sgbot.base.lazy import lazy_exports

_EXPORTS = {
    "HEAD_CLASSES": "config",
    "NetConfig": "config",
    "TrainSettings": "config",
    "SegmenterRecipe": "config",
    "tiny_recipe": "config",
    "SegmenterNet": "net",
    "train_segmenter": "train",
    "LearnedSegmenter": "segmenter",
    "shipped_weights": "weights",
    "evaluate_segmenter": "measure",
}

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
