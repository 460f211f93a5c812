"""Occupancy: is an object's goal region free of the other objects on the table? (C++ kernel)

Distances are exact closest point-to-point distances between clouds, in 3-D or -- the default, as the
authors do -- with both clouds projected on the table plane (world z-up: z is dropped). A goal is blocked
by an object when that distance is below ``sigma`` (the authors use 1e-4 m, which only fires when the
footprints really overlap; 5 mm to 1 cm leaves a margin).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sgbot import _core
from sgbot.base.checks import as_points, as_positive, as_threads

__all__ = ["nearest_distances", "check_occupancy", "Occupancy"]


def _clouds(values: Sequence[np.ndarray], name: str) -> list[np.ndarray]:
    if isinstance(values, np.ndarray):
        raise TypeError(f"{name} must be a sequence of (N_i, 3) arrays, got one array; wrap it in a list")
    return [as_points(v, f"{name}[{i}]") for i, v in enumerate(values)]


def nearest_distances(
    goals: Sequence[np.ndarray],
    others: Sequence[np.ndarray],
    *,
    projected: bool = True,
    max_distance: float = np.inf,
    skip: np.ndarray | None = None,
    num_threads: int = 1,
) -> np.ndarray:
    """Closest distance from every goal cloud to every other cloud.

    Args:
        goals: C clouds (N_i, 3), world frame, metres.
        others: M clouds (N_j, 3), world frame, metres (e.g. the current objects).
        projected: measure on the table plane (drop z) instead of in 3-D.
        max_distance: searches are bounded by this (metres): distances at or beyond it come back as
            +inf, which is much faster (far objects are skipped by a box test).
        skip: optional (C, M) bool; pairs set here are not computed and come back as +inf (e.g. an
            object against itself).
        num_threads: threads over goals (0 = all hardware threads).

    Returns:
        (C, M) float64 distances, metres; +inf for empty clouds, skipped pairs and pairs >= max_distance.
    """
    goal_list, other_list = _clouds(goals, "goals"), _clouds(others, "others")
    bound = as_positive(max_distance, "max_distance", allow_inf=True)
    skip_array = None
    if skip is not None:
        skip_array = np.asarray(skip)
        if skip_array.dtype != np.bool_:
            raise TypeError(f"skip must be a bool array, got dtype {skip_array.dtype}")
        if skip_array.shape != (len(goal_list), len(other_list)):
            raise ValueError(
                f"skip must have shape (len(goals), len(others)) = "
                f"{(len(goal_list), len(other_list))}, got {skip_array.shape}"
            )
        skip_array = np.ascontiguousarray(skip_array)
    return _core._occupancy_distances(
        goal_list, other_list, bool(projected), bound, skip_array, as_threads(num_threads)
    )


@dataclass(frozen=True)
class Occupancy:
    """The verdict of :func:`check_occupancy` for one goal cloud.

    Attributes:
        free: no other cloud comes closer than sigma.
        blocked_by: indices (into ``others``) of the clouds closer than sigma, nearest first.
        distances: (M,) distance to each other cloud, metres; +inf where it is >= ``max_distance``.
        sigma: the threshold used, metres.
    """

    free: bool
    blocked_by: tuple[int, ...]
    distances: np.ndarray
    sigma: float


def check_occupancy(
    goal: np.ndarray,
    others: Sequence[np.ndarray],
    sigma: float = 0.01,
    *,
    projected: bool = True,
    max_distance: float | None = None,
    num_threads: int = 1,
) -> Occupancy:
    """Whether ``goal`` (an object's goal cloud) is free of ``others`` at threshold ``sigma``.

    Args:
        goal: (N, 3) goal cloud, world frame, metres.
        others: the clouds of the other current objects.
        sigma: blocked when a distance is below this (metres).
        projected: compare on the table plane (default) or in 3-D.
        max_distance: distances are reported exactly below this bound (default ``sigma``, the fastest);
            raise it to see how far the free neighbours are.
    """
    sigma = as_positive(sigma, "sigma")
    bound = sigma if max_distance is None else as_positive(max_distance, "max_distance", allow_inf=True)
    bound = max(bound, sigma)
    distances = nearest_distances(
        [goal], others, projected=projected, max_distance=bound, num_threads=num_threads
    )[0]
    blocking = np.flatnonzero(distances < sigma)
    order = blocking[np.argsort(distances[blocking], kind="stable")]
    return Occupancy(
        free=order.size == 0, blocked_by=tuple(int(i) for i in order), distances=distances, sigma=sigma
    )
