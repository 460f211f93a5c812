"""The learned segmenter's second pass (sgbot.observe.learned.refine, refine_train): its input, that it
starts as the identity, that training it recovers a thin part the first pass lost, how refined pixels
join their instances, the cut of cutlery off tableware, and the weights file's refiner entry."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sgbot.observe.learned.config import (
    HEAD_CLASSES,
    RefinerConfig,
    RefinerRecipe,
    SegmenterRecipe,
    tiny_recipe,
)
from sgbot.observe.learned.refine import (
    REFINE_FEATURES,
    RefinerNet,
    assign_to_instances,
    object_logit,
    refine_boxes,
    refine_features,
)
from sgbot.observe.learned.refine_train import add_refiner, train_refiner
from sgbot.observe.learned.segmenter import LearnedSegmenter, split_by_class
from sgbot.observe.learned.weights import save_file

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_features_bring_out_a_raised_strip_and_carry_the_first_pass():
    depth = np.full((40, 50), 0.8, np.float32)
    depth[18:21, 5:45] = 0.796  # a 4 mm high, 3 px wide strip: a knife's blade
    depth[0, :] = 0.0
    rgb = np.full((40, 50, 3), 120, np.uint8)
    logit = np.full((40, 50), -3.0, np.float32)
    x = refine_features(rgb, depth, logit)
    assert x.shape == (len(REFINE_FEATURES), 40, 50) and x.dtype == np.float32
    relief = x[REFINE_FEATURES.index("relief")]
    assert relief[19, 10:40].min() > 0.5 and abs(relief[30, 10:40]).max() < 0.1
    assert (x[REFINE_FEATURES.index("valid"), 0] == -1).all() and (relief[0] == 0).all()
    assert np.allclose(x[REFINE_FEATURES.index("coarse")] * 4.0, -3.0)
    assert object_logit(np.array([0.0, 0.5, 1.0])).tolist() == pytest.approx([-8.0, 0.0, 8.0], abs=1e-3)


def test_an_untrained_refiner_returns_the_first_pass_unchanged():
    net = RefinerNet(RefinerConfig(width=4, dilations=(1, 2))).eval()
    x = torch.randn(2, len(REFINE_FEATURES), 24, 20)
    assert torch.allclose(net(x), x[:, -1:] * 4.0)


def _lines(n: int, size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Crops of a 2 px bright line on a noisy grey table whose first-pass logit is blurred to half
    resolution: the line's thin end is lost there."""
    inputs, targets = [], []
    yy, xx = np.mgrid[:size, :size]
    for _ in range(n):
        a = rng.uniform(0, np.pi)
        c = rng.uniform(size * 0.35, size * 0.65, 2)
        d = np.abs((yy - c[0]) * np.cos(a) - (xx - c[1]) * np.sin(a))
        along = (yy - c[0]) * np.sin(a) + (xx - c[1]) * np.cos(a)
        line = (d <= 1.0) & (np.abs(along) < size * 0.4)
        rgb = rng.normal(110, 6, (size, size, 3)).clip(0, 255)
        rgb[line] = rng.uniform(180, 240)
        coarse = line.reshape(size // 2, 2, size // 2, 2).mean(axis=(1, 3))  # half-resolution coverage
        up = np.kron(coarse, np.ones((2, 2))) * 0.45  # a thin line is never more than half sure
        depth = np.full((size, size), 0.8, np.float32)
        inputs.append(refine_features(rgb.astype(np.uint8), depth, object_logit(up)).astype(np.float16))
        targets.append(line.astype(np.uint8))
    return {"input": np.stack(inputs), "target": np.stack(targets)}


def test_training_recovers_a_thin_line_the_first_pass_lost():
    rng = np.random.default_rng(0)
    train, held_out = _lines(64, 32, rng), _lines(16, 32, rng)
    recipe = RefinerRecipe(
        config=RefinerConfig(width=8, dilations=(1, 2)),
        steps=150,
        batch_size=8,
        recolour_share=0.0,
        hue_share=0.0,
    )
    with torch.random.fork_rng():
        net, summary = train_refiner(train, recipe, log=None)
    assert summary["steps"] == 150 and summary["crops"] == 64
    net.eval()
    with torch.no_grad():
        refined = net(torch.from_numpy(held_out["input"].astype(np.float32)))[:, 0].numpy() > 0
    truth = held_out["target"] > 0
    before = held_out["input"][:, -1] > 0  # the first pass at its threshold: nothing of the line

    def iou(a: np.ndarray) -> float:
        return float((a & truth).sum() / max(1, (a | truth).sum()))

    assert iou(before) < 0.05 and iou(refined) > 0.6


def test_refined_pixels_join_the_instance_they_grow_from():
    ids = np.zeros((20, 30), np.int32)
    ids[5:8, 2:8] = 1  # a spoon's bowl
    ids[12:16, 20:26] = 2  # another object
    fg = np.zeros((20, 30), bool)
    fg[5:8, 2:8] = True
    fg[6, 8:18] = True  # its handle, lost by the first pass, found by the second
    fg[12:16, 20:26] = True
    fg[13, 14:20] = True  # a stub of the other object
    fg[0, 25:28] = True  # a speck no instance reaches
    ids[1, 1] = 2  # an id the refined mask does not hold: dropped
    out = assign_to_instances(ids, fg)
    assert (out[6, 8:14] == 1).all() and (out[13, 14:20] == 2).all()
    assert (out[0, 25:28] == 0).all() and out[1, 1] == 0 and (out[~fg] == 0).all()
    assert (out[fg] > 0).sum() == fg.sum() - 3


def _logits(classes_map: np.ndarray) -> np.ndarray:
    logits = np.full((len(HEAD_CLASSES),) + classes_map.shape, -5.0, np.float32)
    for c in np.unique(classes_map):
        logits[c][classes_map == c] = 5.0
    return logits


def test_cutlery_lying_against_a_plate_is_cut_off_it_and_a_spoon_is_never_split():
    plate, fork = HEAD_CLASSES.index("plate"), HEAD_CLASSES.index("fork")
    teaspoon = HEAD_CLASSES.index("teaspoon")
    instances = np.zeros((30, 40), np.uint16)
    instances[2:20, 2:20] = 1
    instances[5:25, 20:24] = 1  # one instance: the plate and the fork beside it
    instances[24:28, 26:39] = 2  # a teaspoon whose tip looks like a fork's
    cls = np.zeros((30, 40), np.int64)
    cls[2:20, 2:20] = plate
    cls[5:25, 20:24] = fork
    cls[24:28, 26:33] = teaspoon
    cls[24:28, 33:39] = fork
    out = split_by_class(instances, _logits(cls), HEAD_CLASSES)
    assert len(np.unique(out[2:20, 2:20])) == 1 and len(np.unique(out[5:25, 20:24])) == 1
    assert out[10, 10] != out[10, 21] and (out[24:28, 26:39] == out[25, 27]).all()
    assert (out[instances == 0] == 0).all()


def test_the_boxes_hold_every_object_pixel_with_a_margin_one_box_per_group():
    p = np.zeros((200, 240), np.float32)
    assert refine_boxes(p) == []
    p[40:50, 60:70] = 0.9
    p[150:160, 200:210] = 0.6  # another object, far away: a box of its own
    p[5:8, 200:203] = 0.3  # a speck no instance can hold: no box
    boxes = sorted(refine_boxes(p))
    assert len(boxes) == 2
    (a0, a1, b0, b1), (c0, c1, d0, d1) = boxes
    assert a0 < 40 and a1 > 50 and b0 < 60 and b1 > 70
    assert c0 < 150 and c1 == 184 and d0 < 200 and d1 == 234
    assert sum((y1 - y0) * (x1 - x0) for y0, y1, x0, x1 in boxes) < 0.5 * p.size


def test_tiny_weights_hold_a_refiner_that_can_be_retrained_or_left_out(tiny_weights, tiny_data, tmp_path):
    doc = torch.load(tiny_weights.path, weights_only=True)
    assert set(doc["refiner"]) >= {"config", "model", "recipe", "steps"}
    assert "refiner" in tiny_weights.summary
    on, off = LearnedSegmenter(tiny_weights.path), LearnedSegmenter(tiny_weights.path, refine=False)
    assert on.refiner is not None and off.refiner is None
    frame = tiny_data.test[0].initial.views[0]
    for seg in (on, off):
        masks = [m for m, _, _ in seg.segment(frame).values()]
        assert sum(m.sum() for m in masks) == np.any(masks, axis=0).sum() if masks else True
    # retraining the second pass rewrites only its entry
    copy = tmp_path / "copy.pt"
    copy.write_bytes(tiny_weights.path.read_bytes())
    recipe = tiny_recipe().refiner
    summary = add_refiner(tiny_data.train, copy, recipe, threads=1, log=None)
    again = torch.load(copy, weights_only=True)
    assert summary["steps"] == recipe.steps and again["model"].keys() == doc["model"].keys()


def test_a_broken_refiner_entry_is_refused_naming_the_weights(tiny_weights, tmp_path):
    doc = torch.load(tiny_weights.path, weights_only=True)
    payload = {k: v for k, v in doc.items() if k not in ("format", "kind", "format_version")}
    payload["refiner"] = {"config": {"width": 4, "dilations": [1, 2]}, "model": {}}
    save_file(tmp_path / "bad.pt", payload)
    with pytest.raises(ValueError, match="weights: its refiner entry does not fit"):
        LearnedSegmenter(tmp_path / "bad.pt")
    assert LearnedSegmenter(tmp_path / "bad.pt", refine=False).refiner is None


def test_recipes_round_trip_and_older_ones_have_no_second_pass():
    recipe = SegmenterRecipe()
    assert SegmenterRecipe.from_dict(recipe.to_dict()) == recipe and recipe.refiner is not None
    old = recipe.to_dict()
    del old["refiner"]
    assert SegmenterRecipe.from_dict(old).refiner is None
    with pytest.raises(ValueError, match="steps"):
        RefinerRecipe(steps=0)
    with pytest.raises(ValueError, match="refiner config"):
        RefinerConfig(width=0)
