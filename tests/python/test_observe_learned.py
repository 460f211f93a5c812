"""The learned segmenter (sgbot.observe.learned): features, the training data and its targets, the
training loop (loss, determinism, resume), the grouping of pixels into instances, the segmenter's
contract and its bad inputs, the measurement, the command, and the shipped weights on a render."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from sgbot.base import vocab
from sgbot.observe.learned.config import HEAD_CLASSES, NetConfig, TrainSettings, tiny_recipe
from sgbot.observe.learned.data import build_cache, sample_batch
from sgbot.observe.learned.features import FEATURES, input_features, resize_frame, scale_intrinsics
from sgbot.observe.learned.measure import evaluate_segmenter, match_frame
from sgbot.observe.learned.segmenter import LearnedSegmenter, _group, split_by_components
from sgbot.observe.learned.train import train_segmenter
from sgbot.observe.learned.weights import save_file, shipped_weights

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _frame(rgb, depth, K):
    return SimpleNamespace(rgb=rgb, depth=depth, K=K, T_world_camera=None)


# ----------------------------------------------------------------------------- features


def test_head_classes_are_the_background_then_the_object_classes_without_the_table():
    assert HEAD_CLASSES[0] == "background"
    assert set(HEAD_CLASSES[1:]) == set(vocab.OBJECT_CLASSES) - {vocab.SUPPORT_CLASS}
    assert len(HEAD_CLASSES) == 13


def test_features_of_a_plane_facing_the_camera():
    """A fronto-parallel plane at 1 m: no relief, normals (0, 0, -1), a pixel of 1000/f mm."""
    h, w, f = 48, 64, 250.0
    K = np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1]])
    rgb = np.full((h, w, 3), 128, np.uint8)
    x = input_features(rgb, np.ones((h, w), np.float32), K)
    assert x.shape == (len(FEATURES), h, w) and x.dtype == np.float32
    named = dict(zip(FEATURES, x))
    np.testing.assert_allclose(named["relief"], 0.0, atol=1e-5)
    np.testing.assert_allclose(named["nz"], -1.0, atol=1e-5)
    np.testing.assert_allclose(named["pixel_mm"], 1000.0 / f / 4.0 - 1.0, atol=1e-5)
    np.testing.assert_allclose(named["valid"], 1.0)


def test_features_without_depth_are_finite_and_mark_it():
    K = np.array([[100.0, 0, 16], [0, 100.0, 12], [0, 0, 1]])
    x = input_features(np.zeros((24, 32, 3), np.uint8), np.zeros((24, 32), np.float32), K)
    assert np.all(np.isfinite(x))
    named = dict(zip(FEATURES, x))
    assert np.all(named["valid"] == -1.0) and np.all(named["relief"] == 0.0) and np.all(named["nz"] == 0.0)


def test_a_box_on_a_plane_stands_out_in_the_relief():
    h, w = 64, 64
    depth = np.ones((h, w), np.float32)
    depth[28:36, 28:36] = 0.9  # 10 cm nearer
    x = dict(
        zip(FEATURES, input_features(np.zeros((h, w, 3), np.uint8), depth, np.diag([100.0, 100.0, 1.0])))
    )
    assert x["relief"][32, 32] < -1.5 and abs(x["relief"][5, 5]) < 0.05


def test_resized_intrinsics_keep_a_point_on_its_pixel():
    """A point that projects to pixel (u, v) at full resolution projects to where OpenCV's resize
    puts that pixel: (u + 0.5) * s - 0.5."""
    K = np.array([[514.7, 0, 320.0], [0, 514.7, 239.0], [0, 0, 1]])
    p = np.array([0.1, -0.05, 0.9])
    uv = (K @ p)[:2] / p[2]
    small = scale_intrinsics(K, 0.5, 0.5)
    np.testing.assert_allclose((small @ p)[:2] / p[2], (uv + 0.5) * 0.5 - 0.5, atol=1e-9)
    rgb, depth, K2 = resize_frame(
        np.zeros((480, 640, 3), np.uint8), np.ones((480, 640), np.float32), K, (240, 320)
    )
    assert rgb.shape == (240, 320, 3) and depth.shape == (240, 320) and np.allclose(K2, small)


def test_resized_depth_ignores_missing_pixels():
    depth = np.ones((4, 4), np.float32)
    depth[0, 0], depth[0, 1] = 0.0, np.nan
    _, small, _ = resize_frame(np.zeros((4, 4, 3), np.uint8), depth, np.eye(3), (2, 2))
    np.testing.assert_allclose(small, 1.0)


# ----------------------------------------------------------------------------- data and targets


def test_cache_holds_every_view_of_both_states(tiny_data):
    cache = build_cache(tiny_data.train, NetConfig())
    assert len(cache) == 4 * len(tiny_data.train)
    assert cache.factor == 1  # 160 x 120 renders (fy ~ 129) are shrunk by no whole factor
    assert cache.rgb.shape[1:] == (120, 160, 3)


def test_batch_targets_match_the_segmentation(tiny_data, monkeypatch):
    """With the crop covering the whole frame and no augmentation, the semantic target is the
    one-hot class image of seg, and the heatmap peaks (value 1) sit at each object's centroid."""
    from sgbot.observe.learned import data

    monkeypatch.setattr(data, "_crop_origin", lambda *args: (0, 0))
    net = NetConfig()
    cache = build_cache(tiny_data.train[:1], net)
    plain = TrainSettings(
        crop=(128, 160),
        recolour_share=0,
        hue_share=0,
        grey_share=0,
        shuffle_share=0,
        flip_share=0,
        no_depth_share=0,
    )
    batch = sample_batch(cache, [0], np.random.default_rng(0), plain, net)
    view = tiny_data.train[0].initial.views[0]
    classes = tiny_data.train[0].classes
    expected = np.zeros((128, 160), np.int64)
    for node, cls in classes.items():
        if cls != vocab.SUPPORT_CLASS:
            expected[:120][view.seg == node + 1] = HEAD_CLASSES.index(cls)
    assert batch["input"].shape == (1, len(FEATURES), 128, 160)
    np.testing.assert_array_equal(batch["semantic"][0].argmax(0).numpy(), expected)
    np.testing.assert_allclose(batch["semantic"].sum(1).numpy(), 1.0, atol=1e-6)
    node = next(n for n, c in classes.items() if c != vocab.SUPPORT_CLASS and (view.seg == n + 1).sum() > 20)
    ys, xs = np.nonzero(view.seg == node + 1)
    cy, cx = int(round(ys.mean())), int(round(xs.mean()))
    assert batch["heat"][0, 0, cy, cx] > 0.8
    off = batch["offset"][0, :, ys, xs].numpy() * net.offset_scale  # pixel -> centroid
    np.testing.assert_allclose((ys + off[0]).mean(), ys.mean(), atol=1e-3)
    np.testing.assert_allclose((xs + off[1]).mean(), xs.mean(), atol=1e-3)


