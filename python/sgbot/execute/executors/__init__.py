"""Executors: how one planned move is carried out in the PyBullet world, and their registry.

An :class:`Executor` has a ``name`` and ``move(world, node, T_delta, *, kind, observation, points)
-> MoveOutcome``: move object ``node`` of a :class:`~sgbot.execute.world.SimWorld` by the world-frame
motion ``T_delta`` (so its pose becomes ``T_delta @ T_world_object``), and say how it went
(:mod:`.base`).

``oracle`` (:class:`OracleExecutor`, :mod:`.oracle`; the default, what the paper's numbers use)
    Sets the object to the target pose lifted 5 cm and lets physics settle it, as the authors' code does.
``pick_place`` (:class:`PickPlaceExecutor`, :mod:`.pick_place`)
    The Franka Panda of ``pybullet_data`` picks the object with a grasp planned on its observed
    cloud (:mod:`sgbot.execute.grasp`) and places it along collision-free paths
    (:mod:`sgbot.execute.motion`: IK, OMPL); grasps that cannot be planned or that fail are
    retried with the next candidate, and every failure is reported with its reason.

:data:`EXECUTORS` is the one list of executor names (``{name: "module:Class"}``): the command line,
the demo and the evaluation read their choices from it; :func:`make_executor` loads the class of a
name. Importing this package loads neither PyBullet nor the compiled core (``pick_place`` and its
observation helpers load on first use).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from sgbot.base.lazy import lazy_exports
from sgbot.execute.executors.base import Executor, MoveOutcome
from sgbot.execute.executors.oracle import OracleExecutor

__all__ = [
    "Executor",
    "MoveOutcome",
    "OracleExecutor",
    "PickPlaceExecutor",
    "EXECUTORS",
    "DEFAULT_EXECUTOR",
    "make_executor",
    "as_executor",
]

#: The executors: name -> ``"module:Class"`` (a submodule of this package); ``tuple(EXECUTORS)``
#: are the names a user may choose, :func:`make_executor` loads the class of one.
EXECUTORS: dict[str, str] = {"oracle": "oracle:OracleExecutor", "pick_place": "pick_place:PickPlaceExecutor"}

#: The executor of the loop, the pipeline, the demo and the evaluation unless told otherwise.
DEFAULT_EXECUTOR = "oracle"

# PickPlaceExecutor loads on first use (its module reads observations: the compiled core).
__getattr__, __dir__ = lazy_exports(__name__, {"PickPlaceExecutor": "pick_place"})

if TYPE_CHECKING:  # static checkers see the real name
    from sgbot.execute.executors.pick_place import PickPlaceExecutor


def make_executor(name: str, **kwargs: Any) -> Executor:
    """An executor by name (one of :data:`EXECUTORS`: ``"oracle"`` or ``"pick_place"``) with its
    keyword arguments (the class's module loads here)."""
    if name not in EXECUTORS:
        raise ValueError(f"executor: expected one of {', '.join(EXECUTORS)}, got {name!r}")
    module, cls = EXECUTORS[name].split(":")
    return getattr(importlib.import_module(f".{module}", __name__), cls)(**kwargs)


def as_executor(executor: str | Executor) -> Executor:
    """``executor`` itself, or the executor of that name with its defaults (:func:`make_executor`)."""
    return make_executor(executor) if isinstance(executor, str) else executor
