"""The plane fit and the table-top segmentation on generated frames, and their input checks."""

from __future__ import annotations

import numpy as np
import pytest

from sgbot.native.segment import PlaneFit, TabletopSegmentation, fit_plane, segment_tabletop

TABLE_RGB = np.array([194.0, 150.0, 101.0])


def camera():
    """160x120 pinhole camera 0.6 m behind and 0.7 m above the table centre, looking at it."""
    K = np.array([[160.0, 0.0, 79.5], [0.0, 160.0, 59.5], [0.0, 0.0, 1.0]])
    eye = np.array([0.0, -0.6, 0.7])
    forward = -eye / np.linalg.norm(eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    R_world_camera = np.stack([right, np.cross(forward, right), forward], axis=1)
    return K, R_world_camera, eye


def render(boxes, *, sigma=0.003, seed=0, size=(120, 160)):
    """Ray-cast depth (metres), RGB and the true box index per pixel (-1 table, -2 nothing) of
    axis-aligned boxes ((lo, hi, rgb), world metres, z up) on a 1.0 x 0.8 m table at z = 0."""
    K, R, eye = camera()
    H, W = size
    v, u = np.mgrid[0:H, 0:W]
    rays_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((H, W))], axis=-1)
    rays = rays_cam @ R.T
    t_table = -eye[2] / rays[..., 2]
    hit = eye + t_table[..., None] * rays
    on_table = (t_table > 0) & (np.abs(hit[..., 0]) < 0.5) & (np.abs(hit[..., 1]) < 0.4)
    best = np.where(on_table, t_table, np.inf)
    truth = np.where(on_table, -1, -2)
    colour = np.broadcast_to(TABLE_RGB, (H, W, 3)).copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        for k, (lo, hi, rgb) in enumerate(boxes):
            t1 = (np.asarray(lo) - eye) / rays
            t2 = (np.asarray(hi) - eye) / rays
            near = np.minimum(t1, t2).max(axis=-1).clip(min=0)
            far = np.maximum(t1, t2).min(axis=-1)
            t = np.where(near <= far, near, np.inf)
            closer = t < best
            best = np.where(closer, t, best)
            truth[closer] = k
            colour[closer] = rgb
    rng = np.random.default_rng(seed)
    depth = np.where(np.isfinite(best), best + sigma * rng.standard_normal((H, W)), 0.0).astype(np.float32)
    rgb = np.clip(np.rint(colour + 3.0 * rng.standard_normal((H, W, 3))), 0, 255).astype(np.uint8)
    return depth, rgb, truth


def iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


SMALL = dict(sample_stride=2, min_pixels=25)  # 160 x 120: a 16th of a 640 x 480 frame


