"""sgbot: SG-Bot object rearrangement with a fast native geometry core.

The whole loop is :class:`sgbot.SGBot` (observe -> imagine -> execute). One folder per stage, each
importing only from the folders below it (docs/architecture.md; tests/python/test_layers.py):
:mod:`sgbot.observe` (frames -> Observation), :mod:`sgbot.graph` (scene graphs, the coarse stage),
:mod:`sgbot.imagine` (goal graph -> GoalScene), :mod:`sgbot.execute` (GoalScene -> moves), with
:mod:`sgbot.sim` (PyBullet), :mod:`sgbot.data` (the dataset), :mod:`sgbot.evaluation`,
:mod:`sgbot.baselines` and :mod:`sgbot.cli` around them. The geometry kernels (back-projection,
filters, KD-tree, multi-seed ICP matching, occupancy and collision checks) are C++ behind pybind11
(:mod:`sgbot.native`); this package owns their public names, defaults and docs::

    import sgbot
    result = sgbot.match(P, Q)          # T_goal_initial: maps P onto Q
    P_goal = sgbot.transform_points(result.T, P)

Names are loaded lazily, so ``import sgbot.graph`` does not load the compiled extension and nothing
happens at import time beyond defining names.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sgbot.base.lazy import lazy_exports
from sgbot.base.version import __version__

# public name -> submodule that defines it
_EXPORTS = {
    "backproject": "native.geometry",
    "voxel_downsample": "native.geometry",
    "remove_statistical_outliers": "native.geometry",
    "farthest_point_sample": "native.geometry",
    "transform_points": "native.geometry",
    "KDTree": "native.kdtree",
    "match": "native.match",
    "match_batch": "native.match",
    "MatchResult": "native.match",
    "seed_rotations": "native.match",
    "SEED_PRESETS": "native.match",
    "nearest_distances": "native.occupancy",
    "check_occupancy": "native.occupancy",
    "Occupancy": "native.occupancy",
    "ConvexHull": "native.collision",
    "SceneGraph": "graph",
    "load_graph": "graph",
    "save_graph": "graph",
    "commonsense_graph": "graph",
    "apply_edits": "graph",
    "validate": "graph",
    "satisfied": "graph",
    "label_graph": "graph",
    "solve_layout": "graph",
    "draw_graph": "graph",
    "SGBot": "pipeline",
    "GoalScene": "scene.goal",
    "Imaginer": "imagine.imaginer",
    "load_dataset": "data",
}

__all__ = sorted(_EXPORTS) + ["__version__"]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, listed=__all__)


if TYPE_CHECKING:  # static checkers see the real names
    from sgbot.data import load_dataset
    from sgbot.graph import (
        SceneGraph,
        apply_edits,
        commonsense_graph,
        draw_graph,
        label_graph,
        load_graph,
        satisfied,
        save_graph,
        solve_layout,
        validate,
    )
    from sgbot.imagine.imaginer import Imaginer
    from sgbot.native.collision import ConvexHull
    from sgbot.native.geometry import (
        backproject,
        farthest_point_sample,
        remove_statistical_outliers,
        transform_points,
        voxel_downsample,
    )
    from sgbot.native.kdtree import KDTree
    from sgbot.native.match import SEED_PRESETS, MatchResult, match, match_batch, seed_rotations
    from sgbot.native.occupancy import Occupancy, check_occupancy, nearest_distances
    from sgbot.pipeline import SGBot
    from sgbot.scene.goal import GoalScene
