"""A move plan a real arm can run: the closed loop dry-run on the observed clouds, one grasp per move.

:func:`plan_moves` takes an observation and a goal scene and runs :func:`~sgbot.execute.loop.rearrange`
on a :class:`PlanningWorld` -- the observed clouds, moved rigidly by each commanded motion, with no
physics -- through a :class:`PlanningExecutor`, which plans a grasp for every move on the object's
current cloud with the other clouds as obstacles (:func:`sgbot.execute.grasp.plan_grasps`) and
records it. The moves come out in execution order, with the policy's choices (cutlery first, goals
checked free, obstacles parked, blockers moved aside) exactly as the loop makes them, since it is
the loop that makes them.

Every pose is ``T_table_gripper`` (4 x 4, metres) in the **table frame**: origin at the table top's
centre, z up along its normal, x and y along its edges (the project's convention; for a dataset
scene the world frame moved down to the top's centre, for files the frame found in the depth). A
move's ``place`` is its grasp carried by the object's motion: ``place = T_delta @ grasp`` in the
world frame, then expressed in the table frame; ``pre_grasp`` is backed off along the gripper's
approach axis (its z), and ``pre_place = T_delta @ pre_grasp``. Where the hand has no room to set
the object down (a tall neighbour beside the place), ``place`` is raised by the grasp's ``drop``
and the object let go there; ``opening`` is how far the hand is open on the approach and
``release_opening`` how far it may open to let go (metres). ``plan.json`` (:meth:`MovePlan.to_json`) holds::

    {"schema": "sgbot.move_plan", "version": 1, "frame": "table", "units": "m", "table": {...},
     "moves": [{"node", "cls", "kind", "grasp", "pre_grasp", "width", "place", "pre_place",
                "grasp_kind", "score", "sentence", "opening", "release_opening"}, ...],
     "unplanned": [{"node", "cls", "reason"}, ...], "complete": bool, "reason": str, "log": [...]}

The executor protocol a robot adapter implements is in docs/executors.md.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from sgbot.base.checks import as_rigid
from sgbot.execute.config import ExecutionConfig, ParkingArea
from sgbot.execute.executors.base import MoveOutcome, checked_motion
from sgbot.execute.executors.push import PUSH_CLASSES, SLIDE_CLASSES, PushSettings, push_poses, push_way
from sgbot.execute.grasp import Grasp, plan_grasps
from sgbot.execute.grasp.plan import completed_by
from sgbot.execute.loop import rearrange
from sgbot.observe.boxes import box_from_points
from sgbot.observe.observation import ObjectObservation, Observation
from sgbot.scene.goal import GoalScene
from sgbot.scene.table import TableSpec

__all__ = [
    "PLAN_SCHEMA",
    "PlannedMove",
    "MovePlan",
    "PlanningWorld",
    "PlanningExecutor",
    "plan_moves",
    "table_from_world",
]

PLAN_SCHEMA = "sgbot.move_plan"
PLAN_VERSION = 1

#: ``plan_grasps(points, cls, table, *, obstacles, place, seed, num_threads) -> [Grasp]``, best first.
GraspPlanner = Callable[..., Sequence[Grasp]]


def table_from_world(table: TableSpec) -> np.ndarray:
    """``T_table_world`` (4 x 4): the world frame moved to the table top's centre (the table is
    axis-aligned in the world frame, :class:`~sgbot.scene.table.TableSpec`)."""
    T = np.eye(4)
    T[:3, 3] = [-table.cx, -table.cy, -table.height]
    return T


def _matrix(value: Any, name: str) -> np.ndarray:
    try:
        return as_rigid(np.asarray(value, dtype=np.float64), name)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a 4 x 4 rigid transform ({exc})") from None


@dataclass(frozen=True)
class PlannedMove:
    """One move of a plan (module docstring); poses are (4, 4) ``T_table_gripper``, metres."""

    node: int
    cls: str
    kind: str
    grasp: np.ndarray
    pre_grasp: np.ndarray
    width: float
    place: np.ndarray
    pre_place: np.ndarray
    grasp_kind: str = ""
    score: float = 0.0
    sentence: str = ""
    opening: float = 0.08
    release_opening: float = 0.08

    def to_json(self) -> dict[str, Any]:
        doc: dict[str, Any] = {"node": int(self.node), "cls": self.cls, "kind": self.kind}
        for name in ("grasp", "pre_grasp"):
            doc[name] = np.round(getattr(self, name), 6).tolist()
        doc["width"] = round(float(self.width), 5)
        for name in ("place", "pre_place"):
            doc[name] = np.round(getattr(self, name), 6).tolist()
        doc.update(grasp_kind=self.grasp_kind, score=round(float(self.score), 4), sentence=self.sentence)
        doc.update(
            opening=round(float(self.opening), 5), release_opening=round(float(self.release_opening), 5)
        )
        return doc

    @classmethod
    def from_json(cls, doc: Mapping[str, Any], where: str = "move") -> PlannedMove:
        try:
            return cls(
                node=int(doc["node"]),
                cls=str(doc["cls"]),
                kind=str(doc.get("kind", "move")),
                grasp=_matrix(doc["grasp"], f"{where}.grasp"),
                pre_grasp=_matrix(doc["pre_grasp"], f"{where}.pre_grasp"),
                width=float(doc["width"]),
                place=_matrix(doc["place"], f"{where}.place"),
                pre_place=_matrix(doc.get("pre_place", doc["place"]), f"{where}.pre_place"),
                grasp_kind=str(doc.get("grasp_kind", "")),
                score=float(doc.get("score", 0.0)),
                sentence=str(doc.get("sentence", "")),
                opening=float(doc.get("opening", 0.08)),
                release_opening=float(doc.get("release_opening", doc.get("opening", 0.08))),
            )
        except KeyError as exc:
            raise ValueError(f"{where}: missing key {exc.args[0]!r}") from None


@dataclass
class MovePlan:
    """The moves in execution order, what could not be planned, and the loop's verdict."""

    table: TableSpec
    moves: list[PlannedMove] = field(default_factory=list)
    unplanned: list[dict[str, Any]] = field(default_factory=list)
    complete: bool = False
    reason: str = ""
    log: list[str] = field(default_factory=list)
    seconds: float = 0.0

    def to_json(self) -> dict[str, Any]:
        t = self.table
        return {
            "schema": PLAN_SCHEMA,
            "version": PLAN_VERSION,
            "frame": "table",
            "units": "m",
            "table": {"length": t.length, "width": t.width, "height_in_world": t.height},
            "moves": [m.to_json() for m in self.moves],
            "unplanned": list(self.unplanned),
            "complete": bool(self.complete),
            "reason": self.reason,
            "log": list(self.log),
            "seconds": round(float(self.seconds), 3),
        }

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> MovePlan:
        """The plan of a ``plan.json`` document (``ValueError`` naming what is wrong)."""
        if not isinstance(doc, Mapping) or doc.get("schema") != PLAN_SCHEMA:
            raise ValueError(f"plan: expected a {PLAN_SCHEMA!r} document")
        if doc.get("version") != PLAN_VERSION or doc.get("frame") != "table" or doc.get("units") != "m":
            raise ValueError(f"plan: expected version {PLAN_VERSION}, frame 'table', units 'm'")
        t = doc.get("table", {})
        table = TableSpec(length=float(t["length"]), width=float(t["width"]), height=0.0)
        moves = [PlannedMove.from_json(m, f"moves[{i}]") for i, m in enumerate(doc.get("moves", []))]
        return cls(
            table,
            moves,
            list(doc.get("unplanned", [])),
            bool(doc.get("complete", False)),
            str(doc.get("reason", "")),
            list(doc.get("log", [])),
            float(doc.get("seconds", 0.0)),
        )


