"""The execution stage: match every object to its goal, then move them one at a time, closed-loop.

Given a :class:`~sgbot.scene.goal.GoalScene` (imagined, or the true goal for an oracle run) and a
world to act on, :func:`rearrange` repeats, until every object is placed or no move is possible
(bounded by ``ExecutionConfig.max_moves``):

1. **Observe** the table afresh (:meth:`SimWorld.observe`).
2. **Match** (:func:`match_objects`): for every object still to be placed,
   ``T_goal_current = sgbot.match(observed partial cloud, goal cloud of the same node)`` with the
   seed preset ``ExecutionConfig.seeds`` (default ``"yaw20"``, the authors' 20 yaw seeds: objects on
   a table turn about z; ``cutlery_seeds="yaw20_flip"`` adds the authors' half-turn about x for
   cutlery, ``"euler125"`` is the paper's grid), point-to-point ICP with a 2 cm correspondence
   distance. The observed cloud is thinned to ``match_points`` points first (speed; the result
   barely changes). ``fix_targets`` turns on the authors' target fix-up: the goal
   cloud is scaled about its centroid by observed height / goal height and its bottom moved to the
   observed bottom.
3. **In place?** An object whose observed cloud already sits on its goal (the goal cloud's
   centroid moves less than ``place_tolerance[0]`` under ``T^-1`` and ``T`` turns less than
   ``place_tolerance[1]``; or, for smooth and symmetric objects whose partial view slides on the
   goal surface, it moves less than twice that and the unmoved cloud fits the goal cloud about as
   well as the aligned one) is *placed*. The **anchor** (the graph's plate, else the largest object that stays:
   :func:`sgbot.graph.choose_anchor`) uses the looser ``anchor_tolerance``, so it stays unless its
   goal really differs; if it must move, it moves last.
4. **Decide** (:func:`decide`): candidates in the authors' order, *cutlery first*, then the other
   objects, then the objects that leave the table (obstacles, ``GoalScene.removed``), then the
   anchor. A goal move is allowed when
   * its goal region is free: the nearest distance on the table plane between the goal cloud and
     the observed cloud of every other current object is at least ``sigma`` (the authors: 1e-4 m on
     dense clouds; default 5 mm here, as our clouds are voxelised at 3 mm). Plates and the table are
     skipped, as the authors do (things are placed on and beside plates), once they are placed (a
     plate that has still to move is in the way like any other object). A close object that is
     itself already placed does not block (it will not move away); it still has to pass the next
     test;
   * and the goal pose does not collide (FCL convex hulls: the goal cloud's hull against the hull
     of each other object's observed cloud extended down to the table top) with what is there.
   Obstacles are parked off the table, on a parking shelf beside it (:class:`ParkingArea`).
   The first candidate that passes moves; blocked candidates are skipped (and retried after the
   next move). When nothing can move but some goal is blocked by an object that could itself move
   (a deadlock, e.g. two objects each standing on the other's goal), one blocker is moved to a free
   *temporary spot* on the table (clear of every object and of the pending goals), or parked if the
   table has none. Otherwise the loop stops and reports which objects block which.
   Each other object is seen as its observed cloud plus its goal cloud brought back to where it
   stands (the inverse of its match), because a partial view misses its far side
   (``complete_shapes``).
5. **Execute** the move with an :class:`~sgbot.execute.executors.Executor` (``oracle`` by default) and go
   back to 1: every decision is re-made from the new observation. An executor may refuse a move
   whose target would sink into another object (``MoveOutcome.blocked_by``): the object then
   waits for those objects to move. A move that does not end at the goal is retried up to
   ``max_attempts`` times; a placed object found pushed away later is moved again; an object that
   is not visible after its move is not trusted to be anywhere.

Every step is a :class:`StepRecord`: the object, the commanded motion and target pose, the
occupancy and collision verdicts of the chosen and of the skipped objects, a sentence for the
action log, the executor's outcome, timings and optionally an image of the table after the step.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.observe.observation import Observation, observe
from sgbot.scene.goal import GoalScene
from sgbot.scene.table import TableSpec

__all__ = [
    "ExecutionConfig",
    "ParkingArea",
    "Verdict",
    "Decision",
    "StepRecord",
    "ExecutionResult",
    "ObjectStatus",
    "SimWorld",
    "match_objects",
    "decide",
    "rearrange",
    "top_camera",
    "rotation_angle",
]

#: Relation phrases for the action log ("moving the knife to the right of the plate").
_PHRASES = {
    "left": "to the left of",
    "right": "to the right of",
    "front": "in front of",
    "behind": "behind",
    "close by": "close to",
    "standing on": "onto",
    "lying on": "onto",
    "lying in": "into",
    "symmetrical to": "symmetrical to",
}


def rotation_angle(R: np.ndarray) -> float:
    """Angle (radians, in [0, pi]) of a 3x3 rotation."""
    c = (float(np.trace(np.asarray(R)[:3, :3])) - 1.0) / 2.0
    return float(math.acos(max(-1.0, min(1.0, c))))


def _translation(dx: float, dy: float, dz: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [dx, dy, dz]
    return T


# ----------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class ParkingArea:
    """Where objects that leave the table go: slots on a flat shelf beside the table.

    Slot ``k`` is at ``(x0 + (k // rows) * spacing, y0 - (k % rows) * spacing)`` on the shelf top
    ``z`` (metres, world frame). :meth:`beside` puts a shelf against the table's +x edge.

    Attributes:
        x0, y0: first slot centre, metres. spacing: distance between slot centres, metres.
        rows: slots per column (along y). columns: number of columns (slots = rows * columns).
        z: height of the shelf top, metres. extent: ``(xmin, xmax, ymin, ymax)`` of the shelf.
    """

    x0: float
    y0: float
    z: float
    spacing: float = 0.27
    rows: int = 3
    columns: int = 2
    extent: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    @classmethod
    def beside(
        cls, table: TableSpec, *, gap: float = 0.02, depth: float = 0.6, spacing: float = 0.27, rows: int = 3
    ) -> ParkingArea:
        """A shelf ``depth`` metres deep along x, ``gap`` metres right of the table, as wide as the
        table, its top level with the table top; ``rows`` slots along y."""
        xmin = table.xmax + gap
        xmax = xmin + depth
        columns = max(1, int((depth - 0.02) // spacing))
        y0 = (
            table.cy + (rows - 1) * spacing / 2
        )  # the first slot at the back, nearest a robot behind the table
        return cls(
            xmin + 0.01 + spacing / 2,
            y0,
            table.height,
            spacing,
            rows,
            columns,
            (xmin, xmax, table.ymin, table.ymax),
        )

    @property
    def slots(self) -> int:
        return self.rows * self.columns

    def slot(self, k: int) -> tuple[float, float]:
        """Centre ``(x, y)`` of slot ``k`` (metres)."""
        if not 0 <= k < self.slots:
            raise ValueError(f"k: expected a slot index in [0, {self.slots}), got {k!r}")
        return (self.x0 + (k // self.rows) * self.spacing, self.y0 - (k % self.rows) * self.spacing)


@dataclass(frozen=True)
class ExecutionConfig:
    """Settings of the execution loop (see the module docstring).

    Attributes:
        sigma: occupancy threshold on the table plane, metres (the authors: 1e-4 on dense clouds).
        collision: also check the goal pose for convex-hull collisions (FCL).
        skip_classes: classes ignored by the occupancy and collision checks (the authors skip
            plates and the table).
        seeds, cutlery_seeds: seed presets of :func:`sgbot.match` (``cutlery_seeds`` ``None``: as
            ``seeds``; the authors' code uses ``"yaw20_flip"`` for cutlery).
        max_correspondence_distance: ICP pairing distance, metres.
        match_points: observed clouds are thinned to at most this many points (an even stride)
            before matching (0: no cap).
        fix_targets: the authors' target fix-up (scale the goal cloud to the observed height,
            align the bottoms) before matching.
        complete_shapes: the occupancy and collision checks see each other object as its observed
            cloud plus its goal cloud moved back to where it stands (the inverse of its match): a
            partial view misses the far side of an object (our addition; the authors use the
            observed cloud only).
        upright: objects stand on the table (or the parking shelf, level with it) before and
            after a move, so each match is projected to a turn about world z and a translation
            whose z lifts the object from the table top to the goal cloud's bottom. This removes
            the few degrees of tilt and the centimetres of sinking that ICP of a partial view
            leaves (the hidden bottom is not observed); ``False`` keeps the full 6-DoF result, as
            the authors do. Stacked starts are not modelled. A match that turns the object by
            more than ``upright_max_tilt`` (it lies on its side, e.g. after falling over) is kept
            whole, so that the move stands it up again.
        fallback_seeds: a match whose inlier fraction is below ``fallback_below[0]`` or whose
            inlier RMSE is above ``fallback_below[1]`` metres (a yaw-only seed cannot align an
            object lying on its side) is redone with these seeds and the better kept (``None``: never).
        place_tolerance: ``(metres, radians)`` within which an object counts as at its goal.
        anchor_tolerance: the same for the anchor (looser: it stays unless its goal differs more).
        fit_margin: symmetric objects: the unmoved cloud counts as fitting when its mean
            distance to the goal cloud is within this (metres) of the aligned cloud's.
        displaced_tolerance: a placed object whose observed cloud is on average this much
            farther (metres) from its goal cloud than when it was placed was pushed away (by a
            falling neighbour or the robot's arm) and is moved again (0: never re-checked).
        max_moves: bound on the executed moves (goal moves, parkings and temporary moves).
        max_attempts: goal moves per object that may fail before the object is given up.
        max_temporary: temporary moves per object.
        temporary_clearance: free margin around a temporary spot, metres.
        temporary_step: grid step of the temporary-spot search, metres.
        unknown: what to do with an observed object that has no goal and is not listed as
            removed: ``"error"`` (raise ``ValueError``), ``"park"`` or ``"ignore"``.
        record_images: render a top-down image after every step (``StepRecord.image``).
        num_threads: threads of the matching.
    """

    sigma: float = 0.005
    collision: bool = True
    skip_classes: tuple[str, ...] = ("plate", "support_table")
    seeds: str = "yaw20"
    cutlery_seeds: str | None = None
    max_correspondence_distance: float = 0.02
    match_points: int = 400
    fix_targets: bool = False
    complete_shapes: bool = True
    upright: bool = True
    upright_max_tilt: float = math.radians(25.0)
    fallback_seeds: str | None = "euler125_open"
    fallback_below: tuple[float, float] = (0.9, 0.006)
    place_tolerance: tuple[float, float] = (0.015, math.radians(12.0))
    anchor_tolerance: tuple[float, float] = (0.03, math.radians(20.0))
    fit_margin: float = 0.0015
    displaced_tolerance: float = 0.012
    max_moves: int = 40
    max_attempts: int = 3
    max_temporary: int = 2
    temporary_clearance: float = 0.015
    temporary_step: float = 0.02
    unknown: str = "error"
    record_images: bool = False
    num_threads: int = 1

    def __post_init__(self) -> None:
        if not (self.sigma > 0 and math.isfinite(self.sigma)):
            raise ValueError(f"sigma: expected metres > 0, got {self.sigma!r}")
        for name in ("max_moves", "max_attempts", "match_points", "max_temporary"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"{name}: expected an int >= 0, got {v!r}")
        if self.max_attempts < 1:
            raise ValueError(f"max_attempts: expected an int >= 1, got {self.max_attempts!r}")
        for name in ("place_tolerance", "anchor_tolerance"):
            v = getattr(self, name)
            if len(v) != 2 or not all(x > 0 for x in v):
                raise ValueError(f"{name}: expected (metres > 0, radians > 0), got {v!r}")
        if self.unknown not in ("error", "park", "ignore"):
            raise ValueError(f"unknown: expected 'error', 'park' or 'ignore', got {self.unknown!r}")
        if not (self.temporary_step > 0 and self.temporary_clearance >= 0):
            raise ValueError(
                f"temporary_step, temporary_clearance: expected > 0 and >= 0 metres, got "
                f"{self.temporary_step!r}, {self.temporary_clearance!r}"
            )
        from sgbot.native.match import seed_rotations

        seed_rotations(self.seeds)
        if self.fallback_seeds is not None:
            seed_rotations(self.fallback_seeds)
        if self.cutlery_seeds is not None:
            seed_rotations(self.cutlery_seeds)


# ----------------------------------------------------------------------------- records


@dataclass
class Verdict:
    """Occupancy and collision verdict of one object's goal (or of a spot) at one step.

    Attributes:
        node: the object.
        free: whether it may move there now.
        blocked_by: objects that will move later and are closer than sigma to the goal region.
        touching: placed (static) objects closer than sigma: they do not block, but are noted.
        collides_with: objects whose hull the goal pose would intersect.
        min_distance: nearest distance on the table plane to any other object, metres (+inf when
            none is within 5 cm).
        reason: a sentence ("the cup's goal is occupied by the bowl"), empty when free.
    """

    node: int
    free: bool
    blocked_by: tuple[int, ...] = ()
    touching: tuple[int, ...] = ()
    collides_with: tuple[int, ...] = ()
    min_distance: float = math.inf
    reason: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "node": self.node,
            "free": self.free,
            "blocked_by": list(self.blocked_by),
            "touching": list(self.touching),
            "collides_with": list(self.collides_with),
            "min_distance": None if not math.isfinite(self.min_distance) else round(self.min_distance, 6),
            "reason": self.reason,
        }


@dataclass
class Decision:
    """What :func:`decide` chose.

    Attributes:
        kind: ``"move"`` (to the goal), ``"park"`` (off the table), ``"temporary"`` (out of the
            way), ``"done"`` (nothing left) or ``"stuck"`` (nothing can move).
        node: the object to move (``None`` for done / stuck).
        T_delta: (4, 4) world-frame motion to apply to the object (``T_goal_current`` for a goal
            move), or ``None``.
        verdict: the chosen object's verdict. skipped: verdicts of the candidates passed over.
        sentence: the action-log sentence.
        slot: the parking slot used (park), else ``None``.
    """

    kind: str
    node: int | None = None
    T_delta: np.ndarray | None = None
    verdict: Verdict | None = None
    skipped: list[Verdict] = field(default_factory=list)
    sentence: str = ""
    slot: int | None = None


@dataclass
class StepRecord:
    """One executed move.

    Attributes:
        index: step number (0-based). node, cls: the object. action: ``move``/``park``/``temporary``.
        T_delta: (4, 4) commanded world motion. target: (4, 4) commanded ``T_world_object``
            (from the executor). final: (4, 4) pose after the move.
        match: the object's match (``score``, ``inlier_fraction``, ``rmse``, ``seed_index``) or ``{}``.
        verdict: the chosen object's :class:`Verdict`; skipped: the candidates passed over.
        sentence: the action-log line; notes: further lines (blocked objects, failures).
        success: the executor's verdict; error: ``(metres, radians)`` of final vs target.
        placed: whether the next observation found the object at its goal (goal moves).
        seconds: ``observe``, ``match``, ``decide``, ``execute``, ``image`` timings of the step.
        image: optional (H, W, 3) uint8 top-down image of the table after the step.
        refused_by: the objects the executor found in the way when it refused the move (the
            object did not move; it waits for them).
    """

    index: int
    node: int
    cls: str
    action: str
    T_delta: np.ndarray
    target: np.ndarray | None
    final: np.ndarray | None
    match: dict[str, Any]
    verdict: Verdict | None
    skipped: list[Verdict]
    sentence: str
    notes: list[str]
    success: bool
    error: tuple[float, float]
    placed: bool | None
    seconds: dict[str, float]
    image: np.ndarray | None = None
    refused_by: tuple[int, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable summary (no image)."""
        return {
            "index": self.index,
            "node": self.node,
            "cls": self.cls,
            "action": self.action,
            "T_delta": np.round(self.T_delta, 6).tolist(),
            "target": None if self.target is None else np.round(self.target, 6).tolist(),
            "final": None if self.final is None else np.round(self.final, 6).tolist(),
            "match": self.match,
            "verdict": None if self.verdict is None else self.verdict.to_dict(),
            "skipped": [v.to_dict() for v in self.skipped],
            "sentence": self.sentence,
            "notes": self.notes,
            "success": self.success,
            "error_m": round(self.error[0], 6),
            "error_rad": round(self.error[1], 6),
            "placed": self.placed,
            "refused_by": list(self.refused_by),
            "seconds": {k: round(v, 6) for k, v in self.seconds.items()},
        }


@dataclass
class ObjectStatus:
    """Where one object stands in the loop: ``state`` is ``pending``, ``placed``, ``parked``,
    ``failed`` or ``ignored``; counters of goal attempts and temporary moves."""

    node: int
    cls: str
    role: str  # "goal", "removed", "unknown"
    state: str = "pending"
    attempts: int = 0
    temporary: int = 0
    anchor: bool = False
    note: str = ""
    fit: float = 0.0  # mean distance of the observed cloud to the goal cloud when it was placed, metres


@dataclass
class ExecutionResult:
    """Outcome of :func:`rearrange`.

    Attributes:
        steps: the executed moves, in order.
        status: ``{node: ObjectStatus}`` at the end.
        complete: every object with a goal is placed and every removed object parked.
        reason: why the loop ended (a sentence).
        blocked: at the end, ``{node: blocker nodes}`` of the objects that could not move.
        log: the action log, one sentence per line, in order.
        matches: the first match of every object (``{node: dict}``: T, score, inliers ...).
        moves: number of executed moves.
        seconds: totals per stage (observe, match, decide, execute, image) and ``total``.
        final_observation: the last observation.
    """

    steps: list[StepRecord]
    status: dict[int, ObjectStatus]
    complete: bool
    reason: str
    blocked: dict[int, tuple[int, ...]]
    log: list[str]
    matches: dict[int, dict[str, Any]]
    moves: int
    seconds: dict[str, float]
    final_observation: Observation | None = None

    @property
    def placed(self) -> list[int]:
        return sorted(n for n, s in self.status.items() if s.state == "placed")

    @property
    def parked(self) -> list[int]:
        return sorted(n for n, s in self.status.items() if s.state == "parked")

    @property
    def failed(self) -> dict[int, str]:
        return {n: s.note for n, s in self.status.items() if s.state == "failed"}

    def action_log(self) -> str:
        """The action log as text (numbered lines)."""
        return "\n".join(f"{k + 1:3d}. {line}" for k, line in enumerate(self.log)) + "\n"

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable summary."""
        return {
            "complete": self.complete,
            "reason": self.reason,
            "moves": self.moves,
            "placed": self.placed,
            "parked": self.parked,
            "failed": {str(k): v for k, v in self.failed.items()},
            "blocked": {str(k): list(v) for k, v in self.blocked.items()},
            "status": {
                str(n): {
                    "cls": s.cls,
                    "role": s.role,
                    "state": s.state,
                    "attempts": s.attempts,
                    "temporary": s.temporary,
                    "anchor": s.anchor,
                    "note": s.note,
                }
                for n, s in self.status.items()
            },
            "matches": {str(k): v for k, v in self.matches.items()},
            "seconds": {k: round(v, 6) for k, v in self.seconds.items()},
            "steps": [s.to_dict() for s in self.steps],
            "log": self.log,
        }


# ----------------------------------------------------------------------------- the world


def top_camera(
    table: TableSpec,
    *,
    width: int = 320,
    height: int = 240,
    distance: float = 1.6,
    fov_y: float = 42.0,
    x_offset: float = 0.0,
) -> Any:
    """A camera looking straight down at the table centre (image up = world +y, right = +x)."""
    from sgbot.sim.camera import Camera

    c = (table.cx + x_offset, table.cy, table.height)
    return Camera(int(width), int(height), float(fov_y), (c[0], c[1], c[2] + distance), c, up=(0.0, 1.0, 0.0))


class SimWorld:
    """A live PyBullet table to observe and act on: a :class:`~sgbot.sim.scene.Scene`, the
    cameras that observe it, a segmenter and the parking shelf.

    Args:
        scene: the scene (objects keep their node ids; the world owns it and closes it).
        cameras: the cameras of an observation (e.g. ``GeneratedScene.cameras``).
        segmenter: default :class:`~sgbot.observe.GroundTruthSegmenter` of the scene's objects.
        noise: add sensor noise to the renders (depth ``depth_sigma`` m, RGB ``rgb_sigma``).
        seed: seed of the noise.
        parking: the parking area (default :meth:`ParkingArea.beside` the table); a static shelf
            is added to the scene under it.
        observe_options: keyword arguments of :func:`sgbot.observe.observe`.
        shadow: render shadows.
    """

    def __init__(
        self,
        scene: Any,
        cameras: Sequence[Any],
        *,
        segmenter: Any = None,
        noise: bool = False,
        depth_sigma: float = 0.003,
        rgb_sigma: float = 3.0,
        seed: int = 0,
        parking: ParkingArea | None = None,
        observe_options: Mapping[str, Any] | None = None,
        shadow: bool = False,
    ) -> None:
        from sgbot.observe import GroundTruthSegmenter

        if not cameras:
            raise ValueError("cameras: expected at least one camera")
        self.scene = scene
        self.table: TableSpec = scene.table
        self.cameras = list(cameras)
        self.segmenter = (
            segmenter
            if segmenter is not None
            else GroundTruthSegmenter({n: o.model.cls for n, o in scene.objects.items()})
        )
        self.noise = bool(noise)
        self.depth_sigma, self.rgb_sigma = float(depth_sigma), float(rgb_sigma)
        self.rng = np.random.default_rng(seed)
        self.parking = parking if parking is not None else ParkingArea.beside(self.table)
        self.observe_options = dict(observe_options or {})
        self.shadow = bool(shadow)
        self._add_shelf()

    def _add_shelf(self) -> None:
        import pybullet as p

        x0, x1, y0, y1 = self.parking.extent
        if x1 <= x0 or y1 <= y0:
            self.shelf_body = None
            return
        th = self.table.thickness
        half = [(x1 - x0) / 2, (y1 - y0) / 2, th / 2]
        c = self.scene.client
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half, rgbaColor=[0.55, 0.55, 0.6, 1.0], physicsClientId=c
        )
        self.shelf_body = p.createMultiBody(
            0.0, col, vis, [(x0 + x1) / 2, (y0 + y1) / 2, self.parking.z - th / 2], physicsClientId=c
        )
        p.changeDynamics(self.shelf_body, -1, lateralFriction=0.8, physicsClientId=c)

    @classmethod
    def from_state(
        cls,
        models: Mapping[int, Any],
        poses: Mapping[int, np.ndarray],
        cameras: Sequence[Any],
        *,
        table: TableSpec | None = None,
        settle_steps: int = 120,
        cache_dir: str | None = None,
        **kwargs: Any,
    ) -> SimWorld:
        """A world with ``models[node]`` at ``poses[node]`` (``T_world_object``), settled for at most
        ``settle_steps`` steps. ``kwargs`` go to the constructor."""
        from sgbot.scene.table import DEFAULT_TABLE
        from sgbot.sim.scene import Scene

        scene = Scene(table or DEFAULT_TABLE, cache_dir=cache_dir)
        try:
            for node in sorted(models):
                if node not in poses:
                    raise ValueError(f"poses: no pose for node {node}")
                scene.add(models[node], np.asarray(poses[node], dtype=np.float64), node=int(node))
            if settle_steps:
                scene.settle(int(settle_steps))
        except Exception:
            scene.close()
            raise
        return cls(scene, cameras, **kwargs)

    @classmethod
    def from_generated(cls, generated: Any, state: str = "initial", **kwargs: Any) -> SimWorld:
        """The world of a :class:`~sgbot.data.generate.GeneratedScene` in its ``initial`` (or
        ``goal``) state, observed by the scene's cameras. Pass ``table=`` when the scene was
        generated on another table than the default; other ``kwargs`` go to :meth:`from_state`."""
        if state not in ("initial", "goal"):
            raise ValueError(f"state: expected 'initial' or 'goal', got {state!r}")
        st = getattr(generated, state)
        return cls.from_state(generated.objects, st.poses, generated.cameras, **kwargs)

    # -- sensing
    def frames(self) -> list[Any]:
        """Render every camera (with noise when enabled)."""
        from sgbot.sim.camera import add_noise

        out = []
        for cam in self.cameras:
            f = self.scene.render(cam, shadow=self.shadow)
            if self.noise:
                f = add_noise(f, self.rng, depth_sigma=self.depth_sigma, rgb_sigma=self.rgb_sigma)
            out.append(f)
        return out

    def observe(self) -> Observation:
        """Render and observe (:func:`sgbot.observe.observe`)."""
        t0 = time.perf_counter()
        frames = self.frames()
        t1 = time.perf_counter()
        obs = observe(frames, self.segmenter, table=self.table, **self.observe_options)
        obs.meta.setdefault("seconds", {})["render"] = t1 - t0
        return obs

    def image(self, camera: Any = None) -> np.ndarray:
        """(H, W, 3) uint8 RGB of the table from ``camera`` (default: :func:`top_camera`)."""
        cam = camera if camera is not None else top_camera(self.table, x_offset=0.15)
        return self.scene.render(cam, shadow=True).rgb

    # -- state
    def pose(self, node: int) -> np.ndarray:
        return self.scene.pose(node)

    def set_pose(self, node: int, T: np.ndarray) -> None:
        self.scene.set_pose(node, T)

    @property
    def nodes(self) -> list[int]:
        return sorted(self.scene.objects)

    def classes(self) -> dict[int, str]:
        return {n: o.model.cls for n, o in self.scene.objects.items()}

    def close(self) -> None:
        self.scene.close()

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


# ----------------------------------------------------------------------------- matching


def _thin(points: np.ndarray, count: int) -> np.ndarray:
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
    config: ExecutionConfig = ExecutionConfig(),
    *,
    nodes: Iterable[int] | None = None,
    points: Mapping[int, np.ndarray] | None = None,
) -> dict[int, Any]:
    """``{node: MatchResult}``: ``T_goal_current`` of every observed object that has a goal.

    Args:
        observation: the current observation.
        goal: the goal scene.
        config: seeds and options (module docstring).
        nodes: restrict to these nodes (default: every observed node with a goal).
        points: override the observed cloud of some nodes (e.g. remembered clouds of objects that
            are out of view).
    """
    from sgbot.native.match import match, match_batch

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
    out: dict[int, Any] = {}
    for seeds, ns in groups.items():
        Ps, Qs = [], []
        for n in ns:
            P = clouds[n]
            if config.match_points and len(P) > config.match_points:
                P = _thin(P, config.match_points)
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
                if math.acos(max(-1.0, min(1.0, float(r.T[2, 2])))) <= config.upright_max_tilt
                else r
                for r, P, Q in zip(results, Ps, Qs)
            ]
        out.update(dict(zip(ns, results)))
    return out


def _upright(result: Any, P: np.ndarray, goal_bottom: float, current_bottom: float) -> Any:
    """The match projected to a yaw about world z (the heading of R's x axis) and a translation
    that keeps where the centroid of P goes on the table plane and lifts the object from its
    support (``current_bottom``) to the goal cloud's bottom."""
    from dataclasses import replace as _replace

    T = np.asarray(result.T)
    yaw = math.atan2(T[1, 0], T[0, 0]) if math.hypot(T[0, 0], T[1, 0]) > 1e-6 else 0.0
    c, s = math.cos(yaw), math.sin(yaw)
    U = np.eye(4)
    U[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    centre = P.mean(axis=0)
    moved = T[:3, :3] @ centre + T[:3, 3]
    U[:2, 3] = moved[:2] - U[:2, :2] @ centre[:2]
    U[2, 3] = goal_bottom - current_bottom
    return _replace(result, T=U)


def _match_summary(result: Any) -> dict[str, Any]:
    return {
        "T": np.round(result.T, 6).tolist(),
        "score": float(result.score),
        "rmse": float(result.rmse),
        "inlier_fraction": float(result.inlier_fraction),
        "seed_index": int(result.seed_index),
        "translation": float(np.linalg.norm(result.T[:3, 3])),
        "rotation": rotation_angle(result.T[:3, :3]),
    }


def _mean_distance(P: np.ndarray, Q: np.ndarray, cache: dict[int, Any]) -> float:
    """Mean distance from the points of P to the cloud Q (KD-tree of Q cached by ``id(Q)``)."""
    from sgbot.native.kdtree import KDTree

    key = id(Q)
    if key not in cache:
        cache[key] = KDTree(Q)
    return float(cache[key].query(_thin(P, 300))[0].mean())


def _in_place(
    P: np.ndarray,
    Q: np.ndarray,
    T: np.ndarray,
    tolerance: tuple[float, float],
    fit_margin: float,
    tree: Any = None,
) -> tuple[bool, float]:
    """Whether the cloud P already sits on its goal Q under the match T; also the centroid motion."""
    from sgbot.native.kdtree import KDTree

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


# ----------------------------------------------------------------------------- deciding


class _Names:
    def __init__(self, classes: Mapping[int, str]) -> None:
        self.classes = dict(classes)
        counts: dict[str, int] = {}
        for c in self.classes.values():
            counts[c] = counts.get(c, 0) + 1
        self._dup = {c for c, k in counts.items() if k > 1}

    def __call__(self, node: int) -> str:
        cls = self.classes.get(node, "object")
        return f"the {cls} #{node}" if cls in self._dup else f"the {cls}"

    def possessive(self, node: int) -> str:
        return self(node) + "'s"

    def join(self, nodes: Iterable[int]) -> str:
        names = [self(n) for n in nodes]
        if len(names) <= 1:
            return "".join(names)
        return ", ".join(names[:-1]) + " and " + names[-1]


def _move_sentence(node: int, goal: GoalScene, names: _Names) -> str:
    g = goal.graph
    if g is not None and node in g:
        edges = [
            e
            for e in g.edges
            if e.subject == node
            and e.object in g
            and g.node(e.object).cls != vocab.SUPPORT_CLASS
            and e.name in _PHRASES
        ]
        if edges:
            e = edges[0]
            return f"moving {names(node)} {_PHRASES[e.name]} {names(e.object)}"
        inverse = [
            e
            for e in g.edges
            if e.object == node
            and e.subject in g
            and e.name in vocab.INVERSE_RELATION
            and g.node(e.subject).cls != vocab.SUPPORT_CLASS
        ]
        if inverse:
            e = inverse[0]
            return f"moving {names(node)} {_PHRASES[vocab.INVERSE_RELATION[e.name]]} {names(e.subject)}"
    return f"moving {names(node)} to its goal"


class _Hulls:
    """Convex hulls of goal clouds (cached) and of observed clouds (per observation)."""

    def __init__(self, table: TableSpec) -> None:
        self.table = table
        self.goal: dict[int, Any] = {}
        self.current: dict[int, Any] = {}

    @staticmethod
    def _make(points: np.ndarray) -> Any:
        from sgbot.native.collision import ConvexHull

        try:
            return ConvexHull(points)
        except ValueError:
            lo, hi = points.min(axis=0), points.max(axis=0)
            hi = np.maximum(hi, lo + 2e-3)
            corners = np.array(
                [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
            )
            return ConvexHull(corners)

    def of_goal(self, node: int, points: np.ndarray) -> Any:
        if node not in self.goal:
            P = points
            self.goal[node] = self._make(_thin(P, 600))
        return self.goal[node]

    def of_current(self, node: int, points: np.ndarray) -> Any:
        if node not in self.current:
            P = _thin(points, 300)
            floor = P.copy()
            floor[:, 2] = np.minimum(floor[:, 2], self.table.height + 1e-3)
            self.current[node] = self._make(np.vstack([P, floor]))
        return self.current[node]


def _goal_verdict(
    node: int,
    Q: np.ndarray,
    others: Mapping[int, np.ndarray],
    movable: set[int],
    config: ExecutionConfig,
    hulls: _Hulls,
    names: _Names,
    *,
    ignore_static_occupancy: bool = True,
    own_kind: str = "goal",
) -> Verdict:
    """Occupancy (projected nearest distance < sigma) and collision (hull vs hull) of cloud Q."""
    from sgbot.native.occupancy import nearest_distances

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
            h = hulls.of_goal(node, Q) if own_kind == "goal" else _Hulls._make(Q)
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
    from shapely.geometry import MultiPoint

    return MultiPoint([tuple(p) for p in np.unique(np.round(points[:, :2], 4), axis=0)]).convex_hull.buffer(
        buffer
    )


def _temporary_spot(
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
    from shapely import affinity
    from shapely.ops import unary_union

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


def decide(
    observation: Observation,
    goal: GoalScene,
    matches: Mapping[int, Any],
    status: Mapping[int, ObjectStatus],
    config: ExecutionConfig,
    *,
    parking: ParkingArea,
    used_slots: set[int],
    hulls: Any = None,
    clouds: Mapping[int, np.ndarray] | None = None,
    learned: Mapping[int, Iterable[int]] | None = None,
) -> Decision:
    """Choose the next move from the current observation (module docstring, step 4).

    Args:
        observation: the current observation.
        goal: the goal scene.
        matches: ``{node: MatchResult}`` of the pending goal objects.
        status: ``{node: ObjectStatus}`` (``pending`` objects are candidates).
        config: thresholds.
        parking: the parking area; used_slots: its occupied slots.
        hulls: a hull cache (internal; a fresh one when ``None``).
        clouds: current clouds per node (default: the observation's).
        learned: ``{node: blocker nodes}`` the executor reported in the way of the node's goal
            (a refused move); they block it until they move.

    Returns:
        A :class:`Decision`; ``kind`` ``"done"`` when no object is pending, ``"stuck"`` when none
        can move (``skipped`` then holds every blocked object's verdict).
    """
    table = observation.table
    hulls = hulls if hulls is not None else _Hulls(table)
    names = _Names({**{n: s.cls for n, s in status.items()}, **observation.classes})
    cur = dict(clouds) if clouds is not None else {n: o.points for n, o in observation.objects.items()}
    skip = set(config.skip_classes)
    # the "others" of occupancy and collision: observed objects on the table, not of a skipped class
    # (plates, the table), unless such an object has still to move: then it is in the way like any other
    others: dict[int, np.ndarray] = {}
    for n, P in cur.items():
        cls = status[n].cls if n in status else observation.objects[n].cls
        pending_here = n in status and status[n].state == "pending"
        if (cls in skip and not pending_here) or (n in status and status[n].state == "parked"):
            continue
        o = observation.objects.get(n)
        if o is not None and not o.on_table:
            continue
        others[n] = P
    pending = [n for n, s in status.items() if s.state == "pending"]
    if not pending:
        return Decision("done", sentence="every object is placed")
    movable = set(pending)

    def priority(n: int) -> tuple[int, int]:
        s = status[n]
        if s.role != "goal":
            group = 2
        elif s.anchor:
            group = 3
        elif s.cls in vocab.CUTLERY:
            group = 0
        else:
            group = 1
        return (group, n)

    skipped: list[Verdict] = []
    for n in sorted(pending, key=priority):
        s = status[n]
        if n not in cur:
            skipped.append(Verdict(n, False, reason=f"{names(n)} is not visible"))
            continue
        if s.role != "goal":
            slot = next((k for k in range(parking.slots) if k not in used_slots), None)
            if slot is None:
                skipped.append(Verdict(n, False, reason="the parking area is full"))
                continue
            P = cur[n]
            x, y = parking.slot(slot)
            c = P.mean(axis=0)
            dz = parking.z - table.height
            T = _translation(x - c[0], y - c[1], dz)
            what = "an obstacle" if s.cls == vocab.OBSTACLE_CLASS else "not in the goal"
            return Decision(
                "park",
                n,
                T,
                Verdict(n, True),
                skipped,
                f"taking {names(n)} off the table ({what}) to parking spot {slot + 1}",
                slot,
            )
        if n not in matches:
            skipped.append(Verdict(n, False, reason=f"{names(n)} could not be matched"))
            continue
        Q = goal.objects[n].points
        v = _goal_verdict(n, Q, others, movable, config, hulls, names)
        extra = sorted(set(learned.get(n, ())) - set(v.blocked_by) - set(v.collides_with)) if learned else []
        if extra:
            blocked = v.blocked_by + tuple(b for b in extra if b in movable)
            collides = v.collides_with + tuple(b for b in extra if b not in movable)
            reason = (
                v.reason + " and " if v.reason else f"{names.possessive(n)} goal "
            ) + f"overlaps {names.join(extra)} (found by the executor)"
            v = Verdict(n, False, blocked, v.touching, collides, v.min_distance, reason)
        if v.free:
            return Decision(
                "move",
                n,
                np.asarray(matches[n].T, dtype=np.float64),
                v,
                skipped,
                _move_sentence(n, goal, names),
            )
        skipped.append(v)

    # Nothing can move. A blocker that could itself move breaks the deadlock with a temporary move.
    blocks: dict[int, set[int]] = {}
    for v in skipped:
        for b in v.blocked_by + tuple(c for c in v.collides_with if c in movable):
            blocks.setdefault(v.node, set()).add(b)
    blockers = sorted(
        {b for bs in blocks.values() for b in bs},
        key=lambda b: (
            0 if any(b in blocks.get(a, ()) and a in blocks.get(b, ()) for a in blocks) else 1,
            priority(b),
        ),
    )
    for b in blockers:
        sb = status[b]
        if sb.temporary >= config.max_temporary or b not in cur:
            continue
        victims = sorted(a for a, bs in blocks.items() if b in bs)
        pending_goals = [goal.objects[a].points for a in pending if a in goal.objects and a != b]
        spot = _temporary_spot(b, cur[b], others, pending_goals, table, config)
        if spot is None:
            spot = _temporary_spot(
                b, cur[b], others, [goal.objects[a].points for a in victims], table, config
            )
        why = f"it stands on {' and '.join(names.possessive(a) + ' goal' for a in victims)}"
        if spot is not None:
            return Decision(
                "temporary",
                b,
                _translation(spot[0], spot[1]),
                Verdict(b, True),
                skipped,
                f"moving {names(b)} out of the way to a free spot: {why}",
            )
        slot = next((k for k in range(parking.slots) if k not in used_slots), None)
        if slot is not None:
            c = cur[b].mean(axis=0)
            x, y = parking.slot(slot)
            return Decision(
                "temporary",
                b,
                _translation(x - c[0], y - c[1], parking.z - table.height),
                Verdict(b, True),
                skipped,
                f"moving {names(b)} off the table for now (parking spot {slot + 1}): {why}",
                slot,
            )
    return Decision("stuck", skipped=skipped, sentence="no move is possible")


# ----------------------------------------------------------------------------- the loop


def _validate(observation: Observation, goal: GoalScene, config: ExecutionConfig) -> None:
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


def _complete(
    clouds: Mapping[int, np.ndarray],
    matches: Mapping[int, Any],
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
                cache[n] = _thin(Q, 800)
            Q = cache[n]
            if s.state == "placed":
                extra = Q
            elif (
                n in matches
                and math.acos(max(-1.0, min(1.0, float(matches[n].T[2, 2])))) <= config.upright_max_tilt
            ):
                Ti = np.linalg.inv(np.asarray(matches[n].T))
                extra = Q @ Ti[:3, :3].T + Ti[:3, 3]
        out[n] = P if extra is None else np.vstack([P, extra])
    return out


def _anchor_of(goal: GoalScene, observation: Observation) -> int | None:
    from sgbot.graph.solver import choose_anchor

    sizes = {n: o.box[:3] for n, o in observation.objects.items() if n in goal.objects}
    if goal.graph is not None:
        try:
            graph = goal.graph.subgraph(
                [
                    n
                    for n in goal.graph.node_ids
                    if n in sizes or goal.graph.node(n).cls == vocab.SUPPORT_CLASS
                ]
            )
            a = choose_anchor(graph, sizes)
            if a is not None:
                return int(a)
        except (ValueError, KeyError):
            pass
    plates = sorted(n for n in sizes if goal.objects[n].cls == "plate")
    if plates:
        return plates[0]
    if not sizes:
        return None
    return sorted(sizes, key=lambda n: (-float(sizes[n][0] * sizes[n][1]), n))[0]


def rearrange(
    world: Any,
    goal: GoalScene,
    *,
    executor: Any = "oracle",
    config: ExecutionConfig = ExecutionConfig(),
    observation: Observation | None = None,
    image_camera: Any = None,
) -> ExecutionResult:
    """Run the closed loop (module docstring) until every object is placed or no move is possible.

    Args:
        world: what to observe and act on (a :class:`SimWorld`: ``observe()``, ``pose``,
            ``set_pose``, ``scene``, ``parking``, ``image()``).
        goal: the goal scene (imagined, or the true goal).
        executor: an :class:`~sgbot.execute.executors.Executor` or its name (``"oracle"``, ``"pick_place"``).
        config: the loop's settings.
        observation: the first observation (default: ``world.observe()``).
        image_camera: camera of the per-step images (default: top-down).

    Returns:
        An :class:`ExecutionResult` (per-step records, the action log, what is placed, what blocks what).

    Raises:
        ValueError: an empty table, an observed object with no goal (``config.unknown="error"``),
            a goal that is not on the table.
    """
    from sgbot.execute.executors import make_executor

    ex = make_executor(executor) if isinstance(executor, str) else executor
    t_start = time.perf_counter()
    totals = {"observe": 0.0, "match": 0.0, "decide": 0.0, "execute": 0.0, "image": 0.0}
    if observation is None:
        t0 = time.perf_counter()
        observation = world.observe()
        totals["observe"] += time.perf_counter() - t0
    _validate(observation, goal, config)
    removed = set(goal.removed)
    status: dict[int, ObjectStatus] = {}
    for n, o in sorted(observation.objects.items()):
        if n in goal.objects:
            status[n] = ObjectStatus(n, o.cls, "goal")
        elif n in removed:
            status[n] = ObjectStatus(n, o.cls, "removed")
        elif config.unknown == "park":
            status[n] = ObjectStatus(n, o.cls, "unknown")
        else:
            status[n] = ObjectStatus(n, o.cls, "unknown", state="ignored", note="no goal; left where it is")
        if not o.on_table and status[n].role != "goal":
            status[n].state = "parked"
            status[n].note = "already off the table"
    names = _Names({**{n: g.cls for n, g in goal.objects.items()}, **observation.classes})
    log: list[str] = []
    missing = sorted(n for n in goal.objects if n not in observation.objects)
    for n in missing:
        log.append(f"{names(n)} of the goal scene is not visible on the table; it is left out")
    anchor = _anchor_of(goal, observation)
    if anchor is not None and anchor in status:
        status[anchor].anchor = True
    hulls = _Hulls(observation.table)
    parking: ParkingArea = getattr(world, "parking", None) or ParkingArea.beside(observation.table)
    used_slots: set[int] = set()
    memory: dict[int, np.ndarray] = {n: o.points for n, o in observation.objects.items()}
    sampled: dict[int, np.ndarray] = {}
    trees: dict[int, Any] = {}
    first_matches: dict[int, dict[str, Any]] = {}
    steps: list[StepRecord] = []
    reason = ""
    blocked: dict[int, tuple[int, ...]] = {}
    last_verdict_reason: dict[int, str] = {}
    moves = 0
    pending_after: dict[int, str] = {}  # node -> action of the last move, checked at the next observation
    learned: dict[int, set[int]] = {}  # node -> objects the executor found in the way of its goal
    while True:
        # -- refresh clouds: what is seen now, what was last seen otherwise
        for n, o in observation.objects.items():
            memory[n] = o.points
        hulls.current = {}
        clouds = {n: memory[n] for n in status if n in memory}
        # placed objects that were pushed away (by a falling neighbour, by the robot) go back to pending
        for n, s_ in status.items():
            if (
                s_.state == "placed"
                and s_.role == "goal"
                and n in observation.objects
                and config.displaced_tolerance > 0
            ):
                d = _mean_distance(observation.objects[n].points, goal.objects[n].points, trees)
                if d > s_.fit + config.displaced_tolerance:
                    s_.state = "pending"
                    log.append(f"{names(n)} was pushed away from its goal; it will be moved again")
        t0 = time.perf_counter()
        todo = [n for n, s in status.items() if s.state == "pending" and s.role == "goal" and n in clouds]
        matches = match_objects(
            observation,
            goal,
            config,
            nodes=todo,
            points={n: clouds[n] for n in todo if n not in observation.objects},
        )
        t_match = time.perf_counter() - t0
        totals["match"] += t_match
        # -- who is in place?
        t0 = time.perf_counter()
        for n in todo:
            if n not in matches:
                continue
            if n not in first_matches:
                first_matches[n] = _match_summary(matches[n])
            s = status[n]
            tol = config.anchor_tolerance if s.anchor else config.place_tolerance
            ok, moved = _in_place(clouds[n], goal.objects[n].points, matches[n].T, tol, config.fit_margin)
            last = pending_after.pop(n, None)
            if steps and last == "move" and steps[-1].node == n:
                steps[-1].placed = ok
            if ok:
                s.state = "placed"
                s.fit = _mean_distance(clouds[n], goal.objects[n].points, trees)
                if last == "move":
                    pass  # the move's own sentence says it
                elif s.anchor:
                    log.append(
                        f"{names(n)} stays where it is (the anchor; its goal is {moved * 100:.1f} cm away)"
                    )
                else:
                    log.append(f"{names(n)} is already at its goal")
            elif last == "move":
                s.attempts += 1
                if s.attempts >= config.max_attempts:
                    s.state = "failed"
                    s.note = f"not at its goal after {s.attempts} move(s) ({moved * 100:.1f} cm off)"
                    log.append(
                        f"{names(n)} did not reach its goal ({moved * 100:.1f} cm off); giving up on it"
                    )
                else:
                    log.append(
                        f"{names(n)} did not reach its goal ({moved * 100:.1f} cm off); it will be retried"
                    )
        if steps and steps[-1].node in pending_after:
            pending_after.pop(steps[-1].node, None)
        shapes = (
            _complete(clouds, matches, status, goal, config, sampled) if config.complete_shapes else clouds
        )
        decision = decide(
            observation,
            goal,
            matches,
            status,
            config,
            parking=parking,
            used_slots=used_slots,
            hulls=hulls,
            clouds=shapes,
            learned=learned,
        )
        t_decide = time.perf_counter() - t0
        totals["decide"] += t_decide
        notes = []
        for v in decision.skipped:
            if v.reason and last_verdict_reason.get(v.node) != v.reason:
                notes.append(v.reason)
                last_verdict_reason[v.node] = v.reason
        if decision.kind in ("done", "stuck"):
            log.extend(notes)
            if decision.kind == "done":
                reason = (
                    "every object is placed"
                    if not any(s.state == "failed" for s in status.values())
                    else "no object is left to move (some failed)"
                )
            else:
                blocked = {
                    v.node: tuple(dict.fromkeys(v.blocked_by + v.collides_with)) for v in decision.skipped
                }
                lines = [v.reason for v in decision.skipped if v.reason]
                reason = "no move is possible: " + "; ".join(lines) if lines else "no move is possible"
            break
        if moves >= config.max_moves:
            blocked = {v.node: tuple(v.blocked_by + v.collides_with) for v in decision.skipped}
            reason = f"stopped after the maximum of {config.max_moves} moves"
            log.extend(notes)
            break
        log.extend(notes)
        node = int(decision.node)  # type: ignore[arg-type]
        s = status[node]
        t0 = time.perf_counter()
        outcome = ex.move(
            world,
            node,
            decision.T_delta,
            kind=decision.kind,
            observation=observation.objects.get(node),
            points=clouds.get(node),
        )
        t_exec = time.perf_counter() - t0
        totals["execute"] += t_exec
        moves += 1
        refused = bool(getattr(outcome, "blocked_by", ()))
        if refused:
            learned.setdefault(node, set()).update(int(b) for b in outcome.blocked_by)
            log.append(
                f"{names(node)} cannot go to its goal yet: it would overlap "
                f"{names.join(sorted(outcome.blocked_by))}"
            )
        else:
            log.append(
                decision.sentence
                + ("" if outcome.success else f" — the {ex.name} executor failed: {outcome.message}")
            )
            for a in list(learned):  # whatever blocked others here has moved now
                learned[a].discard(node)
                if not learned[a]:
                    del learned[a]
        # remembered cloud follows the commanded motion (used while the object is out of view)
        if node in memory and not refused:
            T = decision.T_delta
            memory[node] = memory[node] @ T[:3, :3].T + T[:3, 3]
        if decision.kind == "park":
            if outcome.success:
                s.state = "parked"
                used_slots.add(int(decision.slot))  # type: ignore[arg-type]
            else:
                s.attempts += 1
                if s.attempts >= config.max_attempts:
                    s.state = "failed"
                    s.note = f"could not be parked: {outcome.message}"
        elif decision.kind == "temporary":
            s.temporary += 1
            if decision.slot is not None and outcome.success:
                used_slots.add(int(decision.slot))
                s.note = f"parked for now in slot {decision.slot + 1}"
        elif not refused:
            pending_after[node] = "move"
            last_verdict_reason.pop(node, None)
        if not outcome.success and not refused and not getattr(outcome, "retry", True):
            s.state = "failed"  # trying again cannot help
            s.note = outcome.message
            pending_after.pop(node, None)
        sentence = log[-1]
        t0 = time.perf_counter()
        observation = world.observe()
        t_obs = time.perf_counter() - t0
        if decision.kind != "temporary" and node not in observation.objects:
            # where it went is unknown: do not trust the commanded motion
            memory.pop(node, None)
            if decision.kind == "move":
                log.append(f"{names(node)} is not visible after the move")
        totals["observe"] += t_obs
        # a temporarily parked object leaves its slot when it moves again
        if decision.kind == "move" and not refused and s.note.startswith("parked for now in slot"):
            used_slots.discard(int(s.note.rsplit(" ", 1)[-1]) - 1)
            s.note = ""
        image = None
        t_img = 0.0
        if config.record_images and hasattr(world, "image"):
            t0 = time.perf_counter()
            image = world.image(image_camera)
            t_img = time.perf_counter() - t0
            totals["image"] += t_img
        m = matches.get(node)
        steps.append(
            StepRecord(
                index=len(steps),
                node=node,
                cls=s.cls,
                action=decision.kind,
                T_delta=np.asarray(decision.T_delta),
                target=outcome.target,
                final=outcome.final,
                match={} if m is None else _match_summary(m),
                verdict=decision.verdict,
                skipped=list(decision.skipped),
                sentence=sentence,
                notes=notes,
                success=bool(outcome.success),
                error=(float(outcome.position_error), float(outcome.rotation_error)),
                placed=None,
                seconds={
                    "match": t_match,
                    "decide": t_decide,
                    "execute": t_exec,
                    "observe": t_obs,
                    "image": t_img,
                },
                image=image,
                refused_by=tuple(int(b) for b in getattr(outcome, "blocked_by", ())),
            )
        )
    complete = all(s.state in ("placed", "parked", "ignored") for s in status.values())
    log.append(("done: " if complete else "stopped: ") + reason)
    totals["total"] = time.perf_counter() - t_start
    return ExecutionResult(
        steps, status, complete, reason, blocked, log, first_matches, moves, totals, observation
    )