def test_recolouring_changes_objects_not_their_targets(tiny_data):
    net = NetConfig()
    cache = build_cache(tiny_data.train[:1], net)
    base = dict(
        crop=(64, 64), hue_share=0, grey_share=0, shuffle_share=0, no_depth_share=0, contrast=0, brightness=0
    )
    a = sample_batch(cache, [0, 1], np.random.default_rng(3), TrainSettings(**base, recolour_share=0), net)
    b = sample_batch(cache, [0, 1], np.random.default_rng(3), TrainSettings(**base, recolour_share=1), net)
    assert torch.equal(a["semantic"], b["semantic"]) and torch.equal(a["heat"], b["heat"])
    objects = a["semantic"][:, 0:1] < 0.5
    changed = (a["input"][:, :3] - b["input"][:, :3]).abs().sum(1, keepdim=True) > 0.1
    assert changed[objects].float().mean() > 0.5 and changed[~objects].float().mean() < 0.05


# ----------------------------------------------------------------------------- training


def test_training_lowers_the_loss_and_writes_a_weights_file(tiny_weights):
    s = tiny_weights.summary
    assert s["steps"] == 3 * 3 and Path(s["path"]).is_file() and Path(s["checkpoint"]).is_file()
    doc = torch.load(s["path"], weights_only=True)
    assert doc["kind"] == "segmenter" and doc["meta"]["frames"] == 12
    first, last = torch.load(s["checkpoint"], weights_only=True)["history"][0][1], s["final_loss"]
    assert last < first


