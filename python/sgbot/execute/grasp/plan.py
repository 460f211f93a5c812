"""``plan_grasps``: grasps of one object on its observed cloud, best first.

Per class, the kinds a person would use (:data:`CLASS_KINDS`: rims of bowls and plates, handles of
cups, teapots and pitchers, sides of cans and boxes, top-down for lying cutlery) make candidate
poses (:mod:`~sgbot.execute.grasp.kinds`); the C++ check (:mod:`sgbot.native.grasp`) recentres each
between its contacts, rejects those whose contacts slip (friction cone), that are wider than the
opening, or whose fingers, palm or wrist -- at the grasp, on the straight approach from the
pre-grasp, or while closing -- touch the table, the object outside its grasped part or any other
object's points, and scores the rest (antipodality, width, approach, clearance).

Contact normals are judged by kind: a solid's side (``side``) on outward normals (a finger inside the
solid, or a pinch across its edge, is refused) or, top-down, on its outline seen from above plus the
seen wall's normals; a rim's thin wall on the median and mean of its contact points' normals; a
handle and lying cutlery (thinner than the sensor's noise) on their outline seen along the approach.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from sgbot.base.checks import as_int, as_points, as_threads
from sgbot.base.vocab import OBJECT_CLASSES, SUPPORT_CLASS
from sgbot.execute.grasp import Grasp
from sgbot.execute.grasp.gripper import PANDA_HAND, PandaHand
from sgbot.execute.grasp.kinds import (
    Candidates,
    handle_candidates,
    outline_candidates,
    rim_candidates,
    side_candidates,
    top_candidates,
)
from sgbot.native.geometry import voxel_downsample
from sgbot.native.grasp import GraspScene, estimate_normals

__all__ = ["APPROACH_DISTANCE", "CLASS_KINDS", "PRESHAPE_MARGIN", "SURFACE_NOISE", "plan_grasps"]

#: The strategies tried per class, with a preference in [0, 1] that weighs into the score. ``outline``
#: makes ``side`` grasps (top-down across an upright body, judged on its outline from above).
CLASS_KINDS: dict[str, dict[str, float]] = {
    "fork": {"top": 1.0},
    "knife": {"top": 1.0},
    "tablespoon": {"top": 1.0},
    "teaspoon": {"top": 1.0},
    "plate": {"rim": 1.0},
    "bowl": {"rim": 1.0, "side": 0.6},
    "cup": {"handle": 1.0, "rim": 0.8, "side": 0.6},
    "teapot": {"handle": 1.0, "side": 0.5},
    "pitcher": {"handle": 1.0, "rim": 0.6, "side": 0.5},
    "can": {"side": 1.0, "outline": 0.9},
    "box": {"side": 1.0, "outline": 0.9},
    "obstacle": {"side": 1.0, "outline": 0.8},
}
#: The pre-grasp's distance behind the grasp along the approach (metres); that approach is checked.
APPROACH_DISTANCE = 0.08
#: Where the fully open hand has no room, a hand open to the contact width plus this (metres) is tried.
PRESHAPE_MARGIN = 0.02
#: The noise correction of the contacts (sigma, metres; see ``sgbot.native.grasp``): 0, measured. On
#: the test split's ground-truth-mask clouds (fused views, 3 mm voxels) the points' extremes across a
#: can came out 0-5 mm *inside* its true diameter (the voxel centroids average the noise away); with
#: the contacts moved 3 mm further in, widths were 1 cm short and 5 of 38 cans wider than the opening
#: got grasps.
SURFACE_NOISE = 0.0
_PREFERENCE_WEIGHT = 0.2  # score = 0.8 * the check's score + 0.2 * prior x kind preference
_VOXEL = 0.003  # the observed clouds' voxel (sgbot.observe); a shape cloud is brought to it


def _merged(points: np.ndarray, shape: np.ndarray | None) -> np.ndarray:
    if shape is None:
        return points
    S = as_points(shape, "shape")
    return voxel_downsample(np.vstack([points, S]), _VOXEL) if len(S) else points


def _candidates(
    kind: str,
    P: np.ndarray,
    normals: np.ndarray,
    table_height: float,
    hand: PandaHand,
    seed: int,
    num_threads: int,
) -> Candidates:
    if kind == "top":
        return top_candidates(P, table_height, hand)
    if kind == "rim":
        return rim_candidates(P, table_height, hand)
    if kind == "handle":
        return handle_candidates(P, table_height, hand)
    if kind == "outline":
        return outline_candidates(P, table_height, hand)
    return side_candidates(P, normals, table_height, hand, seed=seed, num_threads=num_threads)


def plan_grasps(
    points: np.ndarray,
    cls: str,
    table: Any,
    *,
    shape: np.ndarray | None = None,
    obstacles: Sequence[np.ndarray] = (),
    max_candidates: int = 20,
    seed: int = 0,
    num_threads: int = 1,
) -> list[Grasp]:
    """Grasps of one object for the Panda hand, best first; an empty list when nothing fits.

    Args:
        points: (N, 3) the object's observed cloud (world or table frame, metres, z up).
        cls: its class, one of :data:`sgbot.base.vocab.OBJECT_CLASSES` (not the table).
        table: a :class:`~sgbot.scene.table.TableSpec` (its ``height`` is the table top's z).
        shape: optional (M, 3) denser cloud of the same object in the same frame (its imagined
            shape), merged with ``points``.
        obstacles: the other objects' clouds ((M_i, 3) each): nothing of the gripper may touch them.
        max_candidates: at most this many grasps (distinct poses) come back.
        seed: the antipodal sampler's seed (same seed, same grasps).
        num_threads: threads of the C++ checks (1 = the caller's thread only).

    Raises:
        ValueError: bad shapes or values, an unknown class, or the table's class.
    """
    if cls == SUPPORT_CLASS or cls not in OBJECT_CLASSES:
        raise ValueError(f"cls: expected a graspable class of {sorted(CLASS_KINDS)}, got {cls!r}")
    P = _merged(as_points(points, "points", min_points=3), shape)
    others = [as_points(o, f"obstacles[{k}]") for k, o in enumerate(obstacles)]
    O = np.vstack(others) if others else np.zeros((0, 3))
    max_candidates = as_int(max_candidates, "max_candidates", minimum=1)
    seed = as_int(seed, "seed", minimum=0, maximum=2**32 - 1)
    threads = as_threads(num_threads)
    height = float(table.height)
    hand = PANDA_HAND
    normals = estimate_normals(P, k=16, num_threads=threads)
    # outward for a solid body (away from its centroid); the rim, handle and top checks ignore the sign
    normals *= np.where(np.einsum("ij,ij->i", P - P.mean(axis=0), normals) < 0, -1.0, 1.0)[:, None]
    boxes, fingers = hand.boxes()
    scene = GraspScene(
        P,
        normals,
        O,
        boxes=boxes,
        fingers=fingers,
        opening=hand.opening,
        pad_half_width=hand.pad_half_width,
        pad_z=hand.pad_z,
    )
    found: list[Grasp] = []
    for strategy, preference in CLASS_KINDS[cls].items():
        cand = _candidates(strategy, P, normals, height, hand, seed, threads)
        if len(cand.poses):
            found += _checked(scene, cand, preference, height, threads)
    found.sort(key=lambda g: -g.score)
    return _distinct(found, max_candidates)


def _checked(
    scene: GraspScene, cand: Candidates, preference: float, table_height: float, threads: int
) -> list[Grasp]:
    """The candidates that pass the C++ check, as grasps scored with their prior and preference."""
    r = scene.evaluate(
        cand.poses,
        table_height=table_height,
        preferred_approach=cand.preferred_approach,
        silhouette_normals=cand.silhouette,
        # a solid's normals point out (side grasps): a finger inside the solid is refused; a rim's
        # or a handle's thin wall has no inside in the cloud
        oriented_normals=cand.kind == "side",
        strict_contacts=cand.kind == "rim",
        preshape_margin=PRESHAPE_MARGIN,
        surface_noise=SURFACE_NOISE,
        width_margin=cand.width_margin,
        approach_distance=APPROACH_DISTANCE,
        num_threads=threads,
    )
    ok = np.flatnonzero(r["verdict"] == 0)
    prior = np.clip(cand.prior[ok], 0.0, 1.0) * preference
    score = (1 - _PREFERENCE_WEIGHT) * r["score"][ok] + _PREFERENCE_WEIGHT * prior
    return [
        _grasp(r["pose"][k], float(r["width"][k]), float(s), cand.kind, float(r["opening"][k]))
        for k, s in zip(ok, score)
    ]


def _grasp(pose: np.ndarray, width: float, score: float, kind: str, opening: float) -> Grasp:
    pre = pose.copy()
    pre[:3, 3] -= APPROACH_DISTANCE * pose[:3, 2]
    return Grasp(pose=pose, pre_grasp=pre, width=width, score=score, kind=kind, opening=opening)


def _distinct(
    grasps: list[Grasp], limit: int, *, distance: float = 0.005, angle_deg: float = 10.0
) -> list[Grasp]:
    """The best grasps, skipping any within ``distance`` and ``angle_deg`` of one already kept."""
    kept: list[Grasp] = []
    cos_limit = np.cos(np.radians(angle_deg))
    for g in grasps:
        near = any(
            np.linalg.norm(g.pose[:3, 3] - k.pose[:3, 3]) < distance
            and (np.trace(k.pose[:3, :3].T @ g.pose[:3, :3]) - 1) / 2 > cos_limit
            for k in kept
        )
        if not near:
            kept.append(g)
            if len(kept) == limit:
                break
    return kept
