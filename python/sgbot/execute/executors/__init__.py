"""Executors: how one planned move is carried out in the PyBullet world, and their registry.

An :class:`Executor` has a ``name`` and ``move(world, node, T_delta, *, kind, observation, points)
-> MoveOutcome``: move object ``node`` of a :class:`~sgbot.execute.world.SimWorld` by the world-frame
motion ``T_delta`` (so its pose becomes ``T_delta @ T_world_object``), and say how it went
(:mod:`.base`).

``oracle`` (:class:`OracleExecutor`, :mod:`.oracle`; the default, what the paper's numbers use)
    Sets the object to the target pose lifted 5 cm and lets physics settle it, as the authors' code does.
``pick_place`` (:class:`PickPlaceExecutor`, :mod:`.pick_place`)
    The Franka Panda of ``pybullet_data`` picks the object with a top-down grasp chosen from its
    observed cloud and places it; every failure is reported with its reason.

:data:`EXECUTORS` is the one list of executor names (``{name: class}``): the command line, the demo
and the evaluation read their choices from it. Importing this package does not load PyBullet.
"""

from __future__ import annotations

from typing import Any

from sgbot.execute.executors.base import Executor, MoveOutcome
from sgbot.execute.executors.oracle import OracleExecutor
from sgbot.execute.executors.pick_place import PickPlaceExecutor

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

#: The executors by name; ``tuple(EXECUTORS)`` are the names a user may choose.
EXECUTORS: dict[str, type] = {"oracle": OracleExecutor, "pick_place": PickPlaceExecutor}

#: The executor of the loop, the pipeline, the demo and the evaluation unless told otherwise.
DEFAULT_EXECUTOR = "oracle"


def make_executor(name: str, **kwargs: Any) -> Executor:
    """An executor by name (one of :data:`EXECUTORS`: ``"oracle"`` or ``"pick_place"``) with its
    keyword arguments."""
    if name not in EXECUTORS:
        raise ValueError(f"executor: expected one of {', '.join(EXECUTORS)}, got {name!r}")
    return EXECUTORS[name](**kwargs)


def as_executor(executor: str | Executor) -> Executor:
    """``executor`` itself, or the executor of that name with its defaults (:func:`make_executor`)."""
    return make_executor(executor) if isinstance(executor, str) else executor
