"""A StructFormer-style baseline: a transformer over per-object observed clouds that regresses goal poses.

StructFormer (Liu et al., ICRA 2022; ``wliu88/StructFormer``) encodes each object's partial point
cloud, runs a transformer over the object tokens and a language instruction, and regresses each
object's goal pose.  Here there is no instruction: the "structure" is the tidy arrangement the
dataset's goals follow, so the model is conditioned on nothing but the observation and learns
the dataset's goal poses (by default only from the scenes whose goal graph is the commonsense one:
the other 30 % change relations in ways an unconditioned model cannot know, and a regressor
trained on them would average, e.g., a fork left and right of the plate onto the plate).

Model (:class:`~sgbot.baselines.StructFormerNet`, sizes in :class:`~sgbot.baselines.StructFormerConfig`),
one token per object:

* a PointNet embedding (shared per-point MLP ``3 -> 32 -> 64 -> 128``, max-pool) of the object's
  observed cloud in its observed box frame (centred on the box, turned so that x runs along the
  box's long side, divided by :data:`~sgbot.baselines.structformer.config.CLOUD_SCALE` metres;
  size kept);
* a class embedding;
* an MLP of its observed placement: centre relative to the anchor
  (/ :data:`~sgbot.baselines.structformer.config.POS_SCALE`), centre relative to the table
  (/ half extents), box ``l, w, h`` (/ ``CLOUD_SCALE``), an anchor flag and the long side's
  heading ``phi`` as ``sin 2 phi, cos 2 phi``;
* summed, then a transformer encoder (no positional encoding: the output is permutation
  equivariant over objects) and a head giving, per object, the goal ``x, y`` of its observed box
  centre relative to the anchor's observed centre (/ ``POS_SCALE``) and the goal heading
  ``psi`` of its long side twice: as an axis (``sin 2 psi, cos 2 psi``) and as a direction
  (``sin psi, cos psi``).  The axis is decoded first and the direction only picks its end: a
  regressed ``sin, cos`` pair averages two opposite answers into noise, and which end of a fork
  is its handle is much harder to see than how it lies (measured on 295 training scenes: axis
  errors of 2-7 degrees for cutlery on held-out scenes, the direction near chance).

Targets come from the true motion of each object, ``T = T_world_goal T_world_initial^-1``: the
goal of the observed box centre ``c`` is ``T c``; ``psi = phi + Delta`` with ``Delta`` the yaw
of ``T``.  Boxes (the same turned by pi) have no direction target, bodies of revolution
(plates, bowls, cans; :data:`sgbot.scene.boxes.SYMMETRY`) no rotation target at all (their
turn cannot be seen and they are not turned).  Loss: mean squared error of the position (scaled
units) plus ``rotation_weight`` times those of the axis and direction pairs, over the objects
that stay on the table (obstacles are not tokens).  Augmentation (non-anchor objects): random
point subsets and jitter, a random observed heading (the goal heading does not depend on it),
and the box frame turned by pi (cloud and goal heading turned with it).

At inference (:class:`~sgbot.baselines.StructFormerBaseline`) the anchor keeps its observed pose
(``keep_anchor``), every other object's observed cloud is turned by ``Delta = psi - phi`` about its
box centre and carried to the predicted centre (clamped to lie ``table.margin`` inside the table
edges), its box bottom set on the table (``z = table height + h / 2``):
the goal cloud is the observed partial cloud moved rigidly, as in ``graph-placement``.

Training (:func:`~sgbot.baselines.train_structformer_on_dataset`, which calls
:func:`~sgbot.baselines.train_structformer`;
``sgbot baseline-train structformer --data DIR --out FILE``): the observed clouds of the training
split are the back-projected initial views (:func:`sgbot.observe.observe` with ground-truth masks,
:func:`~sgbot.baselines.observe_record`), computed once and cached next to the checkpoint; Adam
with a cosine learning-rate decay, seeded (point subsets, the per-object turn augmentation, the
validation split and the initial weights).

Modules: :mod:`.config` (sizes, settings, constants; no torch), :mod:`.net` (the network),
:mod:`.samples` (training samples from dataset records), :mod:`.training` (training on samples),
:mod:`.recipe` (from a dataset folder to a checkpoint), :mod:`.checkpoint` (save and load),
:mod:`.baseline` (the goal source).  The public names are those of :mod:`sgbot.baselines`.
"""
