"""Matching (step 2 of :mod:`sgbot.execute`): ``T_goal_current`` of every observed object, by
multi-seed ICP of its observed partial cloud onto its goal cloud (:func:`sgbot.match`), and the
tests on a match that the loop uses (is the object already in place, how well does it fit).

An object that stands gets its heading from planar fits (:mod:`sgbot.execute.planar`): the search
result turned every 10 degrees about the goal's vertical axis (the best of each quarter refined),
the loop's previous estimate and the object's current pose are each refined by ICP over turns about
z and shifts on the table; fits that the cameras would have seen through are dropped
(:mod:`sgbot.execute.visibility`), and the best planar score wins (ties, within
``ExecutionConfig.heading_tie``, go to the previous estimate, then to the current pose). Six-DoF
scores barely tell a knife from its half turn (a tilt absorbs the thicker handle); planar scores
do. An object whose last move failed, or whose observed top is not at its goal's height, is also
matched with the six-DoF ``fallback_seeds``: a cup lying on its side is stood up.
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
from sgbot.execute.planar import (
    choose_fit,
    heading_turns,
    planar_refine,
    planar_refine_many,
    rivals,
    scan_headings,
)
from sgbot.execute.visibility import FreeSpace
from sgbot.native.kdtree import KDTree
from sgbot.native.match import MatchResult, match, match_batch
from sgbot.observe.observation import Observation
from sgbot.scene.boxes import symmetry_of
from sgbot.scene.goal import GoalScene

__all__ = [
    "match_objects",
    "thin_points",
    "match_summary",
    "mean_distance",
    "in_place",
    "symmetric_turn",
    "repeated_turn",
]

#: the headings a standing object's planar fits start from (every 10 degrees)
_TURNS = heading_turns(10.0)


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
    priors: Mapping[int, np.ndarray] | None = None,
    recheck: Iterable[int] = (),
) -> dict[int, MatchResult]:
    """``{node: MatchResult}``: ``T_goal_current`` of every observed object that has a goal.

    Args:
        observation: the current observation.
        goal: the goal scene.
        config: seeds and options (:class:`ExecutionConfig`; ``None``: the defaults).
        nodes: restrict to these nodes (default: every observed node with a goal).
        points: override the observed cloud of some nodes (e.g. remembered clouds of objects that
            are out of view).
        priors: ``{node: (4, 4) T_goal_current}`` the loop believes from its last match and the
            motions since; a start of the planar fits, preferred on a tie (module docstring).
        recheck: nodes whose last move failed (the object may lie on its side now): they are
            matched again with ``config.fallback_seeds`` as well.
    """
    config = config if config is not None else ExecutionConfig()
    priors = priors or {}
    recheck = set(recheck)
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
            support = float(observation.table.height)
            for k, r in enumerate(results):
                evidence = ns[k] in recheck or _stands_otherwise(Ps[k], Qs[k], support)  # it may lie
                if (
                    evidence
                    or r.inlier_fraction < config.fallback_below[0]
                    or r.rmse > config.fallback_below[1]
                ):
                    r2 = match(
                        Ps[k],
                        Qs[k],
                        seeds=config.fallback_seeds,
                        max_correspondence_distance=config.max_correspondence_distance,
                        num_threads=config.num_threads,
                    )
                    if _better(r2, r, config, may_tip=evidence):
                        results[k] = r2
        if config.upright:
            support = float(observation.table.height)
            results = [
                _standing(
                    r,
                    (P, thin_points(clouds[n], config.refine_points)),
                    Q,
                    goal.objects[n].cls,
                    priors.get(n),
                    support,
                    config,
                    _views(observation, n),
                )
                if tilt_of(r.T) <= config.upright_max_tilt
                else r
                for n, r, P, Q in zip(ns, results, Ps, Qs)
            ]
        out.update(dict(zip(ns, results)))
    return out


def _stands_otherwise(P: np.ndarray, Q: np.ndarray, support: float) -> bool:
    """Whether the observed top of P (above the support) and the goal cloud's height differ by more
    than 1 cm and 15 %: the object lies on another side than in its goal (a cup on its side)."""
    top = float(np.percentile(P[:, 2], 98)) - support
    height = float(np.ptp(Q[:, 2]))
    return abs(top - height) > max(0.01, 0.15 * height)


def _better(fallback: MatchResult, result: MatchResult, config: ExecutionConfig, *, may_tip: bool) -> bool:
    """Whether the fallback search's match replaces the first one: a lower score; and when it tips
    an object the first match keeps standing, only where there is evidence that the object does not
    stand as in its goal (``may_tip``: its move failed, its top is not at the goal's height) and
    with a clearly lower score (``config.tilt_evidence``): a standing can or spoon fits its goal
    upside down about as well, and turning it over is no repair."""
    if not fallback.score < result.score:
        return False
    tips = tilt_of(fallback.T) > config.upright_max_tilt >= tilt_of(result.T)
    return not tips or (may_tip and fallback.score < config.tilt_evidence * result.score)


def _views(observation: Observation, node: int) -> tuple[list[Any], dict[int, Any]] | None:
    """``(frames, the node's masks per view)`` where the current observation saw the node."""
    o = observation.objects.get(node)
    if o is None or not observation.frames or not o.masks:
        return None
    return list(observation.frames), dict(o.masks)


def _standing(
    result: MatchResult,
    clouds: tuple[np.ndarray, np.ndarray],
    Q: np.ndarray,
    cls: str,
    prior: np.ndarray | None,
    support: float,
    config: ExecutionConfig,
    views: tuple[list[Any], dict[int, Any]] | None = None,
) -> MatchResult:
    """The match of a standing object: projected upright (:func:`_upright`) and, with
    ``config.planar``, its heading chosen by planar fits (module docstring); with ``views``
    (frames and masks) and ``config.free_space``, fits that the cameras saw through are left out
    (:class:`sgbot.execute.visibility.FreeSpace`). ``clouds``: the observed cloud as matched
    (``match_points``) and denser (``refine_points``), for the chosen fit's last refinement."""
    P, dense = clouds
    goal_bottom = float(Q[:, 2].min())
    base = _upright(result, P, goal_bottom, support)
    if not config.planar:
        return base
    starts = []
    if prior is not None and tilt_of(prior) <= config.upright_max_tilt:
        starts.append(_upright(replace(result, T=np.asarray(prior)), P, goal_bottom, support).T)
    starts.append(_upright(replace(result, T=np.eye(4)), P, goal_bottom, support).T)  # where it stands
    tree = KDTree(Q)
    d = config.max_correspondence_distance
    seen = None
    if views is not None and config.free_space:
        whole, space = thin_points(Q, 300), FreeSpace(*views)

        def seen(T: np.ndarray) -> float:
            back = np.linalg.inv(T)  # the whole object where T says it stands now
            return space.share(whole @ back[:3, :3].T + back[:3, 3])

    fits = planar_refine_many(P, tree, np.stack(starts), max_distance=d)
    turns = (0.0,) if symmetry_of(cls) == "z" else _TURNS  # a round object has no heading
    slack = config.free_space_slack
    fits += scan_headings(P, tree, base.T, Q.mean(axis=0), turns, max_distance=d, seen=seen, slack=slack)
    if seen is not None:
        shares = [seen(fit.T) for fit in fits]
        fits = [fit for fit, v in zip(fits, shares) if v <= min(shares) + slack]
    if len(dense) > len(P):  # decide and refine on more points: a handle is a few dozen of 400
        fits = planar_refine_many(
            dense, tree, np.stack([fit.T for fit in fits]), max_distance=d, iterations=3
        )
    band = config.ambiguity_band
    tie = max(config.heading_tie, band) if rivals(fits, band) else config.heading_tie
    f = fits[choose_fit(fits, tie)]
    if len(dense) > len(P):
        f = planar_refine(dense, tree, f.T, max_distance=d)
    return replace(result, T=f.T, score=f.score, residual=f.residual, inlier_fraction=f.inlier_fraction)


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
    *,
    symmetry: str = "none",
    forgive_turn: bool = False,
    turn_margin: float | None = None,
) -> tuple[bool, float]:
    """Whether the cloud P already sits on its goal Q under the match T; also the centroid motion.

    ``symmetry`` is the object's kind (:func:`sgbot.scene.boxes.instance_symmetry`): the turn of T
    is measured modulo it (a bowl turned about its axis has not moved). A match that turns the
    object by more than ``tolerance[1]`` modulo its symmetry means it is not in place: the planar
    fits (module docstring) already keep the current pose when a view cannot tell the headings
    apart, so a fit test must not overrule them (a flipped knife fits its goal within 1.5 mm).
    ``forgive_turn`` lets the fit test judge a turn too: for a turn the last move carried out and
    the next view proposes again (:func:`repeated_turn`), which is the view's bias on an imperfect
    goal cloud (an imagined cup's body fits best at one heading relative to the camera), not the
    object's heading; such a turn is judged with ``turn_margin`` (metres, default ``fit_margin``):
    a move that turned a cup the wrong way also gets proposed again, its true error, and its
    aligned cloud then fits clearly better (measured: 1.2 mm; imagined cups' biases 0.4-1.1 mm).
    """
    # the goal cloud is whole, so its centroid lies on any symmetry axis: a turn about that axis
    # (a bowl matched at another angle) does not move it, unlike the centroid of a partial view
    c = Q.mean(axis=0)
    moved = float(np.linalg.norm(T[:3, :3].T @ (c - T[:3, 3]) - c))
    if moved >= 2.0 * tolerance[0]:
        return False, moved
    turn = symmetric_turn(T, symmetry)
    if turn >= tolerance[1] and not forgive_turn:
        return False, moved
    if moved < tolerance[0] and turn < tolerance[1]:
        return True, moved
    # a smooth or symmetric object's partial view slides along its surface (a bowl, a can): it is
    # in place when the match does not fit it better than where it stands
    tree = tree if tree is not None else KDTree(Q)
    d_now = float(tree.query(P)[0].mean())
    d_aligned = float(tree.query(P @ T[:3, :3].T + T[:3, 3])[0].mean())
    if turn >= tolerance[1] and turn_margin is not None:
        fit_margin = turn_margin
    return d_now <= d_aligned + fit_margin, moved


def repeated_turn(previous: np.ndarray, current: np.ndarray, symmetry: str, tolerance: float) -> bool:
    """Whether the match ``current`` (4, 4) turns a standing object by more than ``tolerance``
    radians (modulo ``symmetry``) about as the move ``previous`` (4, 4) just did: within
    ``tolerance`` of the same turn about z."""
    if symmetric_turn(current, symmetry) < tolerance or symmetric_turn(previous, symmetry) < tolerance:
        return False
    return symmetric_turn(np.asarray(current) @ np.linalg.inv(previous), symmetry) < tolerance


def symmetric_turn(T: np.ndarray, symmetry: str) -> float:
    """The angle (radians) of the world-frame motion ``T`` (4, 4) of a standing object modulo its
    symmetry kind: ``"z"`` only its tilt; ``"d2"`` / ``"d4"`` the least over half / quarter turns
    about the vertical (a standing object's own z is world z); ``"none"`` the whole turn."""
    R = np.asarray(T)[:3, :3]
    if symmetry == "z":
        return tilt_of(R)
    if symmetry in ("d2", "d4"):
        step = math.pi if symmetry == "d2" else math.pi / 2
        turns = [yaw_rotation(k * step) for k in range(int(round(2 * math.pi / step)))]
        return min(rotation_angle(R @ S) for S in turns)
    if symmetry != "none":
        raise ValueError(f"symmetry: expected 'none', 'z', 'd2' or 'd4', got {symmetry!r}")
    return rotation_angle(R)


def yaw_rotation(yaw: float) -> np.ndarray:
    """(3, 3) the turn by ``yaw`` radians about world z."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
