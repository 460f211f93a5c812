"""Observation: ground-truth masks -> per-object world clouds and boxes (sgbot.observe)."""

from __future__ import annotations

import math

import numpy as np
import pytest


@pytest.fixture(scope="module")
def generated():
    from sgbot.data.generate import GenerationConfig, generate_scene

    config = GenerationConfig(
        seed=3,
        scenes=2,
        test=0,
        width=160,
        height=120,
        min_objects=5,
        max_objects=6,
        instances=4,
        points=1024,
        noise=True,
    )
    return generate_scene(config, 1)


def test_ground_truth_segmenter_reads_seg_ids(generated):
    from sgbot.observe import GroundTruthSegmenter, Segmenter

    seg = GroundTruthSegmenter({0: "support_table", **{n: m.cls for n, m in generated.objects.items()}})
    assert isinstance(seg, Segmenter)
    assert 0 not in seg.classes  # the table is not an object
    frame = generated.initial.frames[0]
    masks = seg.segment(frame)
    for node, (mask, cls) in masks.items():
        assert cls == generated.objects[node].cls
        assert mask.dtype == np.bool_ and mask.shape == frame.seg.shape
        assert np.array_equal(mask, frame.seg == node + 1)
    with pytest.raises(ValueError, match="classes"):
        GroundTruthSegmenter({1: "spaceship"})


def test_observe_gives_one_object_per_visible_node_near_the_true_surface(generated):
    from sgbot.native.kdtree import KDTree
    from sgbot.observe import GroundTruthSegmenter, observe

    seg = GroundTruthSegmenter({n: m.cls for n, m in generated.objects.items()})
    frames = generated.initial.frames
    obs = observe(frames, seg)
    visible = {
        n for n in generated.objects if sum(int(np.count_nonzero(f.seg == n + 1)) for f in frames) >= 30
    }
    assert visible and set(obs.objects) == visible
    for n, o in obs.objects.items():
        assert o.cls == generated.objects[n].cls
        assert o.points.dtype == np.float64 and o.points.ndim == 2 and o.points.shape[1] == 3
        T = generated.initial.poses[n]
        surface = generated.objects[n].sample_surface(30000, 0) @ T[:3, :3].T + T[:3, 3]
        d, _ = KDTree(surface).query(o.points)
        assert np.median(d) < 0.004, (o.cls, np.median(d))  # 3 mm depth noise, 3 mm voxels
        assert np.percentile(d, 95) < 0.012, (o.cls, np.percentile(d, 95))
        # the box holds the points and stands on the table
        b = o.box
        c, s = math.cos(b[6]), math.sin(b[6])
        local = (o.points[:, :2] - b[3:5]) @ np.array([[c, -s], [s, c]])
        assert np.all(np.abs(local) <= b[:2] / 2 + 1e-6)
        assert abs(b[5] - b[2] / 2 - obs.table.height) < 1e-9
        assert b[0] >= b[1] and -math.pi / 2 <= b[6] < math.pi / 2
    assert set(obs.meta["seconds"]) >= {"segment", "backproject", "filter"}


def test_views_are_fused(generated):
    from sgbot.observe import GroundTruthSegmenter, observe

    seg = GroundTruthSegmenter({n: m.cls for n, m in generated.objects.items()})
    one = observe(generated.initial.frames[:1], seg, voxel_size=0.0, outlier_neighbours=0)
    both = observe(generated.initial.frames, seg, voxel_size=0.0, outlier_neighbours=0)
    for n, o in one.objects.items():
        assert len(both.objects[n].points) > len(o.points)


def test_box_from_points_recovers_a_rotated_rectangle():
    from sgbot.graph import TableSpec
    from sgbot.observe import box_from_points

    rng = np.random.default_rng(0)
    u = rng.uniform(-0.1, 0.1, 2000)
    v = rng.uniform(-0.03, 0.03, 2000)
    yaw = 0.6
    xy = np.stack([u * math.cos(yaw) - v * math.sin(yaw), u * math.sin(yaw) + v * math.cos(yaw)], 1) + [
        0.2,
        -0.1,
    ]
    z = rng.uniform(0.02, 0.05, 2000)  # the bottom 2 cm is hidden, as in a view from above
    box = box_from_points(np.column_stack([xy, z]), TableSpec(height=0.0))
    assert box[0] == pytest.approx(0.2, abs=0.003) and box[1] == pytest.approx(0.06, abs=0.003)
    assert box[3] == pytest.approx(0.2, abs=0.003) and box[4] == pytest.approx(-0.1, abs=0.003)
    assert box[6] == pytest.approx(yaw, abs=0.02)
    assert box[2] == pytest.approx(0.05, abs=1e-3) and box[5] == pytest.approx(0.025, abs=1e-3)
    with pytest.raises(ValueError, match="points"):
        box_from_points(np.zeros((0, 3)))


def test_observe_rejects_bad_input(generated):
    from sgbot.observe import GroundTruthSegmenter, observe

    seg = GroundTruthSegmenter({n: m.cls for n, m in generated.objects.items()})
    with pytest.raises(ValueError, match="frames"):
        observe([], seg)
    with pytest.raises(ValueError, match="segmenter"):
        observe(generated.initial.frames, object())

    class Bad:
        def segment(self, frame):
            return {1: (np.ones((3, 3), bool), "cup")}

    with pytest.raises(ValueError, match="mask"):
        observe(generated.initial.frames, Bad())