def test_training_is_deterministic_and_resumes_where_it_stopped(tiny_data, tmp_path):
    recipe = tiny_recipe(epochs=2)
    a = train_segmenter(tiny_data.train, tmp_path / "a.pt", recipe=recipe, threads=1, log=None)

    class Stop(Exception):
        pass

    def stop_after_first_epoch(line: str) -> None:
        if line.startswith("epoch 1/"):
            raise Stop

    with pytest.raises(Stop):
        train_segmenter(
            tiny_data.train, tmp_path / "b.pt", recipe=recipe, threads=1, log=stop_after_first_epoch
        )
    b = train_segmenter(tiny_data.train, tmp_path / "b.pt", recipe=recipe, threads=1, log=None)
    assert b["steps_run"] == a["steps"] // 2
    wa = torch.load(a["path"], weights_only=True)["model"]
    wb = torch.load(b["path"], weights_only=True)["model"]
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    with pytest.raises(ValueError, match="another recipe"):
        train_segmenter(tiny_data.train, tmp_path / "b.pt", recipe=tiny_recipe(epochs=3), threads=1, log=None)


# ----------------------------------------------------------------------------- grouping


def test_an_instance_whose_full_resolution_pixels_fall_apart_is_cut_in_pieces():
    # one instance at the working resolution: two spoons 2 full-resolution pixels apart, and a
    # 3-pixel speck of the same instance that stays with the larger piece
    full = np.zeros((40, 60), dtype=np.int32)
    full[5:35, 10:14] = 1
    full[5:35, 16:20] = 1
    full[2, 40:43] = 1
    full[20:30, 45:55] = 2  # another instance, whole
    foreground = full > 0
    out = split_by_components(full, foreground, min_pixels=20)
    pieces = {int(out[10, 11]), int(out[10, 17]), int(out[25, 50])}
    assert len(pieces) == 3 and 0 not in pieces
    assert (
        out[2, 40] == out[10, 11] or out[2, 40] == out[10, 17]
    )  # the speck joins its instance's largest piece
    assert np.all((out > 0) == foreground)
    for k in np.unique(out[out > 0]):  # no piece holds two instances
        assert len(np.unique(full[out == k])) == 1
    # pixels the full-resolution foreground joins stay one instance
    assert len(np.unique(split_by_components(full, np.ones_like(foreground), 20)[full == 1])) == 1


def test_grouping_splits_touching_objects_by_their_centres():
    """Two touching bars (one component) with a centre each, and a lone blob without a centre."""
    fg = np.zeros((20, 30), bool)
    fg[5:15, 2:10] = fg[5:15, 10:18] = True
    fg[2:5, 24:28] = True
    heat = np.zeros((20, 30), np.float32)
    heat[10, 6], heat[10, 14] = 0.9, 0.8
    ys, xs = np.mgrid[0:20, 0:30]
    target_x = np.where(xs < 10, 6, 14)
    offset = np.stack([10 - ys, target_x - xs]).astype(np.float32)
    ids = _group(fg, heat, offset, 0.1)
    left, right, blob = ids[10, 4], ids[10, 16], ids[3, 25]
    assert len({left, right, blob}) == 3 and 0 not in (left, right, blob)
    assert np.all(ids[5:15, 2:10] == left) and np.all(ids[5:15, 10:18] == right)
    assert np.all(ids[~fg] == 0)


def test_a_spurious_centre_winning_a_sliver_does_not_split_an_object():
    fg = np.zeros((20, 30), bool)
    fg[5:15, 2:20] = True
    heat = np.zeros((20, 30), np.float32)
    heat[10, 10], heat[5, 19] = 0.9, 0.5  # the second peak sits in a corner
    ys, xs = np.mgrid[0:20, 0:30]
    offset = np.stack([10 - ys, 10 - xs]).astype(np.float32)
    offset[:, 5:7, 18:20] = 0  # four corner pixels vote for themselves (nearest the corner peak)
    ids = _group(fg, heat, offset, 0.1)
    assert set(np.unique(ids[fg]).tolist()) == {1}


# ----------------------------------------------------------------------------- the segmenter


