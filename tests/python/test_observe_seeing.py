"""Seeing without the simulator's masks: the table frame from depth, the geometric segmenter, and
observations made with per-frame ids (sgbot.observe.table_frame, .geometric, observe())."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sgbot.data.generate import GenerationConfig, generate_scene
from sgbot.observe.files import CameraFrame
from sgbot.scene.table import DEFAULT_TABLE
from sgbot.sim.camera import add_noise, look_at
from sgbot.sim.scene import Scene


@pytest.fixture(scope="module")
def generated():
    config = GenerationConfig(
        seed=5,
        scenes=2,
        test=0,
        width=160,
        height=120,
        min_objects=5,
        max_objects=6,
        instances=4,
        points=1024,
    )
    return generate_scene(config, 0)


def _render(generated, cameras, *, noise=True, seed=0):
    scene = Scene(DEFAULT_TABLE)
    try:
        for node, model in sorted(generated.objects.items()):
            scene.add(model, generated.initial.poses[node], node=node)
        rng = np.random.default_rng(seed)
        frames = [scene.render(c) for c in cameras]
        return [add_noise(f, rng) if noise else f for f in frames]
    finally:
        scene.close()


def _angle(a, b):
    return math.degrees(math.acos(np.clip(abs(float(np.dot(a, b))), -1.0, 1.0)))


@pytest.mark.parametrize("azimuth, elevation, distance", [(-90, 70, 1.3), (-80, 66, 1.35), (-99, 72, 1.25)])
def test_table_frame_recovered_from_depth_within_1cm_and_1deg(generated, azimuth, elevation, distance):
    from sgbot.observe.table_frame import find_table_frame

    cam = look_at(np.zeros(3), distance, azimuth, elevation, width=320, height=240, fov_y=50.0)
    (f,) = _render(generated, [cam])
    withheld = CameraFrame(f.rgb, f.depth, f.K, None)
    tf = find_table_frame(withheld)
    T_true, T = f.T_world_camera, tf.T_table_camera
    # the table frame is the world frame: same axes, same origin
    for k in range(3):
        assert _angle(T[:3, k], T_true[:3, k]) < 1.0, (k, T[:3, :3], T_true[:3, :3])
    assert np.linalg.norm(T[:3, 3] - T_true[:3, 3]) < 0.01, (T[:3, 3], T_true[:3, 3])
    assert set(tf.sides_seen) == {"left", "right", "front", "back"}
    assert abs(tf.table.length - 1.0) < 0.02 and abs(tf.table.width - 0.8) < 0.02


def test_table_frame_of_a_view_that_cuts_the_table(generated):
    from sgbot.observe.table_frame import find_table_frame

    f = generated.initial.frames[0]  # a dataset view: the near edge is out of the image
    tf = find_table_frame(CameraFrame(f.rgb, f.depth, f.K, None))
    T_true, T = f.T_world_camera, tf.T_table_camera
    # the axes are the world's (the heading comes from the edges it sees) ...
    for k in range(3):
        assert _angle(T[:3, k], T_true[:3, k]) < 1.0, k
    # ... and the camera's height above the table is right; the origin is the visible part's centre
    assert abs(T[2, 3] - T_true[2, 3]) < 0.01
    # every side it says it saw is where the true table's edge is
    origin = (T_true @ np.linalg.inv(T))[:3, 3]  # the table frame's origin in the world
    t = DEFAULT_TABLE
    edges = {
        "left": (origin[0] - tf.table.length / 2, t.xmin),
        "right": (origin[0] + tf.table.length / 2, t.xmax),
        "front": (origin[1] - tf.table.width / 2, t.ymin),
        "back": (origin[1] + tf.table.width / 2, t.ymax),
    }
    assert "back" in tf.sides_seen
    for side in tf.sides_seen:
        assert abs(edges[side][0] - edges[side][1]) < 0.01, (side, edges[side])


def test_no_plane_is_one_clear_error():
    from sgbot.observe.table_frame import find_table_frame

    rng = np.random.default_rng(0)
    depth = rng.uniform(0.3, 1.5, size=(60, 80)).astype(np.float32)  # a cloud of noise, no plane
    K = np.array([[60.0, 0, 40], [0, 60.0, 30], [0, 0, 1]])
    with pytest.raises(ValueError, match="plane"):
        find_table_frame(CameraFrame(np.zeros((60, 80, 3), np.uint8), depth, K, None))


def test_geometric_segmenter_finds_every_object_including_flat_cutlery(generated):
    from sgbot.observe.geometric import GeometricSegmenter

    seg = GeometricSegmenter()  # class-agnostic: clusters only
    cams = [look_at(np.zeros(3), 1.0, -90, 60, width=320, height=240, fov_y=50.0)]
    (f,) = _render(generated, cams)
    masks = seg.segment(f)
    assert all(cls == "obstacle" and conf == 0.0 for _, cls, conf in masks.values())
    found = 0
    visible = [n for n in generated.objects if np.count_nonzero(f.seg == n + 1) >= 30]
    for n in visible:
        truth = f.seg == n + 1
        best = max(
            (np.logical_and(m, truth).sum() / np.logical_or(m, truth).sum() for m, _, _ in masks.values()),
            default=0,
        )
        found += best >= 0.5
    assert found >= len(visible) - 1, (found, len(visible), [generated.objects[n].cls for n in visible])
    # no mask covers the table
    table = f.seg == 1
    assert all(np.logical_and(m, table).sum() < 0.05 * m.sum() for m, _, _ in masks.values())


def test_empty_table_gives_no_objects(generated):
    from sgbot.observe.geometric import GeometricSegmenter

    scene = Scene(DEFAULT_TABLE)
    try:
        f = scene.render(look_at(np.zeros(3), 1.0, -90, 60, width=160, height=120, fov_y=50.0))
    finally:
        scene.close()
    assert GeometricSegmenter().segment(add_noise(f, np.random.default_rng(1))) == {}


def test_observe_with_per_frame_ids_joins_views_in_3d(generated):
    from sgbot.observe import GroundTruthSegmenter, observe

    classes = {n: m.cls for n, m in generated.objects.items()}

    class Shuffled:
        """Ground-truth masks under per-frame ids (a stand-in for a learned segmenter)."""

        stable_ids = False

        def __init__(self):
            self.gt = GroundTruthSegmenter(classes)
            self.rng = np.random.default_rng(0)

        def segment(self, frame):
            masks = self.gt.segment(frame)
            ids = self.rng.permutation(len(masks)) + 1
            return {int(i): (m, c, 0.9) for i, (m, c) in zip(ids, masks.values())}

    frames = generated.initial.frames
    truth = observe(frames, GroundTruthSegmenter(classes))
    seen = observe(frames, Shuffled())
    assert len(seen.objects) == len(truth.objects)
    assert sorted(o.cls for o in seen.objects.values()) == sorted(o.cls for o in truth.objects.values())
    for o in seen.objects.values():  # each joined object is one true object, its views fused
        d = [np.linalg.norm(o.box[3:5] - t.box[3:5]) for t in truth.objects.values()]
        assert min(d) < 0.01
        assert 0 < o.confidence <= 0.9
        assert set(o.masks) <= {0, 1}