class PlanningWorld:
    """The observed table as rigid clouds: :meth:`observe` gives them where the commanded motions
    took them (a :class:`~sgbot.execute.world.World` for :func:`~sgbot.execute.loop.rearrange`)."""

    def __init__(self, observation: Observation, parking: ParkingArea | None = None) -> None:
        self.table = observation.table
        self.parking = parking if parking is not None else ParkingArea.beside(observation.table)
        self._start = dict(observation.objects)
        self._motion = {n: np.eye(4) for n in self._start}
        self._frames = list(observation.frames)

    @property
    def nodes(self) -> list[int]:
        """The objects' node ids."""
        return list(self._start)

    def cls(self, node: int) -> str:
        """The observed class of ``node``."""
        return self._start[node].cls

    def points(self, node: int) -> np.ndarray:
        """(N, 3) the cloud of ``node`` where it is now, world frame, metres."""
        T = self._motion[node]
        return self._start[node].points @ T[:3, :3].T + T[:3, 3]

    def observe(self) -> Observation:
        objects = {}
        for n, o in self._start.items():
            P = self.points(n)
            box = box_from_points(P, self.table)
            objects[n] = ObjectObservation(n, o.cls, P, box, o.pixels, o.on_table, o.confidence)
        return Observation(objects, self._frames, self.table, {"planning": True})

    def pose(self, node: int) -> np.ndarray:
        T0 = np.eye(4)
        T0[:3, 3] = self._start[node].box[3:6]
        return self._motion[node] @ T0

    def set_pose(self, node: int, T: np.ndarray) -> None:
        T0 = np.eye(4)
        T0[:3, 3] = self._start[node].box[3:6]
        self._motion[node] = np.asarray(T, dtype=np.float64) @ np.linalg.inv(T0)

    def move(self, node: int, T_delta: np.ndarray) -> None:
        """Carry ``node`` by ``T_delta`` (world frame)."""
        self._motion[node] = T_delta @ self._motion[node]


