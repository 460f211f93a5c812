"""The simulated world (PyBullet): meshes, procedural objects, cameras, tabletop scenes.

* :mod:`~sgbot.sim.meshes` -- ``MeshData`` and the mesh builders (lathe, tube, convex hull,
  extrusion), surface sampling, OBJ writing.
* :mod:`~sgbot.sim.shapes` -- the seeded generator of every object class (cutlery, vessels,
  solids); :mod:`~sgbot.sim.objects` -- ``ObjectModel``, ``make_object``, ``ObjectLibrary``, the
  authors' per-class dynamics and sizes.
* :mod:`~sgbot.sim.external` -- external meshes from a manifest, with V-HACD collision pieces.
* :mod:`~sgbot.sim.camera` -- cameras, rendered ``Frame`` objects, sensor noise.
* :mod:`~sgbot.sim.scene` -- :class:`~sgbot.sim.scene.Scene`, a table and objects in a private
  PyBullet client (placement in :mod:`~sgbot.sim.placement`).
* :mod:`~sgbot.sim.synthetic` -- registration cases (partial views of real meshes) for the
  matcher's tests and benchmarks.

May import :mod:`sgbot.base`, :mod:`sgbot.native`, :mod:`sgbot.scene` and :mod:`sgbot.graph`.
PyBullet, scipy, shapely and trimesh load only inside the functions that need them, so importing
any of these modules starts no simulator.
"""
