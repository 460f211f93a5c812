"""Planar refinement of a match: ICP restricted to the motions of an object that stands on the table
(a turn about world z and a shift along the table plane; the height is fixed by the support).

A partial view of a flat or near-symmetric object (a knife, a fork, a cup whose handle is small)
fits its goal cloud almost as well turned by a half turn when the fit may also tilt it: six
degrees of freedom absorb a handle that stands higher than a blade. Kept upright, the wrong heading
shows in the heights, so scores of planar fits tell the headings apart where 6-DoF scores barely do
(measured on the test split: docs/evaluation.md, "Precise matching").

Frames and units: world frame z-up, metres, radians; ``T`` is ``T_goal_current`` (maps the observed
cloud onto the goal cloud).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from sgbot.native.kdtree import KDTree

__all__ = [
    "PlanarFit",
    "planar_refine",
    "planar_refine_many",
    "scan_headings",
    "rivals",
    "choose_fit",
    "yaw_pose",
    "turn_about",
    "heading_turns",
]


def heading_turns(step_degrees: float = 10.0) -> tuple[float, ...]:
    """Turns (radians) about the goal's vertical axis that :func:`scan_headings` starts from: every
    ``step_degrees`` round the circle, 0 first. A cup's handle or a pitcher's spout decides its
    heading only within a narrow basin (measured: a 10-degree scan finds it where the 20 yaw seeds
    of the six-DoF search and the quarter turns do not); the half turn is a knife's twin."""
    if not 0 < step_degrees <= 180:
        raise ValueError(f"step_degrees: expected degrees in (0, 180], got {step_degrees!r}")
    k = max(1, int(round(360.0 / step_degrees)))
    return tuple(2.0 * math.pi * i / k for i in range(k))


@dataclass(frozen=True)
class PlanarFit:
    """A planar ICP result.

    Attributes:
        T: (4, 4) ``T_goal_current``: a turn about world z and a translation.
        score: mean over the points of ``min(d, d_max)^2`` (m^2; lower is better), the criterion of
            :func:`sgbot.match`.
        inlier_fraction: share of the points with a goal point within ``d_max``.
        residual: mean squared distance of those points, m^2.
    """

    T: np.ndarray
    score: float
    inlier_fraction: float
    residual: float = 0.0


def yaw_pose(yaw: float, translation: np.ndarray) -> np.ndarray:
    """(4, 4) a turn by ``yaw`` radians about world z followed by ``translation`` (3,) metres."""
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = translation
    return T


def turn_about(T: np.ndarray, yaw: float, centre: np.ndarray) -> np.ndarray:
    """``T`` followed by a turn of ``yaw`` radians about the vertical line through ``centre`` (3,)."""
    R = yaw_pose(yaw, np.zeros(3))
    R[:3, 3] = centre - R[:3, :3] @ centre
    return R @ T


def planar_refine(
    P: np.ndarray,
    tree: KDTree,
    T_init: np.ndarray,
    *,
    max_distance: float = 0.02,
    iterations: int = 40,
    tolerance: float = 1e-4,
) -> PlanarFit:
    """ICP of the cloud ``P`` (N, 3) onto the cloud of ``tree`` from ``T_init`` over turns about
    world z and shifts in x, y only (the z of ``T_init`` and its tilt are kept: pass an upright one).

    Each iteration pairs every point with its nearest goal point (pairs farther than
    ``max_distance`` metres are left out of the update) and solves the planar Procrustes problem on
    the pairs' x, y; it stops after ``iterations`` or when an update moves less than ``tolerance``
    (metres, and radians times 0.1 m).
    """
    T = np.asarray(T_init, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"T_init: expected a (4, 4) transform, got shape {T.shape}")
    return planar_refine_many(
        P, tree, T[None], max_distance=max_distance, iterations=iterations, tolerance=tolerance
    )[0]


