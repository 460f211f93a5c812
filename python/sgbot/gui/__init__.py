"""``sgbot gui``: the goal-graph editor, a local web page for SG-Bot's user-defined mode.

The page shows the observed table (each object outlined with its id and class), the goal graph as a
diagram seen from the viewer (left is left, behind is up) that the mouse edits (every edit through
:func:`sgbot.graph.validate`; a refused one says why beside its edge), the imagined goal scene from
above with the edges it satisfies, and the rearrangement: of a simulated table (progress, the step
strip, the final picture, the action log), or of a table seen from files its move plan (the moves
with their grasps, the plan's picture, ``plan.json`` to download).  Rooms, lowest first:

* :mod:`~sgbot.gui.errors` (each refusal's HTTP status), :mod:`~sgbot.gui.commands` (edit requests,
  checked), :mod:`~sgbot.gui.editor` (the goal graph with undo and redo), :mod:`~sgbot.gui.paths`
  (file names inside the working folder);
* :mod:`~sgbot.gui.scene` (the observed table: a dataset scene or RGB-D files),
  :mod:`~sgbot.gui.pictures` (PNGs and the top-down data), :mod:`~sgbot.gui.planning` (the move
  plan of a table from files), :mod:`~sgbot.gui.work` (imagine and rearrange),
  :mod:`~sgbot.gui.jobs` (the worker thread);
* :mod:`~sgbot.gui.session` (the API without HTTP), :mod:`~sgbot.gui.guard` (body limit, headers),
  :mod:`~sgbot.gui.api` (the Starlette app), :mod:`~sgbot.gui.server` (uvicorn), ``static/`` (the
  page: plain HTML, JavaScript and CSS, the diagram drawn in SVG).

Floor: above ``evaluation`` (it rebuilds dataset scenes with :func:`sgbot.evaluation.record_world`),
below ``cli``.  Importing this package loads nothing; the server library (Starlette, uvicorn) loads
with :mod:`~sgbot.gui.api` and :mod:`~sgbot.gui.server`.
"""

from __future__ import annotations
