"""The layout-ambiguity floor (`sgbot.evaluation.ambiguity`) on toy records, and its report section."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from sgbot.base import vocab
from sgbot.evaluation import report as R
from sgbot.evaluation.ambiguity import format_ambiguity, layout_ambiguity
from sgbot.imagine.train.toy import toy_records

RESULTS = Path(__file__).resolve().parents[1] / "data" / "evaluation" / "results"


@pytest.fixture(scope="module")
def records():
    return toy_records(3, seed=4, views=1)


def _objects(r):
    return [n for n in r.goal_spec.node_ids if r.goal_spec.node(n).cls != vocab.SUPPORT_CLASS]


def test_floor_is_seeded_and_the_mean_is_never_worse_than_one_draw(records):
    a = layout_ambiguity(records, draws=3, seed=1, progress=False, log=None)
    b = layout_ambiguity(records, draws=3, seed=1, progress=False, log=None)
    a.pop("seconds"), b.pop("seconds")
    assert a == b
    assert a["scenes"] == 3 and a["objects"] == sum(len(_objects(r)) for r in records)
    one, mean = a["one_draw"], a["mean_of_draws"]
    # |mean(x) - t| <= mean(|x - t|) for every object (the norm is convex), so for the averages too
    assert 0.0 <= mean["centre_cm"] <= one["centre_cm"] + 1e-9
    for s in a["per_scene"]:
        assert s["mean_of_draws_cm"] <= s["one_draw_cm"] + 1e-9
    # the anchor keeps its true pose in every draw: leaving it out can only raise the mean
    assert one["centre_cm_without_anchor"] >= one["centre_cm"]
    for key in ("iou_gt_0.25", "iou_gt_0.5"):
        assert 0.0 <= one[key] <= 1.0 and 0.0 <= mean[key] <= 1.0
    assert one["iou_gt_0.5"] <= one["iou_gt_0.25"]


def test_a_truth_moved_away_from_every_layout_shows_up_as_that_distance(records):
    """Shifting every non-anchor true goal box by 2 m along +y puts the truth far from what the
    solver can draw on the table; the measured distance grows by about that much."""
    r = copy.deepcopy(records[0])
    base = layout_ambiguity([records[0]], draws=2, progress=False, log=None)
    anchor = r.goal_spec.meta.get("anchor")
    if anchor is None:
        from sgbot.graph import choose_anchor

        anchor = choose_anchor(r.goal_spec, {n: np.asarray(r.goal.boxes[n])[:3] for n in _objects(r)})
    moved = [n for n in _objects(r) if n != anchor]
    assert moved
    for n in moved:
        b = np.asarray(r.goal.boxes[n], dtype=np.float64).copy()
        b[4] += 2.0
        r.goal.boxes[n] = b
    far = layout_ambiguity([r], draws=2, progress=False, log=None)
    # every moved object is now between 2 m - its old error and 2 m + it away
    assert far["one_draw"]["centre_cm_without_anchor"] == pytest.approx(
        200.0, abs=base["one_draw"]["centre_cm_without_anchor"] + 1e-6
    )
    assert far["one_draw"]["iou_gt_0.25"] <= 1.0 / len(_objects(r)) + 1e-12  # only the anchor can still hit


def test_bad_input_is_named(records):
    with pytest.raises(ValueError, match="draws"):
        layout_ambiguity(records, draws=1, progress=False, log=None)
    with pytest.raises(ValueError, match="records"):
        layout_ambiguity([], progress=False, log=None)
    r = copy.deepcopy(records[0])
    n = _objects(r)[0]
    del r.goal.boxes[n]
    with pytest.raises(ValueError, match=f"no goal box for graph nodes \\[{n}\\]"):
        layout_ambiguity([r], progress=False, log=None)


def test_the_report_prints_the_floor_under_the_table(records, tmp_path):
    amb = layout_ambiguity(records, draws=2, progress=False, log=None)
    path = tmp_path / "ambiguity.json"
    path.write_text(json.dumps(amb))
    out = R.write_report(RESULTS, tmp_path / "table.md", plots=False, ambiguity=path)
    assert "## How much the goal graph leaves open" in out.text
    assert format_ambiguity(amb).splitlines()[2] in out.text  # the table's header row
    assert f"| another draw of the generator | {amb['one_draw']['centre_cm']:.2f} |" in out.text
    plain = R.write_report(RESULTS, "-")
    assert "leaves open" not in plain.text
    (tmp_path / "bad.json").write_text(json.dumps({"scenes": 1}))
    with pytest.raises(ValueError, match="ambiguity: not a `sgbot ambiguity` result"):
        R.write_report(RESULTS, "-", ambiguity=tmp_path / "bad.json")
    with pytest.raises(ValueError, match="ambiguity: cannot read"):
        R.write_report(RESULTS, "-", ambiguity=tmp_path / "missing.json")
