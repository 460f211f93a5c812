"""The checks of a goal move (step 4 of :mod:`sgbot.execute`): is the goal region free
(occupancy: the nearest distance on the table plane to every other object, at least
``ExecutionConfig.sigma``), does the goal pose collide (convex hulls, FCL), where is a free
*temporary spot* on the table; and the shapes those checks see for the other objects
(:func:`completed_clouds`: observed cloud plus the goal cloud brought back to where the object stands).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sgbot.base.transforms import tilt_of
from sgbot.execute.config import ExecutionConfig
from sgbot.execute.matching import thin_points
from sgbot.execute.records import ObjectStatus, Verdict
from sgbot.execute.sentences import Names
from sgbot.native.collision import ConvexHull
from sgbot.native.match import MatchResult
from sgbot.native.occupancy import nearest_distances
from sgbot.observe.observation import Observation
from sgbot.scene.goal import GoalScene
from sgbot.scene.table import TableSpec

__all__ = ["HullCache", "hull_of", "goal_verdict", "temporary_spot", "completed_clouds", "check_inputs"]


def hull_of(points: np.ndarray) -> ConvexHull:
    """The convex hull of a cloud; of its bounding box (at least 2 mm thick) when the cloud is flat."""
    try:
        return ConvexHull(points)
    except ValueError:
        lo, hi = points.min(axis=0), points.max(axis=0)
        hi = np.maximum(hi, lo + 2e-3)
        corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        return ConvexHull(corners)


class HullCache:
    """Convex hulls of goal clouds (cached for the run) and of observed clouds (per observation:
    clear ``current`` when the clouds change)."""

    def __init__(self, table: TableSpec) -> None:
        self.table = table
        self.goal: dict[int, ConvexHull] = {}
        self.current: dict[int, ConvexHull] = {}

    def of_goal(self, node: int, points: np.ndarray) -> ConvexHull:
        if node not in self.goal:
            self.goal[node] = hull_of(thin_points(points, 600))
        return self.goal[node]

    def of_current(self, node: int, points: np.ndarray) -> ConvexHull:
        """The hull of an observed cloud extended down to the table top (its hidden underside)."""
        if node not in self.current:
            P = thin_points(points, 300)
            floor = P.copy()
            floor[:, 2] = np.minimum(floor[:, 2], self.table.height + 1e-3)
            self.current[node] = hull_of(np.vstack([P, floor]))
        return self.current[node]


def goal_verdict(
    node: int,
    Q: np.ndarray,
    others: Mapping[int, np.ndarray],
    movable: set[int],
    config: ExecutionConfig,
    hulls: HullCache,
    names: Names,
    *,
    ignore_static_occupancy: bool = True,
    own_kind: str = "goal",
) -> Verdict:
    """Occupancy (projected nearest distance < sigma) and collision (hull vs hull) of cloud Q."""
    ids = [n for n in sorted(others) if n != node]
    if not ids:
        return Verdict(node, True)
    bound = max(0.05, config.sigma)
    d = nearest_distances([Q], [others[n] for n in ids], projected=True, max_distance=bound)[0]
    close = [ids[k] for k in np.argsort(d, kind="stable") if d[k] < config.sigma]
    blocked = tuple(n for n in close if n in movable)
    touching = tuple(n for n in close if n not in movable)
    collides: tuple[int, ...] = ()
    if config.collision:
        near = [ids[k] for k in range(len(ids)) if d[k] < bound]
        if near:
            h = hulls.of_goal(node, Q) if own_kind == "goal" else hull_of(Q)
            eye = np.eye(4)
            collides = tuple(n for n in near if h.collide(eye, hulls.of_current(n, others[n]), eye))
    hard = set(blocked) | set(collides)
    if not ignore_static_occupancy:
        hard |= set(touching)
    min_d = float(d.min()) if len(d) else math.inf
    if not hard:
        return Verdict(node, True, (), touching, collides, min_d, "")
    occupied = [n for n in (blocked + (touching if not ignore_static_occupancy else ()))]
    hit = [n for n in collides if n not in occupied]
    parts = []
    what = f"{names.possessive(node)} goal" if own_kind == "goal" else f"the spot for {names(node)}"
    if occupied:
        parts.append(f"{what} is occupied by {names.join(occupied)}")
    if hit:
        parts.append(("it" if parts else what) + f" would collide with {names.join(hit)}")
    return Verdict(node, False, blocked, touching, collides, min_d, " and ".join(parts))


def _footprint_polygon(points: np.ndarray, buffer: float) -> Any:
    """The convex hull of a cloud's footprint on the table plane, grown by ``buffer`` metres."""
    from shapely.geometry import MultiPoint  # deferred: loads shapely

    return MultiPoint([tuple(p) for p in np.unique(np.round(points[:, :2], 4), axis=0)]).convex_hull.buffer(
        buffer
    )