def test_fit_plane_recovers_a_noisy_plane_among_outliers():
    rng = np.random.default_rng(3)
    normal = np.array([0.1, -0.6, -0.79])
    normal /= np.linalg.norm(normal)
    e1 = np.cross(normal, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    s, t = rng.uniform(-0.5, 0.5, (2, 2000, 1))
    on_plane = -0.8 * normal + s * e1 + t * e2 + rng.normal(0, 0.002, (2000, 1)) * normal
    outliers = rng.uniform(-0.5, 0.5, (1000, 3)) + [0, 0, 1.0]
    points = np.concatenate([on_plane, outliers, [[np.nan, 0.0, 1.0]]])
    fit = fit_plane(points)
    assert isinstance(fit, PlaneFit)
    assert np.degrees(np.arccos(fit.normal @ normal)) < 0.3  # towards the origin: d > 0
    assert fit.offset == pytest.approx(0.8, abs=1e-3)
    distance = np.abs(points @ fit.normal + fit.offset)
    np.testing.assert_array_equal(fit.inliers, np.flatnonzero(distance <= 0.01))  # NaN row excluded
    assert fit.inliers.dtype == np.int64 and np.isin(np.arange(2000), fit.inliers).all()
    np.testing.assert_allclose(fit.coefficients, [*fit.normal, fit.offset])
    again = fit_plane(points)
    np.testing.assert_array_equal(again.normal, fit.normal)
    flipped = fit_plane(points, viewpoint=(0.0, 0.0, 5.0))  # the far side of the plane
    np.testing.assert_allclose(flipped.normal, -fit.normal)


def test_segment_tabletop_two_boxes_and_a_flat_slab():
    boxes = [
        ((-0.25, -0.05, 0.0), (-0.1, 0.1, 0.08), (40, 160, 60)),
        ((0.1, 0.0, 0.0), (0.2, 0.1, 0.12), (200, 60, 60)),
        ((-0.05, -0.25, 0.0), (0.12, -0.22, 0.004), (215, 215, 220)),  # cutlery: 4 mm high
    ]
    depth, rgb, truth = render(boxes, seed=1)
    result = segment_tabletop(depth, camera()[0], rgb=rgb, **SMALL)
    assert isinstance(result, TabletopSegmentation)
    assert result.count == 3
    assert result.labels.shape == depth.shape and result.labels.dtype == np.int32
    assert result.table_mask.dtype == np.bool_ and result.heights.dtype == np.float32
    for k in range(3):
        best = max(iou(mask, truth == k) for mask in result.masks())
        assert best > (0.5 if k == 2 else 0.85), (k, best)
    _, R, eye = camera()
    up = R.T @ [0.0, 0.0, 1.0]
    assert np.degrees(np.arccos(result.plane[:3] @ up)) < 0.5
    assert result.plane[3] == pytest.approx(eye[2], abs=3e-3)
    assert np.isnan(result.heights[truth == -2]).all()
    assert result.table_mask[truth == -1].mean() > 0.95
    assert not (result.table_mask & (result.labels >= 0)).any()
    np.testing.assert_allclose(result.table_colour, TABLE_RGB, atol=3)
    assert result.seconds > 0
    # Without rgb the slab is found by the smoothed height alone; the threads change nothing.
    plain = segment_tabletop(depth, camera()[0], **SMALL)
    assert plain.table_colour is None
    assert max(iou(mask, truth == 2) for mask in plain.masks()) > 0.5
    two = segment_tabletop(depth, camera()[0], rgb=rgb, num_threads=2, **SMALL)
    np.testing.assert_array_equal(two.labels, result.labels)


def test_touching_boxes_split_on_their_colours_and_an_empty_table_has_none():
    boxes = [
        ((-0.15, -0.05, 0.0), (0.0, 0.1, 0.06), (200, 40, 40)),
        ((0.0, -0.05, 0.0), (0.15, 0.1, 0.06), (40, 60, 200)),
    ]
    depth, rgb, truth = render(boxes, sigma=0.002, seed=2)
    K = camera()[0]
    assert segment_tabletop(depth, K, rgb=rgb, **SMALL).count == 2
    assert segment_tabletop(depth, K, rgb=rgb, edge_chroma=None, **SMALL).count == 1
    empty = segment_tabletop(*render([], seed=4)[:1], K, **SMALL)
    assert empty.count == 0 and (empty.labels == -1).all()


def test_a_given_plane_and_an_axis():
    depth, rgb, _ = render([((-0.05, -0.05, 0.0), (0.05, 0.05, 0.1), (40, 160, 60))], seed=5)
    K, R, eye = camera()
    up = R.T @ [0.0, 0.0, 1.0]
    given = segment_tabletop(depth, K, plane=[*(-2 * up), -2 * eye[2]], **SMALL)  # scaled, wrong sign
    np.testing.assert_allclose(given.plane, [*up, eye[2]], atol=1e-12)
    assert given.count == 1
    constrained = segment_tabletop(depth, K, axis=up + [0.05, 0, 0], max_angle_deg=10, **SMALL)
    np.testing.assert_allclose(constrained.plane, given.plane, atol=5e-3)
    with pytest.raises(ValueError, match="no table plane found"):
        segment_tabletop(depth, K, axis=[1.0, 0.0, 0.0], max_angle_deg=10, **SMALL)


@pytest.fixture(scope="module")
def frame():
    depth, rgb, _ = render([((-0.05, -0.05, 0.0), (0.05, 0.05, 0.1), (40, 160, 60))], seed=6)
    return depth, camera()[0], rgb


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(depth=np.zeros((4, 4, 1), np.float32)), "depth must be a non-empty"),
        (dict(depth=np.ones((120, 160), np.int32)), "depth must be a float image"),
        (dict(depth=np.zeros((120, 160), np.float32)), "depth: no valid pixels"),
        (dict(depth=np.full((120, 160), np.nan, np.float32)), "depth: no valid pixels"),
        (dict(K=np.eye(3) * [1, 1, 2]), "K must be a pinhole"),
        (dict(K=np.diag([-1.0, 1.0, 1.0])), "K must be a pinhole"),
        (dict(K=np.eye(4)), r"K must have shape \(3, 3\)"),
        (dict(rgb=np.zeros((60, 80, 3), np.uint8)), "rgb has size"),
        (dict(rgb=np.zeros((120, 160, 3), np.float32)), "rgb must be a uint8"),
        (dict(rgb=np.zeros((120, 160), np.uint8)), r"rgb must have shape \(H, W, 3\)"),
        (dict(plane=[0, 0, 0, 1]), "plane must have a non-zero normal"),
        (dict(plane=[0, 0, 1, 1], axis=[0, 0, 1]), "plane and axis are exclusive"),
        (dict(axis=[0, 0, 1], max_angle_deg=120), "max_angle_deg"),
        (dict(depth_range=(1.0, 0.5)), "depth_range"),
        (dict(smooth_pixels=3), "smooth_pixels"),
        (dict(min_table_share=1.5), "min_table_share"),
        (dict(min_pixels=0), "min_pixels"),
        (dict(num_threads=-1), "num_threads"),
        (dict(neighbour_distance=0.0), "neighbour_distance"),
        (dict(min_table_share=0.99), "no table plane found"),
    ],
)
def test_segment_tabletop_rejects_bad_input(frame, change, message):
    depth, K, rgb = frame
    arguments = dict(depth=depth, K=K, rgb=rgb, **SMALL)
    arguments.update(change)
    with pytest.raises(ValueError, match=message):
        segment_tabletop(arguments.pop("depth"), arguments.pop("K"), **arguments)


@pytest.mark.parametrize(
    "points, kwargs, message",
    [
        (np.zeros((5, 2)), {}, r"points must have shape \(N, 3\)"),
        (np.array([[0.0, 0, 1], [1, 0, 1]]), {}, "no plane found"),
        (np.array([[0.01 * i, 0.02 * i, 1.0] for i in range(30)]), {}, "no plane found"),
        (np.random.default_rng(0).random((50, 3)), dict(distance=0), "distance"),
        (np.random.default_rng(0).random((50, 3)), dict(axis=[0, 0, 0]), "axis"),
        (np.random.default_rng(0).random((50, 3)), dict(viewpoint=[0, 0]), "viewpoint"),
        (np.random.default_rng(0).random((50, 3)), dict(seed=-1), "seed"),
        (np.random.default_rng(0).random((50, 3)), dict(axis="up"), "axis must be 3 numbers"),
    ],
)
def test_fit_plane_rejects_bad_input(points, kwargs, message):
    with pytest.raises(ValueError, match=message):
        fit_plane(points, **kwargs)
