"""``plan_grasps``: grasps of one object on its observed cloud, best first.

Per class, the kinds a person would use (:data:`CLASS_KINDS`: rims of bowls and plates, handles of
cups, teapots and pitchers, sides of cans and boxes, top-down for lying cutlery) make candidate
poses (:mod:`~sgbot.execute.grasp.kinds`); the C++ check (:mod:`sgbot.native.grasp`) recentres each
between its contacts, rejects those whose contacts slip (friction cone), that are wider than the
opening, or whose fingers, palm or wrist -- at the grasp, on the straight approach from the
pre-grasp, or while closing -- touch the table, the object outside its grasped part or any other
object's points, and scores the rest (antipodality, width, approach, clearance). Given the object's
planned motion (``place``), a grasp must also clear the other objects and the table where it lets go:
the hand carried by the motion, open as it was on the approach, checked the same way there (a fork
put down 1.5 cm beside a tall bowl cannot be held across its middle: the palm reaches 10 cm to
either side of the closing line).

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
from sgbot.execute.grasp.fits import find_handle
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
from sgbot.native.grasp import VERDICTS, GraspScene, estimate_normals

__all__ = [
    "APPROACH_DISTANCE",
    "CLASS_KINDS",
    "FLAT_HEIGHT",
    "PRESHAPE_MARGIN",
    "RELEASE_DROPS",
    "SURFACE_NOISE",
    "TALL_RELEASE_DROPS",
    "completed_by",
    "plan_grasps",
]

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
#: Heights (metres) above its target at which an object may be let go where the hand has no room
#: lower (a spoon beside a tall bowl: the palm, 4 cm above the fingertips, spans 20 cm across the
#: closing line); flat objects (under :data:`FLAT_HEIGHT`) fall these few centimetres flat, taller ones
#: may tip over, so they get less.
RELEASE_DROPS: tuple[float, ...] = (0.0, 0.015, 0.03, 0.045)
TALL_RELEASE_DROPS: tuple[float, ...] = (0.0, 0.01)
FLAT_HEIGHT = 0.03
# where the hand lets go, only what it touches counts: the contacts were judged at the grasp
_PLACE_COLLISIONS = np.array([VERDICTS.index(v) for v in ("neighbour_between", "table", "obstacle")])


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


def completed_by(points: np.ndarray, cls: str, shape: np.ndarray | None) -> np.ndarray | None:
    """``shape`` (M, 3), an object's imagined shape where it stands, when it shows a part of it that
    a class's grasps hold and its observed ``points`` (N, 3) lack: the handle of a class grasped by
    its handle (:data:`CLASS_KINDS`) that no view shows (turned away from the cameras); else
    ``None``. The shape is only as right as its match (a cup's body fits at any turn), so callers
    complete a cloud with it only where the cloud alone gives no grasp."""
    if shape is None or "handle" not in CLASS_KINDS.get(cls, {}) or find_handle(points) is not None:
        return None
    S = as_points(shape, "shape", min_points=3)
    return S if find_handle(_merged(points, S)) is not None else None


def plan_grasps(
    points: np.ndarray,
    cls: str,
    table: Any,
    *,
    shape: np.ndarray | None = None,
    obstacles: Sequence[np.ndarray] = (),
    max_candidates: int = 20,
    place: np.ndarray | None = None,
    place_obstacles: Sequence[np.ndarray] | None = None,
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
        place: optional (4, 4) ``T_delta``, the object's planned motion in the same frame (its target
            is ``T_delta @ T_object``): only grasps whose hand at ``T_delta @ pose``, open as on the
            approach and swept back along it, clears ``place_obstacles`` and the table come back --
            at the place, or a few centimetres above it (:data:`RELEASE_DROPS`; the grasp's ``drop``
            says how high the object is let go; the drop in metres comes off its score).
        place_obstacles: the other objects' clouds around the place (default: ``obstacles``).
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
    scene = _scene(P, normals, O, hand)
    there = None
    if place is not None:
        near = obstacles if place_obstacles is None else place_obstacles
        O_there = [as_points(o, f"place_obstacles[{k}]") for k, o in enumerate(near)]
        there = _PlaceCheck(place, P, normals, np.vstack(O_there) if O_there else np.zeros((0, 3)), hand)
    found: list[Grasp] = []
    for strategy, preference in CLASS_KINDS[cls].items():
        cand = _candidates(strategy, P, normals, height, hand, seed, threads)
        if len(cand.poses):
            found += _checked(scene, cand, preference, height, threads, there)
    found.sort(key=lambda g: -g.score)
    return _distinct(found, max_candidates)


def _scene(P: np.ndarray, normals: np.ndarray, O: np.ndarray, hand: PandaHand) -> GraspScene:
    boxes, fingers = hand.boxes()
    return GraspScene(
        P,
        normals,
        O,
        boxes=boxes,
        fingers=fingers,
        opening=hand.opening,
        pad_half_width=hand.pad_half_width,
        pad_z=hand.pad_z,
    )


def _evaluate(
    scene: GraspScene, poses: np.ndarray, cand: Candidates, table_height: float, threads: int
) -> dict[str, np.ndarray]:
    return scene.evaluate(
        poses,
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


def _checked(
    scene: GraspScene,
    cand: Candidates,
    preference: float,
    table_height: float,
    threads: int,
    there: _PlaceCheck | None = None,
) -> list[Grasp]:
    """The candidates that pass the C++ check (and, with ``there``, clear the place), as grasps
    scored with their prior and preference (a grasp that must let go higher up scores less)."""
    r = _evaluate(scene, cand.poses, cand, table_height, threads)
    ok = np.flatnonzero(r["verdict"] == 0)
    opening, drop = r["opening"][ok], np.zeros(len(ok))
    release = opening.copy()
    if there is not None and len(ok):
        drop, release = there.release(r["pose"][ok], cand, table_height, threads)
        clear = np.isfinite(drop)
        # the hand lets go opening no wider than either end leaves room for
        opening, release = opening[clear], np.minimum(opening, release)[clear]
        ok, drop = ok[clear], drop[clear]
    prior = np.clip(cand.prior[ok], 0.0, 1.0) * preference
    score = (1 - _PREFERENCE_WEIGHT) * r["score"][ok] + _PREFERENCE_WEIGHT * prior - drop
    return [
        _grasp(r["pose"][k], float(r["width"][k]), float(s), cand.kind, float(o), float(d), float(e))
        for k, s, o, d, e in zip(ok, score, opening, drop, release)
    ]


class _PlaceCheck:
    """The hand where it lets go: the object's cloud carried by ``T_delta`` (its normals turned), the
    other objects' points ``O`` around the place. :meth:`release` finds, per grasp, the lowest of
    :data:`RELEASE_DROPS` (the flat objects') or :data:`TALL_RELEASE_DROPS` at which the hand, open
    as on the approach, touches neither ``O`` nor the table."""

    def __init__(
        self, T_delta: Any, P: np.ndarray, normals: np.ndarray, O: np.ndarray, hand: PandaHand
    ) -> None:
        T = np.asarray(T_delta, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"place: expected a finite (4, 4) T_delta, got shape {T.shape}")
        self.T, self.O, self.hand = T, O, hand
        self.P, self.normals = P @ T[:3, :3].T + T[:3, 3], normals @ T[:3, :3].T
        height = float(np.ptp(P[:, 2]))
        self.drops = RELEASE_DROPS if height < FLAT_HEIGHT else TALL_RELEASE_DROPS
        self._scenes: dict[float, GraspScene] = {}

    def _scene_at(self, drop: float) -> GraspScene:
        if drop not in self._scenes:  # the object held ``drop`` metres above its target
            self._scenes[drop] = _scene(self.P + (0.0, 0.0, drop), self.normals, self.O, self.hand)
        return self._scenes[drop]

    def release(
        self, poses: np.ndarray, cand: Candidates, table_height: float, threads: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(drop (K,) metres, NaN where none clears; opening (K,) metres)`` for grasp poses (K, 4, 4)."""
        K = len(poses)
        drop, opening = np.full(K, np.nan), np.zeros(K)
        todo = np.arange(K)
        for d in self.drops:
            if not len(todo):
                break
            at = self.T @ poses[todo]
            at[:, 2, 3] += d
            r = _evaluate(self._scene_at(d), at, cand, table_height, threads)
            clear = ~np.isin(r["verdict"], _PLACE_COLLISIONS)
            drop[todo[clear]], opening[todo[clear]] = d, r["opening"][clear]
            todo = todo[~clear]
        return drop, opening


def _grasp(
    pose: np.ndarray,
    width: float,
    score: float,
    kind: str,
    opening: float,
    drop: float = 0.0,
    release: float | None = None,
) -> Grasp:
    pre = pose.copy()
    pre[:3, 3] -= APPROACH_DISTANCE * pose[:3, 2]
    return Grasp(pose, pre, width, score, kind, opening, drop, opening if release is None else release)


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