def temporary_spot(
    node: int,
    P: np.ndarray,
    others: Mapping[int, np.ndarray],
    avoid_goals: Sequence[np.ndarray],
    table: TableSpec,
    config: ExecutionConfig,
) -> tuple[float, float] | None:
    """A translation (dx, dy) that puts cloud P on a free part of the table: its footprint (plus
    the clearance) inside the top and clear of every other object and of the goals to avoid.
    Grid candidates are tried nearest first."""
    from shapely import affinity  # deferred: loads shapely
    from shapely.ops import unary_union  # deferred: loads shapely

    clearance = config.temporary_clearance + config.sigma
    fp = _footprint_polygon(P, clearance)
    blockers = [_footprint_polygon(Q, 0.0) for n, Q in others.items() if n != node and len(Q)]
    blockers += [_footprint_polygon(Q, 0.0) for Q in avoid_goals if len(Q)]
    blocked = unary_union(blockers) if blockers else None
    minx, miny, maxx, maxy = fp.bounds
    lo_x = table.xmin + table.margin - minx
    hi_x = table.xmax - table.margin - maxx
    lo_y = table.ymin + table.margin - miny
    hi_y = table.ymax - table.margin - maxy
    if lo_x > hi_x or lo_y > hi_y:
        return None
    step = config.temporary_step
    xs = np.arange(lo_x, hi_x + 1e-9, step)
    ys = np.arange(lo_y, hi_y + 1e-9, step)
    cand = np.array([(dx, dy) for dx in xs for dy in ys])
    order = np.argsort(np.hypot(cand[:, 0], cand[:, 1]), kind="stable")
    for k in order:
        dx, dy = cand[k]
        moved = affinity.translate(fp, float(dx), float(dy))
        if blocked is None or not moved.intersects(blocked):
            return float(dx), float(dy)
    return None


def completed_clouds(
    clouds: Mapping[int, np.ndarray],
    matches: Mapping[int, MatchResult],
    status: Mapping[int, ObjectStatus],
    goal: GoalScene,
    config: ExecutionConfig,
    cache: dict[int, np.ndarray],
) -> dict[int, np.ndarray]:
    """Each object's observed cloud plus its goal cloud brought back to where it stands now
    (``T^-1`` of its match; the goal cloud itself once it is placed): a partial view misses the
    object's far side, which would let a goal overlap it unnoticed. Objects without a trusted
    match (no goal, or lying on their side) keep the observed cloud only."""
    out: dict[int, np.ndarray] = {}
    for n, P in clouds.items():
        s = status.get(n)
        extra = None
        if s is not None and s.role == "goal" and n in goal.objects:
            if n not in cache:
                Q = goal.objects[n].points
                cache[n] = thin_points(Q, 800)
            Q = cache[n]
            if s.state == "placed":
                extra = Q
            elif n in matches and tilt_of(matches[n].T) <= config.upright_max_tilt:
                extra = _brought_back(Q, matches[n].T)
        out[n] = P if extra is None else np.vstack([P, extra])
    return out


def _brought_back(Q: np.ndarray, T_goal_current: Any) -> np.ndarray:
    Ti = np.linalg.inv(np.asarray(T_goal_current, dtype=np.float64))
    return Q @ Ti[:3, :3].T + Ti[:3, 3]


def imagined_here(goal: GoalScene, matches: Mapping[int, MatchResult], node: int) -> np.ndarray | None:
    """Object ``node``'s goal cloud (its imagined shape, world frame) brought back to where it stands
    now (``T^-1`` of its match), or ``None`` without a match or a goal: what an executor that grasps
    may complete the observed cloud with."""
    if node not in matches or node not in goal.objects:
        return None
    return _brought_back(goal.objects[node].points, matches[node].T)


def check_inputs(observation: Observation, goal: GoalScene, config: ExecutionConfig) -> None:
    """Raise ``ValueError`` unless the loop can start: a goal scene, objects on the table, a goal
    for each of them (``config.unknown="error"``), every goal on the table top."""
    if not isinstance(goal, GoalScene):
        raise ValueError(f"goal: expected a GoalScene, got {type(goal).__name__}")
    if not observation.objects:
        raise ValueError(
            "observation: no objects were observed on the table; there is nothing to rearrange "
            "(check the cameras and the segmenter)"
        )
    removed = set(goal.removed)
    if config.unknown == "error":
        unknown = [n for n in observation.objects if n not in goal.objects and n not in removed]
        if unknown:
            desc = ", ".join(f"{observation.objects[n].cls} (node {n})" for n in unknown)
            raise ValueError(
                f"goal: observed object(s) {desc} have no goal in the goal scene and are not listed as "
                f"removed; add them to the goal graph, list them in GoalScene.removed, or pass "
                f"ExecutionConfig(unknown='park')"
            )
    t = observation.table
    for n, g in goal.objects.items():
        b = g.box
        if (
            not (t.xmin <= b[3] <= t.xmax and t.ymin <= b[4] <= t.ymax)
            or abs((b[5] - b[2] / 2) - t.height) > 0.1
        ):
            raise ValueError(
                f"goal: the goal of {g.cls} (node {n}) at x={b[3]:.3f}, y={b[4]:.3f}, bottom "
                f"z={b[5] - b[2] / 2:.3f} m is not on the table top (x in [{t.xmin:.2f}, {t.xmax:.2f}], "
                f"y in [{t.ymin:.2f}, {t.ymax:.2f}], z {t.height:.2f}); it is unreachable"
            )
