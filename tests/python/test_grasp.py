"""Grasp planning on small generated clouds: every class gets a grasp of its kind that fits the
Panda's opening, holds the cloud between its pads with opposed normals, and touches nothing else --
checked here by brute force, independent of the C++ check."""

from __future__ import annotations

import numpy as np
import pytest

from sgbot.execute.grasp import GRASP_KINDS, Grasp, plan_grasps
from sgbot.execute.grasp.gripper import PANDA_HAND
from sgbot.execute.grasp.plan import SURFACE_NOISE, completed_by
from sgbot.native.geometry import voxel_downsample
from sgbot.scene.table import TableSpec
from sgbot.sim.shapes import GENERATORS

TABLE = TableSpec(height=0.0)


def sample_mesh(meshes, count: int, rng: np.random.Generator) -> np.ndarray:
    """Area-weighted points on the meshes' triangles, 0.5 mm noise, on a 3 mm voxel grid."""
    tris = np.concatenate([m.vertices[m.faces] for m in meshes])
    area = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    pick = rng.choice(len(tris), size=count, p=area / area.sum())
    a, b = rng.random((2, count, 1))
    flip = a + b > 1
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    t = tris[pick]
    P = t[:, 0] + a * (t[:, 1] - t[:, 0]) + b * (t[:, 2] - t[:, 0])
    return voxel_downsample(P + rng.normal(0, 0.0005, P.shape), 0.003)


def library_object(cls: str, seed: int = 0, count: int = 20000) -> tuple[np.ndarray, dict]:
    """A procedural object of ``cls`` standing (or lying) on the table at the origin."""
    rng = np.random.default_rng(seed)
    meshes, _, params, _ = GENERATORS[cls](rng)
    P = sample_mesh(meshes, count, rng)
    P[:, 2] -= P[:, 2].min()
    return P, params


