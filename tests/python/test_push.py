"""What a grasp from behind the table cannot do: a plate pushed to its target by the simulated Panda
(towards and away from the robot), the push's geometry (the hand's frame, the circle through a partial
rim), the verdicts where a push cannot be made (a neighbour on the way, a class that is not round),
a box wider than the hand pushed onto the parking shelf, and a move out of reach from behind the
table made with the base driven to its front."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sgbot.base.transforms import pose_matrix, yaw_of
from sgbot.execute import PickPlaceExecutor, SimWorld
from sgbot.execute.executors.push import PUSH_CLASSES, PushSettings, _legs, push_pose, round_centre
from sgbot.execute.executors.push_geometry import box_outline, fence_for, push_way
from sgbot.scene.table import DEFAULT_TABLE


def _model(library, cls, index=0):
    return library.get(library.keys(cls)[index])


def _pose(model, x, y, yaw=0.0):
    return pose_matrix(x, y, model.size[2] / 2 + 0.002, yaw)


def _shift(dx, dy):
    T = np.eye(4)
    T[:2, 3] = (dx, dy)
    return T


def test_the_push_frame_leans_along_the_push_with_the_closing_line_square_to_it():
    for heading in np.linspace(-math.pi, math.pi, 7):
        d = np.array([math.cos(heading), math.sin(heading), 0.0])
        for tilt in (0.0, 25.0, 45.0):
            R = push_pose(d, tilt)
            assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
            z, y = R[:, 2], R[:, 1]
            assert z[2] == pytest.approx(-math.cos(math.radians(tilt)))  # down, leaning by ``tilt``
            assert z[:2] @ d[:2] == pytest.approx(math.sin(math.radians(tilt)))  # forward
            assert abs(y @ d) < 1e-12 and abs(y[2]) < 1e-12  # the closing line: level, square to it


def test_the_centre_of_a_rim_seen_from_one_side_is_its_circle():
    rng = np.random.default_rng(0)
    phi = rng.uniform(-0.3 * math.pi, 0.6 * math.pi, 400)  # a third of the rim seen, nothing behind
    r = rng.uniform(0.10, 0.12, 400)
    rim = np.column_stack([0.3 + r * np.cos(phi), -0.1 + r * np.sin(phi), 0.02 + rng.normal(0, 0.001, 400)])
    floor = np.column_stack(
        [0.3 + rng.uniform(0, 0.05, 300), -0.1 + rng.uniform(0, 0.05, 300), np.full(300, 0.005)]
    )
    centre = round_centre(np.vstack([rim, floor]))
    assert np.linalg.norm(centre - (0.3, -0.1)) < 0.005


@pytest.mark.parametrize("shift", [(0.1, 0.0), (-0.1, 0.0), (0.0, -0.08)])
def test_a_plate_no_grasp_takes_is_pushed_to_its_target(library, cameras, shift):
    plate = _model(library, "plate")
    with SimWorld.from_state({1: plate}, {1: _pose(plate, 0.0, 0.05)}, cameras, settle_steps=120) as world:
        start = world.pose(1)
        obs = world.observe()
        T = _shift(*shift)
        out = PickPlaceExecutor().move(world, 1, T, observation=obs.objects[1])
        final, target = world.pose(1), T @ start
        assert out.success and "pushed" in out.message, out.message
        assert np.linalg.norm(final[:2, 3] - target[:2, 3]) < 0.015
        assert final[2, 2] > math.cos(math.radians(10.0))  # still flat on the table


def test_a_push_with_a_neighbour_on_the_way_is_refused_and_nothing_moves(library, cameras):
    plate, can = _model(library, "plate"), _model(library, "can")
    poses = {1: _pose(plate, -0.15, 0.05), 2: _pose(can, 0.12, 0.05)}
    with SimWorld.from_state({1: plate, 2: can}, poses, cameras, settle_steps=120) as world:
        before = {n: world.pose(n) for n in (1, 2)}
        obs = world.observe()
        out = PickPlaceExecutor(grasps="top").move(world, 1, _shift(0.25, 0.0), observation=obs.objects[1])
        assert not out.success and "no push either: the way is blocked" in out.message, out.message
        for n in (1, 2):
            assert np.linalg.norm(world.pose(n)[:3, 3] - before[n][:3, 3]) < 0.005


def test_only_round_objects_are_pushed():
    assert {"plate", "can", "bowl"} == set(PUSH_CLASSES)
    assert not {"box", "knife", "teapot", "cup"} & PUSH_CLASSES  # their yaw has a goal


def test_a_round_object_that_slipped_out_of_a_grasp_is_pushed_at_once_and_after(library, cameras):
    can = _model(library, "can")
    with SimWorld.from_state({1: can}, {1: _pose(can, 0.0, 0.05)}, cameras, settle_steps=120) as world:
        ex = PickPlaceExecutor()
        slips = []

        def slipping(world, arm, node, plan, grasp):  # the grasp holds nothing: as a plate's rim may
            slips.append(grasp.kind)
            return "the object slipped (lifted 0.0 cm)", False

        ex._execute = slipping
        start = world.pose(1)
        obs = world.observe()
        first = ex.move(world, 1, _shift(0.08, 0.0), observation=obs.objects[1])
        assert slips and first.success, first.message
        assert "slipped" in first.message and "pushed instead (1 push)" in first.message, first.message
        assert np.linalg.norm(world.pose(1)[:2, 3] - (start[:2, 3] + (0.08, 0.0))) < 0.015
        start = world.pose(1)
        obs = world.observe()
        second = ex.move(world, 1, _shift(-0.08, 0.0), observation=obs.objects[1])
        assert len(slips) == 1, "no grasp is tried again"
        assert second.success and "pushed" in second.message, second.message
        assert np.linalg.norm(world.pose(1)[:2, 3] - (start[:2, 3] + (-0.08, 0.0))) < 0.015


def test_a_move_out_of_reach_from_behind_the_table_is_made_from_its_front(library, cameras):
    knife = _model(library, "knife")
    start, goal = (0.3, -0.33, 0.4), (0.15, -0.3, 1.2)  # by the front edge: 0.8 m from the back
    outcomes = {}
    for mobile in (False, True):
        pose = pose_matrix(start[0], start[1], knife.size[2] / 2 + 0.002, start[2])
        with SimWorld.from_state({1: knife}, {1: pose}, cameras, settle_steps=120) as world:
            rest = world.pose(1)
            T = pose_matrix(0.0, 0.0, 0.0, goal[2] - start[2])
            T[:3, 3] = np.array([goal[0], goal[1], rest[2, 3]]) - T[:3, :3] @ rest[:3, 3]
            obs = world.observe()
            ex = PickPlaceExecutor(mobile=mobile)
            out = ex.move(world, 1, T, observation=obs.objects[1])
            outcomes[mobile] = out
            # the base is back behind the table after the move
            position, _ = world.scene._p.getBasePositionAndOrientation(
                ex._arm.body, physicsClientId=world.scene.client
            )
            assert position[1] > world.table.ymax
    assert not outcomes[False].success and "out of reach" in outcomes[False].message
    assert outcomes[True].success and outcomes[True].message.startswith("from the front"), outcomes[
        True
    ].message
    assert outcomes[True].position_error < 0.03


def test_a_push_goes_round_a_neighbour_in_two_legs(library, cameras):
    plate, can = _model(library, "plate"), _model(library, "can", 1)
    poses = {1: _pose(plate, -0.25, -0.15), 2: _pose(can, -0.08, 0.08)}  # the can by the diagonal
    goal = np.array([0.2, 0.2])
    with SimWorld.from_state({1: plate, 2: can}, poses, cameras, settle_steps=120) as world:
        can_before = world.pose(2)
        ex = PickPlaceExecutor(grasps="top")  # no grasp fits the plate: pushed
        here = world.pose(1)
        obs = world.observe()
        out = ex.move(world, 1, _shift(*(goal - here[:2, 3])), observation=obs.objects[1])
        # the corner first, then (looking again) the rest, in one move
        assert out.success and "corner of a way round a neighbour, then" in out.message, out.message
        assert np.linalg.norm(world.pose(1)[:2, 3] - goal) < 0.015
        assert np.linalg.norm(world.pose(2)[:3, 3] - can_before[:3, 3]) < 0.005  # not touched
        assert ex._push_only == {1}  # pushed once, pushed on: no grasp is tried on it again


def test_an_object_too_wide_for_the_hand_is_pushed_onto_the_parking_shelf(library, cameras):
    widest = max(library.keys("box"), key=lambda k: min(library.get(k).size[:2]))
    box = library.get(widest)
    assert min(box.size[:2]) > 0.09  # the fixture: wider than the opening every way
    with SimWorld.from_state({1: box}, {1: _pose(box, 0.3, 0.2, 0.3)}, cameras, settle_steps=120) as world:
        x, y = world.parking.slot(0)
        here = world.pose(1)
        obs = world.observe()
        out = PickPlaceExecutor().move(
            world, 1, _shift(x - here[0, 3], y - here[1, 3]), kind="park", observation=obs.objects[1]
        )
        end = world.pose(1)
        assert out.success and "onto the shelf" in out.message, out.message
        x0, x1, y0, y1 = world.parking.extent
        assert x0 < end[0, 3] < x1 and y0 < end[1, 3] < y1 and end[2, 2] > 0.95  # on the shelf, upright
    # the same box moved on the table is pushed to its position, its heading kept,
    # along its short side, its long side and towards the arm (which the outline's back decides:
    # a circle through its corners would start the fingers 1-2 cm too far back, its cloud's rearmost
    # point 1.3 cm too near, and the descent met the box)
    for start, shift in (((0.0, 0.0), (0.1, 0.0)), ((0.0, 0.0), (0.0, 0.1)), ((0.0, 0.1), (0.0, -0.12))):
        yawed = {1: _pose(box, *start, 0.3)}
        with SimWorld.from_state({1: box}, yawed, cameras, settle_steps=120) as world:
            obs, here = world.observe(), world.pose(1)
            out = PickPlaceExecutor().move(world, 1, _shift(*shift), observation=obs.objects[1])
            end = world.pose(1)
            assert out.success and "(turned towards its heading)" in out.message, out.message
            assert np.linalg.norm(end[:2, 3] - here[:2, 3] - shift) < 0.03 and end[2, 2] > 0.95
    # turned 20 deg on its way: the fingertips along its target's back face, square to it, then a
    # look and a push for what is left (scene-free: the same box alone)
    with SimWorld.from_state({1: box}, {1: _pose(box, 0.0, 0.05, 0.3)}, cameras, settle_steps=120) as world:
        obs, here = world.observe(), world.pose(1)
        T = pose_matrix(0.0, 0.0, 0.0, math.radians(20.0))
        T[:3, 3] = here[:3, 3] + (0.1, 0.0, 0.0) - T[:3, :3] @ here[:3, 3]
        out = PickPlaceExecutor().move(world, 1, T, observation=obs.objects[1])
        end, target = world.pose(1), T @ here
        turn = (yaw_of(end[:3, :3]) - yaw_of(target[:3, :3]) + math.pi / 4) % (math.pi / 2) - math.pi / 4
        assert "then 1 more" in out.message or "then 2 more" in out.message, out.message
        assert np.linalg.norm(end[:2, 3] - target[:2, 3]) < 0.02 and abs(math.degrees(turn)) < 6.0
        # the fence turns at most 25 deg from the face as it stands
        d = np.array([1.0, 0.0, 0.0])
        for want, got in ((20.0, 20.0), (40.0, 25.0), (-35.0, -25.0)):
            R = pose_matrix(0.0, 0.0, 0.0, math.radians(want))
            fence = fence_for(obs.objects[1].points, R, d)
            face = math.degrees(math.atan2(fence[1], fence[0])) - math.degrees(0.3) - 90.0
            assert abs((face - got + 45.0) % 90.0 - 45.0) < 2.0, (want, face)
    # the box's rectangle: grown 3 mm, about its centre
    P = box.sample_surface(4000, 1)
    P = P[P[:, 2] > box.size[2] * 0.4]  # the top and the upper sides, as cameras see them
    centre, outline = box_outline(P)
    assert np.allclose(centre, 0.0, atol=0.004)
    assert np.abs(outline).max(axis=0) == pytest.approx(np.asarray(box.size[:2]) / 2 + 0.003, abs=0.004)


def test_only_what_a_push_comes_nearer_to_is_in_its_way():
    # a can (a 4 cm disc, 8 cm tall) pushed 15 cm along +x; a neighbour's wall touching its back
    # (or its side) as it stands is left behind, one ahead of it blocks the straight way
    rng = np.random.default_rng(0)
    a, r = rng.uniform(0, 2 * np.pi, 3000), 0.04 * np.sqrt(rng.uniform(0, 1, 3000))
    can = np.c_[r * np.cos(a), r * np.sin(a), rng.uniform(0.0, 0.08, 3000)]
    wall = np.c_[np.zeros(40), np.linspace(-0.05, 0.05, 40), np.full(40, 0.03)]
    side = np.c_[np.linspace(-0.03, 0.0, 10), np.full(10, 0.043), np.full(10, 0.03)]
    push = _shift(0.15, 0.0)
    for kind in (True, False):  # a round body's disc, a box's outline
        behind = push_way(can, DEFAULT_TABLE, push, [wall + (-0.042, 0.0, 0.0)], 0.005, kind)
        beside = push_way(can, DEFAULT_TABLE, push, [side], 0.005, kind)
        assert not isinstance(behind, str) and not behind[2], behind  # straight, not round a corner
        assert not isinstance(beside, str), beside
        ahead = push_way(can, DEFAULT_TABLE, push, [wall + (0.1, 0.0, 0.0)], 0.005, kind)
        assert isinstance(ahead, str) or ahead[2], ahead  # blocked, or round an L-shaped way


def test_grasp_kinds_take_turns_so_a_cup_whose_handle_is_out_of_reach_gets_its_rim_tried():
    from sgbot.execute.executors.pick_plan import by_kind_in_turn
    from sgbot.execute.grasp import Grasp

    def grasp(kind, score):
        return Grasp(np.eye(4), np.eye(4), 0.01, score, kind)

    ranked = [grasp("handle", 0.95 - 0.01 * k) for k in range(8)] + [
        grasp("rim", 0.8),
        grasp("rim", 0.7),
        grasp("side", 0.5),
    ]
    turns = by_kind_in_turn(ranked, 6)
    assert [g.kind for g in turns] == ["handle", "rim", "side", "handle", "rim", "handle"]
    assert [g.score for g in turns if g.kind == "handle"] == pytest.approx([0.95, 0.94, 0.93])  # best first
    assert by_kind_in_turn([], 6) == [] and len(by_kind_in_turn(ranked, 50)) == len(ranked)
    # one approach at five heights, then from above: the one from above comes second
    tilted = [
        Grasp(pose_matrix(0, 0, 0.01 * k, 0.0), np.eye(4), 0.01, 0.9 - 0.01 * k, "handle") for k in range(5)
    ]
    above = np.eye(4)
    above[:3, :3] = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # the approach (z) turned 90 deg
    ranked = [*tilted, Grasp(above, np.eye(4), 0.01, 0.5, "handle")]
    assert [g.score for g in by_kind_in_turn(ranked, 3)] == pytest.approx([0.9, 0.5, 0.89])


def test_a_box_move_splits_into_legs_along_its_faces_the_longer_first():
    rng = np.random.default_rng(3)
    yaw = math.radians(30.0)
    R = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    local = rng.uniform((-0.07, -0.05), (0.07, 0.05), (800, 2))
    P = np.c_[local @ R.T + (0.0, 0.05), rng.uniform(0.06, 0.07, 800)]  # the top face of a yawed box
    centre = np.array([*box_outline(P)[0], 0.0])
    move = 0.12 * R[:, 0] - 0.05 * R[:, 1]
    legs = _legs(P, DEFAULT_TABLE, centre, centre + [*move, 0.0], [], PushSettings(), True)
    assert len(legs) == 2
    shifts = [leg[1][:2] - leg[0][:2] for leg in legs]
    # along the faces (the rectangle's axes, fitted to the cloud), the longer first; together, the move
    assert np.allclose(shifts[0], 0.12 * R[:, 0], atol=0.003) and np.allclose(
        shifts[1], -0.05 * R[:, 1], atol=0.003
    )
    assert abs(float(shifts[0] @ shifts[1])) < 1e-9 and np.allclose(shifts[0] + shifts[1], move, atol=1e-9)
    # a leg of 1 cm or less is none
    assert (
        len(
            _legs(
                P,
                DEFAULT_TABLE,
                centre,
                centre + [*(0.12 * R[:, 0] + 0.005 * R[:, 1]), 0.0],
                [],
                PushSettings(),
                True,
            )
        )
        == 1
    )