def test_segment_returns_disjoint_masks_with_classes(tiny_weights, tiny_data):
    seg = LearnedSegmenter(tiny_weights.path, min_pixels=1, score_threshold=0.0)
    assert seg.classes == HEAD_CLASSES
    frame = tiny_data.test[0].initial.views[0].frame()
    out = seg.segment(frame)
    assert list(out) == list(range(1, len(out) + 1))
    total = np.zeros(frame.depth.shape, int)
    for mask, cls, conf in out.values():
        assert mask.shape == frame.depth.shape and mask.dtype == bool and mask.any()
        assert cls in HEAD_CLASSES[1:] and 0.0 <= conf <= 1.0
        total += mask
    assert total.max() <= 1
    probs = seg.class_probabilities(frame)
    assert probs.shape == (len(HEAD_CLASSES),) + frame.depth.shape and probs.dtype == np.float32
    np.testing.assert_allclose(probs.sum(0), 1.0, atol=1e-5)
    again = seg.segment(frame)
    assert again.keys() == out.keys() and all(np.array_equal(again[k][0], out[k][0]) for k in out)


def test_any_resolution_and_no_depth(tiny_weights, tiny_data):
    seg = LearnedSegmenter(tiny_weights.path, min_pixels=1, score_threshold=0.0)
    view = tiny_data.test[0].initial.views[0]
    big = _frame(
        np.repeat(np.repeat(view.rgb, 2, 0), 2, 1),
        np.repeat(np.repeat(view.depth, 2, 0), 2, 1),
        scale_intrinsics(view.K, 2, 2),
    )
    assert seg.class_probabilities(big).shape[1:] == (240, 320)
    assert all(m.shape == (240, 320) for m, _, _ in seg.segment(big).values())
    blind = _frame(view.rgb, np.full(view.depth.shape, np.nan, np.float32), view.K)
    assert isinstance(seg.segment(blind), dict)
    mirrored = LearnedSegmenter(tiny_weights.path, min_pixels=1, score_threshold=0.0, flip_test=True)
    probs = mirrored.class_probabilities(view.frame())
    assert probs.shape[1:] == view.depth.shape and np.allclose(probs.sum(0), 1.0, atol=1e-5)
    assert torch.get_num_threads() == 1  # restored after each call


def test_bad_frames_are_refused_naming_the_attribute(tiny_weights, tiny_data):
    seg = LearnedSegmenter(tiny_weights.path)
    view = tiny_data.test[0].initial.views[0]
    rgb, depth, K = view.rgb, view.depth, view.K
    cases = {
        "frame.depth": _frame(rgb, depth[:-1], K),
        "frame.rgb": _frame(rgb.astype(np.float32), depth, K),
        "frame.K": _frame(rgb, depth, np.eye(2)),
    }
    for name, frame in cases.items():
        with pytest.raises(ValueError, match=name.replace(".", r"\.")):
            seg.segment(frame)
    with pytest.raises(ValueError, match=r"frame\.K"):
        seg.segment(SimpleNamespace(rgb=rgb, depth=depth))
    with pytest.raises(ValueError, match=r"frame\.K"):
        seg.segment(_frame(rgb, depth, np.zeros((3, 3))))


def test_bad_weights_and_settings_are_refused(tmp_path, tiny_weights):
    with pytest.raises(ValueError, match="weights: .* does not exist"):
        LearnedSegmenter(tmp_path / "none.pt")
    (tmp_path / "text.pt").write_text("not a model")
    with pytest.raises(ValueError, match="weights: .*not a readable torch file"):
        LearnedSegmenter(tmp_path / "text.pt")
    torch.save({"format": "sgbot-model", "kind": "graph"}, tmp_path / "graph.pt")
    with pytest.raises(ValueError, match="not a segmenter file"):
        LearnedSegmenter(tmp_path / "graph.pt")
    doc = torch.load(tiny_weights.path, weights_only=True)
    save_file(
        tmp_path / "cut.pt",
        {"config": doc["config"], "model": {k: v for k, v in list(doc["model"].items())[3:]}},
    )
    with pytest.raises(ValueError, match="does not fit"):
        LearnedSegmenter(tmp_path / "cut.pt")
    for kwargs, name in (
        ({"score_threshold": 2}, "score_threshold"),
        ({"num_threads": 0}, "num_threads"),
        ({"min_pixels": 0}, "min_pixels"),
        ({"edge_threshold": -0.1}, "edge_threshold"),
        ({"centre_threshold": "high"}, "centre_threshold"),
    ):
        with pytest.raises(ValueError, match=name):
            LearnedSegmenter(tiny_weights.path, **kwargs)


# ----------------------------------------------------------------------------- measuring


