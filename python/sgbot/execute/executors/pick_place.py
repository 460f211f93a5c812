"""The ``pick_place`` executor (:class:`PickPlaceExecutor`): the Franka Panda of ``pybullet_data``
(``franka_panda/panda.urdf``), fixed behind the table, moving along collision-free paths.

For one move: grasp candidates are planned on the object's observed cloud
(:func:`sgbot.execute.grasp.plan_grasps`, the other observed objects as obstacles), followed by a
top-down grasp across the cloud's footprint (:meth:`PickPlaceExecutor.top_down_grasp`) as the last resort
(the only candidate with ``grasps="top"`` or where the grasp planner is not installed).
Best first, each candidate (and its twin turned half a turn about the approach axis: the gripper is
symmetric) gets a full motion plan (:func:`~sgbot.execute.executors.pick_plan.plan_pick_place`: IK
for pre-grasp, grasp, lift, pre-place and place, the place being the grasp composed with the move,
``T_delta @ T_grasp``; OMPL paths between them, checked against a collision model of the world in
its own PyBullet client). A candidate whose IK or planning fails is skipped and the next tried; the
first full plan is executed by position control in the simulation (approach, close, lift, transfer,
descent, open, retreat, home). Success is checked by where the object ends up. Every failed try is
listed in :attr:`MoveOutcome.message` (on success too, after the grasp used), so the action log
shows why a grasp was passed over. A failure after the arm started moving (the fingers closed on
nothing, the object slipped) ends the move: the loop observes again and may retry. A round object
no grasp takes (a plate, a wide can) is pushed instead (:mod:`~sgbot.execute.executors.push`).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from sgbot.execute.executors.base import MoveOutcome, SimExecutor, judged
from sgbot.execute.executors.candidates import grasp_candidates
from sgbot.execute.executors.panda import SimArm, checker_for, object_name
from sgbot.execute.executors.pick_plan import (
    PickPlan,
    PlanSettings,
    flipped,
    footprint_grasp,
    plan_pick_place,
    run_pick_place,
)
from sgbot.execute.executors.push import (
    PUSH_CLASSES,
    PushSettings,
)
from sgbot.execute.executors.push_moves import PushMoves
from sgbot.execute.grasp import Grasp
from sgbot.execute.motion.panda import HOME, LOWER, MAX_OPENING, UPPER, base_pose, station_name, stations
from sgbot.execute.motion.planner import plan_joint_path
from sgbot.scene.table import TableSpec

__all__ = ["PickPlaceExecutor", "flipped"]


class PickPlaceExecutor(PushMoves, SimExecutor):
    """Pick and place with the Franka Panda from ``pybullet_data`` (module docstring).

    Args:
        base: ``(x, y, z)`` of the robot base, metres (default: 5 cm behind the middle of the
            table's back edge, at table height, facing the table centre; the arm reaches about
            0.8 m, so the front corners of the default 1 m x 0.8 m table are out of reach).
        grip_force: newtons per finger. finger_friction: lateral friction of the finger pads.
        pad_torque: the pads' spinning and rolling friction, metres (:class:`SimArm`).
        settle_steps: simulation steps to close or open the gripper.
        tolerance: ``(metres, radians)``: success when the object ends this close to the target
            (yaw compared) and upright within 30 degrees.
        max_steps: bound on the simulation steps of one move.
        width_margin: the top-down fallback grasp needs the object this much narrower than the
            opening (metres).
        max_candidates: grasp candidates tried at most (each also flipped).
        margin: collision margin of the planned paths, metres.
        plan: the motion planner's bounds and distances (:class:`PlanSettings`).
        approach: metres of the fallback grasp's straight approach.
        max_touches: candidates tried with the arm in one move at most (a blocked approach or
            fingers closing on nothing back off to the pre-grasp and the next candidate is tried).
        blocked_distance: metres short of the grasp at which the approach counts as blocked.
        grasps: ``"auto"``: :func:`sgbot.execute.grasp.plan_grasps` where it is installed, else the
            top-down grasp; ``"top"``: always the top-down grasp (:meth:`top_down_grasp`).
        pushes: a round object (:data:`~sgbot.execute.executors.push.PUSH_CLASSES`) that no grasp
            could take is pushed to its target instead (its yaw is then not judged).
        push: the push's distances (:class:`~sgbot.execute.executors.push.PushSettings`).
        mobile: with the default ``base``, a move the arm cannot plan from behind the table is
            planned again with the base driven in front of it
            (:func:`~sgbot.execute.motion.panda.stations`), then the base goes back.
    """

    name = "pick_place"
    HOME = HOME

    def __init__(
        self,
        *,
        base: tuple[float, float, float] | None = None,
        grip_force: float = 60.0,
        finger_friction: float = 2.0,
        pad_torque: float = 0.01,
        settle_steps: int = 120,
        tolerance: tuple[float, float] = (0.03, math.radians(25.0)),
        max_steps: int = 8000,
        width_margin: float = 0.01,
        max_candidates: int = 6,
        margin: float = 0.004,
        plan: PlanSettings | None = None,
        approach: float = 0.10,
        grasps: str = "auto",
        max_touches: int = 3,
        blocked_distance: float = 0.008,
        pushes: bool = True,
        push: PushSettings | None = None,
        mobile: bool = True,
    ) -> None:
        if grasps not in ("auto", "top"):
            raise ValueError(f"grasps: expected 'auto' or 'top', got {grasps!r}")
        self.grasps, self.base, self.max_opening = grasps, base, MAX_OPENING
        self.grip_force, self.finger_friction = float(grip_force), float(finger_friction)
        self.pad_torque, self.settle_steps = float(pad_torque), int(settle_steps)
        self.tolerance = (float(tolerance[0]), float(tolerance[1]))
        self.max_steps, self.width_margin = int(max_steps), float(width_margin)
        self.max_candidates, self.margin = int(max_candidates), float(margin)
        self.plan = plan if plan is not None else PlanSettings()
        self.approach, self.max_touches = float(approach), int(max_touches)
        self.blocked_distance, self.mobile = float(blocked_distance), bool(mobile)
        self.pushes, self.push = bool(pushes), (push if push is not None else PushSettings())
        self._scene: Any = None  # the scene the arm and the collision model below belong to
        self._arm: SimArm | None = None
        self._checker: Any = None
        self._push_only: set[int] = set()  # round objects of this scene pushed from now on
        self.last_plan: PickPlan | None = None  # the plan of the last move executed (for tests, plots)
        #: seconds of the last move's grasp planning (``grasps``) and motion planning, all tries
        #: (``motion``), and the number of candidates planned (``tries``)
        self.last_timing: dict[str, float] = {}
        self.last_crowded = False  # the last grasp_candidates found none only for the neighbours

    def __repr__(self) -> str:
        return f"PickPlaceExecutor(base={self.base}, grip_force={self.grip_force})"

    # -- set-up
    def _setup(self, world: Any) -> tuple[SimArm, Any]:
        """The arm in ``world`` and the world's collision model, its objects at their poses now."""
        names = {object_name(n) for n in world.scene.objects}
        if self._scene is not world.scene or not names <= set(self._checker.obstacles):
            if self._checker is not None:
                self._checker.close()
            self._arm = SimArm(
                world,
                self.base,
                grip_force=self.grip_force,
                finger_friction=self.finger_friction,
                pad_torque=self.pad_torque,
            )
            self._checker = checker_for(world, self.base, margin=self.margin)
            self._scene, self._push_only = world.scene, set()
            self._station = base_pose(world.table, self.base)
        for n in world.scene.objects:
            self._checker.set_pose(object_name(n), world.pose(n))
        return self._arm, self._checker  # type: ignore[return-value]

    # -- grasp candidates
    def top_down_grasp(self, points: np.ndarray, table: TableSpec) -> Grasp:
        """:func:`~sgbot.execute.executors.pick_plan.footprint_grasp` with this executor's approach."""
        return footprint_grasp(points, table, self.approach)

    def grasp_candidates(
        self,
        world: Any,
        node: int,
        points: np.ndarray,
        cls: str | None,
        T_delta: np.ndarray | None = None,
        shape: np.ndarray | None = None,
    ) -> tuple[list[Grasp], str]:
        """``(candidates best first, why there are none)`` for object ``node``'s cloud (world frame):
        :func:`~sgbot.execute.grasp.plan_grasps`'s best ``max_candidates`` (class ``cls``, the other
        observed objects' clouds as obstacles; with the move ``T_delta``, only grasps whose hand also
        clears them where it lets go), then the top-down grasp when the object fits the gripper;
        only the top-down grasp with ``grasps="top"``, no class, or no grasp planner. Where none fits,
        the cloud completed by the imagined ``shape`` (:func:`~sgbot.execute.grasp.plan.completed_by`)."""
        kw = {"max_opening": self.max_opening, "width_margin": self.width_margin}
        top = self.top_down_grasp(points, world.table)
        candidates, why, self.last_crowded = grasp_candidates(
            world,
            node,
            points,
            cls,
            top,
            T_delta=T_delta,
            shape=shape,
            planner=self.grasps == "auto",
            max_candidates=self.max_candidates,
            **kw,
        )
        return candidates, why

    # -- the move
    def _carry_out(
        self, world: Any, node: int, T_delta: Any, t0: float, obs: Any, points: Any, *, shape: Any = None
    ) -> MoveOutcome:
        start = world.pose(node)
        target = T_delta @ start
        P = points if points is not None else (obs.points if obs is not None else None)
        if P is None or len(P) < 3:
            return self._outcome(world, node, target, t0, 0, "no point cloud to grasp from")
        cls = getattr(obs, "cls", None) or (world.classes().get(node) if hasattr(world, "classes") else None)
        arm, checker = self._setup(world)
        t_grasps = time.perf_counter()
        candidates, why = self.grasp_candidates(world, node, np.asarray(P, float), cls, T_delta, shape)
        self.last_timing = {"grasps": time.perf_counter() - t_grasps, "motion": 0.0, "tries": 0}
        if node in self._push_only:  # a round object that slipped out of the hand or was pushed before
            candidates, why = [], "it slipped out of the hand or was pushed before"
        near, shelf = (start[:3, 3], target[:3, 3]), getattr(getattr(world, "parking", None), "extent", None)
        places = stations(world.table, self.base, mobile=self.mobile, near=near, shelf=shelf)
        outcomes: list[tuple[str, MoveOutcome]] = []
        # any grasp or straight push from any station first; a push round the others (a long way,
        # which a grasp from the front of the table would spare) last
        self.way_blocked = False
        for route in (False, True):
            if route and not self.way_blocked:
                break
            for k, (position, yaw) in enumerate(places):
                if (k or route) and not self._drive(arm, checker, position, yaw):
                    continue
                arm.free(checker, self.max_steps)
                arm.steps = 0
                tried = (candidates, why) if not route else ([], "no grasp from any station")
                out = self._from_here(world, arm, checker, node, T_delta, t0, P, cls, *tried, route=route)
                outcomes.append((station_name(world.table, position), out))
                if out.success or arm.steps or not out.retry:  # the arm moved: observe again
                    break
            if out.success or arm.steps or not out.retry:
                break
        out = outcomes[-1][1]
        if not np.allclose(self._station[0], places[0][0]):  # back where the cameras expect the arm
            self._drive(arm, checker, *places[0])
        if len(outcomes) > 1:
            said = [f"from {'the ' * (s[:6] != 'behind')}{s}: {o.message or 'placed'}" for s, o in outcomes]
            out.message = "; ".join(said[-1:] if out.success else said)
        return out

    def _drive(self, arm: SimArm, checker: Any, position: np.ndarray, yaw: float) -> bool:
        """Drive the (mobile) base to ``position``, ``yaw``; False (and not moved) where the arm as it
        stands would collide there."""
        checker.move_base(position, yaw)
        if checker.is_valid(np.clip(arm.q(), LOWER, UPPER)):
            arm.move_base(position, yaw)
            self._station = (position, yaw)
            return True
        checker.move_base(*self._station)
        return False

    def _from_here(
        self,
        world: Any,
        arm: SimArm,
        checker: Any,
        node: int,
        T_delta: np.ndarray,
        t0: float,
        P: np.ndarray,
        cls: str | None,
        candidates: list[Grasp],
        why: str,
        *,
        route: bool = False,
    ) -> MoveOutcome:
        """The move with the arm's base where it stands: the candidates best first, then a push
        (``route``: also round the others on a grid)."""
        target = T_delta @ world.pose(node)
        if not candidates:
            pushed = self._push(world, arm, checker, node, T_delta, P, cls, t0, why, route)
            if pushed is not None:
                return pushed
            out = self._outcome(world, node, target, t0, 0, why)
            out.retry = self.last_crowded  # the loop tries it again once something else has moved
            return out
        tries: list[str] = []
        touched = 0  # candidates that were tried with the arm and backed off
        for k, g in enumerate(candidates):
            for turn, cand in enumerate((g, flipped(g))):
                label = f"grasp {k + 1} ({g.kind}, score {g.score:.2f}{', flipped' if turn else ''})"
                t1 = time.perf_counter()
                q_start = np.clip(arm.q(), LOWER, UPPER)
                here = world.pose(node)  # the collision model's, like the other objects' poses
                plan = plan_pick_place(checker, cand, T_delta, here, object_name(node), q_start, self.plan)
                self.last_timing["motion"] += time.perf_counter() - t1
                self.last_timing["tries"] += 1
                if isinstance(plan, str):
                    tries.append(f"{label}: {plan}")
                    continue
                self.last_plan = plan
                failure, backed_off = self._execute(world, arm, node, plan, cand)
                if failure and backed_off and touched + 1 < self.max_touches:
                    touched += 1
                    tries.append(f"{label}: {failure}")
                    self._setup(world)  # the object may have been nudged
                    break  # its twin would meet the same obstacle: on to the next grasp
                notes = "; ".join(tries)
                if failure:
                    slipped = failure.startswith("the object slipped") and cls in PUSH_CLASSES and self.pushes
                    failure = f"{label}: {failure}" + (f" (before it: {notes})" if notes else "")
                    out = self._home_and(world, arm, node, target, t0, failure)
                    return self._push_after_slip(world, node, P, T_delta, target, t0, out) if slipped else out
                note = f"{label} after {len(tries)} failed: {notes}" if tries else ""
                return self._home_and(world, arm, node, target, t0, "", note)
        failure = ("no grasp worked: " if touched else "no grasp could be planned: ") + "; ".join(tries)
        if touched:  # the arm tried and backed off: take it home
            return self._home_and(world, arm, node, target, t0, failure)
        pushed = self._push(world, arm, checker, node, T_delta, P, cls, t0, failure, route)
        if pushed is not None:
            return pushed
        return self._outcome(world, node, target, t0, arm.steps, failure)

    def _execute(self, world: Any, arm: SimArm, node: int, plan: PickPlan, grasp: Grasp) -> tuple[str, bool]:
        """:func:`~sgbot.execute.executors.pick_plan.run_pick_place` with this executor's settings."""
        return run_pick_place(
            world, arm, node, plan, grasp, self.settle_steps, self.max_steps, self.blocked_distance
        )

    def _home_and(
        self,
        world: Any,
        arm: SimArm,
        node: int,
        target: np.ndarray,
        t0: float,
        failure: str,
        note: str = "",
        *,
        symmetric: bool = False,
    ) -> MoveOutcome:
        """Take the arm home along a planned path (the objects where they are now) and report."""
        arm.release(0)
        checker = self._setup(world)[1]
        arm.free(checker, self.max_steps)
        r = plan_joint_path(
            checker.is_valid, np.clip(arm.q(), LOWER, UPPER), np.asarray(HOME), seed=self.plan.seed
        )
        if r.ok:
            arm.follow(r.path, max_steps=self.max_steps + 4000)
        else:
            note = (note + "; " if note else "") + f"the arm stayed where it was ({r.reason} home)"
        arm.step(120)
        world.scene.settle(240)
        return self._outcome(world, node, target, t0, arm.steps, failure, note, symmetric=symmetric)

    def _outcome(
        self,
        world: Any,
        node: int,
        target: np.ndarray,
        t0: float,
        steps: int,
        failure: str,
        note: str = "",
        *,
        symmetric: bool = False,
    ) -> MoveOutcome:
        """How the move went (:func:`~sgbot.execute.executors.base.judged`)."""
        seconds = time.perf_counter() - t0
        final = world.pose(node)
        return judged(final, target, self.tolerance, seconds, steps, failure, note, symmetric=symmetric)
