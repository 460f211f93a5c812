"""The compiled kernels (``sgbot._core``, C++ behind pybind11) and their Python wrappers: one
module per ``bindings/bind_*.cpp``.

* :mod:`~sgbot.native.geometry` (``bind_geometry.cpp``) -- depth back-projection, voxel
  downsampling, statistical outlier removal, farthest point sampling, ``transform_points``.
* :mod:`~sgbot.native.kdtree` (``bind_kdtree.cpp``) -- :class:`~sgbot.native.kdtree.KDTree`.
* :mod:`~sgbot.native.match` (``bind_match.cpp``) -- multi-seed ICP: ``match``, ``match_batch``,
  ``seed_rotations``.
* :mod:`~sgbot.native.occupancy` (``bind_occupancy.cpp``) -- ``nearest_distances``,
  ``check_occupancy``: is a goal region free?
* :mod:`~sgbot.native.collision` (``bind_collision.cpp``) -- convex hulls and collision checks (FCL).
* :mod:`~sgbot.native.layout` (``bind_layout.cpp``) -- the layout solver's penalty and minimiser.
* :mod:`~sgbot.native.segment` (``bind_segment.cpp``) -- geometric segmentation: ``fit_plane``
  (PCL RANSAC, least-squares refit) and ``segment_tabletop`` (table plane, heights, clusters).
* :mod:`~sgbot.native.grasp` (``bind_grasp.cpp``) -- grasp planning's hot loops: ``estimate_normals``,
  ``sample_antipodal_pairs`` and ``GraspScene`` (the hand's boxes against the clouds and the table).

Each wrapper owns its kernel's public names, defaults and documentation and converts its
arguments with :mod:`sgbot.base.checks` before the C++ sees them.  Imports only
:mod:`sgbot.base` and ``sgbot._core``; importing this package itself loads nothing.
"""
