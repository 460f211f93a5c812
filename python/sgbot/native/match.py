"""Multi-seed ICP matching of an observed cloud onto its goal twin (C++ kernel).

``match(P, Q)`` returns ``T_goal_initial``: the rigid transform that maps P onto Q, so that
``p_goal = R @ p + t``. Both clouds are centred on their centroids, every seed rotation is tried about
those centroids, each is refined by point-to-point ICP with a maximum correspondence distance, and the
best is kept by the truncated mean squared distance ``mean_i min(d_i^2, d_max^2)`` (low residual and
high inlier fraction together).

Seed presets:

``"euler125"`` (default)
    The paper's grid: Euler angles R = Rz(c) Ry(b) Rx(a) with a, b, c each one of 5 values on
    [-pi, pi], both ends included. Those 125 triples hold only 24 distinct rotations (the rotations of
    a cube); duplicates are skipped, so 24 are tried.
``"euler125_open"``
    5 values on [-pi, pi) (step 2 pi / 5): 125 distinct rotations.
``"yaw20"``
    The authors' code: 20 rotations about the world z axis, every 18 degrees.
``"yaw20_flip"``
    ``yaw20`` plus the same preceded by a half turn about x (the authors' extra seeds for cutlery): 40.
``"identity"``
    No rotation: plain ICP from the centred pose.

Any (K, 3, 3) array of rotation matrices works as well.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sgbot import _core
from sgbot.base.checks import as_int, as_points, as_positive, as_rigid, as_threads

__all__ = ["match", "match_batch", "MatchResult", "seed_rotations", "SEED_PRESETS"]

SEED_PRESETS = ("euler125", "euler125_open", "yaw20", "yaw20_flip", "identity")


def seed_rotations(seeds: str | np.ndarray = "euler125") -> np.ndarray:
    """The (K, 3, 3) seed rotations of a preset name (see the module docs), or a checked copy of an array.

    Presets are returned in full, duplicates included, so that ``MatchResult.seed_index`` indexes them.
    """
    if isinstance(seeds, str):
        if seeds == "euler125":
            return _core._euler_grid_rotations(np.linspace(-np.pi, np.pi, 5).tolist())
        if seeds == "euler125_open":
            return _core._euler_grid_rotations((-np.pi + 2 * np.pi * np.arange(5) / 5).tolist())
        if seeds == "yaw20":
            return _core._yaw_rotations(20, False)
        if seeds == "yaw20_flip":
            return _core._yaw_rotations(20, True)
        if seeds == "identity":
            return np.eye(3)[None].copy()
        raise ValueError(
            f"seeds must be one of {', '.join(SEED_PRESETS)} or a (K, 3, 3) array, got {seeds!r}"
        )
    array = np.asarray(seeds)
    if array.dtype.kind not in "fiu":
        raise TypeError(f"seeds must hold real numbers, got dtype {array.dtype}")
    if array.ndim != 3 or array.shape[1:] != (3, 3) or array.shape[0] == 0:
        raise ValueError(f"seeds must have shape (K, 3, 3) with K >= 1, got {array.shape}")
    array = np.ascontiguousarray(array, dtype=np.float64)
    if not np.isfinite(array).all():
        raise ValueError("seeds must be finite")
    gram = np.einsum("kji,kjl->kil", array, array)
    bad = ~(np.abs(gram - np.eye(3)).max(axis=(1, 2)) <= 1e-6) | (np.linalg.det(array) < 0)
    if bad.any():
        raise ValueError(
            f"seeds[{int(np.flatnonzero(bad)[0])}] must be a rotation matrix (orthonormal, det +1)"
        )
    return array


@dataclass(frozen=True)
class MatchResult:
    """The outcome of :func:`match`.

    Attributes:
        T: (4, 4) ``T_goal_initial``, mapping P onto Q (world frame, metres).
        score: mean over P of min(d^2, d_max^2), m^2 (the selection criterion; lower is better).
        residual: mean squared closest-point distance over the inliers, m^2.
        inlier_fraction: share of P with a Q point within ``max_correspondence_distance``.
        seed_index: index of the winning seed in ``seed_rotations(seeds)``.
        seed_rotation: (3, 3) that seed.
        iterations: ICP iterations of the winner (coarse stage plus refinement).
        converged: whether the winner met the tolerances before ``max_iterations``.
        seeds_tried: distinct seeds evaluated.
    """

    T: np.ndarray
    score: float
    residual: float
    inlier_fraction: float
    seed_index: int
    seed_rotation: np.ndarray = field(repr=False)
    iterations: int
    converged: bool
    seeds_tried: int

    @property
    def R(self) -> np.ndarray:
        """(3, 3) rotation of T."""
        return self.T[:3, :3]

    @property
    def t(self) -> np.ndarray:
        """(3,) translation of T, metres."""
        return self.T[:3, 3]

    @property
    def rmse(self) -> float:
        """Root of the inlier residual, metres."""
        return float(np.sqrt(self.residual))

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Maps (N, 3) points of the initial frame into the goal: R p + t."""
        return as_points(points, "points") @ self.R.T + self.t


