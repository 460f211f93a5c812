"""Relations from geometry: the authors' tests, labelling and satisfaction."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sgbot.graph import (
    Edge,
    RelationTests,
    SceneGraph,
    TableSpec,
    as_box,
    holding_relations,
    label_graph,
    label_relations,
    relation_holds,
    satisfied,
    world_aabb,
)

PLATE = [0.26, 0.26, 0.02, 0.0, 0.0, 0.01]


@pytest.mark.parametrize(
    "rel, a, expect",
    [
        ("left", [0.03, 0.19, 0.015, -0.131, 0.0, 0.0075], True),  # cx < xmin(B) = -0.13
        ("left", [0.03, 0.19, 0.015, -0.129, 0.0, 0.0075], False),
        ("right", [0.03, 0.19, 0.015, 0.131, 0.0, 0.0075], True),
        ("right", [0.03, 0.19, 0.015, 0.12, 0.0, 0.0075], False),
        ("front", [0.03, 0.19, 0.015, 0.0, -0.14, 0.0075], True),
        ("front", [0.03, 0.19, 0.015, 0.0, -0.12, 0.0075], False),
        ("behind", [0.09, 0.08, 0.1, 0.0, 0.2, 0.05], True),
        ("behind", [0.09, 0.08, 0.1, 0.0, 0.1, 0.05], False),
        # close by: 3-D centre distance <= hypot(0.26, 0.26)/2 + 0.05 = 0.2338
        ("close by", [0.05, 0.05, 0.02, 0.23, 0.0, 0.01], True),
        ("close by", [0.05, 0.05, 0.02, 0.24, 0.0, 0.01], False),
        ("close by", [0.05, 0.05, 0.02, 0.2, 0.0, 0.2], False),  # 3-D: too high
        ("symmetrical to", [0.05, 0.05, 0.02, 0.04, 0.31, 0.01], True),  # round(0.04, 1) == round(0, 1)
        ("symmetrical to", [0.05, 0.05, 0.02, 0.31, 0.33, 0.01], False),
        ("standing on", [0.09, 0.08, 0.1, 0.05, 0.05, 0.07], True),  # bottom 0.02 = top of plate
        ("standing on", [0.09, 0.08, 0.1, 0.2, 0.05, 0.07], False),  # centre outside the plate
        ("standing on", [0.03, 0.19, 0.015, 0.0, 0.0, 0.0275], False),  # flat: lying
        ("lying on", [0.03, 0.19, 0.015, 0.0, 0.0, 0.0275], True),
        ("lying on", [0.09, 0.08, 0.1, 0.05, 0.05, 0.07], False),
        ("lying in", [0.03, 0.15, 0.015, 0.0, 0.0, 0.0075], True),  # bottom at the plate's bottom
        ("lying in", [0.03, 0.15, 0.015, 0.0, 0.0, 0.05], False),
        ("none", [0.03, 0.19, 0.015, -0.3, 0.0, 0.0075], False),
    ],
)
def test_relation_tests(rel, a, expect):
    assert relation_holds(rel, a, PLATE) is expect


def test_yaw_uses_the_world_box():
    # a knife 0.21 long along its x axis, turned 90 degrees: 0.21 along world y
    knife = [0.21, 0.025, 0.012, 0.15, 0.0, 0.006, math.pi / 2]
    aabb = world_aabb(knife)
    assert aabb[0] == pytest.approx(0.025) and aabb[1] == pytest.approx(0.21)
    assert relation_holds("right", knife, PLATE)


def test_yawed_object_as_b():
    plate45 = [0.26, 0.26, 0.02, 0.0, 0.0, 0.01, math.pi / 4]  # world x extent 0.368
    fork = [0.03, 0.19, 0.015, -0.15, 0.0, 0.0075]
    assert relation_holds("left", fork, PLATE) and not relation_holds("left", fork, plate45)


@pytest.mark.parametrize(
    "bad", [[1, 2, 3], [0, 1, 1, 0, 0, 0], [1, 1, 1, 0, np.nan, 0], "abc", [[1, 2, 3, 4, 5, 6]] * 2]
)
def test_bad_boxes(bad):
    with pytest.raises(ValueError, match="box"):
        as_box(bad)


def test_thresholds_are_parameters():
    a = [0.05, 0.05, 0.02, 0.25, 0.0, 0.01]
    assert not relation_holds("close by", a, PLATE)
    assert relation_holds("close by", a, PLATE, tests=RelationTests(close_by_margin=0.1))


def test_holding_relations_lists_all():
    cup = [0.09, 0.08, 0.1, 0.2, 0.2, 0.05]
    assert holding_relations(cup, PLATE) == ["right", "behind"]


def test_label_graph_and_satisfied_agree():
    table = TableSpec()
    boxes = {
        0: PLATE,
        1: [0.03, 0.19, 0.015, -0.16, 0.0, 0.0075],
        2: [0.025, 0.21, 0.012, 0.16, 0.0, 0.006],
        3: [0.09, 0.08, 0.1, 0.0, 0.0, 0.07],
    }
    classes = {0: "plate", 1: "fork", 2: "knife", 3: "cup", 9: "support_table"}
    g = label_graph(boxes, classes, table=table)
    E = set(g.edges)
    assert {
        Edge(1, "left", 0),
        Edge(2, "right", 0),
        Edge(0, "right", 1),
        Edge(3, "standing on", 0),
        Edge(0, "lying on", 9),
        Edge(1, "lying on", 9),
        Edge(2, "lying on", 9),
    } <= E
    assert Edge(3, "standing on", 9) not in E  # the cup is on the plate, not on the table
    assert not [e for e in g.edges if e.subject == 9]
    assert not [e for e in g.edges if e.object == 9 and e.name not in ("standing on", "lying on", "lying in")]
    rep = satisfied(g, boxes, table=table)
    assert rep.all_satisfied and rep.accuracy == 1.0 and rep.evaluated == len(g.edges)


def test_satisfied_counts_and_per_relation():
    boxes = {0: PLATE, 1: [0.03, 0.19, 0.015, -0.16, 0.0, 0.0075]}
    g = SceneGraph(
        {0: "plate", 1: "fork"}, [(1, "left", 0), (1, "right", 0), (1, "none", 0), (0, "right", 1)]
    )
    rep = satisfied(g, boxes)
    assert [c.holds for c in rep] == [True, False, None, True]
    assert rep.evaluated == 3 and rep.n_satisfied == 2 and rep.accuracy == pytest.approx(2 / 3)
    assert rep.by_relation == {"left": (1, 1), "right": (1, 2)}
    assert rep.unsatisfied == [Edge(1, "right", 0)]


def test_satisfied_missing_boxes_are_named():
    g = SceneGraph({0: "plate", 1: "fork", 2: "support_table"}, [(1, "left", 0), (1, "lying on", 2)])
    with pytest.raises(ValueError, match=r"\[1, 2\]"):
        satisfied(g, {0: PLATE})
    with pytest.raises(ValueError, match="support_table"):
        satisfied(g, {0: PLATE, 1: PLATE})


def test_table_spec_checks():
    with pytest.raises(ValueError, match="length"):
        TableSpec(length=0)
    with pytest.raises(ValueError, match="margin"):
        TableSpec(length=0.1, width=0.1, margin=0.06)
    t = TableSpec(length=1.0, width=0.8, height=0.7)
    assert t.box()[5] + t.box()[2] / 2 == pytest.approx(0.7)
    assert TableSpec.from_dict(t.to_dict()) == t
    assert t.contains([0.1, 0.1, 0.1, 0.0, 0.0, 0.75]) and not t.contains([0.1, 0.1, 0.1, 0.47, 0.0, 0.75])


box_st = st.tuples(
    st.floats(0.02, 0.3),
    st.floats(0.02, 0.3),
    st.floats(0.01, 0.2),
    st.floats(-0.4, 0.4),
    st.floats(-0.4, 0.4),
    st.floats(0.0, 0.3),
    st.floats(-3.2, 3.2),
)


@settings(max_examples=80, deadline=None)
@given(st.lists(box_st, min_size=2, max_size=5))
def test_labels_always_satisfied_and_opposites_exclusive(bxs):
    boxes = {i: list(b) for i, b in enumerate(bxs)}
    edges = label_relations(boxes)
    g = SceneGraph({i: "can" for i in boxes}, edges)
    assert satisfied(g, boxes).all_satisfied
    E = set(edges)
    for e in edges:
        if e.name in ("left", "front"):
            inv = "right" if e.name == "left" else "behind"
            assert Edge(e.subject, inv, e.object) not in E
            assert Edge(e.object, e.name, e.subject) not in E
        if e.name == "standing on":
            assert Edge(e.subject, "lying on", e.object) not in E
