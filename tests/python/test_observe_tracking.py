"""Views joined in 3-D and identities kept over time (sgbot.observe.association, .tracking)."""

from __future__ import annotations

import numpy as np
import pytest

from sgbot.observe.association import FusedInstance, ViewInstance, associate_views, merge_fragments
from sgbot.observe.observation import MaskCrop, ObjectObservation, Observation
from sgbot.observe.tracking import Tracker, names_by_overlap
from sgbot.scene.table import DEFAULT_TABLE


def _box_surface(rng, centre, size, n=600):
    """Points on the surface of an axis-aligned box (a stand-in for an object's cloud)."""
    size = np.asarray(size, dtype=float)
    pts = rng.uniform(-0.5, 0.5, size=(n, 3)) * size
    axis = rng.integers(0, 3, size=n)
    pts[np.arange(n), axis] = np.sign(rng.uniform(-1, 1, size=n)) * size[axis] / 2
    return pts + np.asarray(centre)


def _obs(objects):
    objs = {}
    for node, (cls, pts) in objects.items():
        objs[node] = ObjectObservation(node, cls, pts, np.zeros(7))
    return Observation(objs, [], DEFAULT_TABLE, {})


def test_association_joins_two_sides_of_one_object_and_keeps_neighbours_apart():
    rng = np.random.default_rng(0)
    cup = _box_surface(rng, [0.0, 0.0, 0.05], [0.08, 0.08, 0.1])
    bowl = _box_surface(rng, [0.11, 0.0, 0.03], [0.12, 0.12, 0.06])  # 1 cm gap to the cup
    # view 1 sees the -y halves, view 2 the +y halves (plus some overlap at the middle)
    v1 = [
        ViewInstance(0, 3, cup[cup[:, 1] < 0.01], "cup", 0.9, 100),
        ViewInstance(0, 1, bowl[bowl[:, 1] < 0.01], "bowl", 0.8, 150),
    ]
    v2 = [
        ViewInstance(1, 1, cup[cup[:, 1] > -0.01], "cup", 0.7, 90),
        ViewInstance(1, 2, bowl[bowl[:, 1] > -0.01], "plate", 0.3, 140),
    ]
    fused = associate_views([v1, v2])
    assert len(fused) == 2
    by_cls = {f.vote()[0]: f for f in fused}
    assert set(by_cls) == {"cup", "bowl"}  # the bowl's 0.8 x 150 vote beats the 0.3 x 140 plate vote
    assert {(m.view, m.label) for m in by_cls["cup"].members} == {(0, 3), (1, 1)}
    cls, conf = by_cls["bowl"].vote()
    assert 0 < conf < 0.8
    # a third object only one view sees stays on its own
    extra = _box_surface(rng, [-0.3, 0.2, 0.02], [0.05, 0.05, 0.04])
    fused = associate_views([v1, [*v2, ViewInstance(1, 7, extra, "can", 1.0, 40)]])
    assert len(fused) == 3
    with pytest.raises(ValueError, match="radius"):
        associate_views([v1], radius=0)


def _one(view, label, points, cls="cup"):
    return FusedInstance([ViewInstance(view, label, points, cls, 0.9, len(points))])


def _members(fused):
    return sorted(sorted((m.view, m.label) for m in f.members) for f in fused)


