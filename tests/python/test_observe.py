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


class _Finder:
    """A segmenter with class distributions: two instances over (background, cup, pitcher, fork)."""

    classes = ("background", "cup", "pitcher", "fork")

    def __init__(self, distributions):
        self.distributions = distributions

    def segment_with_probabilities(self, frame):
        masks = [np.eye(4, dtype=bool), ~np.eye(4, dtype=bool)]
        return {i + 1: (m, np.asarray(p), 0.9) for i, (m, p) in enumerate(zip(masks, self.distributions))}

    def segment(self, frame):
        found = self.segment_with_probabilities(frame)
        return {i: (m, self.classes[int(np.argmax(p)) + 1], c) for i, (m, p, c) in found.items()}


class _Namer:
    """An instance classifier over (pitcher, cup, teapot): its own order and one class the finder lacks."""

    classes = ("pitcher", "cup", "teapot")

    def __init__(self, rows):
        self.rows = np.asarray(rows, dtype=np.float32)

    def probabilities(self, frame, masks):
        assert len(masks) == len(self.rows)
        return self.rows

    def classify(self, frame, masks):
        return [(self.classes[int(np.argmax(r))], float(r.max())) for r in self.rows]


def test_reclassified_classes_combine_both_distributions_by_class_name():
    from sgbot.observe.segmenters import ReclassifiedSegmenter

    # instance 1: the finder is sure of a cup, the namer leans to a pitcher: the product says cup;
    # instance 2: no class both find possible (fork vs teapot): the namer decides
    finder = _Finder([[0.9, 0.1, 0.0], [0.0, 0.0, 1.0]])
    namer = _Namer([[0.6, 0.4, 0.0], [0.0, 0.1, 0.9]])
    out = ReclassifiedSegmenter(finder, namer).segment(None)
    assert out[1][1] == "cup" and out[1][2] == pytest.approx(0.36 / (0.36 + 0.06))
    assert out[2][1] == "teapot" and out[2][2] == pytest.approx(0.9)
    assert (out[1][0] == np.eye(4, dtype=bool)).all()
    plain = ReclassifiedSegmenter(finder, namer, combine=False).segment(None)
    assert plain[1][1] == "pitcher" and plain[2][1] == "teapot"
    # a segmenter without distributions: the classifier's classes replace its own
    names_only = ReclassifiedSegmenter(type("S", (), {"segment": finder.segment})(), namer)
    assert not names_only.combine and names_only.segment(None)[1][1] == "pitcher"
