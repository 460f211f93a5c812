"""Back-projection and filters against NumPy references, and their input checks."""

from __future__ import annotations

import numpy as np
import pytest

import sgbot

K = np.array([[400.0, 0.0, 31.5], [0.0, 410.0, 23.5], [0.0, 0.0, 1.0]])


def pinhole(depth, K, T=None, lo=0.2, hi=1.8):
    v, u = np.nonzero(np.isfinite(depth) & (depth >= lo) & (depth <= hi))
    z = depth[v, u].astype(np.float64)
    y = (v - K[1, 2]) / K[1, 1]
    x = (u - K[0, 2] - K[0, 1] * y) / K[0, 0]
    points = np.stack([x * z, y * z, z], axis=1)
    return points if T is None else points @ T[:3, :3].T + T[:3, 3]


def test_backproject_matches_pinhole_formula(rng):
    depth = rng.uniform(0.1, 2.0, (48, 64)).astype(np.float32)
    depth[3, 4] = np.nan
    T = np.eye(4)
    T[:3, :3] = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    T[:3, 3] = [0.1, -0.2, 0.7]
    points = sgbot.backproject(depth, K, T_world_camera=T)
    np.testing.assert_allclose(points, pinhole(depth, K, T), atol=1e-6)


def test_backproject_uint16_millimetres():
    depth = np.array([[500, 0], [1200, 3000]], dtype=np.uint16)
    points = sgbot.backproject(depth, K)
    np.testing.assert_allclose(points[:, 2], [0.5, 1.2])
    np.testing.assert_allclose(sgbot.backproject(depth, K, depth_scale=0.0005)[:, 2], [0.25, 0.6, 1.5])


def test_backproject_instances_split_and_erode():
    depth = np.full((30, 40), 1.0, dtype=np.float32)
    labels = np.full((30, 40), -1, dtype=np.int64)  # any integer dtype
    labels[5:15, 5:15] = 7
    labels[:, 25:] = 3
    labels[0, 0] = 9
    clouds = sgbot.backproject(depth, K, labels=labels, ignore_labels=[9])
    assert sorted(clouds) == [3, 7]
    assert len(clouds[7]) == 100 and len(clouds[3]) == 30 * 15
    np.testing.assert_allclose(clouds[7], pinhole(np.where(labels == 7, depth, np.nan), K))
    eroded = sgbot.backproject(depth, K, labels=labels, erode_pixels=2, ignore_labels=[9])
    assert len(eroded[7]) == 36 and len(eroded[3]) == 30 * 13


def test_backproject_empty_results():
    assert sgbot.backproject(np.zeros((8, 8), np.float32), K).shape == (0, 3)
    assert sgbot.backproject(np.zeros((8, 8), np.float32), K, labels=np.ones((8, 8), np.int32)) == {}


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(K=np.zeros((3, 3))), "focal"),
        (dict(K=np.eye(2)), r"shape \(3, 3\)"),
        (dict(K=np.full((3, 3), np.nan)), "finite"),
        (dict(depth_range=(1.0, 0.5)), "depth_range"),
        (dict(depth_scale=-1.0), "depth_scale"),
        (dict(T_world_camera=np.ones((4, 4))), "T_world_camera"),
        (dict(labels=np.zeros((3, 3), np.int32)), "labels"),
        (dict(labels=np.zeros((8, 8), np.float32)), "labels"),
        (dict(erode_pixels=1), "labels"),
    ],
)
def test_backproject_rejects_bad_input(kwargs, message):
    args = dict(depth=np.ones((8, 8), np.float32), K=K)
    args.update(kwargs)
    with pytest.raises((ValueError, TypeError), match=message):
        sgbot.backproject(**args)


@pytest.mark.parametrize(
    "depth", [np.ones((4,), np.float32), np.ones((0, 3), np.float32), np.ones((4, 4), np.complex64)]
)
def test_backproject_rejects_bad_depth(depth):
    with pytest.raises((ValueError, TypeError), match="depth"):
        sgbot.backproject(depth, K)


def voxel_reference(points, size):
    keys = np.floor(points / size).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    sums = np.zeros((len(first), 3))
    np.add.at(sums, inverse.reshape(-1), points)
    centroids = sums / np.bincount(inverse.reshape(-1))[:, None]
    return centroids[np.argsort(first)]  # first-seen order


def test_voxel_downsample_matches_numpy(rng):
    points = rng.uniform(-0.3, 0.3, (20000, 3))
    np.testing.assert_allclose(
        sgbot.voxel_downsample(points, 0.02), voxel_reference(points, 0.02), atol=1e-12
    )


def test_voxel_downsample_is_deterministic_and_accepts_any_layout(rng):
    points = rng.uniform(-1, 1, (500, 3))
    a = sgbot.voxel_downsample(points, 0.1)
    assert np.array_equal(a, sgbot.voxel_downsample(np.asfortranarray(points), 0.1))
    single = points.astype(np.float32)  # float32 input is converted, not rejected
    assert np.array_equal(
        sgbot.voxel_downsample(single, 0.1), sgbot.voxel_downsample(single.astype(np.float64), 0.1)
    )
    assert np.array_equal(a, sgbot.voxel_downsample(points, 0.1))


@pytest.mark.parametrize("size", [0.0, -0.1, np.nan, np.inf])
def test_voxel_downsample_rejects_bad_size(size):
    with pytest.raises(ValueError, match="voxel_size"):
        sgbot.voxel_downsample(np.zeros((3, 3)), size)


def test_statistical_outliers(rng):
    points = rng.normal(scale=0.01, size=(400, 3))
    points[[5, 50]] = [[1.0, 1.0, 1.0], [-1.0, 0.0, 2.0]]
    kept, index = sgbot.remove_statistical_outliers(points, k=10, std_ratio=2.0)
    assert 5 not in index and 50 not in index
    np.testing.assert_array_equal(kept, points[index])
    assert len(sgbot.remove_statistical_outliers(points[:5], k=10)[0]) == 5  # too few: kept whole


def test_farthest_point_sample(rng):
    points = rng.uniform(size=(200, 3))
    index = sgbot.farthest_point_sample(points, 20, start_index=3)
    assert index[0] == 3 and len(set(index.tolist())) == 20
    chosen = [3]
    nearest = np.linalg.norm(points - points[3], axis=1)
    for _ in range(19):  # greedy definition
        chosen.append(int(np.argmax(nearest)))
        nearest = np.minimum(nearest, np.linalg.norm(points - points[chosen[-1]], axis=1))
    assert index.tolist() == chosen
    assert len(sgbot.farthest_point_sample(points[:3], 8)) == 8  # fixed count even from fewer points
    with pytest.raises(ValueError, match="start_index"):
        sgbot.farthest_point_sample(points, 4, start_index=500)