def _options(
    max_correspondence_distance: float,
    max_iterations: int,
    translation_tolerance: float,
    rotation_tolerance: float,
    relative_score_tolerance: float,
    coarse_points: int,
    coarse_iterations: int,
    coarse_distance_factor: float,
    refine_top: int,
    num_threads: int,
    align_centroids: bool = True,
) -> Any:
    o = _core._MatchOptions()
    o.relative_score_tolerance = as_positive(
        relative_score_tolerance, "relative_score_tolerance", allow_zero=True
    )
    factor = as_positive(coarse_distance_factor, "coarse_distance_factor")
    if factor < 1.0:
        raise ValueError(f"coarse_distance_factor must be >= 1, got {coarse_distance_factor!r}")
    o.coarse_distance_factor = factor
    o.align_centroids = bool(align_centroids)
    o.max_correspondence_distance = as_positive(max_correspondence_distance, "max_correspondence_distance")
    o.max_iterations = as_int(max_iterations, "max_iterations", minimum=1)
    o.translation_tolerance = as_positive(translation_tolerance, "translation_tolerance", allow_zero=True)
    o.rotation_tolerance = as_positive(rotation_tolerance, "rotation_tolerance", allow_zero=True)
    o.coarse_points = as_int(coarse_points, "coarse_points", minimum=0)
    o.coarse_iterations = as_int(coarse_iterations, "coarse_iterations", minimum=0)
    o.refine_top = as_int(refine_top, "refine_top", minimum=0)
    o.num_threads = as_threads(num_threads)
    return o


def _result(raw: dict, seeds: np.ndarray) -> MatchResult:
    return MatchResult(
        T=raw["T"],
        score=raw["score"],
        residual=raw["residual"],
        inlier_fraction=raw["inlier_fraction"],
        seed_index=raw["seed_index"],
        seed_rotation=seeds[raw["seed_index"]].copy(),
        iterations=raw["iterations"],
        converged=raw["converged"],
        seeds_tried=raw["seeds_tried"],
    )


