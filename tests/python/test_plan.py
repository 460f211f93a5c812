"""The move plan (sgbot.execute.plan): the loop dry-run on rigid clouds, one grasp per move, plan.json.

A tiny generated table (library meshes, seeded noise) is observed once in the simulator; the plan
is made from that observation alone, with a stand-in grasp planner (top-down at the cloud's centre)
so that the plan's bookkeeping is tested apart from grasp planning.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from sgbot.base.transforms import pose_matrix, yaw_of
from sgbot.execute import SimWorld
from sgbot.execute.grasp import Grasp
from sgbot.execute.plan import MovePlan, PlanningWorld, plan_moves, table_from_world
from sgbot.scene.goal import GoalObject, GoalScene
from sgbot.scene.table import TableSpec
from sgbot.sim.camera import table_cameras
from sgbot.sim.objects import ObjectLibrary


def top_down(points, cls, table, *, obstacles=(), place=None, seed=0, num_threads=1, refuse=("plate",)):
    """A stand-in planner: one top-down grasp at the cloud's centre, none for ``refuse`` classes."""
    if cls in refuse:
        return []
    c = points.mean(axis=0)
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])  # approach (z) straight down
    pose[:3, 3] = [c[0], c[1], points[:, 2].max() - 0.01]
    pre = pose.copy()
    pre[2, 3] += 0.1
    return [Grasp(pose, pre, 0.03, 0.9, "top")]


@pytest.fixture(scope="module")
def table_state():
    library = ObjectLibrary(4)
    models = {n: library.get(library.keys(c)[0]) for n, c in {1: "fork", 2: "cup", 3: "plate"}.items()}
    start = {1: (-0.25, -0.2, 0.3), 2: (0.2, -0.15, 0.0), 3: (0.0, 0.15, 0.0)}
    goal = {1: (-0.1, 0.1, 1.57), 2: (0.25, 0.2, 0.0), 3: (0.1, -0.1, 0.0)}
    poses = {n: pose_matrix(x, y, models[n].size[2] / 2 + 0.002, t) for n, (x, y, t) in start.items()}
    cameras = table_cameras(np.random.default_rng(5), views=2, width=320, height=240)
    with SimWorld.from_state(models, poses, cameras, settle_steps=120, noise=True, seed=0) as world:
        observation = world.observe()
        initial = {n: world.pose(n) for n in models}
    objects = {}
    for n, (x, y, t) in goal.items():
        T = pose_matrix(x, y, models[n].size[2] / 2, t)
        pts = models[n].sample_surface(2048, n) @ T[:3, :3].T + T[:3, 3]
        objects[n] = GoalObject(n, models[n].cls, np.r_[models[n].size, T[:3, 3], yaw_of(T[:3, :3])], pts)
    return observation, GoalScene(objects, (), None, "test"), initial, objects


def test_plan_moves_each_object_once_in_the_loops_order_with_places_carried_by_the_motion(table_state):
    observation, goal, initial, goal_objects = table_state
    plan = plan_moves(observation, goal, grasp_planner=lambda *a, **k: top_down(*a, **k, refuse=()))
    # the fork (cutlery goes first) waits: its goal is under the plate, which moves before it
    assert plan.log[0] == "the fork's goal is occupied by the plate"
    assert [m.node for m in plan.moves] == [2, 3, 1] and plan.complete and not plan.unplanned
    for m in plan.moves:
        # the grasp relative to the object is the same before and after the move
        T_goal = pose_matrix(*goal_objects[m.node].box[3:6], goal_objects[m.node].box[6])
        before = np.linalg.inv(initial[m.node]) @ m.grasp
        after = np.linalg.inv(T_goal) @ m.place
        assert np.linalg.norm(before[:2, 3] - after[:2, 3]) < 0.02, m.node
        assert m.place[2, 2] < -0.99 and np.allclose(
            m.pre_place[:3, 3], m.place[:3, 3] + [0, 0, 0.1], atol=1e-6
        )
        assert m.sentence and m.kind == "move" and m.grasp_kind == "top"


def test_an_object_no_grasp_fits_is_reported_and_the_rest_is_planned(table_state):
    observation, goal, _, _ = table_state
    plan = plan_moves(observation, goal, grasp_planner=lambda *a, **k: top_down(*a, **k, refuse=("cup",)))
    assert plan.unplanned == [{"node": 2, "cls": "cup", "reason": "no grasp fits"}]
    assert sorted(m.node for m in plan.moves) == [1, 3] and not plan.complete
    assert any("cup" in line and "no grasp fits" in line for line in plan.log)


