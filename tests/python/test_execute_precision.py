"""Precise matching in the loop: a standing object's heading from planar fits, the in-place check
modulo symmetry, a fallen object stood up again, square boxes in the metric.

Every case is small and generated (library meshes on an empty table, seeded sensor noise); each
failed before the change it tests (the half turn accepted as placed, the handle left on the wrong
side, a cup left on its side, a square box's quarter turn counted as an error).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sgbot.base.transforms import pose_matrix, rotation_angle, tilt_of, wrap_angle, yaw_of
from sgbot.evaluation.metrics import final_pose_errors, symmetric_rotation_error
from sgbot.execute import ExecutionConfig, OracleExecutor, SimWorld, match_objects, rearrange
from sgbot.execute.matching import in_place, repeated_turn, symmetric_turn
from sgbot.execute.planar import (
    PlanarFit,
    choose_fit,
    heading_turns,
    planar_refine,
    rivals,
    scan_headings,
    turn_about,
)
from sgbot.execute.visibility import seen_through
from sgbot.native.kdtree import KDTree
from sgbot.observe.observation import MaskCrop
from sgbot.scene.boxes import SQUARE_BOX_TOLERANCE, instance_symmetry
from sgbot.scene.goal import GoalObject, GoalScene
from sgbot.sim.camera import table_cameras

TURN_TOLERANCE = ExecutionConfig().place_tolerance[1]  # 12 degrees


@pytest.fixture(scope="module")
def cameras():
    # the dataset's resolution: at 320 x 240 a cup's handle is a handful of points, and no view
    # can tell its side (then the loop rightly keeps the cup as it stands)
    return table_cameras(np.random.default_rng(5), views=2, width=640, height=480)


def _model(library, cls, index=0):
    return library.get(library.keys(cls)[index])


def _pose(model, x, y, yaw=0.0):
    return pose_matrix(x, y, model.size[2] / 2 + 0.002, yaw)


def _goal(models, goal_poses):
    objects = {}
    for n, T in goal_poses.items():
        m = models[n]
        pts = m.sample_surface(2048, n) @ T[:3, :3].T + T[:3, 3]
        objects[n] = GoalObject(n, m.cls, np.r_[m.size, T[:3, 3], yaw_of(T[:3, :3])], pts)
    return GoalScene(objects, (), None, "test")


def _world(models, poses, cameras, seed=0):
    # the dataset's sensor: 3 mm depth noise
    return SimWorld.from_state(models, poses, cameras, settle_steps=120, noise=True, seed=seed)


def _settled(models, poses, cameras):
    """The poses after the objects settle there (a goal of the dataset is a settled state: cutlery
    rests on its handle and blade, a degree or two off level)."""
    with _world(models, poses, cameras) as world:
        return {n: world.pose(n) for n in models}


def _turned(T, yaw):
    """``T`` turned by ``yaw`` radians about the vertical through its origin."""
    return turn_about(T, yaw, T[:3, 3])


def _turn(world, node, T_goal):
    """The final heading error (radians) of a standing object without symmetry."""
    return rotation_angle(world.pose(node)[:3, :3] @ T_goal[:3, :3].T)


# ----------------------------------------------------------------------------- the loop


def test_a_flipped_knife_is_not_accepted_as_placed(library, cameras):
    # the knife lies on its goal spot turned by a half turn; before, its re-match fitted the goal
    # within the 1.5 mm fit margin and the loop said "already at its goal"
    plate, knife = _model(library, "plate"), _model(library, "knife")
    models = {1: plate, 2: knife}
    goals = _settled(models, {1: _pose(plate, -0.1, 0.0), 2: _pose(knife, 0.12, 0.0, math.pi / 2)}, cameras)
    start = {1: goals[1], 2: _turned(goals[2], math.pi)}
    with _world(models, start, cameras) as world:
        assert _turn(world, 2, goals[2]) > 3.0  # the premise: it starts flipped
        result = rearrange(world, _goal(models, goals))
        assert result.status[2].state == "placed", result.log
        assert any(s.node == 2 and s.action == "move" for s in result.steps), result.log
        assert _turn(world, 2, goals[2]) < TURN_TOLERANCE, result.log


def test_a_cup_with_its_handle_on_the_wrong_side_is_matched_again(library, cameras):
    plate, cup = _model(library, "plate"), _model(library, "cup")
    models = {1: plate, 2: cup}
    goals = _settled(models, {1: _pose(plate, -0.12, 0.0), 2: _pose(cup, 0.12, 0.02)}, cameras)
    start = {1: goals[1], 2: _turned(goals[2], math.pi)}  # the handle to the left instead of the right
    with _world(models, start, cameras) as world:
        result = rearrange(world, _goal(models, goals))
        assert result.status[2].state == "placed", result.log
        assert any(s.node == 2 and s.action == "move" for s in result.steps), result.log
        assert _turn(world, 2, goals[2]) < TURN_TOLERANCE, result.log
        assert np.linalg.norm(world.pose(2)[:2, 3] - goals[2][:2, 3]) < 0.01


@pytest.mark.parametrize("index", [0, 1])
def test_a_cup_whose_handle_was_hidden_at_first_ends_with_it_on_the_right_side(library, cameras, index):
    # the handle points away from both cameras (every heading fits the first view equally); the
    # goal shows it. The first match is a guess; the views after the move must correct it
    plate, cup = _model(library, "plate"), _model(library, "cup", index)
    models = {1: plate, 2: cup}
    start = _settled(models, {1: _pose(plate, -0.15, 0.0), 2: _pose(cup, 0.15, 0.0, math.pi / 2)}, cameras)
    goals = {1: start[1], 2: _settled(models, {1: start[1], 2: _pose(cup, 0.05, 0.16)}, cameras)[2]}
    with _world(models, start, cameras) as world:
        result = rearrange(world, _goal(models, goals))
        assert result.status[2].state == "placed", result.log
        # the handle's side is right; a handle seen from one side leaves a few degrees of doubt
        assert _turn(world, 2, goals[2]) < math.radians(20.0), result.log
        assert np.linalg.norm(world.pose(2)[:2, 3] - goals[2][:2, 3]) < 0.01, result.log


def test_a_cup_lying_on_its_side_is_stood_up_and_placed(library, cameras):
    # before, its match was projected to a turn about z (a yaw-only fit of a lying cup keeps an
    # RMSE under the fallback's 6 mm), so every move left it lying
    plate, cup = _model(library, "plate"), _model(library, "cup")
    models = {1: plate, 2: cup}
    lying = pose_matrix(0.05, -0.12, cup.size[1] / 2 + 0.01, 0.4)
    lying[:3, :3] = lying[:3, :3] @ np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    goals = _settled(models, {1: _pose(plate, -0.12, 0.0), 2: _pose(cup, 0.15, 0.1)}, cameras)
    with _world(models, {1: goals[1], 2: lying}, cameras) as world:
        assert tilt_of(world.pose(2)) > math.radians(60)  # the premise: it lies
        result = rearrange(world, _goal(models, goals))
        assert tilt_of(world.pose(2)) < math.radians(15), result.log
        assert np.linalg.norm(world.pose(2)[:2, 3] - goals[2][:2, 3]) < 0.015, result.log
        assert result.status[2].state == "placed", result.log


def test_cutlery_headings_are_found_where_the_six_dof_search_takes_the_twin(library, cameras):
    # forks, knives and spoons on the table, each matched to a goal elsewhere: the yaw20 search
    # alone converged on the half turn for some of them
    names = ("fork", "knife", "teaspoon", "tablespoon")
    models = {k + 1: _model(library, cls, k % 2) for k, cls in enumerate(names)}
    start = {n: _pose(m, -0.25 + 0.13 * (n - 1), -0.15, 0.5 + 1.3 * n) for n, m in models.items()}
    goals = _settled(
        models, {n: _pose(m, -0.25 + 0.13 * (n - 1), 0.15, 2.0 - 0.9 * n) for n, m in models.items()}, cameras
    )
    errors = []
    for seed in range(3):
        with _world(models, start, cameras, seed=seed) as world:
            matches = match_objects(world.observe(), _goal(models, goals))
            for n, r in matches.items():
                implied = np.asarray(r.T) @ world.pose(n)
                errors.append(rotation_angle(implied[:3, :3] @ goals[n][:3, :3].T))
    assert len(errors) == 3 * len(models)
    assert max(errors) < 0.2, np.round(errors, 2)


def test_the_oracle_drop_does_not_throw_a_light_cup_over(library):
    # dropped from the authors' 5 cm, a cup lands at 1 m/s; integrated at their 1/480 s it sank into
    # the table within a step and the contact impulse tipped it over in some drops
    cup = _model(library, "cup", 1)
    camera = table_cameras(np.random.default_rng(5), views=1, width=64, height=48)

    def toppled(**settle):
        count = 0
        for k in range(8):
            start = {1: pose_matrix(0.0, 0.0, cup.size[2] / 2 + 0.002, 0.3 * k)}
            with SimWorld.from_state({1: cup}, start, camera, settle_steps=120) as world:
                OracleExecutor(**settle).move(world, 1, pose_matrix(0.1 + 0.001 * k, 0.05, 0.0, 0.0))
                count += tilt_of(world.pose(1)) > 0.5
        return count

    assert toppled(steps=1000, timestep=1.0 / 480.0) >= 1  # the premise: the authors' step tips it
    assert toppled() == 0


# ----------------------------------------------------------------------------- the pieces


@pytest.mark.parametrize("cls", ["knife", "cup"])
def test_the_in_place_check_does_not_forgive_a_turn(library, cls):
    # a knife turned end for end, a cup turned about its body's axis (the handle on the other side):
    # seen from above, both fit their goal within the fit margin, which accepted them before
    model = _model(library, cls)
    T_goal = pose_matrix(0.1, 0.0, model.size[2] / 2, 0.3)
    canonical = model.sample_surface(2048, 1)
    axis = np.zeros(3)  # the knife's middle; a cup's body is a circle of diameter w at the -x end
    if cls == "cup":
        axis[0] = canonical[:, 0].min() + model.size[1] / 2
    Q = canonical @ T_goal[:3, :3].T + T_goal[:3, 3]
    seen = model.sample_surface(1000, 2)
    top = seen[seen[:, 2] > 0.0]  # what a camera above sees, with 1 mm of noise
    top = top + np.random.default_rng(0).normal(0.0, 0.001, top.shape)
    flip = turn_about(np.eye(4), math.pi, T_goal[:3, :3] @ axis + T_goal[:3, 3])
    P = top @ T_goal[:3, :3].T + T_goal[:3, 3]
    P = P @ flip[:3, :3].T + flip[:3, 3]  # on the goal spot, turned by a half turn
    T = np.linalg.inv(flip)  # the right match turns it back
    tree = KDTree(Q)
    d_now, d_aligned = (float(tree.query(X)[0].mean()) for X in (P, P @ T[:3, :3].T + T[:3, 3]))
    margin = ExecutionConfig().fit_margin
    assert d_now <= d_aligned + margin  # the premise: the old fit test accepted it
    tol = ExecutionConfig().place_tolerance
    ok, moved = in_place(P, Q, T, tol, margin, symmetry="none")
    assert not ok and moved < tol[0]
    assert in_place(P, Q, np.eye(4), tol, margin, symmetry="none")[0]
    # a bowl turned about its axis has not moved; a box's half turn is the same box
    assert in_place(P, Q, T, tol, margin, symmetry="z")[0]
    if cls == "knife":
        assert in_place(P, Q, T, tol, margin, symmetry="d2")[0]


def test_seen_through_counts_surfaces_the_camera_looked_past():
    # a camera 1 m above a table, looking down; an object's mask covers the image's centre square
    K = np.array([[500.0, 0.0, 80.0], [0.0, 500.0, 60.0], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # optical axis straight down (OpenCV axes)
    T[2, 3] = 1.0
    depth = np.full((120, 160), 1.0, dtype=np.float32)  # the table top, z = 0
    depth[50:70, 70:90] = 0.95  # the object, 5 cm tall, seen in its mask
    frame = type("Frame", (), {"depth": depth, "K": K, "T_world_camera": T})()
    mask = np.zeros((120, 160), dtype=bool)
    mask[50:70, 70:90] = True
    masks = {0: MaskCrop.of(mask)}

    def at(u, v, height):  # the world point seen at pixel (u, v) at this height above the table
        d = 1.0 - height
        return np.array([(u + 0.5 - 80.0) * d / 500.0, -(v + 0.5 - 60.0) * d / 500.0, height])

    on_object = np.array([at(u, v, 0.05) for u in range(72, 88, 4) for v in range(52, 68, 4)])
    in_the_open = np.array([at(u, v, 0.05) for u in (20, 30) for v in (20, 30)])  # where the table was seen
    hidden = np.array([at(u, v, -0.05) for u in (20, 30) for v in (20, 30)])  # under the table top
    assert seen_through(on_object, [frame], masks) == 0.0
    assert seen_through(np.vstack([on_object, in_the_open]), [frame], masks) == pytest.approx(4 / 20)
    assert seen_through(np.vstack([on_object, hidden]), [frame], masks) == 0.0
    # just outside the mask (its outline's mixed pixels) does not count; no pose, no view
    edge = np.array([at(68, 60, 0.05), at(91, 55, 0.05)])
    assert seen_through(edge, [frame], masks) == 0.0
    assert (
        seen_through(in_the_open, [type("Frame", (), {"depth": depth, "K": K, "T_world_camera": None})()], {})
        == 0.0
    )
    with pytest.raises(ValueError, match="points"):
        seen_through(np.zeros((3, 2)), [frame], masks)


def test_a_turn_proposed_again_after_the_move_is_left_to_the_fit_test(library):
    # an imperfect (imagined) cup cloud fits best at one heading relative to the camera, so every
    # view proposes the same turn again: before this, the cup was moved until it failed
    turn = pose_matrix(0.01, 0.0, 0.0, math.radians(78.0))
    again = pose_matrix(0.0, 0.005, 0.0, math.radians(81.0))
    other = pose_matrix(0.0, 0.0, 0.0, math.radians(-40.0))
    tol = ExecutionConfig().place_tolerance
    assert repeated_turn(turn, again, "none", tol[1])
    assert not repeated_turn(turn, other, "none", tol[1])
    assert not repeated_turn(turn, pose_matrix(0.0, 0.0, 0.0, 0.05), "none", tol[1])  # within tolerance
    assert not repeated_turn(turn, again, "z", tol[1])  # a bowl's turns are no turns
    cup = _model(library, "cup")
    Q = cup.sample_surface(2048, 1) + [0.1, 0.0, 0.8]
    T = turn_about(np.eye(4), math.radians(81.0), Q.mean(axis=0))
    back = np.linalg.inv(T)
    P = Q[Q[:, 2] > Q[:, 2].mean()][::2] @ back[:3, :3].T + back[:3, 3]  # T puts it on its goal
    assert not in_place(P, Q, T, tol, 0.05, symmetry="none")[0]
    assert in_place(P, Q, T, tol, 0.05, symmetry="none", forgive_turn=True)[0]  # fits within 5 cm: yes
    assert not in_place(P, Q, T, tol, 0.0, symmetry="none", forgive_turn=True)[0]  # the aligned fits better
    # a repeated turn has its own margin: a cup turned the wrong way is proposed its true error again
    assert not in_place(P, Q, T, tol, 0.05, symmetry="none", forgive_turn=True, turn_margin=0.0)[0]
    assert in_place(P, Q, T, tol, 0.0, symmetry="none", forgive_turn=True, turn_margin=0.05)[0]


def test_symmetric_turns():
    quarter = pose_matrix(0.0, 0.0, 0.0, math.pi / 2)
    half = pose_matrix(0.0, 0.0, 0.0, math.pi)
    assert symmetric_turn(half, "none") == pytest.approx(math.pi)
    assert symmetric_turn(half, "d2") == pytest.approx(0.0, abs=1e-7)
    assert symmetric_turn(quarter, "d2") == pytest.approx(math.pi / 2)
    assert symmetric_turn(quarter, "d4") == pytest.approx(0.0, abs=1e-7)
    tipped = np.eye(4)
    tipped[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
    assert symmetric_turn(half @ tipped, "z") == pytest.approx(math.pi / 2)
    with pytest.raises(ValueError, match="symmetry"):
        symmetric_turn(half, "d3")


def test_planar_refine_recovers_a_turn_and_shift_on_the_table(library):
    cup = _model(library, "cup")
    rng = np.random.default_rng(3)
    Q = cup.sample_surface(2048, 2)
    Q = Q @ pose_matrix(0.1, 0.05, 0.8, 0.2)[:3, :3].T + [0.1, 0.05, 0.8]
    true = pose_matrix(0.012, -0.007, 0.0, 0.15)  # T_goal_current
    P = Q[Q[:, 2] > Q[:, 2].mean()][::3]
    P = (P - true[:3, 3]) @ true[:3, :3] + rng.normal(0.0, 0.001, P.shape)  # true maps P onto Q
    fit = planar_refine(P, KDTree(Q), np.eye(4))
    assert rotation_angle(fit.T[:3, :3] @ true[:3, :3].T) < 0.02
    assert np.linalg.norm(fit.T[:3, 3] - true[:3, 3]) < 0.002
    assert fit.T[2, 3] == 0.0 and tilt_of(fit.T) == 0.0  # z and tilt are the start's
    assert fit.inlier_fraction == 1.0 and fit.score < 4e-6
    with pytest.raises(ValueError, match="T_init"):
        planar_refine(P, KDTree(Q), np.eye(3))


def test_the_heading_scan_leaves_a_converged_wrong_basin(library):
    knife = _model(library, "knife")
    canonical = knife.sample_surface(2048, 4)
    Q = canonical + [0.0, 0.0, 0.75]
    P = canonical[canonical[:, 2] > 0.0][::2] + [0.0, 0.0, 0.75]  # already at the goal
    tree = KDTree(Q)
    twin = planar_refine(P, tree, turn_about(np.eye(4), math.pi, Q.mean(axis=0))).T
    assert rotation_angle(twin[:3, :3]) > 3.0  # the premise: the half turn is a basin of its own
    fits = scan_headings(P, tree, twin, Q.mean(axis=0), heading_turns(10.0))
    assert rotation_angle(fits[0].T[:3, :3]) < 0.05
    assert fits[0].score < fits[-1].score
    assert not rivals(fits, 0.1)  # the blade and the handle single out the heading
    assert len(heading_turns(10.0)) == 36 and heading_turns(90.0) == pytest.approx(
        (0.0, math.pi / 2, math.pi, 3 * math.pi / 2)
    )


def test_choose_fit_prefers_the_earlier_fit_on_a_tie():
    eye = np.eye(4)
    fits = [PlanarFit(eye, 1.02e-5, 1.0), PlanarFit(eye, 1.0e-5, 1.0), PlanarFit(eye, 0.5e-5, 1.0)]
    assert choose_fit(fits, 0.03) == 2
    assert choose_fit(fits[:2], 0.03) == 0
    assert choose_fit(fits[:2], 0.0) == 1
    with pytest.raises(ValueError, match="fits"):
        choose_fit([], 0.03)


def test_rivals_are_other_headings_within_the_band():
    turned = pose_matrix(0.0, 0.0, 0.0, math.radians(40.0))
    near = pose_matrix(0.0, 0.0, 0.0, math.radians(10.0))
    best = PlanarFit(np.eye(4), 1.0e-5, 1.0)
    assert rivals([best, PlanarFit(turned, 1.08e-5, 1.0)], 0.1)
    assert not rivals([best, PlanarFit(turned, 1.2e-5, 1.0)], 0.1)
    assert not rivals([best, PlanarFit(near, 1.01e-5, 1.0)], 0.1)  # the same basin
    with pytest.raises(ValueError, match="fits"):
        rivals([], 0.1)


def test_a_square_box_is_four_fold_symmetric_in_the_metric():
    square = (0.064, 0.064 - SQUARE_BOX_TOLERANCE / 2, 0.08)
    oblong = (0.064, 0.064 - 3 * SQUARE_BOX_TOLERANCE, 0.08)
    assert instance_symmetry("box", square) == "d4"
    assert instance_symmetry("box", oblong) == "d2" and instance_symmetry("box") == "d2"
    assert instance_symmetry("cup", square) == "none" and instance_symmetry("bowl", square) == "z"
    goal = pose_matrix(0.1, 0.2, 0.8, 0.3)
    turned = goal @ pose_matrix(0.0, 0.0, 0.0, math.pi / 2)
    assert final_pose_errors(turned, goal, cls="box", size=square).R_sym == pytest.approx(0.0, abs=1e-7)
    assert final_pose_errors(turned, goal, cls="box", size=oblong).R_sym == pytest.approx(math.pi / 2)
    assert final_pose_errors(turned, goal, cls="box").R_sym == pytest.approx(math.pi / 2)
    upside_down = turned.copy()
    upside_down[:3, :3] = turned[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    assert symmetric_rotation_error(upside_down, goal, "box", square) == pytest.approx(0.0, abs=1e-7)
    assert symmetric_rotation_error(upside_down, goal, "d4") == pytest.approx(0.0, abs=1e-7)
    assert wrap_angle(yaw_of(turned[:3, :3]) - yaw_of(goal[:3, :3])) == pytest.approx(math.pi / 2)
