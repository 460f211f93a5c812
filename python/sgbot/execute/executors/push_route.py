"""A way across the table for a pushed object round the others (:func:`route_corner`), where neither
the straight way nor an L-shaped one is clear (:mod:`sgbot.execute.executors.push_geometry`).

The search runs on a 1 cm grid of the object's centre (its configuration space: the object keeps its
heading while pushed straight): a cell is taken where the object's footprint there, grown by the lane,
holds another object's point; the cheapest 8-connected way from the object's centre to a cell from
which the straight way to the target is clear is found (Dijkstra, a turn costing ``turn_cost``
cells: every straight stretch is one push), and the push goes to the farthest cell along it that it
reaches in a straight line. A box's grid lies along its faces and its way keeps to them (each push
square to a face: pushed along a diagonal, its corner pokes between the fingertips and meets the
palm). Where no cell's rest is clear (a neighbour's points crowd the target itself: an imagined goal
a few millimetres too close), the way may end at the reachable cell nearest the target (``near``).
Every straight stretch is checked by the caller's exact sweep (``clear``), the grid only proposes.

Frames and units: world frame, xy on the table, metres.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable

import cv2
import numpy as np

__all__ = ["route_corner"]

_EIGHT = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))


def _taken(
    obstacles: np.ndarray,
    footprint: np.ndarray,
    lane: float,
    origin: np.ndarray,
    shape: tuple[int, int],
    cell: float,
) -> np.ndarray:
    """(H, W) bool: the cells (row i: y, column j: x, cell centres ``origin + cell * (j, i)``) where
    the footprint (its outline (K, 2) about the centre, grown by ``lane``) holds an obstacle point."""
    hits = np.zeros(shape, np.uint8)
    ij = np.round((obstacles - origin) / cell).astype(int)
    inside = (ij[:, 0] >= 0) & (ij[:, 0] < shape[1]) & (ij[:, 1] >= 0) & (ij[:, 1] < shape[0])
    hits[ij[inside, 1], ij[inside, 0]] = 1
    # the footprint mirrored through its centre, as a kernel (odd size, centred), grown by the lane
    # and half a cell (a point anywhere in its cell)
    reach = float(np.max(np.abs(footprint))) + lane + cell
    half = int(math.ceil(reach / cell))
    kernel = np.zeros((2 * half + 1, 2 * half + 1), np.uint8)
    hull = cv2.convexHull(np.round((-footprint / cell + half) * 16).astype(np.int32))
    cv2.fillConvexPoly(kernel, hull, 1, lineType=cv2.LINE_8, shift=4)
    grow = int(math.ceil((lane + 0.5 * cell) / cell))
    if grow:
        kernel = cv2.dilate(kernel, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow + 1,) * 2))
    return cv2.dilate(hits, kernel) > 0


def _line_free(free: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Whether every cell on the grid line from cell ``a`` to ``b`` ((row, column)) is free."""
    n = max(abs(b[0] - a[0]), abs(b[1] - a[1]), 1)
    i = np.round(np.linspace(a[0], b[0], 2 * n + 1)).astype(int)
    j = np.round(np.linspace(a[1], b[1], 2 * n + 1)).astype(int)
    return bool(np.all(free[i, j]))


def _costs(
    free: np.ndarray, start: tuple[int, int], steps: tuple[tuple[int, int], ...], turn_cost: float
) -> tuple[np.ndarray, np.ndarray]:
    """Dijkstra over the free cells from ``start`` in states (row, column, heading): ``(cost (H, W,
    D) in cells, inf where unreached; parent (H, W, D) flat state index, -1 at the start and where
    unreached)``; a step along ``steps[d]`` costs its length, a change of heading ``turn_cost`` more."""
    H, W = free.shape
    D = len(steps)
    cost = np.full((H, W, D), np.inf)
    parent = np.full((H, W, D), -1, dtype=np.int64)
    lengths = [math.hypot(*st) for st in steps]
    heap = []
    for d in range(D):
        cost[start[0], start[1], d] = 0.0
        heap.append((0.0, start[0], start[1], d))
    heapq.heapify(heap)
    while heap:
        c, i, j, d = heapq.heappop(heap)
        if c > cost[i, j, d]:
            continue
        here = (i * W + j) * D + d
        for e, (di, dj) in enumerate(steps):
            a, b = i + di, j + dj
            if 0 <= a < H and 0 <= b < W and free[a, b]:
                nc = c + lengths[e] + (turn_cost if e != d and parent[i, j, d] >= 0 else 0.0)
                if nc < cost[a, b, e]:
                    cost[a, b, e], parent[a, b, e] = nc, here
                    heapq.heappush(heap, (nc, a, b, e))
    return cost, parent


