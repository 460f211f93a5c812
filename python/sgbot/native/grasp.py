"""Grasp candidates on point clouds (C++): surface normals, antipodal contact pairs, and the check and
score of gripper poses against an object's cloud, its neighbours' clouds and the table.

Frames: a pose is ``T_world_tcp`` (the tool centre point between the finger pads) in the clouds'
frame (z up); the gripper frame's z axis is the approach, y the closing direction. The gripper is
given as axis-aligned boxes in that frame (see :mod:`sgbot.execute.grasp.gripper`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sgbot import _core
from sgbot.base.checks import as_int, as_points, as_positive, as_threads

__all__ = ["VERDICTS", "GraspScene", "estimate_normals", "sample_antipodal_pairs"]

#: Verdict codes of :meth:`GraspScene.evaluate`, index = code (``ok`` = 0).
VERDICTS: tuple[str, ...] = (
    "ok",
    "no_contact",
    "neighbour_between",
    "too_wide",
    "too_narrow",
    "not_antipodal",
    "table",
    "object",
    "obstacle",
)


def estimate_normals(points: np.ndarray, *, k: int = 12, num_threads: int = 1) -> np.ndarray:
    """(N, 3) unit normals (unoriented) from the PCA of each point's ``k`` nearest neighbours."""
    return _core._estimate_normals(
        as_points(points, "points", min_points=3), as_int(k, "k", minimum=3), as_threads(num_threads)
    )


def sample_antipodal_pairs(
    points: np.ndarray,
    normals: np.ndarray,
    *,
    samples: int = 200,
    min_width: float = 0.004,
    max_width: float = 0.076,
    friction_cone_deg: float = 30.0,
    line_radius: float = 0.004,
    seed: int = 0,
    num_threads: int = 1,
) -> np.ndarray:
    """(P, 2) int64 index pairs of antipodal contacts: for ``samples`` seed points (drawn with
    ``seed``) and both signs of each one's normal, the farthest point along that line (within
    ``line_radius`` of it, ``min_width``..``max_width`` metres away) whose normal, like the seed's,
    lies within ``friction_cone_deg`` of the line between them."""
    P = as_points(points, "points")
    N = as_points(normals, "normals")
    if N.shape != P.shape:
        raise ValueError(f"normals must have the shape of points {P.shape}, got {N.shape}")
    o = _core._AntipodalOptions()
    o.samples = as_int(samples, "samples", minimum=0)
    o.min_width = as_positive(min_width, "min_width", allow_zero=True)
    o.max_width = as_positive(max_width, "max_width")
    o.friction_cone_deg = as_positive(friction_cone_deg, "friction_cone_deg")
    o.line_radius = as_positive(line_radius, "line_radius")
    o.seed = as_int(seed, "seed", minimum=0, maximum=2**32 - 1)
    o.num_threads = as_threads(num_threads)
    o.check()
    return _core._sample_antipodal_pairs(P, N, o)