def test_a_round_object_no_grasp_fits_is_pushed_in_the_plan(table_state):
    observation, goal, _, goal_objects = table_state
    plan = plan_moves(observation, goal, grasp_planner=top_down)  # no grasp for the plate
    assert plan.unplanned == [] and plan.complete
    (push,) = [m for m in plan.moves if m.node == 3]
    assert push.grasp_kind == "push" and push.width == 0.0 and 0.0 < push.opening <= 0.08
    assert np.allclose(push.pre_grasp[:3, 3], push.grasp[:3, 3] + [0, 0, 0.1], atol=1e-6)
    assert np.allclose(push.pre_place[:3, 3], push.place[:3, 3] + [0, 0, 0.1], atol=1e-6)
    assert abs(push.grasp[2, 3] - push.place[2, 3]) < 1e-9  # a straight push along the table
    # the push carries the plate's centre to its goal (table frame): the hand moves that far and
    # 2 cm more (it starts 2 cm behind the plate)
    shift = push.place[:2, 3] - push.grasp[:2, 3]
    start = observation.objects[3].points
    travel = np.linalg.norm(goal_objects[3].box[3:5] - np.median(start[:, :2], axis=0))
    assert abs(np.linalg.norm(shift) - 0.02 - travel) < 0.02


def test_plan_json_round_trips_and_is_in_the_table_frame(table_state, tmp_path):
    observation, goal, _, _ = table_state
    plan = plan_moves(observation, goal, grasp_planner=lambda *a, **k: top_down(*a, **k, refuse=()))
    doc = json.loads(json.dumps(plan.to_json()))
    assert (doc["frame"], doc["units"], doc["schema"]) == ("table", "m", "sgbot.move_plan")
    keys = {"node", "cls", "grasp", "pre_grasp", "width", "place"}
    assert all(keys <= set(m) and np.asarray(m["grasp"]).shape == (4, 4) for m in doc["moves"])
    back = MovePlan.from_json(doc)
    for a, b in zip(plan.moves, back.moves):
        assert (
            a.node == b.node
            and np.allclose(a.grasp, b.grasp, atol=1e-6)
            and np.allclose(a.place, b.place, atol=1e-6)
        )
    with pytest.raises(ValueError, match="moves\\[0\\].grasp"):
        bad = dict(doc, moves=[dict(doc["moves"][0], grasp=[[1, 0], [0, 1]])])
        MovePlan.from_json(bad)
    with pytest.raises(ValueError, match="sgbot.move_plan"):
        MovePlan.from_json({"moves": []})


def test_table_frame_and_the_planning_world_move_clouds_rigidly(table_state):
    table = TableSpec(length=1.2, width=0.7, height=0.75, cx=0.3, cy=-0.1)
    p = table_from_world(table) @ np.array([0.3, -0.1, 0.75, 1.0])
    assert np.allclose(p[:3], 0.0)
    observation, _, _, _ = table_state
    world = PlanningWorld(observation)
    before = world.points(2).copy()
    T = pose_matrix(0.05, 0.02, 0.0, 0.5)
    world.move(2, T)
    assert np.allclose(world.points(2), before @ T[:3, :3].T + T[:3, 3])
    assert np.allclose(world.observe().objects[2].points, world.points(2))
    assert np.allclose(world.pose(2), T @ PlanningWorld(observation).pose(2))


def test_the_plan_picture_shows_every_move(table_state, tmp_path):
    import cv2

    from sgbot.execute.plan_figure import draw_plan

    observation, goal, _, _ = table_state
    plan = plan_moves(observation, goal, grasp_planner=lambda *a, **k: top_down(*a, **k, refuse=("cup",)))
    path = draw_plan(plan, observation, goal, tmp_path / "plan.png")
    image = cv2.imread(str(path))
    assert image is not None and image.shape[0] > 400 and image.shape[1] > 500
    # the red circle of the cup no grasp fits is drawn
    red = (image[:, :, 2] > 180) & (image[:, :, 1] < 90) & (image[:, :, 0] < 90)
    assert red.sum() > 100


def test_the_plan_command_writes_plan_json_and_png_and_refuses_bad_input(tmp_path, capsys):
    """``sgbot plan`` on a tiny dataset scene (a plate, a fork and a knife): the shipped imagination, the
    real grasp planner; every move's poses are 4 x 4 in the table frame, and the file reads back."""
    from sgbot.cli.main import main
    from sgbot.data import generate_dataset
    from sgbot.data.generate import GenerationConfig

    data = tmp_path / "data"
    config = GenerationConfig(
        scenes=2, test=1, seed=4, width=160, height=120, min_objects=3, max_objects=4, instances=2
    )
    generate_dataset(data, config, progress=False)
    out = tmp_path / "plan"
    code = main(["plan", "--data", str(data), "--scene", "scene_00001", "--out", str(out)])
    assert code in (0, 1)  # 1: a plan with objects left, which the file says
    doc = json.loads((out / "plan.json").read_text())
    plan = MovePlan.from_json(doc)
    assert (doc["frame"], doc["units"]) == ("table", "m") and (out / "plan.png").stat().st_size > 10_000
    assert plan.moves or plan.unplanned
    assert all(m.grasp.shape == (4, 4) and 0 < m.width <= 0.08 for m in plan.moves)
    assert (code == 0) == plan.complete
    printed = capsys.readouterr().out
    assert "wrote" in printed and str(out / "plan.json") in printed
    assert main(["plan", "--out", str(out)]) == 2  # neither a scene nor files
    bad = ["plan", "--data", str(data), "--scene", "scene_00001", "--rgb", "a.png", "--out", str(out)]
    assert main(bad) == 2
    assert "not both" in capsys.readouterr().err
