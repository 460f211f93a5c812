"""Matching (step 2 of :mod:`sgbot.execute`): ``T_goal_current`` of every observed object, by
multi-seed ICP of its observed partial cloud onto its goal cloud (:func:`sgbot.match`), and the
tests on a match that the loop uses (is the object already in place, how well does it fit).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.transforms import rotation_angle, tilt_of
from sgbot.execute.config import ExecutionConfig
from sgbot.native.kdtree import KDTree
from sgbot.native.match import MatchResult, match, match_batch
from sgbot.observe.observation import Observation
from sgbot.scene.goal import GoalScene

__all__ = ["match_objects", "thin_points", "match_summary", "mean_distance", "in_place"]


def thin_points(points: np.ndarray, count: int) -> np.ndarray:
    """At most ``count`` points by an even stride through the array (deterministic and cheap;
    observed clouds come in voxel order and goal clouds in random order, so a stride spreads)."""
    n = len(points)
    if count <= 0 or n <= count:
        return points
    return points[np.linspace(0, n - 1, count).astype(np.int64)]


def _fix_target(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """The authors' fix-up: scale Q about its centroid by height(P)/height(Q), then move its bottom
    to P's bottom (z only)."""
    hP = float(np.ptp(P[:, 2]))
    hQ = float(np.ptp(Q[:, 2]))
    if hQ <= 1e-6 or hP <= 1e-6:
        return Q
    c = Q.mean(axis=0)
    Q2 = (Q - c) * (hP / hQ) + c
    Q2[:, 2] += float(P[:, 2].min() - Q2[:, 2].min())
    return Q2


def match_objects(
    observation: Observation,
    goal: GoalScene,
    config: ExecutionConfig | None = None,
    *,
    nodes: Iterable[int] | None = None,
    points: Mapping[int, np.ndarray] | None = None,
) -> dict[int, MatchResult]:
    """``{node: MatchResult}``: ``T_goal_current`` of every observed object that has a goal.

    Args:
        observation: the current observation.
        goal: the goal scene.
        config: seeds and options (:class:`ExecutionConfig`; ``None``: the defaults).
        nodes: restrict to these nodes (default: every observed node with a goal).
        points: override the observed cloud of some nodes (e.g. remembered clouds of objects that
            are out of view).
    """
    config = config if config is not None else ExecutionConfig()
    clouds = {n: o.points for n, o in observation.objects.items()}
    if points:
        clouds.update(points)
    wanted = sorted(n for n in (clouds if nodes is None else nodes) if n in goal.objects and n in clouds)
    groups: dict[str, list[int]] = {}
    for n in wanted:
        seeds = config.seeds
        if config.cutlery_seeds is not None and goal.objects[n].cls in vocab.CUTLERY:
            seeds = config.cutlery_seeds
        groups.setdefault(seeds, []).append(n)
    out: dict[int, MatchResult] = {}
    for seeds, ns in groups.items():
        Ps, Qs = [], []
        for n in ns:
            P = clouds[n]
            if config.match_points and len(P) > config.match_points:
                P = thin_points(P, config.match_points)
            Q = goal.objects[n].points
            if config.fix_targets:
                Q = _fix_target(P, Q)
            Ps.append(P)
            Qs.append(Q)
        results = match_batch(
            Ps,
            Qs,
            seeds=seeds,
            max_correspondence_distance=config.max_correspondence_distance,
            num_threads=config.num_threads,
        )
        if config.fallback_seeds is not None and config.fallback_seeds != seeds:
            for k, r in enumerate(results):
                if r.inlier_fraction < config.fallback_below[0] or r.rmse > config.fallback_below[1]:
                    r2 = match(
                        Ps[k],
                        Qs[k],
                        seeds=config.fallback_seeds,
                        max_correspondence_distance=config.max_correspondence_distance,
                        num_threads=config.num_threads,
                    )
                    if r2.score < r.score:
                        results[k] = r2
        if config.upright:
            support = float(observation.table.height)
            results = [
                _upright(r, P, float(Q[:, 2].min()), support)
                if tilt_of(r.T) <= config.upright_max_tilt
                else r
                for r, P, Q in zip(results, Ps, Qs)
            ]
        out.update(dict(zip(ns, results)))
    return out


def _upright(result: MatchResult, P: np.ndarray, goal_bottom: float, current_bottom: float) -> MatchResult:
    """The match projected to a yaw about world z (the heading of R's x axis) and a translation
    that keeps where the centroid of P goes on the table plane and lifts the object from its
    support (``current_bottom``) to the goal cloud's bottom."""
    T = np.asarray(result.T)
    yaw = math.atan2(T[1, 0], T[0, 0]) if math.hypot(T[0, 0], T[1, 0]) > 1e-6 else 0.0
    c, s = math.cos(yaw), math.sin(yaw)
    U = np.eye(4)
    U[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    centre = P.mean(axis=0)
    moved = T[:3, :3] @ centre + T[:3, 3]
    U[:2, 3] = moved[:2] - U[:2, :2] @ centre[:2]
    U[2, 3] = goal_bottom - current_bottom
    return replace(result, T=U)


def match_summary(result: MatchResult) -> dict[str, Any]:
    """The JSON-ready summary of a match (``StepRecord.match``, ``ExecutionResult.matches``)."""
    return {
        "T": np.round(result.T, 6).tolist(),
        "score": float(result.score),
        "rmse": float(result.rmse),
        "inlier_fraction": float(result.inlier_fraction),
        "seed_index": int(result.seed_index),
        "translation": float(np.linalg.norm(result.T[:3, 3])),
        "rotation": rotation_angle(result.T[:3, :3]),
    }


def mean_distance(P: np.ndarray, Q: np.ndarray, cache: dict[int, KDTree]) -> float:
    """Mean distance from the points of P to the cloud Q (KD-tree of Q cached by ``id(Q)``)."""
    key = id(Q)
    if key not in cache:
        cache[key] = KDTree(Q)
    return float(cache[key].query(thin_points(P, 300))[0].mean())


def in_place(
    P: np.ndarray,
    Q: np.ndarray,
    T: np.ndarray,
    tolerance: tuple[float, float],
    fit_margin: float,
    tree: KDTree | None = None,
) -> tuple[bool, float]:
    """Whether the cloud P already sits on its goal Q under the match T; also the centroid motion."""
    # the goal cloud is whole, so its centroid lies on any symmetry axis: a turn about that axis
    # (a bowl matched at another angle) does not move it, unlike the centroid of a partial view
    c = Q.mean(axis=0)
    moved = float(np.linalg.norm(T[:3, :3].T @ (c - T[:3, 3]) - c))
    if moved >= 2.0 * tolerance[0]:
        return False, moved
    if moved < tolerance[0] and rotation_angle(T[:3, :3]) < tolerance[1]:
        return True, moved
    # a smooth or symmetric object's partial view slides along its surface (a bowl, a can): it is
    # in place when the match does not fit it better than where it stands
    tree = tree if tree is not None else KDTree(Q)
    d_now = float(tree.query(P)[0].mean())
    d_aligned = float(tree.query(P @ T[:3, :3].T + T[:3, 3])[0].mean())
    return d_now <= d_aligned + fit_margin, moved