class GraspScene:
    """An object's cloud (with normals) and its neighbours' cloud, indexed once for many pose checks.

    Args:
        points: (N, 3) the object's points (world, metres).
        normals: (N, 3) their unit normals (:func:`estimate_normals`).
        obstacles: (M, 3) every other point that the gripper must not touch (M may be 0).
        boxes: (B, 6) the open gripper's boxes ``[lo, hi]`` in the TCP frame; ``fingers`` (B,) their
            finger signs (+1/-1 move along y when closing, 0 fixed).
        opening, pad_half_width, pad_z: the closing region between the pads (metres, TCP frame).
        cell_size: the spatial grid's cell edge (metres).
    """

    def __init__(
        self,
        points: np.ndarray,
        normals: np.ndarray,
        obstacles: np.ndarray,
        *,
        boxes: np.ndarray,
        fingers: np.ndarray,
        opening: float,
        pad_half_width: float,
        pad_z: tuple[float, float],
        cell_size: float = 0.015,
    ) -> None:
        P = as_points(points, "points")
        N = as_points(normals, "normals")
        if N.shape != P.shape:
            raise ValueError(f"normals must have the shape of points {P.shape}, got {N.shape}")
        self._scene = _core._GraspScene(
            P,
            N,
            as_points(obstacles, "obstacles"),
            np.ascontiguousarray(boxes, dtype=np.float64),
            np.ascontiguousarray(fingers, dtype=np.int32),
            as_positive(opening, "opening"),
            as_positive(pad_half_width, "pad_half_width"),
            float(pad_z[0]),
            float(pad_z[1]),
            as_positive(cell_size, "cell_size"),
        )

    def evaluate(
        self,
        poses: np.ndarray,
        *,
        table_height: float,
        preferred_approach: Sequence[float] = (0.0, 0.0, -1.0),
        silhouette_normals: bool = False,
        oriented_normals: bool = False,
        preshape_margin: float = 0.0,
        surface_noise: float = 0.0,
        strict_contacts: bool = False,
        approach_distance: float = 0.08,
        friction_cone_deg: float = 30.0,
        min_width: float = 0.0,
        width_margin: float = 0.004,
        min_contact_points: int = 3,
        table_clearance: float = 0.001,
        closing_tolerance: float = 0.002,
        num_threads: int = 1,
    ) -> dict[str, np.ndarray]:
        """Checks and scores (K, 4, 4) poses ``T_world_tcp``.

        Returns:
            ``verdict`` (K,) uint8 (codes of :data:`VERDICTS`), ``pose`` (K, 4, 4) recentred between
            the contacts, ``width`` (K,) metres, ``antipodal`` (K,) min |cos| of the contact normals
            with the closing axis, ``clearance`` (K,) metres (capped at 2 cm), ``score`` (K,) in [0, 1]
            (0 when rejected), ``contact_pos`` / ``contact_neg`` (K, 3) world contacts of the +y / -y
            finger, ``contact_points`` (K,) int32 object points between the pads, ``opening`` (K,)
            metres the hand is open on the approach (less than the full opening when only a hand
            pre-shaped to the width plus ``preshape_margin`` fits), ``touch_width`` (K,) metres the
            fingers may touch (>= width: out to the outermost grasped points).

        ``oriented_normals``: the normals point out of the object (a solid's), and each contact's must
        face its finger. ``silhouette_normals``: contact normals from the outline seen along the
        approach (objects thinner than the sensor's noise). ``surface_noise`` (sigma, metres): each
        contact 1.5 sigma inside its extreme point (the extremes of noisy points lie 2-3 sigma out).
        ``strict_contacts``: the median of the contact points' own normals must pass too (implied by
        ``oriented_normals``).
        """
        T = np.ascontiguousarray(poses, dtype=np.float64)
        if T.ndim != 3 or T.shape[1:] != (4, 4):
            raise ValueError(f"poses must have shape (K, 4, 4), got {T.shape}")
        a = np.asarray(preferred_approach, dtype=np.float64).reshape(-1)
        if a.shape != (3,) or not math.isclose(float(np.linalg.norm(a)), 1.0, abs_tol=1e-6):
            raise ValueError(f"preferred_approach must be a unit 3-vector, got {preferred_approach!r}")
        o = _core._GraspOptions()
        o.table_height = float(table_height)
        o.preferred_approach = np.ascontiguousarray(a)
        o.silhouette_normals = bool(silhouette_normals)
        o.oriented_normals = bool(oriented_normals)
        o.preshape_margin = as_positive(preshape_margin, "preshape_margin", allow_zero=True)
        o.surface_noise = as_positive(surface_noise, "surface_noise", allow_zero=True)
        o.strict_contacts = bool(strict_contacts)
        o.approach_distance = as_positive(approach_distance, "approach_distance", allow_zero=True)
        o.friction_cone_deg = as_positive(friction_cone_deg, "friction_cone_deg")
        o.min_width = as_positive(min_width, "min_width", allow_zero=True)
        o.width_margin = as_positive(width_margin, "width_margin", allow_zero=True)
        o.min_contact_points = as_int(min_contact_points, "min_contact_points", minimum=1)
        o.table_clearance = as_positive(table_clearance, "table_clearance", allow_zero=True)
        o.closing_tolerance = as_positive(closing_tolerance, "closing_tolerance", allow_zero=True)
        o.num_threads = as_threads(num_threads)
        o.check()
        return self._scene.evaluate(T, o)

    def swept_boxes(
        self,
        width: float,
        *,
        opening: float,
        approach_distance: float = 0.08,
        closing_tolerance: float = 0.002,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The boxes (TCP frame) that hold no point but the grasped ones for a grasp of ``width`` with
        the hand open to ``opening`` on the approach: each open box, each swept back by the approach,
        each finger's closing sweep. ((B', 6), (B',))."""
        return self._scene.swept_boxes(
            float(width), float(approach_distance), float(closing_tolerance), float(opening)
        )