def _line_free(free: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Whether every cell on the grid line from cell ``a`` to ``b`` ((row, column)) is free."""
    n = max(abs(b[0] - a[0]), abs(b[1] - a[1]), 1)
    i = np.round(np.linspace(a[0], b[0], 2 * n + 1)).astype(int)
    j = np.round(np.linspace(a[1], b[1], 2 * n + 1)).astype(int)
    return bool(np.all(free[i, j]))


def _lines_free(free: np.ndarray, rows: np.ndarray, cols: np.ndarray, t: tuple[int, int]) -> np.ndarray:
    """(N,) bool: :func:`_line_free` from each cell ``(rows[k], cols[k])`` to the cell ``t``."""
    n = 2 * max(free.shape) + 1
    u = np.linspace(0.0, 1.0, n)
    out = np.ones(len(rows), bool)
    for k in range(0, len(rows), 512):
        r, c = rows[k : k + 512, None], cols[k : k + 512, None]
        i = np.round(r + u * (t[0] - r)).astype(int)
        j = np.round(c + u * (t[1] - c)).astype(int)
        out[k : k + 512] = np.all(free[i, j], axis=1)
    return out


def _grid(
    start: np.ndarray,
    obstacles: np.ndarray,
    footprint: np.ndarray,
    bounds: tuple[float, float, float, float],
    lane: float,
    R: np.ndarray,
    cell: float,
    escape: float = 0.03,
) -> tuple[np.ndarray, np.ndarray, tuple[int, int]] | None:
    """``(origin (2,), free (H, W), start cell)`` of the centre's grid in the frame of axes ``R`` (2, 2;
    all inputs already in it): its cells cover ``bounds`` (world axes) turned into the frame, a cell
    free where its centre lies within them and the footprint there clear of the obstacles; or
    ``None`` where the bounds hold no cell."""
    xmin, xmax, ymin, ymax = bounds
    if xmax <= xmin or ymax <= ymin:
        return None
    corners = np.array([[xmin, ymin], [xmax, ymin], [xmin, ymax], [xmax, ymax]]) @ R
    origin, top = corners.min(axis=0), corners.max(axis=0)
    shape = (int((top[1] - origin[1]) / cell) + 1, int((top[0] - origin[0]) / cell) + 1)
    O = np.asarray(obstacles, float).reshape(-1, 2)
    # what touches the object where it stands is left to the exact check (it may be slid away from)
    reach = float(np.max(np.linalg.norm(footprint, axis=1))) + lane
    O = O[np.linalg.norm(O - start, axis=1) > reach]
    free = ~_taken(O, footprint, lane, origin, shape, cell)
    i, j = np.mgrid[: shape[0], : shape[1]]
    world = (origin + cell * np.stack([j, i], axis=-1)) @ R.T
    free &= (
        (world[..., 0] >= xmin) & (world[..., 0] <= xmax) & (world[..., 1] >= ymin) & (world[..., 1] <= ymax)
    )
    s = tuple(
        int(v) for v in np.clip(np.round((start - origin) / cell).astype(int)[::-1], 0, np.array(shape) - 1)
    )
    # the object may stand close to a neighbour (its cell, and those round it, taken by the grid's
    # coarser reckoning): the cells within ``escape`` of it are free, the exact check decides
    free[(i - s[0]) ** 2 + (j - s[1]) ** 2 <= (escape / cell) ** 2] = True
    return origin, free, s


def route_corner(
    start: np.ndarray,
    target: np.ndarray,
    obstacles: np.ndarray,
    footprint: np.ndarray,
    bounds: tuple[float, float, float, float],
    lane: float,
    clear: Callable[[np.ndarray, np.ndarray], bool],
    *,
    axes: np.ndarray | None = None,
    near: float = 0.0,
    cell: float = 0.01,
    turn_cost: float = 5.0,
    min_step: float = 0.03,
    max_checks: int = 40,
    square_deg: float = 10.0,
) -> tuple[np.ndarray, np.ndarray] | None:
    """``(corner (2,), end (2,))``: where the next straight push of an object from ``start`` (2,)
    towards ``target`` (2,) should end, round the ``obstacles`` (M, 2) (the other objects' points),
    and where the way ends (``target``, or with ``near`` > 0 and no way there, the reachable cell
    nearest to it within ``near`` metres: a target a neighbour's points crowd is come as near as the
    lane allows); ``None`` where no way is found. ``footprint``: (K, 2) the object's outline about its
    centre; ``bounds``: ``(xmin, xmax, ymin, ymax)`` the centre stays within (the table less the
    object's size); ``clear(a, b)``: the exact check that the straight way from ``a`` to ``b`` is
    clear; ``axes``: (2, 2) a box's axes as columns (its way keeps to them), else any of 8 headings.
    The way's end cell is the cheapest (way so far plus the straight rest) of those whose straight
    rest to ``target`` is clear (at most ``max_checks`` tried); the corner is the farthest cell along
    the way reached straight from ``start`` (a box's: within ``square_deg`` of one of its axes), at
    least ``min_step`` from it."""
    R = np.eye(2) if axes is None else np.asarray(axes, float)
    start_w, target_w = np.asarray(start, float)[:2], np.asarray(target, float)[:2]
    start, target = start_w @ R, target_w @ R
    grid = _grid(
        start,
        np.asarray(obstacles, float).reshape(-1, 2) @ R,
        np.asarray(footprint, float) @ R,
        bounds,
        lane,
        R,
        cell,
    )
    if grid is None:
        return None
    origin, free, s = grid
    steps = _EIGHT[:4] if axes is not None else _EIGHT
    cost, parent = _costs(free, s, steps, turn_cost)
    best = cost.min(axis=2)
    rows, cols = np.nonzero(np.isfinite(best))
    xy = origin + cell * np.c_[cols, rows]
    rest = np.linalg.norm(xy - target, axis=1)
    t = tuple(np.round((target - origin) / cell).astype(int)[::-1])
    inside = 0 <= t[0] < free.shape[0] and 0 <= t[1] < free.shape[1]
    goal, end = None, target
    order = np.argsort(best[rows, cols] * cell + rest)
    if inside:  # cheap: where the grid says the rest is blocked, it is
        order = order[_lines_free(free, rows[order], cols[order], t)]
    for k in order:
        ij = (int(rows[k]), int(cols[k]))
        max_checks -= 1
        if clear(xy[k] @ R.T, target_w):
            goal = ij
            break
        if max_checks <= 0:
            break
    if goal is None and near > 0.0:
        k = int(np.argmin(rest))
        if rest[k] <= near and rest[k] < float(np.linalg.norm(start - target)):
            goal, end = (int(rows[k]), int(cols[k])), xy[k]
    if goal is None:
        return None
    path = _path(parent, goal, int(np.argmin(cost[goal])), len(steps))

    # the farthest cell straight from the start on the grid (a box's: within ``square_deg`` of a face's
    # normal; a jog of a cell or two across its way is pushed askew)
    def fits(k: int) -> bool:
        di, dj = abs(path[k][0] - s[0]), abs(path[k][1] - s[1])
        square = axes is None or min(di, dj) <= math.tan(math.radians(square_deg)) * max(di, dj)
        return square and _line_free(free, s, path[k][:2])

    far = max(k for k in range(len(path)) if fits(k))
    for k in range(far, 0, -max(1, far // 6)):  # back along the way until the exact check passes
        corner = (origin + cell * np.array(path[k][1::-1], float)) @ R.T
        if np.linalg.norm(corner - start_w) < min_step:
            break
        if clear(start_w, corner):
            return corner, end @ R.T
    return None


def _path(parent: np.ndarray, cell: tuple[int, int], heading: int, D: int) -> list[tuple[int, int, int]]:
    """The states (row, column, heading) from the start to ``cell`` reached along ``heading``."""
    W = parent.shape[1]
    path = [(cell[0], cell[1], heading)]
    while True:
        p = int(parent[path[-1]])
        if p < 0:
            break
        path.append((p // D // W, p // D % W, p % D))
    return path[::-1]