def test_overlap_measures_of_hand_made_masks():
    gt = np.zeros((10, 10), int)
    gt[0:4, 0:4] = 1  # 16 px
    gt[6:10, 6:10] = 2  # 16 px
    perfect = match_frame(gt.copy(), gt)
    assert perfect["precision"] == perfect["recall"] == perfect["f"] == 1.0
    pred = np.zeros_like(gt)
    pred[0:4, 0:2] = 5  # half of object 1
    pred[0:4, 2:4] = 6  # the other half: unmatched, it counts against precision
    m = match_frame(pred, gt)
    assert m["precision"] == pytest.approx(8 / 16) and m["recall"] == pytest.approx(8 / 32)
    assert m["pairs"] == [(1, 5, 0.5)] or m["pairs"] == [(1, 6, 0.5)]


def test_evaluation_of_a_perfect_segmenter(tiny_data):
    class Oracle:
        def __init__(self, classes):
            self.classes = classes

        def segment(self, frame):
            return {
                n: (frame.seg == n + 1, c, 1.0) for n, c in self.classes.items() if c != vocab.SUPPORT_CLASS
            }

    rec = tiny_data.test[0]
    r = evaluate_segmenter(Oracle(rec.classes), [rec])
    assert r["frames"] == 4 and r["overlap_f"] == 1.0 and r["class_accuracy"] == 1.0 and r["mask_iou"] == 1.0


# ----------------------------------------------------------------------------- the command and the package


def test_train_segmenter_command(tiny_data, tmp_path, capsys):
    from sgbot.cli.main import main

    out = tmp_path / "seg.pt"
    args = ["train", "segmenter", "--data", str(tiny_data.root), "--out", str(out), "--size", "tiny"]
    assert main([*args, "--epochs", "1", "--threads", "1", "--quiet"]) == 0
    assert out.is_file() and "segmenter: 3 steps" in capsys.readouterr().out
    assert main([*args, "--epochs", "0"]) == 2
    assert "--epochs" in capsys.readouterr().err
    # the second pass alone, on the first pass already there
    first = torch.load(out, weights_only=True)
    assert main([*args, "--refine-only", "--threads", "1", "--quiet"]) == 0
    assert "refiner: 3 steps" in capsys.readouterr().out
    again = torch.load(out, weights_only=True)
    assert all(torch.equal(first["model"][k], again["model"][k]) for k in first["model"])
    assert main([*args[:-4], "--out", str(tmp_path / "none.pt"), "--refine-only", "--quiet"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_importing_sgbot_observe_loads_no_torch():
    code = "import sys, sgbot.observe; print('torch' in sys.modules, 'sgbot.observe.learned' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=dict(os.environ),  # the package the tests run: installed, or the tree via PYTHONPATH
        check=True,
    )
    assert out.stdout.split() == ["False", "False"]


@pytest.mark.skipif(not shipped_weights().is_file(), reason="no shipped segmenter weights")
def test_shipped_weights_find_the_objects_of_a_render():
    """A 640 x 480 scene of seven objects (cup, teaspoon, bowl, tablespoon, plate, fork, knife) drawn
    from the dataset's object library with another seed, rendered now: the UOIS overlap F and the
    class accuracy of its four frames (the shipped weights give 0.96 and 0.93)."""
    from sgbot.data import generate_scene, record_of
    from sgbot.data.generate import GenerationConfig

    rec = record_of(
        generate_scene(GenerationConfig(scenes=1, test=0, seed=3, points=500, settle_steps=300), 0)
    )
    assert len(rec.classes) == 7
    r = evaluate_segmenter(LearnedSegmenter(), [rec])
    assert r["overlap_f"] > 0.9 and r["class_accuracy"] > 0.8


def test_every_segmenter_of_the_registry_says_whether_its_ids_are_stable():
    """Per-frame ids joined as if they were node ids fuse unrelated instances and move the wrong
    bodies: only the simulator's masks carry node ids; the others number every frame afresh."""
    from sgbot.base import vocab
    from sgbot.observe.registry import make_segmenter

    for name in vocab.SEGMENTERS:
        segmenter = (
            make_segmenter(name, classes={1: "cup"}) if name == "ground-truth" else make_segmenter(name)
        )
        assert hasattr(segmenter, "stable_ids"), name
        assert segmenter.stable_ids is (name == "ground-truth"), name
