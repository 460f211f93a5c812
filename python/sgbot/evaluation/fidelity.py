"""Scene fidelity without feature weights: the Fréchet distance, layout descriptors, chamfer distance.

* :func:`frechet_distance` between two Gaussians ``N(mu1, S1)``, ``N(mu2, S2)``:
  ``|mu1 - mu2|^2 + tr(S1 + S2 - 2 (S1 S2)^(1/2))``, with :func:`scipy.linalg.sqrtm` and the
  usual care (an ``eps`` offset on both diagonals when the product is singular, dropping an
  imaginary part that rounding leaves, clipping a rounding-negative result to 0).
  :func:`gaussian_fit` fits ``(mu, S)`` to ``(N, D)`` features (``np.cov``, ``N - 1``), as clean-fid.
* Always available and **not comparable to the paper's FID** (different features, different
  units): :func:`layout_frechet_distance`, the Fréchet distance between per-object layout
  descriptors (:func:`layout_descriptors`: box centre offsets from the scene's anchor, world
  footprint extents, height, nearest-neighbour spacing; metres) of rearranged vs true goal scenes,
  and :func:`chamfer_distance` between a final and a true goal scene cloud (:func:`scene_cloud`).

The paper's FID and FID-CLIP (clean-fid, with weights on disk) are in :mod:`sgbot.evaluation.fid`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.checks import as_points
from sgbot.scene.boxes import as_box, as_pose, world_aabb

__all__ = [
    "gaussian_fit",
    "frechet_distance",
    "frechet_distance_features",
    "chamfer_distance",
    "scene_cloud",
    "LAYOUT_FEATURES",
    "layout_anchor",
    "layout_descriptors",
    "layout_frechet_distance",
]


# ----------------------------------------------------------------------------- Fréchet distance


def gaussian_fit(features: Any, *, argument: str = "features") -> tuple[np.ndarray, np.ndarray]:
    """Mean ``(D,)`` and covariance ``(D, D)`` (``N - 1`` normalisation) of ``(N, D)`` features, N >= 2."""
    try:
        x = np.asarray(features, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{argument}: expected an (N, D) array of numbers") from None
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 2 or x.shape[1] < 1:
        raise ValueError(f"{argument}: expected an (N, D) array with N >= 2 samples, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{argument}: values must be finite")
    return x.mean(axis=0), np.atleast_2d(np.cov(x, rowvar=False))


def _gaussian_args(mu: Any, sigma: Any, name: str) -> tuple[np.ndarray, np.ndarray]:
    m = np.atleast_1d(np.asarray(mu, dtype=np.float64))
    s = np.atleast_2d(np.asarray(sigma, dtype=np.float64))
    if m.ndim != 1 or s.shape != (m.shape[0], m.shape[0]):
        raise ValueError(
            f"mu{name}, sigma{name}: expected shapes (D,) and (D, D), got {m.shape} and {s.shape}"
        )
    if not (np.all(np.isfinite(m)) and np.all(np.isfinite(s))):
        raise ValueError(f"mu{name}, sigma{name}: values must be finite")
    if not np.allclose(s, s.T, rtol=1e-6, atol=1e-12 * max(1.0, float(np.abs(s).max()))):
        raise ValueError(f"sigma{name}: a covariance must be symmetric")
    return m, s


def _trace_sqrt_product_eigh(s1: np.ndarray, s2: np.ndarray) -> float:
    """``tr (S1 S2)^(1/2)`` as ``tr (S1^(1/2) S2 S1^(1/2))^(1/2)`` with symmetric eigen-decompositions
    (always real); the fallback when ``sqrtm`` leaves a large imaginary part."""
    w, V = np.linalg.eigh((s1 + s1.T) / 2)
    r = (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T
    m = r @ s2 @ r
    return float(np.sum(np.sqrt(np.clip(np.linalg.eigvalsh((m + m.T) / 2), 0.0, None))))


def _sqrtm(a: np.ndarray) -> tuple[np.ndarray, bool]:
    """``sqrtm(a)`` and whether scipy flagged it as singular (its LinAlgWarning is consumed;
    other warnings pass on)."""
    from scipy import linalg  # deferred: scipy loads when a distance is computed

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = linalg.sqrtm(a)
    singular = False
    for w in caught:
        if issubclass(w.category, linalg.LinAlgWarning):
            singular = True
        else:  # pragma: no cover - nothing else is expected
            warnings.warn(w.message, w.category, stacklevel=3)
    if isinstance(out, tuple):  # pragma: no cover - old scipy with disp=False semantics
        out = out[0]
    return np.asarray(out), singular


def frechet_distance(mu1: Any, sigma1: Any, mu2: Any, sigma2: Any, *, eps: float = 1e-6) -> float:
    """Fréchet (2-Wasserstein squared) distance between ``N(mu1, sigma1)`` and ``N(mu2, sigma2)``.

    Args:
        mu1, mu2: ``(D,)`` means.
        sigma1, sigma2: ``(D, D)`` symmetric positive semi-definite covariances.
        eps: the diagonal offset added to both covariances when ``S1 S2`` is singular (scipy
            warns) or its square root is not finite.

    Returns:
        ``|mu1 - mu2|^2 + tr(S1) + tr(S2) - 2 tr((S1 S2)^(1/2))`` (units of the features squared),
        >= 0.  An imaginary part of the matrix root is dropped when it is rounding (the
        diagonal's within ``1e-3`` of 0, relative to the scale); otherwise the trace comes from
        the equivalent symmetric form ``tr (S1^(1/2) S2 S1^(1/2))^(1/2)``.
    """
    m1, s1 = _gaussian_args(mu1, sigma1, "1")
    m2, s2 = _gaussian_args(mu2, sigma2, "2")
    if m1.shape != m2.shape:
        raise ValueError(
            f"mu1, mu2: the two Gaussians must have the same dimension, got {m1.shape} and {m2.shape}"
        )
    if not (isinstance(eps, (int, float)) and eps > 0 and math.isfinite(eps)):
        raise ValueError(f"eps: expected a finite number > 0, got {eps!r}")
    diff = m1 - m2
    covmean, singular = _sqrtm(s1 @ s2)
    if singular or not np.all(np.isfinite(covmean)):
        off = np.eye(s1.shape[0]) * eps
        covmean, _ = _sqrtm((s1 + off) @ (s2 + off))
    scale = max(1.0, float(np.trace(s1) + np.trace(s2)))
    if not np.all(np.isfinite(covmean)):
        tr_covmean = _trace_sqrt_product_eigh(s1, s2)
    elif np.iscomplexobj(covmean):
        if np.allclose(np.diagonal(covmean).imag, 0.0, atol=1e-3 * scale):
            tr_covmean = float(np.trace(covmean.real))
        else:
            tr_covmean = _trace_sqrt_product_eigh(s1, s2)
    else:
        tr_covmean = float(np.trace(covmean))
    d = float(diff @ diff + np.trace(s1) + np.trace(s2) - 2.0 * tr_covmean)
    return max(0.0, d)


def frechet_distance_features(features_a: Any, features_b: Any, *, eps: float = 1e-6) -> float:
    """:func:`frechet_distance` between Gaussian fits of two ``(N, D)`` feature sets (N >= 2 each)."""
    ma, sa = gaussian_fit(features_a, argument="features_a")
    mb, sb = gaussian_fit(features_b, argument="features_b")
    if ma.shape != mb.shape:
        raise ValueError(
            f"features_a, features_b: feature dimensions differ ({ma.shape[0]} vs {mb.shape[0]})"
        )
    return frechet_distance(ma, sa, mb, sb, eps=eps)


# ----------------------------------------------------------------------------- point clouds


def _cloud(value: Any, name: str) -> np.ndarray:
    return as_points(value, name, min_points=1)


def chamfer_distance(points_a: Any, points_b: Any) -> float:
    """Symmetric chamfer distance (metres, not squared) between two clouds:
    ``(mean_a min_b |a - b| + mean_b min_a |a - b|) / 2``.

    Args:
        points_a, points_b: ``(N, 3)`` and ``(M, 3)`` points, N, M >= 1, one frame (world).
    """
    from scipy.spatial import cKDTree  # deferred: scipy loads when a distance is computed

    a, b = _cloud(points_a, "points_a"), _cloud(points_b, "points_b")
    da, _ = cKDTree(b).query(a, k=1)
    db, _ = cKDTree(a).query(b, k=1)
    return float((da.mean() + db.mean()) / 2)


def scene_cloud(
    points: Mapping[int, Any], poses: Mapping[int, Any], *, nodes: Iterable[int] | None = None
) -> np.ndarray:
    """One world-frame cloud of a scene: each node's canonical ``(N_i, 3)`` points (object frame)
    moved by its ``(4, 4)`` ``T_world_object``, stacked in node order.

    Args:
        points: ``{node: (N_i, 3)}`` in the object frame (e.g. ``ObjectRecord.points``).
        poses: ``{node: T_world_object}``.
        nodes: which nodes (default: every node of ``poses``, sorted); each needs points.
    """
    keys = sorted(poses) if nodes is None else list(nodes)
    if not keys:
        raise ValueError("poses: expected at least one node")
    parts = []
    for n in keys:
        if n not in points or n not in poses:
            raise ValueError(f"points, poses: node {n!r} needs both its points and its pose")
        T = as_pose(poses[n], f"poses[{n!r}]")
        parts.append(_cloud(points[n], f"points[{n!r}]") @ T[:3, :3].T + T[:3, 3])
    return np.ascontiguousarray(np.vstack(parts))


# ----------------------------------------------------------------------------- layouts

#: Columns of :func:`layout_descriptors` (metres): centre offset from the anchor's centre along
#: world x, y, z; world footprint extents along x and y; height; xy distance to the nearest other
#: object's centre.
LAYOUT_FEATURES: tuple[str, ...] = ("dx", "dy", "dz", "L", "W", "H", "nn")


def layout_anchor(boxes: Mapping[int, Any], classes: Mapping[int, str]) -> int:
    """The scene's anchor: the plate with the lowest id, else the object with the largest
    footprint ``l * w`` (ties: lowest id) — :func:`sgbot.graph.choose_anchor` without its
    stacking test, which needs a graph."""
    if not boxes:
        raise ValueError("boxes: expected at least one object")
    cls = {n: vocab.normalise_class(classes[n], argument=f"classes[{n!r}]") for n in boxes if n in classes}
    missing = [n for n in boxes if n not in cls]
    if missing:
        raise ValueError(f"classes: no class for node(s) {missing}")
    plates = sorted(n for n in boxes if cls[n] == "plate")
    if plates:
        return plates[0]
    area = {n: float(as_box(b)[0] * as_box(b)[1]) for n, b in boxes.items()}
    return sorted(area, key=lambda n: (-area[n], n))[0]


def layout_descriptors(
    boxes: Mapping[int, Any], classes: Mapping[int, str], *, anchor: int | None = None
) -> np.ndarray:
    """``(M, 7)`` descriptors (:data:`LAYOUT_FEATURES`) of every object but the anchor, in node order.

    Args:
        boxes: ``{node: [l, w, h, cx, cy, cz, yaw]}`` of the scene's objects (world frame).
        classes: ``{node: class}``.
        anchor: the reference node (default :func:`layout_anchor`).

    Footprints use the world axis-aligned extents (:func:`sgbot.graph.world_aabb`), so a turn of
    an elongated object shows while a turn of a round one does not.  A one-object scene gives
    ``(0, 7)``.
    """
    bx = {n: as_box(b, argument=f"boxes[{n!r}]") for n, b in boxes.items()}
    a = layout_anchor(bx, classes) if anchor is None else anchor
    if a not in bx:
        raise ValueError(f"anchor: node {a!r} has no box")
    nodes = sorted(bx)
    centres = np.array([bx[n][3:6] for n in nodes])
    rows = []
    for i, n in enumerate(nodes):
        if n == a:
            continue
        d = np.hypot(centres[:, 0] - centres[i, 0], centres[:, 1] - centres[i, 1])
        d[i] = np.inf
        aa = world_aabb(bx[n])
        rows.append([*(bx[n][3:6] - bx[a][3:6]), aa[0], aa[1], aa[2], float(d.min())])
    return np.array(rows, dtype=np.float64).reshape(-1, len(LAYOUT_FEATURES))


def layout_frechet_distance(
    scenes_a: Sequence[tuple[Mapping[int, Any], Mapping[int, str]]],
    scenes_b: Sequence[tuple[Mapping[int, Any], Mapping[int, str]]],
    *,
    eps: float = 1e-6,
) -> float:
    """Fréchet distance (m^2) between the layout descriptors of two sets of scenes, each scene a
    ``(boxes, classes)`` pair (e.g. rearranged final boxes vs true goal boxes).  Ours, weight-free
    and **not comparable to the paper's FID**.  Needs >= 2 descriptors on each side."""
    fa = [layout_descriptors(b, c) for b, c in scenes_a]
    fb = [layout_descriptors(b, c) for b, c in scenes_b]
    xa = np.vstack(fa) if fa else np.zeros((0, len(LAYOUT_FEATURES)))
    xb = np.vstack(fb) if fb else np.zeros((0, len(LAYOUT_FEATURES)))
    if len(xa) < 2 or len(xb) < 2:
        raise ValueError(
            f"scenes_a, scenes_b: need >= 2 non-anchor objects on each side, got {len(xa)} and {len(xb)}"
        )
    return frechet_distance_features(xa, xb, eps=eps)