def local(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    return (points - pose[:3, 3]) @ pose[:3, :3]


def open_boxes(grasp: Grasp, opening: float | None = None) -> np.ndarray:
    boxes, fingers = PANDA_HAND.boxes()
    boxes = boxes.copy()
    inward = 0.5 * (PANDA_HAND.opening - (grasp.opening if opening is None else opening)) * fingers
    boxes[:, [1, 4]] -= inward[:, None]
    return boxes


def inside_any(q: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    return np.any([np.all((q >= b[:3]) & (q <= b[3:]), axis=1) for b in boxes], axis=0)


def between_pads(q: np.ndarray) -> np.ndarray:
    z0, z1 = PANDA_HAND.pad_z
    return (
        (np.abs(q[:, 0]) <= PANDA_HAND.pad_half_width)
        & (q[:, 2] >= z0)
        & (q[:, 2] <= z1)
        & (np.abs(q[:, 1]) <= PANDA_HAND.opening / 2)
    )


def pca_normal(points: np.ndarray, at: np.ndarray, radius: float = 0.006) -> np.ndarray:
    """The least-variance axis of the points within ``radius`` of ``at`` (at least 5 nearest)."""
    dist = np.linalg.norm(points - at, axis=1)
    near = points[dist < max(radius, np.sort(dist)[min(4, len(dist) - 1)] + 1e-9)]
    return np.linalg.eigh(np.cov((near - near.mean(axis=0)).T))[1][:, 0]


def check_grasp(grasp: Grasp, points: np.ndarray, obstacles: np.ndarray | None = None, *, normals=True):
    """The brute-force oracle: width within the opening, the cloud between the pads and centred,
    opposed contact normals, nothing of the object outside the pads nor any obstacle in the open
    hand's boxes, every box corner above the table. Returns the points between the pads (TCP frame)."""
    assert grasp.kind in GRASP_KINDS
    assert 0.0 <= grasp.width <= PANDA_HAND.opening - 0.004
    assert 0.0 <= grasp.score <= 1.0
    R = grasp.pose[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(grasp.pre_grasp[:3, 3], grasp.pose[:3, 3] - 0.08 * R[:, 2])
    q = local(points, grasp.pose)
    held = q[between_pads(q)]
    assert len(held) >= 3
    # the width is between the surfaces under the noise: 1.5 sigma inside the extremes on each side
    extent = held[:, 1].max() - held[:, 1].min()
    assert grasp.width == pytest.approx(max(extent - 3 * SURFACE_NOISE, 0.0), abs=1e-9)
    assert abs(held[:, 1].max() + held[:, 1].min()) < 1e-6  # centred: the fingers close together
    if normals:
        # each contact patch (held points within 3 mm of the extreme): its mean normal along y
        for patch in (
            held[held[:, 1] >= held[:, 1].max() - 0.003],
            held[held[:, 1] <= held[:, 1].min() + 0.003],
        ):
            ns = np.array([pca_normal(points, R @ p + grasp.pose[:3, 3]) for p in patch])
            ns *= np.sign(ns @ R[:, 1])[:, None]
            mean = ns.mean(axis=0)
            assert abs(mean @ R[:, 1]) / np.linalg.norm(mean) > np.cos(np.radians(40))
    boxes = open_boxes(grasp)
    z0, z1 = PANDA_HAND.pad_z
    touch = extent / 2  # the fingers may touch every point out to the extremes
    grasped = between_pads(q) & (np.abs(q[:, 1]) <= touch + 1e-9)
    # the object's own points may touch the pads' faces (the contacts) but not enter the hand
    assert not np.any(inside_any(q, boxes) & ~grasped & (np.abs(np.abs(q[:, 1]) - touch) > 0.0025))
    if obstacles is not None and len(obstacles):
        assert not inside_any(local(obstacles, grasp.pose), boxes).any()
    corners = np.array(
        [[b[0 if i & 1 else 3], b[1 if i & 2 else 4], b[2 if i & 4 else 5]] for b in boxes for i in range(8)]
    )
    assert (corners @ R.T + grasp.pose[:3, 3])[:, 2].min() >= TABLE.height
    return held


@pytest.mark.parametrize(
    "cls, seed, kind",
    # seeds whose objects the hand can hold: most generated boxes are wider than 8 cm every way, and
    # most plates too flat for a finger under their rim (plate 4: a 2.4 cm side plate)
    [
        ("bowl", 1, "rim"),
        ("plate", 4, "rim"),
        ("cup", 1, "rim"),
        ("can", 1, "side"),
        ("box", 3, "side"),
        ("obstacle", 1, "side"),
    ],
)
def test_each_class_gets_a_grasp_of_its_kind(cls, seed, kind):
    P, _ = library_object(cls, seed=seed)
    grasps = plan_grasps(P, cls, TABLE, max_candidates=200)
    of_kind = [g for g in grasps if g.kind == kind]
    assert of_kind, f"{cls}: no {kind} grasp among {[g.kind for g in grasps]}"
    held = check_grasp(of_kind[0], P, normals=kind != "side" or cls != "obstacle")
    if kind == "rim":  # at the rim: the held points are the top of the wall
        world = held @ of_kind[0].pose[:3, :3].T + of_kind[0].pose[:3, 3]
        assert world[:, 2].max() > P[:, 2].max() - 0.006
    assert [g.score for g in grasps] == sorted((g.score for g in grasps), reverse=True)


@pytest.mark.parametrize("cls", ["cup", "teapot", "pitcher"])
def test_handle_grasps_hold_the_handle(cls):
    P, params = library_object(cls, seed=2)
    grasps = [g for g in plan_grasps(P, cls, TABLE) if g.kind == "handle"]
    assert grasps, f"{cls}: no handle grasp"
    held = check_grasp(grasps[0], P, normals=False)
    world = held @ grasps[0].pose[:3, :3].T + grasps[0].pose[:3, 3]
    # the generators put handles on +x of the body's axis: the held points are beyond the body
    axis_xy = np.median(P[:, :2], axis=0)
    body = params.get("radius", 0.03)
    assert np.all(world[:, 0] - axis_xy[0] > 0.6 * body)


def test_a_handle_no_view_shows_is_taken_from_the_imagined_shape():
    P, params = library_object("teapot", seed=2)
    # the view from the spout's side: everything beyond the body on +x (the handle) hidden
    axis_x = np.median(P[:, 0])
    seen = P[P[:, 0] - axis_x < 0.9 * params.get("radius", 0.05)]
    assert completed_by(P, "teapot", P) is None  # the cloud shows its handle: nothing to complete
    assert not [g for g in plan_grasps(seen, "teapot", TABLE) if g.kind == "handle"]
    shape = P[::4] + (0.002, -0.001, 0.0)  # imagined: sparser and a little off
    assert np.array_equal(completed_by(seen, "teapot", shape), shape)
    held = [g for g in plan_grasps(seen, "teapot", TABLE, shape=shape) if g.kind == "handle"]
    assert held and held[0].pose[0, 3] - axis_x > 0.6 * params.get("radius", 0.05)
    for cls, shape_without_handle in (("can", P), ("teapot", seen)):  # no handle kind; no handle on it
        assert completed_by(seen, cls, shape_without_handle) is None
    assert completed_by(seen, "teapot", None) is None


@pytest.mark.parametrize("cls", ["fork", "knife", "tablespoon", "teaspoon"])
def test_cutlery_is_taken_from_above_down_to_the_table(cls):
    P, _ = library_object(cls, seed=3, count=8000)
    grasps = plan_grasps(P, cls, TABLE)
    assert grasps and grasps[0].kind == "top"
    g = grasps[0]
    assert g.pose[:3, 2] @ np.array([0, 0, -1.0]) > 0.95
    check_grasp(g, P, normals=False)
    tips = g.pose[2, 3] - PANDA_HAND.fingertip_z * abs(g.pose[2, 2])
    assert TABLE.height + 0.001 <= tips <= TABLE.height + 0.01


def test_an_object_wider_than_the_hand_has_no_grasp():
    rng = np.random.default_rng(4)
    block = rng.uniform([-0.15, -0.15, 0.0], [0.15, 0.15, 0.1], (6000, 3))
    for axis, value in ((0, -0.15), (0, 0.15), (1, -0.15), (1, 0.15), (2, 0.1)):
        block[rng.random(6000) < 0.2, axis] = value  # points on its faces
    faces = block[(np.abs(block[:, 0]) >= 0.15) | (np.abs(block[:, 1]) >= 0.15) | (block[:, 2] >= 0.1)]
    assert plan_grasps(faces, "box", TABLE) == []


def test_a_neighbour_pressed_against_one_side_removes_that_side():
    P, params = library_object("can", seed=5)
    P = P[:, :] * [0.8, 0.8, 1.0]  # a slim can, graspable from every side
    x_max = P[:, 0].max()
    rng = np.random.default_rng(6)
    # the neighbour's face 3 mm from the can (the side a camera sees), 2.5 mm apart
    y, z = np.meshgrid(np.arange(-0.1, 0.1, 0.0025), np.arange(0.0, 0.3, 0.0025))  # taller than the can
    wall = np.column_stack([np.full(y.size, x_max + 0.003), y.ravel(), z.ravel()])
    wall[:, 0] += rng.uniform(0, 0.001, len(wall))

    def from_plus_x(g: Grasp) -> bool:  # the hand comes from the +x side
        return g.pose[0, 2] < -0.5

    free = plan_grasps(P, "can", TABLE, max_candidates=50)
    crowded = plan_grasps(P, "can", TABLE, obstacles=[wall], max_candidates=50)
    assert any(from_plus_x(g) for g in free)
    assert crowded and not any(from_plus_x(g) for g in crowded)
    for g in crowded[:5]:
        check_grasp(g, P, wall)


def wall_beside(P: np.ndarray, T_delta: np.ndarray, gap: float, height: float) -> np.ndarray:
    """Points of a wall ``height`` tall along the +y side of ``P`` moved by ``T_delta``, ``gap``
    metres from it and 30 cm longer than it at both ends (a tall neighbour where it is put down)."""
    Q = P @ T_delta[:3, :3].T + T_delta[:3, 3]
    y, z = np.meshgrid(
        np.arange(Q[:, 0].min() - 0.3, Q[:, 0].max() + 0.3, 0.003), np.arange(0.0, height, 0.003)
    )
    return np.column_stack([y.ravel(), np.full(y.size, Q[:, 1].max() + gap), z.ravel()])


def test_a_grasp_must_let_go_clear_of_the_neighbours_at_the_place():
    P, _ = library_object("fork", seed=3, count=8000)
    P[:, :2] -= P[:, :2].mean(axis=0)
    lying_along_x = np.linalg.eigh(np.cov(P[:, :2].T))[1][:, 1]
    assert abs(lying_along_x[0]) > 0.9  # the fixture: the fork's long axis is x
    T_delta = np.eye(4)
    T_delta[:3, 3] = (0.3, 0.1, 0.0)
    free = plan_grasps(P, "fork", TABLE, place=T_delta)
    assert free and all(g.drop == 0.0 and g.release == g.opening for g in free)
    # 3 cm beside a wall 7 cm tall: the palm (4 cm above the fingertips, 10 cm to either side of
    # the closing line) clears it only when the fork is let go a few centimetres up
    wall = wall_beside(P, T_delta, 0.03, 0.07)
    beside = plan_grasps(P, "fork", TABLE, place=T_delta, place_obstacles=[wall])
    assert beside and all(g.drop > 0.0 for g in beside)
    assert plan_grasps(P, "fork", TABLE, obstacles=[wall])  # the wall is not at the pick
    for g in beside:
        at = T_delta @ g.pose
        at[2, 3] += g.drop
        assert not inside_any(local(wall, at), open_boxes(g, g.release)).any()
        assert g.release <= g.opening
    # a wall taller than any drop clears: nothing to let go with
    assert (
        plan_grasps(P, "fork", TABLE, place=T_delta, place_obstacles=[wall_beside(P, T_delta, 0.03, 0.2)])
        == []
    )
    with pytest.raises(ValueError, match="place"):
        plan_grasps(P, "fork", TABLE, place=np.eye(3))


def test_shape_completion_and_determinism():
    P, _ = library_object("bowl", seed=7)
    half = P[P[:, 0] < np.median(P[:, 0])]  # a partial view
    a = plan_grasps(half, "bowl", TABLE, shape=P, seed=3)
    b = plan_grasps(half, "bowl", TABLE, shape=P, seed=3, num_threads=2)
    assert a and [g.pose.tolist() for g in a] == [g.pose.tolist() for g in b]


def test_bad_input_is_refused_loudly():
    P, _ = library_object("can")
    with pytest.raises(ValueError, match="cls"):
        plan_grasps(P, "spaceship", TABLE)
    with pytest.raises(ValueError, match="cls"):
        plan_grasps(P, "support_table", TABLE)
    with pytest.raises(ValueError, match="points"):
        plan_grasps(P[:, :2], "can", TABLE)
    with pytest.raises(ValueError, match="obstacles"):
        plan_grasps(P, "can", TABLE, obstacles=[np.zeros((4, 2))])
    with pytest.raises(ValueError, match="max_candidates"):
        plan_grasps(P, "can", TABLE, max_candidates=0)
