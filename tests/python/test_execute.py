"""Execution: matching, the occupancy-ordered move loop on hand-made layouts, and the executors."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import sgbot
import sgbot.execute
from sgbot.base.transforms import pose_matrix, rotation_angle, tilt_of, wrap_angle, yaw_of
from sgbot.data.generate import GenerationConfig, generate_scene
from sgbot.execute import (
    DEFAULT_EXECUTOR,
    EXECUTORS,
    ExecutionConfig,
    Executor,
    OracleExecutor,
    ParkingArea,
    PickPlaceExecutor,
    SimWorld,
    World,
    make_executor,
    match_objects,
    rearrange,
)
from sgbot.execute.executors import MoveOutcome
from sgbot.execute.executors.pick_plan import RELEASE_MARGIN, RELEASE_SLACK
from sgbot.execute.outcomes import Bookkeeping, after_move
from sgbot.execute.records import Decision, ObjectStatus
from sgbot.execute.sentences import Names
from sgbot.native.kdtree import KDTree
from sgbot.pipeline import goalscene_from_state
from sgbot.scene.goal import GoalObject, GoalScene
from sgbot.scene.table import DEFAULT_TABLE

PYTHON_DIR = Path(__file__).resolve().parents[2] / "python"


def _model(library, cls, index=0):
    return library.get(library.keys(cls)[index])


def _pose(model, x, y, yaw=0.0):
    return pose_matrix(x, y, model.size[2] / 2 + 0.002, yaw)


def _goal(models, goal_poses, removed=()):
    objects = {}
    for n, T in goal_poses.items():
        m = models[n]
        pts = m.sample_surface(1500, n) @ T[:3, :3].T + T[:3, 3]
        box = np.r_[m.size, T[:3, 3], yaw_of(T[:3, :3])]
        objects[n] = GoalObject(n, m.cls, box, pts)
    return GoalScene(objects, tuple(removed), None, "test")


def _world(models, poses, cameras):
    return SimWorld.from_state(models, poses, cameras, settle_steps=120)


def _xy_error(world, node, T):
    return float(np.linalg.norm(world.pose(node)[:2, 3] - T[:2, 3]))


# ----------------------------------------------------------------------------- matching


def test_matching_an_oracle_goal_recovers_the_true_motion():
    config = GenerationConfig(
        seed=1,
        scenes=3,
        test=0,
        width=160,
        height=120,
        min_objects=6,
        max_objects=8,
        instances=4,
        points=1024,
    )
    g = generate_scene(config, 2)
    goal = goalscene_from_state(g)
    with SimWorld.from_generated(g, noise=True, settle_steps=0) as world:
        obs = world.observe()
        matches = match_objects(obs, goal, ExecutionConfig())
        errors = []
        for n, r in matches.items():
            m = g.objects[n]
            Ti = world.pose(n)
            V = m.sample_surface(500, 1) @ Ti[:3, :3].T + Ti[:3, 3]
            true = g.goal.poses[n] @ np.linalg.inv(Ti)
            # ADD-S: symmetric objects (bowls, cans, plates) have many right answers
            d, _ = KDTree(sgbot.transform_points(true, V)).query(sgbot.transform_points(r.T, V))
            errors.append(float(d.mean()))
    assert len(errors) >= 4
    assert np.mean(np.array(errors) < 0.015) >= 0.8, errors
    assert all(
        abs(r.T[2, 0]) < 1e-9 and abs(r.T[2, 1]) < 1e-9 for r in matches.values()
    )  # upright projection


# ----------------------------------------------------------------------------- the planner on hand-made layouts


def test_the_first_observation_given_is_the_grasping_executors_obstacles(library, cameras):
    # the evaluation hands the loop the observation of the dataset's stored frames: the first move's
    # grasps were planned with no obstacles at all (a spoon set down beside a bowl hit it)
    can, box = _model(library, "can"), _model(library, "box", 0)
    models = {1: can, 2: box}
    start = {1: _pose(can, -0.25, 0.0), 2: _pose(box, 0.1, 0.05, 0.3)}
    with _world(models, start, cameras) as world:
        obs = world.observe_frames(world.frames())
        assert world.last_observation is obs and sorted(obs.objects) == [1, 2]
        world.last_observation = None  # an observation made elsewhere (sgbot.observe)
        rearrange(world, _goal(models, start), observation=obs, config=ExecutionConfig(max_moves=0))
        assert world.last_observation is obs


def test_a_blocked_goal_waits_for_its_blocker(library, cameras):
    # the box (13 x 7 cm) is the anchor (the largest object; no graph): it moves last unless it blocks
    can, box = _model(library, "can"), _model(library, "box", 0)
    models = {1: can, 2: box}
    start = {1: _pose(can, -0.25, 0.0), 2: _pose(box, 0.1, 0.05, 0.3)}
    goals = {1: _pose(can, 0.1, 0.05), 2: _pose(box, 0.3, -0.15, 0.3)}
    with _world(models, start, cameras) as world:
        result = rearrange(world, _goal(models, goals))
        assert result.complete, result.log
        assert [s.node for s in result.steps] == [2, 1]
        first = result.steps[0]
        assert first.skipped and first.skipped[0].node == 1 and first.skipped[0].blocked_by == (2,)
        assert "the can's goal is occupied by the box" in result.log
        assert result.steps[1].verdict.free
        for n in models:
            assert _xy_error(world, n, goals[n]) < 0.015


class _BlindAtGoal:
    """The simulator's masks, except that ``node`` is not seen once it stands within 3 cm of ``xy``
    (a segmenter that misses a small object at its new place)."""

    def __init__(self, inner, world, node, xy):
        self.inner, self.world, self.node, self.xy = inner, world, node, np.asarray(xy)
        self.stable_ids = True

    def segment(self, frame):
        found = self.inner.segment(frame)
        if np.linalg.norm(self.world.pose(self.node)[:2, 3] - self.xy) < 0.03:
            found.pop(self.node, None)
        return found


def test_an_object_the_segmenter_misses_after_a_good_move_counts_as_placed(library, cameras):
    fork, can = _model(library, "fork"), _model(library, "can")
    models = {1: fork, 2: can}
    start = {1: _pose(fork, -0.25, -0.1), 2: _pose(can, 0.2, 0.1)}
    goals = {1: _pose(fork, 0.0, -0.15, 1.0), 2: _pose(can, 0.25, -0.1)}
    with _world(models, start, cameras) as world:
        world.use_segmenter(_BlindAtGoal(world.segmenter, world, 1, goals[1][:2, 3]))
        result = rearrange(world, _goal(models, goals))
        assert "the fork is not visible after the move; the executor reports it at its target" in result.log
        assert result.complete and result.status[1].state == "placed", result.log
        assert _xy_error(world, 1, goals[1]) < 0.015


def test_a_swap_deadlock_is_broken_by_a_temporary_move(library, cameras):
    can, box = _model(library, "can"), _model(library, "box", 0)
    models = {1: can, 2: box}
    start = {1: _pose(can, -0.1, 0.0), 2: _pose(box, 0.15, 0.0)}
    goals = {1: _pose(can, 0.15, 0.0), 2: _pose(box, -0.1, 0.0)}
    with _world(models, start, cameras) as world:
        result = rearrange(world, _goal(models, goals))
        assert result.complete, result.log
        actions = [(s.node, s.action) for s in result.steps]
        assert actions[0][1] == "temporary" and len(actions) == 3, actions
        assert "out of the way" in result.steps[0].sentence
        for n in models:
            assert _xy_error(world, n, goals[n]) < 0.015


def test_an_obstacle_is_parked_off_the_table(library, cameras):
    can, obstacle = _model(library, "can"), _model(library, "obstacle")
    models = {1: can, 2: obstacle}
    start = {1: _pose(can, -0.25, 0.1), 2: _pose(obstacle, 0.1, 0.0)}
    goals = {1: _pose(can, 0.1, 0.0)}
    with _world(models, start, cameras) as world:
        result = rearrange(world, _goal(models, goals, removed=(2,)))
        assert result.complete, result.log
        assert result.status[2].state == "parked" and result.status[1].state == "placed"
        assert world.pose(2)[0, 3] > world.table.xmax  # on the parking shelf
        assert any("off the table" in line for line in result.log)
        assert _xy_error(world, 1, goals[1]) < 0.015


def test_a_goal_taken_by_a_placed_object_is_reported(library, cameras):
    can, box = _model(library, "can"), _model(library, "box", 1)
    models = {1: can, 2: box}
    start = {1: _pose(can, -0.25, 0.0), 2: _pose(box, 0.1, 0.05)}
    goals = {1: _pose(can, 0.1, 0.05), 2: start[2]}  # the box is already at its goal, on the can's
    with _world(models, start, cameras) as world:
        result = rearrange(world, _goal(models, goals))
        assert not result.complete and result.moves == 0
        assert result.blocked == {1: (2,)}
        assert "would collide with the box" in result.reason
        assert result.status[2].state == "placed"


def test_errors_for_an_empty_table_an_unknown_object_and_an_unreachable_goal(library, cameras):
    can, box = _model(library, "can"), _model(library, "box", 1)
    models = {1: can, 2: box}
    start = {1: _pose(can, -0.2, 0.0), 2: _pose(box, 0.2, 0.0)}
    with _world(models, start, cameras) as world:
        with pytest.raises(ValueError, match="no goal"):
            rearrange(world, _goal(models, {1: _pose(can, 0.0, 0.2)}))
        with pytest.raises(ValueError, match="unreachable"):
            rearrange(world, _goal(models, {1: _pose(can, 0.9, 0.2), 2: start[2]}))
        obs = world.observe()
        result = rearrange(
            world, _goal(models, {1: _pose(can, 0.0, 0.2)}), config=ExecutionConfig(unknown="park")
        )
        assert result.status[2].state == "parked"
        obs.objects.clear()
        with pytest.raises(ValueError, match="no objects were observed"):
            rearrange(world, _goal(models, {1: start[1]}), observation=obs)
    with pytest.raises(ValueError, match="sigma"):
        ExecutionConfig(sigma=0.0)


# ----------------------------------------------------------------------------- executors


def test_a_sim_world_is_a_world(library, cameras):
    box = _model(library, "box", 1)
    with _world({1: box}, {1: _pose(box, -0.1, 0.0)}, cameras) as world:
        assert isinstance(world, World)
    assert not isinstance(object(), World)


def test_oracle_executor_puts_an_object_within_1cm_of_its_target(library, cameras):
    box = _model(library, "box", 1)
    with _world({1: box}, {1: _pose(box, -0.1, 0.0)}, cameras) as world:
        ex = OracleExecutor()
        assert (ex.lift, ex.steps, ex.timestep) == (0.05, 2000, 1.0 / 960.0)
        assert ex.steps * ex.timestep == pytest.approx(1000 / 480)  # the authors' settle time
        T = pose_matrix(0.2, 0.1, 0.0, 0.5)
        T[:3, 3] -= T[:3, :3] @ world.pose(1)[:3, 3] - world.pose(1)[:3, 3]  # turn about the object
        target = T @ world.pose(1)
        out = ex.move(world, 1, T)
        assert out.success and out.steps == 2000
        assert np.linalg.norm(world.pose(1)[:3, 3] - target[:3, 3]) < 0.01
        assert out.rotation_error < math.radians(5)
        assert world.scene.timestep == pytest.approx(1.0 / 240.0)
    with pytest.raises(ValueError, match="steps"):
        OracleExecutor(steps=-1)


def test_oracle_executor_refuses_a_target_inside_another_object(library, cameras):
    can, box = _model(library, "can"), _model(library, "box", 1)
    with _world({1: can, 2: box}, {1: _pose(can, -0.2, 0.0), 2: _pose(box, 0.1, 0.0)}, cameras) as world:
        before = world.pose(1)
        T = np.eye(4)
        T[:2, 3] = world.pose(2)[:2, 3] - before[:2, 3]
        out = OracleExecutor().move(world, 1, T)
        assert not out.success and out.blocked_by == (2,)
        assert np.allclose(world.pose(1), before)


def _has_grasp_planner():
    try:
        from sgbot.execute.grasp import plan_grasps  # noqa: F401
    except ImportError:
        return False
    return True


def _panda_move(library, cameras, cls, index, start_xy_yaw, goal_xy_yaw, **options):
    """Move one object with the Panda on a table of its own: ``(outcome, executor, T_goal, T_final)``."""
    model = _model(library, cls, index)
    with _world({1: model}, {1: _pose(model, *start_xy_yaw)}, cameras) as world:
        rest = world.pose(1)
        # a turn about world z and a shift that put the object's centre at the goal (x, y)
        T = pose_matrix(0.0, 0.0, 0.0, goal_xy_yaw[2] - yaw_of(rest[:3, :3]))
        T[:3, 3] = np.array([*goal_xy_yaw[:2], rest[2, 3]]) - T[:3, :3] @ rest[:3, 3]
        obs = world.observe()
        ex = PickPlaceExecutor(**options)
        out = ex.move(world, 1, T, observation=obs.objects[1])
        return out, ex, T @ rest, world.pose(1)


def _within(target, final, metres=0.02, degrees=15.0):
    return (
        np.linalg.norm(final[:3, 3] - target[:3, 3]) < metres
        and abs(wrap_angle(yaw_of(final[:3, :3]) - yaw_of(target[:3, :3]))) < math.radians(degrees)
        and tilt_of(final) < math.radians(degrees)
    )


def test_pick_place_moves_an_easy_object(library, cameras):
    out, ex, target, final = _panda_move(
        library, cameras, "box", 1, (0.0, 0.05, 0.3), (-0.09, 0.18, 1.4), grasps="top"
    )
    assert out.steps <= ex.max_steps + 8000  # the move, then the way home
    assert out.success, out.message
    assert _within(target, final, 0.03, 25.0)


def test_pick_place_moves_a_knife_top_down_within_2cm_and_15deg(library, cameras):
    out, ex, target, final = _panda_move(library, cameras, "knife", 0, (0.05, 0.05, 0.4), (-0.12, 0.15, 1.2))
    assert out.success, out.message
    assert _within(target, final), (final[:3, 3], target[:3, 3])
    plan = ex.last_plan
    assert plan is not None and plan.width < 0.03
    # it lets go opening just wide enough for the pads to leave it (a knife let go from a few
    # centimetres up, the hand opened wide, tumbled onto a fingertip and was carried off)
    assert plan.release == pytest.approx(plan.width + RELEASE_SLACK)
    # the plan's segments join up: each starts where the last ended
    segments = [plan.to_pre_grasp, plan.approach, plan.lift, plan.transfer, plan.descent, plan.retreat]
    for a, b in zip(segments[:-1], segments[1:]):
        assert np.allclose(a[-1], b[0], atol=1e-9)


@pytest.mark.skipif(not _has_grasp_planner(), reason="sgbot.execute.grasp.plan_grasps is not installed yet")
@pytest.mark.parametrize(
    "cls, start, goal, kind",
    [
        ("bowl", (0.05, 0.02, 0.3), (-0.1, 0.15, 0.9), "rim"),
        ("pitcher", (0.05, 0.0, 0.3), (-0.1, 0.15, 0.0), "handle"),  # its handle in view, facing -x
    ],
)
def test_pick_place_moves_a_rim_and_a_handle_object(library, cameras, cls, start, goal, kind):
    out, ex, target, final = _panda_move(library, cameras, cls, 0, start, goal)
    assert out.success, out.message
    assert _within(target, final), out.message
    assert ex.last_plan.grasp.kind == kind
    if kind == "rim":  # it lets go of a rim opening wide (pads 6 mm from the wall drag a bowl up)
        room = min(ex.last_plan.grasp.opening, ex.last_plan.grasp.release)
        assert ex.last_plan.release == pytest.approx(room - RELEASE_MARGIN)


def test_pick_place_reports_an_unreachable_goal_and_leaves_the_object(library, cameras):
    out, ex, target, final = _panda_move(
        library, cameras, "box", 1, (0.0, 0.05, 0.3), (0.0, -1.3, 0.0), grasps="top"
    )
    assert not out.success and out.retry
    # tried from every side the mobile base drives to, each try with its reason
    assert out.message.startswith("from behind: no grasp could be planned: grasp 1 (top")
    assert out.message.count("; from the front") == 3  # the nearest three of the other stations
    assert out.message.count(": no grasp could be planned: grasp 1 (top") == 4
    assert "pre-place out of reach" in out.message and "flipped" in out.message
    assert np.linalg.norm(final[:2, 3] - np.array([0.0, 0.05])) < 0.01


def test_pick_place_reports_an_object_too_wide_for_the_gripper(library, cameras):
    plate = _model(library, "plate")
    with _world({1: plate}, {1: _pose(plate, 0.0, 0.05)}, cameras) as world:
        before = world.pose(1)
        obs = world.observe()
        T = np.eye(4)
        T[0, 3] = 0.1
        out = PickPlaceExecutor(grasps="top", pushes=False).move(world, 1, T, observation=obs.objects[1])
        assert not out.success and "too wide" in out.message and not out.retry
        assert np.linalg.norm(world.pose(1)[:3, 3] - before[:3, 3]) < 0.005
    with pytest.raises(ValueError, match="grasps"):
        PickPlaceExecutor(grasps="antipodal")


def test_a_placed_object_that_is_pushed_away_is_moved_again(library, cameras):
    class Clumsy:
        """The oracle, but its second move knocks the first object it moved 10 cm aside."""

        name = "clumsy"

        def __init__(self):
            self.inner, self.calls, self.first = OracleExecutor(), 0, None

        def move(self, world, node, T_delta, **kwargs):
            self.calls += 1
            out = self.inner.move(world, node, T_delta, **kwargs)
            if self.calls == 1:
                self.first = node
            elif self.calls == 2:
                T = world.pose(self.first)
                T[0, 3] += 0.1
                world.set_pose(self.first, T)
                world.scene.settle(240)
            return out

    can, box = _model(library, "can"), _model(library, "box", 1)
    models = {1: can, 2: box}
    start = {1: _pose(can, -0.3, -0.1), 2: _pose(box, 0.3, 0.2)}
    goals = {1: _pose(can, -0.1, 0.1), 2: _pose(box, 0.1, -0.15)}
    clumsy = Clumsy()
    assert isinstance(clumsy, Executor)
    with _world(models, start, cameras) as world:
        result = rearrange(world, _goal(models, goals), executor=clumsy)
        assert result.complete, result.log
        assert any("pushed away" in line for line in result.log)
        assert result.moves == 3 and result.steps[2].node == clumsy.first
        for n in models:
            assert _xy_error(world, n, goals[n]) < 0.015


def test_an_object_whose_move_could_not_be_planned_waits_until_another_has_moved(library, cameras):
    class FirstTryUnplanned:
        """The oracle, but the first move it is asked for cannot be planned (nothing moves)."""

        name = "first-try-unplanned"

        def __init__(self):
            self.inner, self.calls = OracleExecutor(), []

        def move(self, world, node, T_delta, **kwargs):
            self.calls.append(node)
            if len(self.calls) == 1:
                here = world.pose(node)
                return MoveOutcome(False, T_delta @ here, here, 0.1, 0.0, 0, 0.0, "no grasp could be planned")
            return self.inner.move(world, node, T_delta, **kwargs)

    can, box = _model(library, "can"), _model(library, "box", 1)
    models = {1: can, 2: box}
    start = {1: _pose(can, -0.3, -0.1), 2: _pose(box, 0.3, 0.2)}
    goals = {1: _pose(can, -0.1, 0.1), 2: _pose(box, 0.1, -0.15)}
    executor = FirstTryUnplanned()
    with _world(models, start, cameras) as world:
        result = rearrange(world, _goal(models, goals), executor=executor)
    first, *rest = executor.calls
    # the other object goes next (the scene as it stood would fail the same way), then the first again
    assert result.complete and rest == [3 - first, first], (executor.calls, result.log)
    assert result.status[first].attempts == 1


def test_an_object_that_only_its_neighbours_leave_no_grasp_is_tried_again_later(library, cameras):
    teapot = _model(library, "teapot", 2)  # its handle on +x, seen by the two cameras
    executor = PickPlaceExecutor()
    with _world({1: teapot}, {1: _pose(teapot, -0.1, 0.0)}, cameras) as world:
        obs = world.observe()
        P = obs.objects[1].points
        grasps, _ = executor.grasp_candidates(world, 1, P, "teapot")
        assert grasps and {g.kind for g in grasps} == {"handle"} and not executor.last_crowded
        # a neighbour's wall 1.5 cm beyond the handle, taller than the hand can pass over
        rng = np.random.default_rng(0)
        u = rng.uniform(size=(3000, 3))
        wall = np.column_stack(
            [P[:, 0].max() + 0.015 + 0.02 * u[:, 0], 0.24 * u[:, 1] - 0.12, 0.25 * u[:, 2]]
        )
        world.last_observation = SimpleNamespace(objects={1: obs.objects[1], 2: SimpleNamespace(points=wall)})
        grasps, why = executor.grasp_candidates(world, 1, P, "teapot")
        assert not grasps and "no grasp fits" in why and executor.last_crowded
        far = P.max(axis=0) + 0.3  # a wide object nothing can take: not for its neighbours
        assert not executor.grasp_candidates(world, 1, np.vstack([P, far, far - 0.01]), "teapot")[0]
        assert not executor.last_crowded


def test_after_move_gives_up_what_cannot_be_retried_and_lets_the_rest_wait():
    config, here = ExecutionConfig(), np.eye(4)
    for retry, steps, state, waits in (
        (False, 0, "failed", False),
        (True, 0, "pending", True),
        (True, 50, "pending", False),
    ):
        book, s = Bookkeeping(waiting={9: "before"}), ObjectStatus(1, "cup", "goal")
        out = MoveOutcome(False, here, here, 0.1, 0.0, steps, 0.0, "no grasp", retry=retry)
        after_move(Decision("move", 1, here), s, out, False, config, book)
        assert s.state == state and (1 in book.waiting) == waits
        assert (9 in book.waiting) == (steps == 0), "whatever waited may fit once something moved"
    book, s = Bookkeeping(waiting={9: "before"}), ObjectStatus(1, "cup", "goal")
    after_move(
        Decision("move", 1, here), s, MoveOutcome(True, here, here, 0.0, 0.0, 0, 0.0), False, config, book
    )
    assert not book.waiting and book.pending_after == {1: "move"}


def test_the_executor_is_given_the_imagined_shape_where_the_object_stands(library, cameras):
    class Recording:
        name = "recording"

        def __init__(self):
            self.inner, self.seen = OracleExecutor(), []

        def move(self, world, node, T_delta, **kwargs):
            self.seen.append((node, world.pose(node), kwargs.get("shape")))
            return self.inner.move(world, node, T_delta, **kwargs)

    cup = _model(library, "cup")
    start, goal = {1: _pose(cup, -0.2, -0.1, 0.5)}, {1: _pose(cup, 0.1, 0.15, 2.0)}
    recording = Recording()
    with _world({1: cup}, start, cameras) as world:
        goal_scene = _goal({1: cup}, goal)
        assert rearrange(world, goal_scene, executor=recording).complete
    node, pose, shape = recording.seen[0]
    assert node == 1 and shape is not None and shape.shape == goal_scene.objects[1].points.shape
    # the goal cloud carried back to the cup where it stood: its centre is the cup's, not the goal's
    assert np.linalg.norm(shape.mean(axis=0)[:2] - pose[:2, 3]) < 0.02


# ----------------------------------------------------------------------------- the package


def test_importing_the_execution_stage_loads_neither_the_compiled_core_nor_pybullet():
    code = (
        "import sys, sgbot.execute, sgbot.execute.config\n"
        "from sgbot.execute import ExecutionConfig\n"
        "assert ExecutionConfig.max_moves == 40\n"
        "heavy = [m for m in ('sgbot._core', 'pybullet', 'torch', 'ompl') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    env = {**os.environ, "PYTHONPATH": str(PYTHON_DIR)}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_the_public_names_resolve_and_the_executor_names_are_one_list():
    for name in sgbot.execute.__all__:
        assert getattr(sgbot.execute, name) is not None, name
    assert set(sgbot.execute.__all__) == set(sgbot.execute._EXPORTS)
    assert tuple(EXECUTORS) == ("oracle", "pick_place") and DEFAULT_EXECUTOR in EXECUTORS
    assert isinstance(make_executor("pick_place"), PickPlaceExecutor)
    assert isinstance(make_executor(DEFAULT_EXECUTOR), OracleExecutor)
    with pytest.raises(ValueError, match="expected one of oracle, pick_place, got 'teleport'"):
        make_executor("teleport")
    with pytest.raises(AttributeError):
        sgbot.execute.rotation_angle  # noqa: B018  (a base helper now: sgbot.base.transforms)


def test_settings_are_checked_with_one_message_per_field():
    assert ExecutionConfig().max_moves == 40
    for field, value, message in [
        ("max_moves", -1, "max_moves: expected an int >= 0, got -1"),
        ("max_moves", True, "max_moves: expected an int >= 0, got True"),
        ("max_attempts", 0, "max_attempts: expected an int >= 1, got 0"),
        ("match_points", 2.5, "match_points: expected an int >= 0, got 2.5"),
        ("unknown", "drop", "unknown: expected 'error', 'park' or 'ignore'"),
        ("seeds", "yaw7", "seeds must be one of"),
    ]:
        with pytest.raises(ValueError, match=message):
            ExecutionConfig(**{field: value})
    with pytest.raises(ValueError, match="steps: expected an int >= 0, got -1"):
        OracleExecutor(steps=-1)
    shelf = ParkingArea.beside(DEFAULT_TABLE)
    assert shelf.slots == 6 and shelf.extent[0] == pytest.approx(DEFAULT_TABLE.xmax + 0.02)
    with pytest.raises(ValueError, match="slot index"):
        shelf.slot(6)


def test_angle_helpers_and_names():
    R = pose_matrix(0.0, 0.0, 0.0, 2.5)[:3, :3]
    assert rotation_angle(R) == pytest.approx(2.5) and tilt_of(R) == 0.0
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    flip = np.diag([1.0, -1.0, -1.0])
    assert tilt_of(flip) == pytest.approx(math.pi) and rotation_angle(flip) == pytest.approx(math.pi)
    names = Names({1: "cup", 2: "cup", 3: "fork"})
    assert names(1) == "the cup #1" and names(3) == "the fork" and names(9) == "the object"
    assert names.join([1, 2, 3]) == "the cup #1, the cup #2 and the fork"


def test_an_executor_refuses_a_node_the_simulation_does_not_hold():

    from sgbot.execute.executors import OracleExecutor

    world = SimpleNamespace(scene=SimpleNamespace(objects={1: object()}))  # a segmenter saw a node 5 as well
    out = OracleExecutor().move(world, 5, np.eye(4))
    assert not out.success and not out.retry and "no object 5" in out.message
