"""The instance classifier: the class of an instance mask from its own pixels at full resolution.

    from sgbot.observe.classify import InstanceClassifier
    clf = InstanceClassifier()                      # the shipped python/sgbot/weights/classifier.pt
    clf.classify(frame, [mask_1, mask_2])           # [("fork", 0.99), ("plate", 0.97)]

A segmenter that finds objects well but names them poorly (the geometric one's clusters, the
learned one's instances at 320 x 240, where a fork's tines vanish) gets its classes here: each
mask is cut out of the full-resolution frame, turned onto its major axis and resized into a small
patch (RGB, mask, relative depth, relief above the surrounding table), and a small CNN reads it
with size features from the depth and K (the resizing hides the size; a teaspoon is a short
tablespoon).

* :mod:`~sgbot.observe.classify.config`: the recipe as data (:class:`PatchConfig`, :class:`NetConfig`,
  :class:`TrainSettings`, :class:`ClassifierRecipe`, :data:`CLASSES`); no torch.
* :mod:`~sgbot.observe.classify.patches`: a mask's patch, its canonical view and size features.
* :mod:`~sgbot.observe.classify.data`: the dataset's instances cut out and cached, augmented inputs.
* :mod:`~sgbot.observe.classify.net`: :class:`ClassifierNet`.
* :mod:`~sgbot.observe.classify.train`: :func:`train_classifier`.
* :mod:`~sgbot.observe.classify.weights`: the weights file and the ``recipe.json`` entry.
* :mod:`~sgbot.observe.classify.classifier`: :class:`InstanceClassifier`.
* :mod:`~sgbot.observe.classify.measure`: accuracy on a split from ground-truth masks.

Floor ``observe``; this package loads torch, so :mod:`sgbot.observe` does not import it.  Names
here load on first use.
"""

from __future__ import annotations

from sgbot.base.lazy import lazy_exports

_EXPORTS = {
    "CLASSES": "config",
    "PatchConfig": "config",
    "NetConfig": "config",
    "TrainSettings": "config",
    "ClassifierRecipe": "config",
    "tiny_recipe": "config",
    "ClassifierNet": "net",
    "train_classifier": "train",
    "InstanceClassifier": "classifier",
    "shipped_weights": "weights",
    "evaluate_classifier": "measure",
}

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
