"""The layout penalty and its box-constrained minimiser (C++: ``cpp/src/layout.cpp``, ``bind_layout.cpp``).

:class:`LayoutProblem` is the native twin of the NumPy penalty of :mod:`sgbot.graph.solver.terms`:
the same term arrays, the same weights, the same projected L-BFGS. The layout solver uses it for its
warm starts (the repair of a given layout), where NumPy's per-call overhead dominated.

Frames and units: centres ``P`` are ``(num_nodes, 2)`` float64 ``x, y`` in metres, world frame
(z-up, +x right, +y away from the viewer); row ``k`` is node ``k`` of the term arrays.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sgbot.base.checks import as_int

__all__ = ["LayoutProblem", "TERM_NAMES"]

#: The term arrays a :class:`LayoutProblem` needs (names as in ``cpp/include/sgbot/layout.hpp``);
#: ``support_limit`` is ``(K, 2)`` and ``centre`` ``(2,)``, every other one 1-D.
TERM_NAMES: tuple[str, ...] = (
    "order_a",
    "order_b",
    "order_axis",
    "order_sign",
    "order_clear",
    "order_space",
    "align_a",
    "align_b",
    "align_axis",
    "align_offset",
    "close_a",
    "close_b",
    "close_limit",
    "close_dz",
    "sym_a",
    "sym_b",
    "support_a",
    "support_b",
    "support_limit",
    "pair_a",
    "pair_b",
    "pair_gap_x",
    "pair_gap_y",
    "pull_nodes",
    "centre",
)


def _weights(weights: Sequence[float]) -> tuple[float, float, float, float, float]:
    try:
        w = tuple(float(x) for x in weights)
    except (TypeError, ValueError):
        raise TypeError(
            f"weights must be five numbers (hard, space, align, centre, home), got {weights!r}"
        ) from None
    if len(w) != 5 or not all(math.isfinite(x) and x >= 0 for x in w):
        raise ValueError(
            f"weights must be five finite numbers >= 0 (hard, space, align, centre, home), got {weights!r}"
        )
    return w  # type: ignore[return-value]


def _number(value: Any, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(x) and x >= 0):
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    return x


def _variable(variable: Any, n: int) -> np.ndarray:
    v = np.asarray(variable)
    if v.ndim != 1 or (v.size and v.dtype.kind not in "iu"):
        raise TypeError(f"variable must be a 1-D array of row indices, got shape {v.shape} dtype {v.dtype}")
    v = v.astype(np.int64, copy=False)
    if v.size and (v.min() < 0 or v.max() >= n):
        raise ValueError(f"variable: row indices must lie in [0, {n - 1}], got {v.tolist()}")
    return v


class LayoutProblem:
    """The layout penalty of one set of term arrays over ``num_nodes`` centres.

    Args:
        num_nodes: rows of the centre arrays (>= 0).
        weights: ``(hard, space, align, centre, home)`` term weights.
        terms: ``{name: array}`` for every name of :data:`TERM_NAMES`: index arrays int64, values
            float64, metres (the dtypes are checked, not converted: the solver's arrays pass as they are).

    Raises:
        ValueError: a missing term, a bad ``support_limit`` or ``centre`` shape, arrays of one term kind
            that differ in length, or an index outside ``[0, num_nodes)`` (each naming the array).
        TypeError: an array of the wrong dtype.
    """

    def __init__(self, num_nodes: int, weights: Sequence[float], terms: Mapping[str, Any]) -> None:
        n = as_int(num_nodes, "num_nodes", minimum=0)
        w = _weights(weights)
        if not isinstance(terms, Mapping):
            raise TypeError(f"terms must be a mapping {{name: array}}, got {type(terms).__name__}")
        missing = [k for k in TERM_NAMES if k not in terms]
        if missing:
            raise ValueError(f"terms: missing {', '.join(missing)}")
        kw = {k: v for k, v in terms.items() if k not in ("support_limit", "centre")}
        lim = np.asarray(terms["support_limit"], dtype=np.float64).reshape(-1, 2)
        kw["support_limit_x"], kw["support_limit_y"] = lim[:, 0].copy(), lim[:, 1].copy()
        centre = np.asarray(terms["centre"], dtype=np.float64).reshape(-1)
        if centre.shape != (2,) or not np.all(np.isfinite(centre)):
            raise ValueError(f"terms: centre must be a finite (x, y), got {terms['centre']!r}")
        kw["centre"] = (float(centre[0]), float(centre[1]))
        self.num_nodes = n
        # deferred: the graph stage (solver, `sgbot graph`) imports this module and must work without the
        # compiled extension until a warm start is asked for, as it did when the solver held this call
        from sgbot import _core

        self._problem = _core._LayoutProblem(n, w, kw)

    def __repr__(self) -> str:
        return f"LayoutProblem(num_nodes={self.num_nodes})"

    def cost(
        self, P: np.ndarray, soft: float, pull: float, home: np.ndarray | None, variable: Any
    ) -> tuple[float, np.ndarray]:
        """The penalty at centres ``P`` (num_nodes, 2) and its gradient (num_nodes, 2).

        ``soft`` scales the tidiness springs, ``pull`` the spring to the centre; ``home``
        (num_nodes, 2) or ``None`` is a warm start whose spring acts on the rows ``variable``.
        """
        return self._problem.cost(
            P, _number(soft, "soft"), _number(pull, "pull"), home, _variable(variable, self.num_nodes)
        )

    def minimize(
        self,
        P0: np.ndarray,
        variable: Any,
        lo: np.ndarray,
        hi: np.ndarray,
        soft: float,
        pull: float,
        home: np.ndarray | None,
        max_iter: int,
    ) -> tuple[np.ndarray, float, int, int]:
        """Minimise over the rows ``variable`` of ``P0`` within the box ``lo <= P <= hi`` (all
        (num_nodes, 2), metres); the other rows stay fixed.

        Returns:
            ``(P (num_nodes, 2), cost, iterations, cost evaluations)``.
        """
        return self._problem.minimize(
            P0,
            _variable(variable, self.num_nodes),
            lo,
            hi,
            _number(soft, "soft"),
            _number(pull, "pull"),
            home,
            as_int(max_iter, "max_iter", minimum=1),
        )
