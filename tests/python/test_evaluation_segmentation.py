"""Segmentation measures (the UOIS overlap protocol after Hungarian matching, mask IoU, class accuracy,
objects found) against hand-made masks with hand-computed values, and the runner and `sgbot segment
evaluate` on a tiny generated dataset."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sgbot.cli.main import main
from sgbot.data import generate_dataset, load_dataset
from sgbot.data.generate import GenerationConfig
from sgbot.evaluation.segmentation import (
    aggregate_scores,
    evaluate_segmenter,
    frame_ground_truth,
    match_instances,
    prediction_masks,
    score_frame,
)


def strip(start: int, stop: int, width: int = 40) -> np.ndarray:
    """A (1, width) mask of the pixels [start, stop): masks on a line make the counts plain."""
    m = np.zeros((1, width), dtype=bool)
    m[0, start:stop] = True
    return m


# ----------------------------------------------------------------------------- hand-made frames


def test_perfect_masks_score_one():
    gt = [(strip(0, 10), "plate"), (strip(10, 16), "fork")]
    s = score_frame(gt, gt)
    assert (s.precision, s.recall, s.overlap_f) == (1.0, 1.0, 1.0)
    assert s.gt_iou == (1.0, 1.0) and s.pair_classes == (("plate", "plate"), ("fork", "fork"))


def test_a_split_object_is_matched_to_its_larger_part():
    # one 24-pixel object cut into 16 + 8 pixels: the 16-pixel part matches (F 0.8 against 0.5)
    gt = [(strip(0, 24), "plate")]
    s = score_frame([(strip(0, 16), "plate"), (strip(16, 24), "plate")], gt)
    assert s.precision == pytest.approx(16 / 24) and s.recall == pytest.approx(16 / 24)
    assert s.overlap_f == pytest.approx(2 / 3)
    assert s.gt_iou == pytest.approx((16 / 24,)) and s.predictions == 2


def test_merged_objects_match_one_of_them():
    # objects of 12 and 8 pixels segmented as one 20-pixel mask: it matches the larger (F 0.75 vs 0.57)
    gt = [(strip(0, 12), "bowl"), (strip(12, 20), "tablespoon")]
    s = score_frame([(strip(0, 20), "bowl")], gt)
    assert s.precision == pytest.approx(12 / 20) and s.recall == pytest.approx(12 / 20)
    assert s.overlap_f == pytest.approx(0.6)
    assert s.gt_iou == pytest.approx((12 / 20, 0.0))
    agg = aggregate_scores([s])
    assert agg["mask_iou"] == pytest.approx(0.3)
    assert agg["found_per_class"] == {"tablespoon": 0.0, "bowl": 1.0}
    assert agg["found_cutlery"] == 0.0 and agg["class_accuracy"] == 1.0


def test_a_missed_object_and_a_false_positive():
    gt = [(strip(0, 10), "cup"), (strip(20, 26), "teaspoon")]
    missed = score_frame([(strip(0, 10), "cup")], gt)
    assert missed.precision == 1.0 and missed.recall == pytest.approx(10 / 16)
    assert missed.overlap_f == pytest.approx(2 * (10 / 16) / (1 + 10 / 16))
    assert missed.gt_iou == (1.0, 0.0)
    extra = score_frame([*gt, (strip(30, 35), "knife")], gt)
    assert extra.precision == pytest.approx(16 / 21) and extra.recall == 1.0
    assert extra.predictions == 3 and len(extra.pair_classes) == 2


def test_a_wrong_class_costs_class_accuracy_not_overlap():
    gt = [(strip(0, 10), "fork"), (strip(10, 20), "knife")]
    s = score_frame([(strip(0, 10), "knife"), (strip(10, 20), "knife")], gt)
    assert s.overlap_f == 1.0
    agg = aggregate_scores([s])
    assert agg["class_accuracy"] == 0.5 and agg["found_cutlery"] == 1.0
    assert agg["counts"]["class_correct"] == 1 and agg["counts"]["matched"] == 2


def test_empty_frames_follow_the_uois_edge_cases():
    gt = [(strip(0, 10), "can")]
    assert _prf(score_frame([], gt)) == (1.0, 0.0, 0.0)
    assert _prf(score_frame(gt, [])) == (0.0, 1.0, 0.0)
    assert _prf(score_frame([], [])) == (1.0, 1.0, 1.0)


def _prf(s):
    return (s.precision, s.recall, s.overlap_f)


def test_the_matching_is_the_optimal_assignment_not_the_greedy_one():
    # F: pred0-gt0 0.64, pred0-gt1 0.56, pred1-gt0 0.33, pred1-gt1 0: greedy takes 0.64 (sum 0.64),
    # the Hungarian assignment pred0-gt1 and pred1-gt0 (sum 0.89)
    gt = [strip(0, 10), strip(10, 20)]
    m = match_instances([strip(2, 17), strip(0, 2)], gt)
    assert m.pairs == ((1, 0), (0, 1))
    assert m.precision == pytest.approx(9 / 17) and m.recall == pytest.approx(9 / 20)
    assert m.intersection.tolist() == [[8, 7], [2, 0]]


def test_non_overlapping_assignments_do_not_count_as_matches():
    m = match_instances([strip(0, 5)], [strip(10, 15)])
    assert m.pairs == () and m.precision == 0.0 and m.recall == 0.0 and m.gt_iou.tolist() == [0.0]


def test_bad_masks_are_refused():
    with pytest.raises(ValueError, match="pred_masks"):
        match_instances([np.zeros((2, 2), dtype=np.uint8)], [])
    with pytest.raises(ValueError, match="image sizes"):
        match_instances([strip(0, 2, 10)], [strip(0, 2, 12)])


def test_overlapping_predictions_go_to_the_larger_id_and_confidences_are_accepted():
    pairs = prediction_masks({2: (strip(5, 15), "cup", 0.9), 1: (strip(0, 10), "bowl")}, (1, 40))
    assert [c for _, c in pairs] == ["bowl", "cup"]
    assert pairs[0][0].sum() == 5 and pairs[1][0].sum() == 10  # pixels 5..9 went to id 2
    with pytest.raises(ValueError, match="id 3"):
        prediction_masks({3: (np.zeros((1, 39), dtype=bool), "cup")}, (1, 40))
    with pytest.raises(ValueError, match="segment"):
        prediction_masks([strip(0, 2)], (1, 40))


def test_ground_truth_ignores_the_table_objects_off_it_and_slivers():
    seg = np.zeros((1, 40), dtype=np.int32)
    seg[0, 0:10] = 1  # the table (node 0)
    seg[0, 10:20] = 2  # node 1 on the table
    seg[0, 20:30] = 3  # node 2 on the floor
    seg[0, 30:32] = 4  # node 3, two pixels
    classes = {1: "plate", 2: "obstacle", 3: "fork"}
    gt, ignore = frame_ground_truth(seg, classes, {1: True, 2: False, 3: True}, min_pixels=3)
    assert [c for _, c in gt] == ["plate"] and gt[0][0].sum() == 10
    assert ignore.sum() == 12 and ignore[0, 20:32].all()
    # a prediction mostly on an ignored object is dropped, not a false positive
    s = score_frame([(strip(10, 20), "plate"), (strip(19, 30), "obstacle")], gt, ignore=ignore)
    assert s.ignored == 1 and s.predictions == 1 and _prf(s) == (1.0, 1.0, 1.0)


def test_aggregates_average_frames_and_pool_objects():
    a = score_frame([(strip(0, 10), "plate")], [(strip(0, 10), "plate")], ms=2.0)
    b = score_frame([], [(strip(0, 10), "fork"), (strip(10, 12), "knife")], ms=4.0)
    agg = aggregate_scores([a, b])
    assert agg["overlap_f"] == 0.5 and agg["precision"] == 1.0 and agg["recall"] == 0.5
    assert agg["mask_iou"] == pytest.approx(1 / 3) and agg["found"] == pytest.approx(1 / 3)
    assert agg["found_per_class"] == {"fork": 0.0, "knife": 0.0, "plate": 1.0}
    assert agg["ms_per_frame"] == 3.0 and agg["counts"]["objects"] == 3 and agg["counts"]["frames"] == 2
    with pytest.raises(ValueError, match="scores"):
        aggregate_scores([])


# ----------------------------------------------------------------------------- a tiny dataset

TINY = GenerationConfig(seed=5, scenes=3, test=2, width=64, height=48, instances=4, points=64)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("seg") / "ds"
    assert generate_dataset(root, TINY, workers=1, progress=False).complete
    return root


class FromSeg:
    """A fake segmenter reading the seg image: ``rename`` maps classes, ``drop`` classes it misses."""

    def __init__(self, classes, rename=None, drop=()):
        self.classes, self.rename, self.drop = classes, rename or {}, set(drop)

    def segment(self, frame):
        out = {}
        for node, cls in self.classes.items():
            mask = frame.seg == node + 1
            if mask.any() and cls not in self.drop:
                out[node] = (mask, self.rename.get(cls, cls))
        return out


def _true_objects(root, split="test"):
    """Per class, the objects on the table visible in the views of both states (the oracle)."""
    ds = load_dataset(root)
    counts: dict[str, int] = {}
    for sid in ds.scene_ids(split):
        r = ds.scene(sid)
        for state in (r.initial, r.goal):
            for v in state.views:
                for node in np.unique(v.seg).tolist():
                    if node - 1 in r.objects and state.on_table[node - 1]:
                        cls = r.objects[node - 1].cls
                        counts[cls] = counts.get(cls, 0) + 1
    return counts


def test_the_runner_scores_fake_segmenters_as_counted_by_hand(tiny):
    counts = _true_objects(tiny)
    perfect = evaluate_segmenter(tiny, lambda r: FromSeg(r.classes), progress=False)
    assert perfect["overlap_f"] == 1.0 and perfect["mask_iou"] == 1.0 and perfect["class_accuracy"] == 1.0
    assert perfect["counts"]["objects_per_class"] == counts
    assert perfect["counts"]["frames"] == 2 * 2 * TINY.views and perfect["scenes"] == 2
    assert len(perfect["per_frame"]) == perfect["counts"]["frames"] and perfect["ms_per_frame"] >= 0
    every = sum(counts.values())
    renamed = evaluate_segmenter(tiny, lambda r: FromSeg(r.classes, rename={"plate": "bowl"}), progress=False)
    assert renamed["class_accuracy"] == pytest.approx(1 - counts.get("plate", 0) / every)
    cutlery = ("fork", "knife", "tablespoon", "teaspoon")
    blind = evaluate_segmenter(tiny, lambda r: FromSeg(r.classes, drop=cutlery), limit=1, progress=False)
    assert blind["found_cutlery"] in (0.0, None) and blind["scenes"] == 1
    assert all(v == (0.0 if c in cutlery else 1.0) for c, v in blind["found_per_class"].items())


def test_bad_runner_arguments_name_themselves(tiny):
    with pytest.raises(ValueError, match="states"):
        evaluate_segmenter(tiny, lambda r: FromSeg(r.classes), states=("mid",), progress=False)
    with pytest.raises(ValueError, match="segmenter"):
        evaluate_segmenter(tiny, 42, progress=False)
    with pytest.raises(ValueError, match="limit"):
        evaluate_segmenter(tiny, lambda r: FromSeg(r.classes), limit=0, progress=False)
    with pytest.raises(ValueError, match="not an sgbot dataset"):
        evaluate_segmenter(tiny.parent, lambda r: FromSeg(r.classes), progress=False)


def test_cli_ground_truth_segmenter_scores_one(tiny, tmp_path, capsys):
    out = tmp_path / "seg.json"
    code = main(
        ["segment", "evaluate", "--data", str(tiny), "--segmenter", "ground-truth"]
        + ["--json", str(out), "--quiet"]
    )
    assert code == 0
    res = json.loads(out.read_text())
    assert res["overlap_f"] == 1.0 and res["precision"] == 1.0 and res["recall"] == 1.0
    assert res["class_accuracy"] == 1.0 and res["mask_iou"] == 1.0 and res["segmenter"] == "ground-truth"
    assert set(res) >= {"found_per_class", "found_cutlery", "ms_per_frame", "counts", "per_frame"}
    table = capsys.readouterr().out
    assert "overlap F           1.000" in table and "found per class" in table


def test_cli_bad_input_is_one_line_and_exit_2(tiny, tmp_path, capsys):
    assert main(["segment", "evaluate", "--data", str(tmp_path / "none"), "--segmenter", "ground-truth"]) == 2
    assert "sgbot segment evaluate: error:" in capsys.readouterr().err
    code = main(
        ["segment", "evaluate", "--data", str(tiny), "--segmenter", "ground-truth"]
        + ["--json", str(tmp_path / "no" / "x.json")]
    )
    assert code == 2 and "json" in capsys.readouterr().err


def test_named_segmenters_are_made_once_and_see_no_seg_image(tiny, monkeypatch):
    from sgbot.observe import registry

    made = []

    class Blind:
        def segment(self, frame):
            assert frame.seg is None and frame.rgb.shape[:2] == frame.depth.shape
            return {}

    def fake_make(name, *, classes=None, weights=None, num_threads=1):
        made.append((name, classes, weights, num_threads))
        return Blind()

    monkeypatch.setattr(registry, "make_segmenter", fake_make)
    res = evaluate_segmenter(tiny, "learned", weights="w.pt", num_threads=2, progress=False)
    assert made == [("learned", None, "w.pt", 2)]
    # nothing found: every frame with objects scores (1, 0, 0)
    assert res["recall"] == 0.0 and res["overlap_f"] == 0.0 and res["precision"] == 1.0
    assert res["found"] == 0.0 and res["class_accuracy"] is None and res["counts"]["predictions"] == 0