class PlanningExecutor:
    """Plans a grasp for each move the loop commands and records it (module docstring).

    Args:
        grasp_planner: ``plan_grasps``-like: ``(points, cls, table, *, obstacles, place, seed,
            num_threads[, shape]) -> [Grasp]`` best first (default :func:`sgbot.execute.grasp.plan_grasps`;
            ``place`` is the move ``T_delta``: grasps that cannot let go there are left out; ``shape``,
            the imagined shape, only where the cloud alone gives none and lacks a handle).
        seed, num_threads: passed to the planner.
    """

    name = "plan"

    def __init__(
        self,
        grasp_planner: GraspPlanner | None = None,
        *,
        seed: int = 0,
        num_threads: int = 1,
    ) -> None:
        self.grasp_planner = plan_grasps if grasp_planner is None else grasp_planner
        self.seed, self.num_threads = int(seed), int(num_threads)
        self.moves: list[tuple[PlannedMove, np.ndarray]] = []
        self.unplanned: list[dict[str, Any]] = []

    def move(
        self,
        world: PlanningWorld,
        node: int,
        T_delta: np.ndarray,
        *,
        kind: str = "move",
        observation: Any = None,
        points: np.ndarray | None = None,
        shape: np.ndarray | None = None,
    ) -> MoveOutcome:
        t0 = time.perf_counter()
        T = checked_motion(T_delta)
        target = T @ world.pose(node)
        cls = observation.cls if observation is not None else world.cls(node)
        P = world.points(node)
        obstacles = [world.points(n) for n in world.nodes if n != node]
        ask = dict(obstacles=obstacles, place=T, seed=self.seed, num_threads=self.num_threads)
        grasps = list(self.grasp_planner(P, cls, world.table, **ask))
        if not grasps and completed_by(P, cls, shape) is not None:  # a handle no view shows
            grasps = list(self.grasp_planner(P, cls, world.table, shape=shape, **ask))
        # the object is carried upright: keep the grasps whose approach still points down (or
        # sideways) at the place pose
        usable = [g for g in grasps if (T[:3, :3] @ g.pose[:3, 2])[2] <= 0.2]
        if not usable:
            reason = "no grasp fits" if not grasps else "no grasp keeps its approach at the place pose"
            if cls in PUSH_CLASSES or cls in SLIDE_CLASSES:  # round, or a wide box: pushed instead
                pushed = self._push(world, node, cls, kind, T, t0)
                if isinstance(pushed, MoveOutcome):
                    return pushed
                reason += f"; no push either: {pushed}"
            self.unplanned.append({"node": int(node), "cls": cls, "reason": reason})
            return MoveOutcome(
                False,
                target,
                world.pose(node),
                np.nan,
                np.nan,
                0,
                time.perf_counter() - t0,
                reason,
                retry=False,
            )
        g = usable[0]
        place = T @ g.pose
        place[2, 3] += g.drop  # where the hand lets go higher up (no room lower)
        self.moves.append(
            (
                PlannedMove(
                    int(node),
                    cls,
                    kind,
                    g.pose,
                    g.pre_grasp,
                    float(g.width),
                    place,
                    T @ g.pre_grasp,  # the pre-grasp carried by the motion
                    g.kind,
                    float(g.score),
                    opening=float(g.opening),
                    release_opening=float(g.release),
                ),
                T,
            )
        )
        world.move(node, T)
        return MoveOutcome(True, target, target, 0.0, 0.0, 0, time.perf_counter() - t0, f"{g.kind} grasp")

    def _push(
        self,
        world: PlanningWorld,
        node: int,
        cls: str,
        kind: str,
        T: np.ndarray,
        t0: float,
    ) -> MoveOutcome | str:
        """A push move of a round object or a wide box (``grasp_kind`` ``push``, docs/executors.md;
        the box's heading stays), or why not; a
        push to the corner of an L-shaped way is not the whole move (the loop's next try goes on)."""
        settings, target, P = PushSettings(), T @ world.pose(node), world.points(node)
        others, round_object = [world.points(n) for n in world.nodes if n != node], cls in PUSH_CLASSES
        way = push_way(P, world.table, T, others, settings.lane, round_object)
        if isinstance(way, str):
            return way
        centre, end, waypoint = way
        poses = push_poses(P, world.table.height, centre, end, settings, settings.tilts_deg[0], round_object)
        if isinstance(poses, str):
            return poses
        leg = np.eye(4)
        leg[:2, 3] = poses.move
        up = poses.end.copy()
        up[2, 3] += settings.above
        sentence = f"pushed {100 * poses.distance:.1f} cm" + (" (to a corner)" if waypoint else "")
        move = PlannedMove(int(node), cls, kind, poses.start, poses.above, 0.0, poses.end, up, "push", 1.0)
        self.moves.append((replace(move, opening=poses.opening, release_opening=poses.opening), leg))
        world.move(node, leg)
        now = world.pose(node)
        off = float(np.linalg.norm(now[:3, 3] - target[:3, 3]))
        return MoveOutcome(not waypoint, target, now, off, 0.0, 0, time.perf_counter() - t0, sentence)