def planar_refine_many(
    P: np.ndarray,
    tree: KDTree,
    T_inits: np.ndarray,
    *,
    max_distance: float = 0.02,
    iterations: int = 40,
    tolerance: float = 1e-4,
) -> list[PlanarFit]:
    """:func:`planar_refine` from each of ``T_inits`` (K, 4, 4) at once (one nearest-neighbour query
    of all K moved clouds per iteration); the fits in the order of the starts."""
    T = np.array(T_inits, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4) or len(T) == 0:
        raise ValueError(f"T_inits: expected a (K, 4, 4) array with K >= 1, got shape {T.shape}")
    P = np.asarray(P, dtype=np.float64)
    K, N = len(T), len(P)
    X = np.einsum("kij,nj->kni", T[:, :3, :3], P) + T[:, None, :3, 3]
    Q2 = tree.points[:, :2]
    active = np.ones(K, dtype=bool)
    for _ in range(iterations):
        ks = np.flatnonzero(active)
        if len(ks) == 0:
            break
        d, idx = tree.query(X[ks].reshape(-1, 3), max_distance=max_distance)  # bounded: faster
        d, idx = d[:, 0].reshape(len(ks), N), idx[:, 0].reshape(len(ks), N)
        w = (d < max_distance).astype(np.float64)
        count = w.sum(axis=1)
        ok = count >= 3
        active[ks[~ok]] = False
        ks, w, idx, count = ks[ok], w[ok], idx[ok], count[ok]
        if len(ks) == 0:
            break
        a, b = X[ks, :, :2], Q2[np.maximum(idx, 0)]  # a missing pair (-1) has weight 0
        ca = (w[..., None] * a).sum(axis=1) / count[:, None]
        cb = (w[..., None] * b).sum(axis=1) / count[:, None]
        H = np.einsum("kn,kni,knj->kij", w, a - ca[:, None], b - cb[:, None])
        yaw = np.arctan2(H[:, 0, 1] - H[:, 1, 0], H[:, 0, 0] + H[:, 1, 1])
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (k, 2, 2)
        shift = cb - np.einsum("kij,kj->ki", R, ca)
        X[ks, :, :2] = np.einsum("kij,knj->kni", R, X[ks, :, :2]) + shift[:, None]
        step = np.tile(np.eye(4), (len(ks), 1, 1))
        step[:, :2, :2], step[:, :2, 3] = R, shift
        T[ks] = step @ T[ks]
        done = (np.abs(yaw) * 0.1 < tolerance) & (np.hypot(shift[:, 0], shift[:, 1]) < tolerance)
        active[ks[done]] = False
    d = tree.query(X.reshape(-1, 3), max_distance=max_distance)[0][:, 0].reshape(K, N)
    fits = []
    for k in range(K):
        near = d[k] < max_distance
        score = float(np.mean(np.minimum(d[k], max_distance) ** 2))
        residual = float(np.mean(d[k][near] ** 2)) if near.any() else float(max_distance**2)
        fits.append(PlanarFit(T[k], score, float(np.mean(near)), residual))
    return fits


def scan_headings(
    P: np.ndarray,
    tree: KDTree,
    T_base: np.ndarray,
    centre: np.ndarray,
    turns: Sequence[float],
    *,
    max_distance: float = 0.02,
    coarse_iterations: int = 4,
    coarse_points: int = 400,
    sectors: int = 4,
    seen: Callable[[np.ndarray], float] | None = None,
    slack: float = 0.02,
) -> list[PlanarFit]:
    """Planar fits of ``P`` from ``T_base`` turned by each of ``turns`` about the vertical line
    through ``centre`` (3,): ``coarse_iterations`` from every start on ``coarse_points`` of ``P``
    (an even stride), then the best start of each of
    ``sectors`` equal runs of ``turns`` (the quarters of the circle) run to convergence; best first.

    The best per sector, not the best few overall: a start that the six-DoF search already
    converged (turn 0) leads the coarse ranking even in the wrong basin, and its neighbours with it.
    ``seen(T)``, when given, is the share of the object that the cameras would have looked through
    under ``T`` (:func:`sgbot.execute.visibility.seen_through`): coarse fits more than ``slack``
    above the least share are left out of the sectors' contest.
    """
    if not turns:
        raise ValueError("turns: expected at least one turn")
    starts = np.stack([turn_about(T_base, a, centre) for a in turns])
    few = P[np.linspace(0, len(P) - 1, min(len(P), max(3, coarse_points))).astype(np.int64)]
    coarse = planar_refine_many(few, tree, starts, max_distance=max_distance, iterations=coarse_iterations)
    allowed = list(range(len(coarse)))
    if seen is not None:
        shares = [seen(f.T) for f in coarse]
        allowed = [k for k in allowed if shares[k] <= min(shares) + slack]
    size = max(1, math.ceil(len(coarse) / max(1, sectors)))
    runs: dict[int, list[int]] = {}
    for k in allowed:
        runs.setdefault(k // size, []).append(k)
    best = [min(ks, key=lambda k: coarse[k].score) for _, ks in sorted(runs.items())]
    fits = planar_refine_many(P, tree, np.stack([coarse[k].T for k in best]), max_distance=max_distance)
    return sorted(fits, key=lambda f: f.score)


def rivals(fits: Sequence[PlanarFit], band: float, apart: float = math.radians(30.0)) -> bool:
    """Whether a fit at least ``apart`` radians from the best one's heading scores within ``band``
    (a share) of it: the view does not single out a heading (a cup whose handle no view sees, a
    knife whose blade and handle look alike), so a difference within the band is noise."""
    if not fits:
        raise ValueError("fits: expected at least one fit")
    best = min(fits, key=lambda f: f.score)
    heading = math.atan2(best.T[1, 0], best.T[0, 0])
    for f in fits:
        turn = abs((math.atan2(f.T[1, 0], f.T[0, 0]) - heading + math.pi) % (2 * math.pi) - math.pi)
        if turn >= apart and f.score <= best.score * (1.0 + band):
            return True
    return False


def choose_fit(fits: Sequence[PlanarFit], tie: float) -> int:
    """The index of the fit to keep: the lowest score, except that an earlier fit whose score is
    within ``tie`` (a share, e.g. 0.03) of the lowest wins. Callers list the fits in order of
    preference (what the loop believed before, the object's current pose, then the search), so that
    a fresh view that cannot tell two headings apart does not swap a good estimate for its twin."""
    if not fits:
        raise ValueError("fits: expected at least one fit")
    best = min(f.score for f in fits)
    return next(k for k, f in enumerate(fits) if f.score <= best * (1.0 + tie) + 1e-12)
