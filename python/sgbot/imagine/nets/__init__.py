"""The imagination's networks (torch).

* :mod:`~sgbot.imagine.nets.atlasnet` -- AtlasNet: a PointNet encoder and patch decoders; A (the
  shape auto-encoder) and B (the shape-prior encoder) are two of them; cloud normalisation and
  the chamfer distance; its sizes (:mod:`~sgbot.imagine.nets.atlas_config`, no torch).
* :mod:`~sgbot.imagine.nets.graph2box` -- Graph-to-3D with shape priors
  (:class:`~sgbot.imagine.nets.graph2box.Graph2Box`), on triplet graph convolutions
  (:mod:`~sgbot.imagine.nets.gcn`); its settings (:mod:`~sgbot.imagine.nets.graph_config`, no
  torch) and its inputs (:mod:`~sgbot.imagine.nets.graph_data`: yaw bins, graph batches,
  mirrored samples).

Imports only :mod:`sgbot.base` of sgbot.
"""
