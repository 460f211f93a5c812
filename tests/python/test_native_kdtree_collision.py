"""KD-tree, occupancy and collision against brute force and analytic cases."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import sgbot


def brute_knn(points, queries, k):
    d = np.linalg.norm(queries[:, None, :] - points[None, :, :], axis=2)
    order = np.argsort(d, axis=1, kind="stable")[:, :k]
    return np.take_along_axis(d, order, axis=1), order


def test_kdtree_matches_brute_force(rng):
    points, queries = rng.uniform(size=(2000, 3)), rng.uniform(-0.2, 1.2, size=(300, 3))
    tree = sgbot.KDTree(points)
    d, i = tree.query(queries, k=4, num_threads=2)
    d_ref, i_ref = brute_knn(points, queries, 4)
    np.testing.assert_allclose(d, d_ref, atol=1e-12)
    np.testing.assert_array_equal(i, i_ref)
    neighbours = tree.query_radius(queries[:20], 0.1)
    for q, found in zip(queries[:20], neighbours):
        expected = np.flatnonzero(np.linalg.norm(points - q, axis=1) < 0.1)
        assert sorted(found.tolist()) == expected.tolist()
    assert len(tree) == 2000 and not tree.points.flags.writeable


def test_kdtree_copies_its_points_and_marks_missing(rng):
    points = rng.uniform(size=(3, 3))
    tree = sgbot.KDTree(points)
    points[:] = 100.0  # later changes to the input do not reach the tree
    d, i = tree.query(np.zeros((1, 3)), k=5)
    assert d[0, 0] < 2 and i[0, 3] == -1 and np.isinf(d[0, 4])


def test_kdtree_queries_run_concurrently_from_threads(rng):
    tree = sgbot.KDTree(rng.uniform(size=(5000, 3)))
    queries = rng.uniform(size=(2000, 3))
    expected = tree.query(queries, k=2)[1]
    results = [None] * 4

    def work(slot):
        results[slot] = tree.query(queries, k=2)[1]

    threads = [threading.Thread(target=work, args=(s,)) for s in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(np.array_equal(r, expected) for r in results)


def brute_cloud_distance(a, b, projected):
    a2, b2 = (a[:, :2], b[:, :2]) if projected else (a, b)
    return np.sqrt(((a2[:, None, :] - b2[None, :, :]) ** 2).sum(axis=2).min())


@pytest.mark.parametrize("projected", [True, False])
def test_nearest_distances_match_brute_force(rng, projected):
    others = [rng.uniform(size=(200, 3)) * 0.05 + [0.1 * j, 0.0, 0.3 * (j % 2)] for j in range(4)]
    goals = [rng.uniform(size=(150, 3)) * 0.05 + [0.15 * i, 0.02, 0.0] for i in range(3)]
    skip = np.zeros((3, 4), dtype=bool)
    skip[0, 0] = True
    d = sgbot.nearest_distances(goals, others, projected=projected, skip=skip, num_threads=2)
    for i in range(3):
        for j in range(4):
            expected = np.inf if skip[i, j] else brute_cloud_distance(goals[i], others[j], projected)
            assert d[i, j] == pytest.approx(expected, abs=1e-12)
    bounded = sgbot.nearest_distances(goals, others, projected=projected, max_distance=0.05)
    full = sgbot.nearest_distances(goals, others, projected=projected)
    np.testing.assert_array_equal(bounded, np.where(full < 0.05, full, np.inf))


def test_occupancy_verdict(rng):
    plate = rng.uniform(-0.1, 0.1, size=(500, 3)) * [1, 1, 0.01]
    cup = rng.uniform(-0.04, 0.04, size=(300, 3)) + [0.0, 0.0, 0.3]  # above the plate: blocks on the plane
    far = rng.uniform(-0.04, 0.04, size=(300, 3)) + [0.5, 0.0, 0.0]
    verdict = sgbot.check_occupancy(plate, [far, cup], sigma=0.005)
    assert not verdict.free and verdict.blocked_by == (1,) and np.isinf(verdict.distances[0])
    assert sgbot.check_occupancy(plate, [far, cup], sigma=0.005, projected=False).free
    assert sgbot.check_occupancy(plate, [far], sigma=0.005, max_distance=1.0).distances[0] == pytest.approx(
        brute_cloud_distance(plate, far, True)
    )
    with pytest.raises(TypeError, match="sequence"):
        sgbot.check_occupancy(plate, far)


def box(hx, hy, hz):
    return np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])


def pose(x=0.0, y=0.0, z=0.0, yaw=0.0):
    T = np.eye(4)
    T[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
    T[:3, 3] = [x, y, z]
    return T


def test_convex_hull_collisions_match_analytic_boxes(rng):
    cube = sgbot.ConvexHull(np.vstack([box(0.05, 0.05, 0.05), rng.uniform(-0.04, 0.04, (20, 3))]))
    assert len(cube.vertices) == 8 and cube.triangles.shape == (12, 3)
    assert cube.volume == pytest.approx(0.001)
    I = np.eye(4)
    assert cube.collide(I, cube, pose(0.09)) and not cube.collide(I, cube, pose(0.11))
    assert cube.distance(I, cube, pose(0.13)) == pytest.approx(0.03, abs=1e-6)
    assert cube.distance(I, cube, pose(0.13, 0.14)) == pytest.approx(np.hypot(0.03, 0.04), abs=1e-6)
    assert cube.distance(I, cube, pose(0.05)) == 0.0
    assert cube.distance(I, cube, pose(0.05 + 0.05 * np.sqrt(2) + 0.01, yaw=np.pi / 4)) == pytest.approx(
        0.01, abs=1e-6
    )
    hits = cube.collide_many(I, [cube, cube], np.stack([pose(0.05), pose(0.5)]))
    assert hits.tolist() == [True, False]


def test_convex_hull_rejects_flat_or_tiny_inputs(rng):
    flat = rng.uniform(size=(30, 3)) * [1, 1, 0]
    with pytest.raises(ValueError, match="span a volume"):
        sgbot.ConvexHull(flat)
    with pytest.raises(ValueError, match="at least 4"):
        sgbot.ConvexHull(np.eye(3))
    with pytest.raises(ValueError, match="T_world_self"):
        cube = sgbot.ConvexHull(box(0.1, 0.1, 0.1))
        cube.collide(np.eye(4) * 2, cube, np.eye(4))
