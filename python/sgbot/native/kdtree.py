"""A 3-D KD-tree built once over a cloud and queried many times (nanoflann, C++)."""

from __future__ import annotations

import numpy as np

from sgbot import _core
from sgbot.base.checks import as_int, as_points, as_positive, as_threads

__all__ = ["KDTree"]


class KDTree:
    """Exact nearest-neighbour queries over a fixed (N, 3) cloud.

    The tree keeps its own copy of the points, so later changes to the input array do not affect it.
    Queries release the GIL and may run from several Python threads at once.

    Example:
        >>> tree = KDTree(np.random.default_rng(0).random((1000, 3)))
        >>> distances, indices = tree.query(np.zeros((1, 3)), k=4)
    """

    def __init__(self, points: np.ndarray, *, leaf_size: int = 16) -> None:
        self._tree = _core._KDTree(as_points(points, "points"), as_int(leaf_size, "leaf_size", minimum=1))

    def __len__(self) -> int:
        return int(self._tree.size)

    def __repr__(self) -> str:
        return f"KDTree(n={len(self)})"

    @property
    def points(self) -> np.ndarray:
        """(N, 3) read-only view of the tree's points."""
        return self._tree.points

    def query(
        self, x: np.ndarray, k: int = 1, *, max_distance: float = np.inf, num_threads: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """The ``k`` nearest points to every row of ``x``, nearest first.

        Args:
            x: (M, 3) query points.
            k: neighbours per query (>= 1).
            max_distance: neighbours this far or farther (metres) are reported missing.
            num_threads: threads for the batch (0 = all hardware threads).

        Returns:
            (distances (M, k) float64 metres, indices (M, k) int64); missing neighbours (k > N or
            beyond max_distance) are +inf and -1.
        """
        return self._tree.query(
            as_points(x, "x"),
            as_int(k, "k", minimum=1),
            as_positive(max_distance, "max_distance", allow_inf=True),
            as_threads(num_threads),
        )

    def query_radius(
        self,
        x: np.ndarray,
        r: float,
        *,
        sort: bool = True,
        return_distances: bool = False,
        num_threads: int = 1,
    ) -> list[np.ndarray] | tuple[list[np.ndarray], list[np.ndarray]]:
        """Indices of every point strictly closer than ``r`` (metres) to each row of ``x``.

        Returns:
            A list of M int64 index arrays (nearest first when ``sort``), and with
            ``return_distances`` a matching list of distance arrays. The arrays are views of one buffer.
        """
        indices, distances, offsets = self._tree.query_radius(
            as_points(x, "x"), as_positive(r, "r", allow_zero=True), bool(sort), as_threads(num_threads)
        )
        split_at = offsets[1:-1]
        index_lists = np.split(indices, split_at)
        if return_distances:
            return index_lists, np.split(distances, split_at)
        return index_lists