def plan_moves(
    observation: Observation,
    goal: GoalScene,
    *,
    grasp_planner: GraspPlanner | None = None,
    config: ExecutionConfig | None = None,
    seed: int = 0,
    num_threads: int = 1,
) -> MovePlan:
    """The move plan that takes the observed table to ``goal`` (module docstring).

    Args:
        observation: the table as seen (world frame; its ``table`` defines the plan's frame).
        goal: the goal scene (imagined, or given), node ids as in ``observation``.
        grasp_planner: see :class:`PlanningExecutor`.
        config: the loop's settings (default :class:`~sgbot.execute.config.ExecutionConfig`).

    Returns:
        A :class:`MovePlan`, poses in the table frame.

    Raises:
        ValueError: an empty table, an object with no goal (as :func:`~sgbot.execute.loop.rearrange`).
    """
    t0 = time.perf_counter()
    world = PlanningWorld(observation)
    executor = PlanningExecutor(grasp_planner, seed=seed, num_threads=num_threads)
    result = rearrange(world, goal, executor=executor, config=config, observation=observation)
    to_table = table_from_world(observation.table)
    # the executor recorded the moves it planned, the loop a sentence for every move it commanded
    sentences = [s.sentence for s in result.steps if s.success]
    moves = []
    for i, (m, _) in enumerate(executor.moves):
        moves.append(
            PlannedMove(
                m.node,
                m.cls,
                m.kind,
                to_table @ m.grasp,
                to_table @ m.pre_grasp,
                m.width,
                to_table @ m.place,
                to_table @ m.pre_place,
                m.grasp_kind,
                m.score,
                sentences[i] if i < len(sentences) else "",
                m.opening,
                m.release_opening,
            )
        )
    return MovePlan(
        observation.table,
        moves,
        executor.unplanned,
        result.complete,
        result.reason,
        list(result.log),
        time.perf_counter() - t0,
    )