def test_merge_fragments_joins_pieces_and_appendages_and_drops_specks():
    rng = np.random.default_rng(1)
    cup = _box_surface(rng, [0.0, 0.0, 0.05], [0.08, 0.08, 0.1], n=1200)
    plate = _box_surface(rng, [0.3, 0.0, 0.01], [0.22, 0.22, 0.02], n=3000)
    fork = _box_surface(rng, [0.3, 0.14, 0.005], [0.15, 0.02, 0.01], n=300)  # beside the plate, 3 cm
    knife = _box_surface(rng, [0.3, 0.0, 0.025], [0.17, 0.02, 0.01], n=300)  # lying on it, both views
    rim = cup[cup[:, 2] > 0.09][:100]  # one view cut the cup's rim off its body
    handle = _box_surface(rng, [0.05, 0.0, 0.05], [0.015, 0.01, 0.07], n=150)  # off the cup's side
    speck = _box_surface(rng, [-0.3, 0.2, 0.003], [0.02, 0.01, 0.006], n=40)  # one view, alone
    small_can = _box_surface(rng, [-0.3, -0.2, 0.003], [0.03, 0.03, 0.006], n=60)  # both views see it
    fused = [
        FusedInstance([ViewInstance(0, 1, cup, "cup", 0.9, 900), ViewInstance(1, 1, cup, "cup", 0.9, 900)]),
        _one(0, 2, rim),
        _one(1, 3, handle, "obstacle"),
        FusedInstance(
            [ViewInstance(0, 4, plate, "plate", 1, 3000), ViewInstance(1, 4, plate, "plate", 1, 3000)]
        ),
        FusedInstance([ViewInstance(0, 5, fork, "fork", 1, 300), ViewInstance(1, 5, fork, "fork", 1, 300)]),
        FusedInstance(
            [ViewInstance(0, 6, knife, "knife", 1, 300), ViewInstance(1, 6, knife, "knife", 1, 300)]
        ),
        _one(1, 7, speck, "teaspoon"),
        FusedInstance(
            [ViewInstance(0, 8, small_can, "can", 1, 60), ViewInstance(1, 8, small_can, "can", 1, 60)]
        ),
    ]
    out = merge_fragments(fused, views=2)
    assert _members(out) == [
        [(0, 1), (0, 2), (1, 1), (1, 3)],  # the cup with its rim piece and its handle
        [(0, 4), (1, 4)],  # the plate keeps the knife on it (both views saw the knife) ...
        [(0, 5), (1, 5)],  # ... and the fork beside it (flat: no appendage)
        [(0, 6), (1, 6)],
        [(0, 8), (1, 8)],  # seen by both views: no speck
    ]
    # a cup 1 cm beside a teapot is no appendage of it (not slender), even with few points
    teapot = _box_surface(rng, [0.0, 0.0, 0.06], [0.15, 0.1, 0.12], n=4000)
    cup_beside = _box_surface(rng, [0.125, 0.0, 0.05], [0.08, 0.08, 0.1], n=1000)
    both = [
        FusedInstance([ViewInstance(v, 1, teapot, "teapot", 1, 4000) for v in (0, 1)]),
        FusedInstance([ViewInstance(v, 2, cup_beside, "cup", 1, 1000) for v in (0, 1)]),
    ]
    assert len(merge_fragments(both, views=2)) == 2
    # a spout held in the air 2.5 cm off the teapot's side (the part between hidden) is part of it
    spout = _box_surface(rng, [0.1125, 0.0, 0.08], [0.025, 0.012, 0.04], n=150)
    with_spout = [*both[:1], FusedInstance([ViewInstance(v, 3, spout, "obstacle", 1, 150) for v in (0, 1)])]
    assert _members(merge_fragments(with_spout, views=2)) == [[(0, 1), (0, 3), (1, 1), (1, 3)]]
    on_table = spout - [0, 0, 0.06]  # the same piece standing on the table is an object of its own
    alone = [*both[:1], FusedInstance([ViewInstance(v, 3, on_table, "obstacle", 1, 150) for v in (0, 1)])]
    assert len(merge_fragments(alone, views=2)) == 2
    # one view only: nothing is partial, and a lone small object is kept
    assert len(merge_fragments([_one(0, 1, speck)], views=1)) == 1
    assert merge_fragments([], views=2) == []


def test_tracker_keeps_ids_across_a_move_whatever_order_the_segmenter_gives():
    rng = np.random.default_rng(1)
    fork = _box_surface(rng, [0.0, -0.1, 0.01], [0.18, 0.02, 0.01])
    knife = _box_surface(rng, [0.04, -0.1, 0.01], [0.2, 0.02, 0.01])  # 4 cm from the fork
    plate = _box_surface(rng, [-0.2, 0.1, 0.01], [0.25, 0.25, 0.02])
    tracker = Tracker()
    first = tracker.first(
        _obs({1: ("fork", fork), 2: ("knife", knife), 3: ("plate", plate)}), {1: 5, 2: 7, 3: 2}
    )
    assert set(first.objects) == {5, 7, 2} and first.objects[7].cls == "knife"
    # the fork moves 30 cm; the segmenter now numbers the objects differently and calls the knife a fork
    T = np.eye(4)
    T[:3, 3] = [0.3, 0.2, 0.0]
    tracker.expect(5, T)
    moved = fork + T[:3, 3]
    again = tracker.update(_obs({1: ("plate", plate), 2: ("fork", knife), 3: ("fork", moved)}))
    assert set(again.objects) == {2, 5, 7}
    assert np.allclose(again.objects[5].points, moved)
    assert np.allclose(again.objects[7].points, knife) and again.objects[7].cls == "knife"  # first class kept
    assert again.meta["observed_classes"][7] == "fork"
    # without the expectation, the moved fork is too far from where it was: it gets a new id
    lost = Tracker()
    lost.first(_obs({1: ("fork", fork), 2: ("knife", knife)}))
    out = lost.update(_obs({1: ("fork", moved), 2: ("knife", knife)}))
    assert 1 not in out.objects and set(out.objects) == {2, 3}


def test_names_by_overlap_uses_masks_and_gives_each_node_once():
    seg = np.zeros((10, 10), dtype=np.int32)
    seg[:, :5] = 4  # node 3
    seg[:, 5:] = 9  # node 8

    class F:
        pass

    f = F()
    f.seg = seg
    m_left = np.zeros((10, 10), dtype=bool)
    m_left[2:8, 1:6] = True  # mostly node 3, a column of node 8
    m_right = np.zeros((10, 10), dtype=bool)
    m_right[0:3, 6:9] = True
    objs = {
        1: ObjectObservation(1, "cup", np.zeros((1, 3)), np.zeros(7), masks={0: MaskCrop.of(m_left)}),
        2: ObjectObservation(2, "cup", np.zeros((1, 3)), np.zeros(7), masks={0: MaskCrop.of(m_right)}),
    }
    names = names_by_overlap(Observation(objs, [f], DEFAULT_TABLE, {}), [f], {3: "cup", 8: "cup"})
    assert names == {1: 3, 2: 8}
    assert np.array_equal(objs[1].masks[0].full(), m_left)