def match(
    P: np.ndarray,
    Q: np.ndarray,
    *,
    seeds: str | np.ndarray = "euler125",
    max_correspondence_distance: float = 0.02,
    max_iterations: int = 100,
    translation_tolerance: float = 1e-6,
    rotation_tolerance: float = 1e-6,
    relative_score_tolerance: float = 1e-3,
    coarse_points: int = 100,
    coarse_iterations: int = 30,
    coarse_distance_factor: float = 3.0,
    refine_top: int = 3,
    num_threads: int = 1,
    T_init: np.ndarray | None = None,
) -> MatchResult:
    """Aligns P onto Q by multi-seed point-to-point ICP; returns ``T_goal_initial``.

    Args:
        P: (N, 3) observed points (e.g. a partial view of an object), world frame, metres.
        Q: (M, 3) target points (e.g. the object's imagined goal cloud), same frame.
        seeds: a preset name (module docs) or a (K, 3, 3) array of seed rotations about the centroids.
        max_correspondence_distance: pairs farther apart are ignored (metres; the authors use 0.02).
        max_iterations: ICP iteration cap per refined seed.
        translation_tolerance, rotation_tolerance: a seed has converged when an update moves less
            than this (metres) and turns less than this (radians), ...
        relative_score_tolerance: ... or when an iteration improves the truncated score by less than
            this share (ICP sliding along a symmetry gains nothing), or its correspondences repeat.
        coarse_points, coarse_iterations: every seed first runs ``coarse_iterations`` on
            ``coarse_points`` farthest-point samples of P (0 skips the coarse stage), pairing points
            up to ``coarse_distance_factor`` times the correspondence distance (a partial view's
            centroid lies centimetres off the object's; the wider pairing pulls that in) ...
        refine_top: ... and the best ``refine_top`` of them run to convergence on all of P
            (0 refines every seed).
        num_threads: threads over seeds, and over the points of the last seeds still refining
            (0 = all hardware threads; a waiting thread yields for at most 50 us, then blocks).
            Results do not depend on it.
        T_init: optional (4, 4) initial guess of ``T_goal_initial``. P is moved by it first and the
            seeds then turn it about its centroid *without* moving it onto Q's centroid, so
            ``seeds="identity"`` refines the guess; the result still maps the original P onto Q.

    Returns:
        A :class:`MatchResult`; ``result.T`` maps P onto Q.

    Example:
        >>> result = sgbot.match(P, Q)
        >>> np.allclose(result.apply(P), P @ result.R.T + result.t)
        True
    """
    seed_array = seed_rotations(seeds)
    options = _options(
        max_correspondence_distance,
        max_iterations,
        translation_tolerance,
        rotation_tolerance,
        relative_score_tolerance,
        coarse_points,
        coarse_iterations,
        coarse_distance_factor,
        refine_top,
        num_threads,
        align_centroids=T_init is None,
    )
    P = as_points(P, "P", min_points=1)
    if T_init is not None:
        T0 = as_rigid(T_init, "T_init")
        raw = _core._match(P @ T0[:3, :3].T + T0[:3, 3], as_points(Q, "Q", min_points=1), seed_array, options)
        raw["T"] = raw["T"] @ T0
        return _result(raw, seed_array)
    raw = _core._match(P, as_points(Q, "Q", min_points=1), seed_array, options)
    return _result(raw, seed_array)


def match_batch(
    Ps: Sequence[np.ndarray],
    Qs: Sequence[np.ndarray],
    *,
    seeds: str | np.ndarray = "euler125",
    max_correspondence_distance: float = 0.02,
    max_iterations: int = 100,
    translation_tolerance: float = 1e-6,
    rotation_tolerance: float = 1e-6,
    relative_score_tolerance: float = 1e-3,
    coarse_points: int = 100,
    coarse_iterations: int = 30,
    coarse_distance_factor: float = 3.0,
    refine_top: int = 3,
    num_threads: int = 1,
) -> list[MatchResult]:
    """:func:`match` for every pair (Ps[i], Qs[i]) of a scene in one call, parallel over pairs.

    Results are in input order and identical to calling :func:`match` pair by pair.
    """
    if len(Ps) != len(Qs):
        raise ValueError(f"Ps and Qs must have the same length, got {len(Ps)} and {len(Qs)}")
    seed_array = seed_rotations(seeds)
    options = _options(
        max_correspondence_distance,
        max_iterations,
        translation_tolerance,
        rotation_tolerance,
        relative_score_tolerance,
        coarse_points,
        coarse_iterations,
        coarse_distance_factor,
        refine_top,
        num_threads,
    )
    P_list = [as_points(p, f"Ps[{i}]", min_points=1) for i, p in enumerate(Ps)]
    Q_list = [as_points(q, f"Qs[{i}]", min_points=1) for i, q in enumerate(Qs)]
    return [_result(raw, seed_array) for raw in _core._match_batch(P_list, Q_list, seed_array, options)]
