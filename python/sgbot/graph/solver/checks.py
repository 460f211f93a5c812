"""Argument checks of :func:`sgbot.graph.solver.solve_layout`: each raises ``ValueError`` naming the argument.

Units: metres and radians; sizes are ``(l, w, h)`` in the object's own frame, starts ``(x, y)`` world.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.checks import as_int
from sgbot.graph.core import SceneGraph

__all__ = ["as_rng", "check_size", "check_options", "check_start", "check_sizes"]


def as_rng(rng: Any) -> np.random.Generator:
    """``rng`` itself when it is a ``numpy.random.Generator``, else a new one seeded by the int ``rng``."""
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    raise ValueError(f"rng: expected a seed (int) or a numpy Generator, got {rng!r}")


def check_size(v: Any, key: Any) -> np.ndarray:
    """``v`` as a (3,) float64 ``(l, w, h)`` of finite extents > 0 (metres); ``ValueError`` naming ``sizes[key]``."""
    try:
        a = np.asarray(v, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"sizes[{key!r}]: expected (l, w, h) in metres, got {v!r}") from None
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"sizes[{key!r}]: expected three finite extents > 0 (l, w, h metres), got {v!r}")
    return a


def check_options(
    *,
    restarts: Any,
    drop_rounds: Any,
    max_iter: Any,
    gap: Sequence[float],
    yaw_jitter: Any,
    align_jitter: Any,
    margin: Any,
    start: Any,
) -> None:
    """The numeric options of :func:`~sgbot.graph.solver.solve_layout`; ``ValueError`` naming the first bad one."""
    if isinstance(restarts, bool) or not isinstance(restarts, int) or restarts < (0 if start else 1):
        raise ValueError(f"restarts: expected an int >= 1 (>= 0 with a start), got {restarts!r}")
    as_int(drop_rounds, "drop_rounds", minimum=0)
    as_int(max_iter, "max_iter", minimum=1)
    if len(gap) != 2 or not (0 <= gap[0] <= gap[1]) or not all(math.isfinite(g) for g in gap):
        raise ValueError(f"gap: expected (low, high) metres with 0 <= low <= high, got {gap!r}")
    for name, val in (("yaw_jitter", yaw_jitter), ("align_jitter", align_jitter), ("margin", margin)):
        if not (isinstance(val, (int, float)) and math.isfinite(val) and val >= 0):
            raise ValueError(f"{name}: expected a finite number >= 0, got {val!r}")


def check_start(start: Mapping[int, Any] | None) -> dict[int, np.ndarray]:
    """The warm start ``{node id: (x, y)}`` (world metres) as (2,) float64 arrays; ``{}`` for ``None``."""
    if start is not None and not isinstance(start, Mapping):
        raise ValueError(f"start: expected a mapping {{node id: (x, y)}}, got {type(start).__name__}")
    start_xy: dict[int, np.ndarray] = {}
    for k, v in (start or {}).items():
        xy = np.asarray(v, dtype=np.float64).reshape(-1)
        if xy.shape != (2,) or not np.all(np.isfinite(xy)):
            raise ValueError(f"start[{k!r}]: expected finite (x, y) metres, got {v!r}")
        start_xy[k] = xy
    return start_xy


def check_sizes(
    graph: SceneGraph, sizes: Mapping[int, Any], yaw: Mapping[int, float]
) -> tuple[list[int], list[int], dict[int, np.ndarray], dict[int, np.ndarray]]:
    """``(object ids, support_table ids, {object: (3,) size}, {off-table id: (3,) size})`` in graph order.

    Every object node needs a size; ids of ``sizes`` that are not in the graph are the off-table
    objects.  ``yaw`` (radians per node) must be finite.
    """
    classes = graph.classes
    table_nodes = [i for i, c in classes.items() if c == vocab.SUPPORT_CLASS]
    objects = [i for i, c in classes.items() if c != vocab.SUPPORT_CLASS]
    missing = [i for i in objects if i not in sizes]
    if missing:
        raise ValueError(f"sizes: no (l, w, h) for node(s) {missing} of the graph")
    size = {i: check_size(sizes[i], i) for i in objects}
    off_sizes = {k: check_size(sizes[k], k) for k in [k for k in sizes if k not in classes]}
    for k, v in yaw.items():
        if not math.isfinite(float(v)):
            raise ValueError(f"yaw[{k!r}]: expected a finite angle in radians, got {v!r}")
    return objects, table_nodes, size, off_sizes
