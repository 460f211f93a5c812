"""The imagination stage: an observation and a goal graph -> a concrete goal scene.

* :mod:`~sgbot.imagine.imaginer` -- :class:`~sgbot.imagine.imaginer.Imaginer` (shape priors from
  the observed clouds, Graph-to-3D boxes and shape codes, AtlasNet clouds) and the shipped
  weight files; its defaults in :mod:`~sgbot.imagine.imaginer_config` (no torch).
* :mod:`~sgbot.imagine.fixups`, :mod:`~sgbot.imagine.repair`, :mod:`~sgbot.imagine.assembly` -- the
  named fix-ups that turn decoded boxes into a buildable goal, and their application in order.
* :mod:`~sgbot.imagine.checkpoints` -- training checkpoints and the inference files that ship.
* :mod:`sgbot.imagine.nets` -- the networks (AtlasNet, Graph-to-3D); :mod:`sgbot.imagine.train`
  -- their training data, loops, recipe and measurements.

May import every floor below it (base, native, scene, graph, sim, data, observe); torch loads with
the networks.  The result is a :class:`~sgbot.scene.goal.GoalScene`.
"""
