"""The instance classifier (sgbot.observe.classify): the mask's frame, patches and their size
features on hand-made frames, the cached training instances and their augmentation, training
(determinism, a falling loss), the classifier's contract and bad inputs, the measurement, and the
shipped weights on a render."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import torch

from sgbot.base import vocab
from sgbot.observe.classify.classifier import InstanceClassifier
from sgbot.observe.classify.config import CLASSES, ClassifierRecipe, PatchConfig, TrainSettings, tiny_recipe
from sgbot.observe.classify.data import PatchSet, build_patches, frame_instances, sample
from sgbot.observe.classify.measure import changed_mask, evaluate_classifier
from sgbot.observe.classify.patches import extract_patch, mask_frame
from sgbot.observe.classify.train import train_classifier
from sgbot.observe.classify.views import CHANNELS, SCALARS, net_input, render
from sgbot.observe.classify.weights import shipped_weights, write_recipe_entry

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def tiny_weights(tiny_data, tmp_path_factory):
    folder = tmp_path_factory.mktemp("classifier")
    with torch.random.fork_rng():
        report = train_classifier(
            tiny_data.root,
            folder / "tiny.pt",
            threads=1,
            progress=None,
            recipe=tiny_recipe(epochs=6),
            cache_folder=folder / "cache",
        )
    return SimpleNamespace(path=folder / "tiny.pt", report=report, folder=folder)


def _plane_frame(f=500.0, h=240, w=320, distance=1.0):
    """A fronto-parallel grey plane ``distance`` metres away (optical axis through the centre)."""
    K = np.array([[f, 0.0, (w - 1) / 2], [0.0, f, (h - 1) / 2], [0.0, 0.0, 1.0]])
    rgb = np.full((h, w, 3), 90, np.uint8)
    depth = np.full((h, w), distance, np.float32)
    return SimpleNamespace(rgb=rgb, depth=depth, K=K, T_world_camera=None)


def _bar(frame, length_m, width_m, angle_deg, lift_m=0.05, colour=(200, 40, 40)):
    """A flat bar ``lift_m`` in front of the plane at the image centre, turned by ``angle_deg``; its mask."""
    h, w = frame.depth.shape
    z = float(frame.depth[h // 2, w // 2]) - lift_m
    f = frame.K[0, 0]
    size = (length_m * f / z, width_m * f / z)
    corners = cv2.boxPoints(((w / 2, h / 2), size, angle_deg))
    mask = np.zeros((h, w), np.uint8)
    cv2.fillPoly(mask, [np.round(corners).astype(np.int32)], 1)
    mask = mask.astype(bool)
    frame.rgb[mask] = colour
    frame.depth[mask] = z
    return mask


# ----------------------------------------------------------------------------- patches


def test_the_head_classes_are_the_object_classes_without_the_table():
    assert CLASSES == tuple(c for c in vocab.OBJECT_CLASSES if c != vocab.SUPPORT_CLASS)
    assert len(CLASSES) == 12 and "obstacle" in CLASSES and vocab.SUPPORT_CLASS not in CLASSES


def test_the_mask_frame_follows_a_turned_bar_and_puts_the_heavier_end_first():
    frame = _plane_frame()
    mask = _bar(frame, 0.2, 0.03, 30.0)
    mf = mask_frame(mask)
    angle = math.degrees(math.atan2(mf.axes[0, 1], mf.axes[0, 0])) % 180.0
    assert angle == pytest.approx(30.0, abs=1.5)
    z = 0.95
    assert 2 * mf.half[0] == pytest.approx(0.2 * 500 / z, rel=0.05)
    assert 2 * mf.half[1] == pytest.approx(0.03 * 500 / z, rel=0.2)
    # a disk on one end (a spoon's bowl): the major axis points towards it, whichever way it lies
    for side in (-1, 1):
        spoon = mask.copy().astype(np.uint8)
        end = np.array(
            [160 + side * 90 * math.cos(math.radians(30)), 120 + side * 90 * math.sin(math.radians(30))]
        )
        cv2.circle(spoon, tuple(int(v) for v in np.round(end)), 12, 1, -1)
        mf = mask_frame(spoon.astype(bool))
        towards = end - mf.centre
        assert float(towards @ mf.axes[0]) > 0
    assert mask_frame(np.zeros((10, 10), bool)) is None


def test_render_lays_the_bar_along_the_width_with_its_size_in_metres():
    config = PatchConfig()
    frame = _plane_frame()
    mask = _bar(frame, 0.2, 0.03, 30.0)
    patch = extract_patch(frame.rgb, frame.depth, frame.K, mask, config)
    view = render(patch, config)
    x = net_input(view)
    assert x.shape == (len(CHANNELS), config.height, config.width) and x.dtype == np.float32
    named = dict(zip(CHANNELS, x))
    rows, cols = np.nonzero(named["mask"] > 0.5)
    assert np.ptp(cols) > 3 * np.ptp(rows)  # along the width
    assert np.ptp(cols) == pytest.approx(config.width / (1 + 2 * config.margin), rel=0.12)
    # the bar stands 5 cm out of the plane: positive relief on it, none on the plane around it
    on, off = named["mask"] > 0.9, (named["mask"] == 0) & (view.window > 0)
    assert named["relief"][on].mean() > 0.1 and abs(float(named["relief"][off].mean())) < 0.02
    s = dict(zip(SCALARS, view.scalars))
    assert math.exp(s["log_length_image"]) * 0.1 == pytest.approx(0.2, rel=0.05)
    assert math.exp(s["log_width_image"]) * 0.1 == pytest.approx(0.03, rel=0.2)
    assert math.exp(s["log_length_3d"]) * 0.1 == pytest.approx(0.2, rel=0.1)
    assert math.exp(s["log_thickness_3d"]) * 0.1 < 0.005  # a flat bar
    assert math.exp(s["log_area"]) * 0.01 == pytest.approx(0.2 * 0.03, rel=0.15)
    assert s["depth_share"] == 1.0 and s["at_border"] == 0.0
    assert math.exp(s["log_pixels"]) * 1000 == pytest.approx(mask.sum(), rel=0.02)


def test_the_size_features_measure_metres_not_pixels():
    """The same bar twice as far (half the pixels) keeps its metric size features."""
    config = PatchConfig()
    near, far = _plane_frame(distance=0.8), _plane_frame(distance=1.6)
    a = render(extract_patch(near.rgb, near.depth, near.K, _bar(near, 0.2, 0.04, 10.0), config), config)
    b = render(extract_patch(far.rgb, far.depth, far.K, _bar(far, 0.2, 0.04, 10.0), config), config)
    for name in ("log_length_3d", "log_width_3d", "log_length_image", "log_width_image", "log_area"):
        i = SCALARS.index(name)
        assert a.scalars[i] == pytest.approx(b.scalars[i], abs=0.12), name
    assert b.scalars[SCALARS.index("log_pixels")] == pytest.approx(
        a.scalars[SCALARS.index("log_pixels")] - math.log(4), abs=0.15
    )


def test_a_large_object_is_shrunk_into_its_patch_and_keeps_its_size():
    config = PatchConfig()
    frame = _plane_frame(f=1000.0, h=600, w=800)
    mask = _bar(frame, 0.3, 0.2, 0.0)  # 330 x 220 pixels: far more than 96 x 48
    patch = extract_patch(frame.rgb, frame.depth, frame.K, mask, config)
    assert patch.reduction > 2.5 and max(patch.rgb.shape[:2]) < 150
    view = render(patch, config)
    assert math.exp(view.scalars[SCALARS.index("log_length_image")]) * 0.1 == pytest.approx(0.3, rel=0.05)
    assert math.exp(view.scalars[SCALARS.index("log_pixels")]) * 1000 == pytest.approx(mask.sum(), rel=0.05)


def test_an_object_cut_by_the_border_and_one_without_depth():
    config = PatchConfig()
    frame = _plane_frame()
    mask = np.zeros(frame.depth.shape, bool)
    mask[100:140, :30] = True  # runs off the left edge
    frame.depth[mask] = 0.95
    view = render(extract_patch(frame.rgb, frame.depth, frame.K, mask, config), config)
    assert view.scalars[SCALARS.index("at_border")] == 1.0
    assert np.all(np.isfinite(net_input(view)))
    # what lies beyond the frame is blanked like context beyond the margin: less context than
    # the same object away from the border has
    inner = np.roll(mask, 100, axis=1)
    frame.depth[inner] = 0.95
    away = render(extract_patch(frame.rgb, frame.depth, frame.K, inner, config), config)
    assert away.scalars[SCALARS.index("at_border")] == 0.0
    assert view.window.sum() < 0.95 * away.window.sum()
    np.testing.assert_allclose(view.scalars[:6], away.scalars[:6], atol=0.05)
    frame.depth[:] = np.nan
    view = render(extract_patch(frame.rgb, frame.depth, frame.K, mask, config), config)
    x = dict(zip(CHANNELS, net_input(view)))
    assert np.all(view.scalars[: SCALARS.index("depth_share") + 1] == 0.0)
    assert (
        np.all(x["valid"][view.window > 0] == -1.0) and np.all(x["depth"] == 0) and np.all(x["relief"] == 0)
    )


# ----------------------------------------------------------------------------- data


def test_the_instances_of_a_split_are_cut_out_once_and_read_back(tiny_data, tmp_path):
    config = tiny_recipe().patch
    patches = build_patches(tiny_data.train, config, CLASSES)
    expected = sum(
        len(frame_instances(v.seg, dict(r.classes), CLASSES, config.min_pixels))
        for r in tiny_data.train
        for s in (r.initial, r.goal)
        for v in s.views
    )
    assert len(patches) == expected > 0
    assert set(patches.labels.tolist()) <= set(range(len(CLASSES)))
    truth = [CLASSES.index(c) for r in tiny_data.train for c in r.classes.values() if c in CLASSES]
    assert set(patches.labels.tolist()) <= set(truth)
    path = patches.save(tmp_path / "p.npz")
    back = PatchSet.load(path)
    assert len(back) == len(patches) and back.classes == patches.classes
    one, two = patches.patch(3), back.patch(3)
    np.testing.assert_array_equal(one.rgb, two.rgb)
    np.testing.assert_array_equal(one.geometry, two.geometry)


def test_augmented_samples_are_seeded_and_vary(tiny_data):
    config, settings = tiny_recipe().patch, TrainSettings()
    patches = build_patches(tiny_data.train[:1], config, CLASSES)
    a = sample(patches, 0, np.random.default_rng(5), settings, config)
    b = sample(patches, 0, np.random.default_rng(5), settings, config)
    c = sample(patches, 0, np.random.default_rng(6), settings, config)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])
    assert a[0].shape == (len(CHANNELS), config.height, config.width) and a[1].shape == (len(SCALARS),)
    plain = sample(
        patches,
        0,
        np.random.default_rng(5),
        TrainSettings(
            erode_share=0,
            cut_share=0,
            coarse_share=0,
            jitter_px=0,
            jitter_degrees=0,
            jitter_scale=0,
            recolour_share=0,
            hue_share=0,
            grey_share=0,
            shuffle_share=0,
            contrast=0,
            brightness=0,
            no_depth_share=0,
        ),
        config,
    )
    view = render(patches.patch(0), config)
    np.testing.assert_allclose(plain[0], net_input(view), atol=1e-5)


def test_changed_masks_grow_and_shrink():
    mask = np.zeros((40, 40), bool)
    mask[10:30, 15:25] = True
    assert changed_mask(mask, 2).sum() > mask.sum() > changed_mask(mask, -2).sum() > 0
    assert changed_mask(mask, 0) is mask
    tiny = np.zeros((40, 40), bool)
    tiny[5, 5] = True
    assert changed_mask(tiny, -2).sum() == 1  # an erosion that would leave nothing keeps the mask


# ----------------------------------------------------------------------------- training


def test_training_lowers_the_loss_and_writes_a_loadable_weights_file(tiny_weights):
    report = tiny_weights.report
    history = report["history"]
    assert len(history) == 6 and history[-1][1] < history[0][1]
    assert report["bytes"] == tiny_weights.path.stat().st_size and report["instances"] > 20
    assert set(report["per_class"]) == set(CLASSES) and not report["cached"]
    clf = InstanceClassifier(tiny_weights.path)
    assert clf.classes == CLASSES and clf.patch == tiny_recipe().patch
    assert clf.meta["recipe"] == tiny_recipe(epochs=6).to_dict()


def test_training_is_deterministic_and_reuses_its_cut_out_instances(tiny_data, tiny_weights, tmp_path):
    with torch.random.fork_rng():
        report = train_classifier(
            tiny_data.root,
            tmp_path / "again.pt",
            threads=1,
            progress=None,
            recipe=tiny_recipe(epochs=6),
            cache_folder=tiny_weights.folder / "cache",
        )
    assert report["cached"]
    a = torch.load(tiny_weights.path, weights_only=True)["model"]
    b = torch.load(tmp_path / "again.pt", weights_only=True)["model"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(ValueError, match="epochs"):
        train_classifier(tiny_data.root, tmp_path / "x.pt", epochs=0, progress=None)
    with pytest.raises(ValueError, match="threads"):
        train_classifier(tiny_data.root, tmp_path / "x.pt", threads=0, progress=None)
    with pytest.raises(ValueError, match="data_dir"):
        train_classifier(tmp_path / "nowhere", tmp_path / "x.pt", progress=None)


def test_the_recipe_round_trips_and_refuses_unknown_keys(tmp_path):
    recipe = tiny_recipe(epochs=3, seed=4)
    assert ClassifierRecipe.from_dict(json.loads(json.dumps(recipe.to_dict()))) == recipe
    with pytest.raises(ValueError, match="unknown keys"):
        ClassifierRecipe.from_dict({"train": {"epoch": 3}})
    with pytest.raises(ValueError, match="width"):
        PatchConfig(width=30)
    path = tmp_path / "recipe.json"
    path.write_text(json.dumps({"segmenter": {"a": 1}, "classifier": {"old": True}}))
    write_recipe_entry(path, {"new": 1})
    assert json.loads(path.read_text()) == {"segmenter": {"a": 1}, "classifier": {"new": 1}}


# ----------------------------------------------------------------------------- the classifier


def test_classify_gives_one_class_and_confidence_per_mask(tiny_weights, tiny_data):
    clf = InstanceClassifier(tiny_weights.path, bf16=False)
    view = tiny_data.test[0].initial.views[0]
    found = frame_instances(view.seg, dict(tiny_data.test[0].classes), CLASSES, 8)
    masks = [m for _, m in found]
    out = clf.classify(view.frame(), masks)
    assert len(out) == len(masks)
    assert all(c in CLASSES and 0.0 <= p <= 1.0 for c, p in out)
    probs = clf.probabilities(view.frame(), masks)
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-5)
    assert [CLASSES[k] for k in probs.argmax(1)] == [c for c, _ in out]
    # one batch per frame: the answer for a mask does not depend on the others
    alone = clf.classify(view.frame(), masks[:1])
    assert alone[0][0] == out[0][0] and alone[0][1] == pytest.approx(out[0][1], abs=1e-5)
    assert clf.classify(view.frame(), []) == []
    # bfloat16 (as trained; the default where the CPU has it) gives nearly the same probabilities
    fast = InstanceClassifier(tiny_weights.path, bf16=True).probabilities(view.frame(), masks)
    np.testing.assert_allclose(fast, probs, atol=0.05)


def test_bad_frames_masks_and_weights_are_refused_by_name(tiny_weights, tiny_data, tmp_path):
    clf = InstanceClassifier(tiny_weights.path)
    frame = tiny_data.test[0].initial.views[0].frame()
    h, w = frame.depth.shape
    mask = np.zeros((h, w), bool)
    mask[40:60, 40:70] = True

    def bad(**changes):
        return SimpleNamespace(**{"rgb": frame.rgb, "depth": frame.depth, "K": frame.K, **changes})

    cases = [
        (bad(rgb=frame.rgb.astype(np.float32)), [mask], "frame.rgb"),
        (bad(depth=frame.depth[:-1]), [mask], "frame.depth"),
        (bad(depth=None), [mask], "frame.depth"),
        (bad(K=np.eye(2)), [mask], "frame.K"),
        (bad(K=np.zeros((3, 3))), [mask], "frame.K"),
        (frame, [mask[:-1]], r"masks\[0\]"),
        (frame, [mask, mask.astype(np.uint8)], r"masks\[1\]"),
        (frame, [np.zeros((h, w), bool)], r"masks\[0\].*empty"),
        (frame, mask, "masks"),
        (frame, "mask", "masks"),
        (frame, 3, "masks"),
        (bad(rgb=None), [], "frame.rgb"),
    ]
    for f, masks, message in cases:
        with pytest.raises(ValueError, match=message):
            clf.classify(f, masks)
    with pytest.raises(ValueError, match="weights.*does not exist"):
        InstanceClassifier(tmp_path / "none.pt")
    torch.save({"kind": "segmenter", "format": "sgbot-model"}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a classifier file"):
        InstanceClassifier(tmp_path / "other.pt")
    (tmp_path / "junk.pt").write_bytes(b"junk")
    with pytest.raises(ValueError, match="not a readable torch file"):
        InstanceClassifier(tmp_path / "junk.pt")
    with pytest.raises(ValueError, match="num_threads"):
        InstanceClassifier(tiny_weights.path, num_threads=0)
    with pytest.raises(ValueError, match="bf16"):
        InstanceClassifier(tiny_weights.path, bf16="yes")


def test_the_measurement_counts_every_object_once(tiny_data):
    """A classifier that says 'plate' for everything: its accuracy is the share of plates."""

    class Plates:
        classes = CLASSES

        def classify(self, frame, masks):
            return [("plate", 1.0) for _ in masks]

    r = evaluate_classifier(Plates(), tiny_data.test, min_pixels=8)
    views = [v for s in (tiny_data.test[0].initial, tiny_data.test[0].goal) for v in s.views]
    truth = [
        CLASSES[k]
        for v in views
        for k, _ in frame_instances(v.seg, dict(tiny_data.test[0].classes), CLASSES, 8)
    ]
    assert r["objects"] == len(truth) and r["frames"] == len(views)
    assert r["accuracy"] == pytest.approx(truth.count("plate") / len(truth))
    assert sum(sum(d.values()) for d in r["confusion"].values()) == len(truth)
    assert all(set(d) == {"plate"} for d in r["confusion"].values())


@pytest.mark.skipif(not shipped_weights().is_file(), reason="no shipped classifier weights")
@pytest.mark.parametrize("colours", ["class", "shared"])
def test_the_shipped_weights_name_the_objects_of_a_render(colours):
    """One 640 x 480 scene of eight classes rendered now (in the classes' colours, and in colours of
    one shared palette), its ground-truth masks: nearly every object named right."""
    from sgbot.data import generate_scene, record_of
    from sgbot.data.generate import GenerationConfig

    config = GenerationConfig(
        scenes=3, test=0, seed=15, instances=2, points=500, settle_steps=300, colours=colours
    )
    rec = record_of(generate_scene(config, 2), points=500)
    assert shipped_weights().stat().st_size <= 3_000_000
    r = evaluate_classifier(InstanceClassifier(), [rec])
    assert len(r["confusion"]) >= 6 and r["objects"] >= 24
    assert r["accuracy"] >= 0.9, r["confusion"]


def test_importing_the_package_and_its_recipe_loads_no_torch():
    code = "import sys, sgbot.observe.classify, sgbot.observe.classify.config; print('torch' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env=dict(os.environ),  # the package the tests run: installed, or the tree via PYTHONPATH
    )
    assert out.stdout.split() == ["False"]


def test_train_classifier_command_installs_its_entry_beside_the_others(
    tiny_data, tmp_path, monkeypatch, capsys
):
    """``sgbot train classifier --install`` writes the weights where InstanceClassifier() loads them
    and sets only the ``classifier`` key of recipe.json; ``--measure`` adds the test accuracy."""
    import sgbot.observe.classify.weights as weights_module
    from sgbot.cli.main import main

    shipped = tmp_path / "package" / "classifier.pt"
    shipped.parent.mkdir()
    (shipped.parent / "recipe.json").write_text(json.dumps({"segmenter": {"epochs": 5}}))
    monkeypatch.setattr(weights_module, "shipped_weights", lambda: shipped)
    monkeypatch.setenv("SGBOT_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "c.pt"
    args = ["train", "classifier", "--data", str(tiny_data.root), "--out", str(out), "--size", "tiny"]
    assert main([*args, "--epochs", "1", "--threads", "1", "--quiet", "--measure", "--install"]) == 0
    text = capsys.readouterr().out
    assert "classifier: " in text and "test split, ground-truth masks: accuracy" in text
    assert shipped.read_bytes() == out.read_bytes()
    recipe = json.loads((shipped.parent / "recipe.json").read_text())
    assert recipe["segmenter"] == {"epochs": 5}
    assert (
        recipe["classifier"]["file"] == "c.pt"
        and 0.0 <= recipe["classifier"]["measured"]["test_accuracy"] <= 1
    )
    assert main([*args, "--epochs", "0"]) == 2
