"""What a table scene is, before any stage acts on it: the table, boxes, and the goal contract.

* :mod:`~sgbot.scene.table` -- :class:`~sgbot.scene.table.TableSpec` (a rectangular table top in
  the world frame) and ``DEFAULT_TABLE``.
* :mod:`~sgbot.scene.boxes` -- boxes ``[l, w, h, cx, cy, cz, yaw]``: checks, footprints,
  overlaps, volumes, 3-D IoU, the boxes of posed objects and point sets, class symmetries.
* :mod:`~sgbot.scene.goal` -- :class:`~sgbot.scene.goal.GoalScene`, what imagination hands to
  execution: a goal box and a dense goal cloud per object.

Frames and units: world z-up, metres, radians.  Imports only :mod:`sgbot.base` (and shapely,
on first use, for footprint overlaps).
"""
