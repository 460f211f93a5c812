"""User-defined mode: phrases, edits and patches."""

from pathlib import Path

import pytest

from sgbot.graph import (
    Edge,
    EditOp,
    SceneGraph,
    apply_edits,
    commonsense_graph,
    conflicting_edges,
    label_graph,
    load_graph,
    load_patch,
    parse_patch,
    parse_phrase,
    resolve_node,
    validate,
)
from sgbot.graph.patch import add_node_op

DATA = Path(__file__).resolve().parents[1] / "data" / "graph"


@pytest.fixture
def goal():
    return commonsense_graph(["plate", "fork", "knife", "teaspoon", "cup", "cup"])


@pytest.mark.parametrize(
    "phrase, triple",
    [
        ("fork right of plate", (1, "right", 0)),
        ("the fork is to the right of the plate", (1, "right", 0)),
        ("Fork, left of plate.", (1, "left", 0)),
        ("teaspoon in front of plate", (3, "front", 0)),
        ("spoon close to cup#2", (3, "close by", 5)),
        ("teaspoon near cup_4", (3, "close by", 4)),
        ("3 lying in 4", (3, "lying in", 4)),
        ("cup#1 on top of plate", (4, "standing on", 0)),
        ("cup#1 standing on plate", (4, "standing on", 0)),
        ("knife behind the plate", (2, "behind", 0)),
        ("knife next to the fork", (2, "close by", 1)),
        ("knife symmetrical to fork", (2, "symmetrical to", 1)),
        ("knife close_by fork", (2, "close by", 1)),
        ("mug:5 lies on plate", (5, "lying on", 0)),
    ],
)
def test_phrases(goal, phrase, triple):
    assert parse_phrase(goal, phrase) == triple


@pytest.mark.parametrize(
    "phrase, match",
    [
        ("fork plate", "no relation found"),
        ("cup left of plate", "ambiguous.*cup#1 \\(id 4\\), cup#2 \\(id 5\\)"),
        ("bowl left of plate", "has no bowl"),
        ("spork left of plate", "neither a node id"),
        ("fork left of fork", "itself"),
        ("fork left of 99", "no node with id 99"),
        ("cup#3 left of plate", "instance 3"),
        ("fork_2 left of plate", "is a knife, not a fork"),
        ("fork any plate", "only allowed when removing"),
        ("left of plate", "no relation found|needs a subject"),
        ("", "non-empty"),
    ],
)
def test_phrase_errors(goal, phrase, match):
    with pytest.raises(ValueError, match=match):
        parse_phrase(goal, phrase)


def test_name_attribute_reference():
    g = SceneGraph([(0, "plate", {"name": "big_plate"}), (1, "fork")])
    assert resolve_node(g, "big_plate") == 0 and resolve_node(g, "the big plate") == 0


def test_set_replaces_contradicting_edges_and_logs_them(goal):
    res = apply_edits(goal, [EditOp("set", phrase="fork right of plate")])
    g = res.graph
    assert Edge(1, "right", 0) in g.edges and Edge(1, "left", 0) not in g.edges
    assert res.log[0].startswith("removed 'fork(id 1) left plate(id 0)'")
    assert validate(g).ok
    # the input is untouched
    assert Edge(1, "left", 0) in goal.edges


def test_conflicts_cover_every_kind():
    g = SceneGraph(
        {0: "plate", 1: "cup"},
        [
            (1, "left", 0),
            (0, "right", 1),
            (0, "left", 1),
            (1, "standing on", 0),
            (1, "none", 0),
            (1, "close by", 0),
        ],
    )
    c = conflicting_edges(g, Edge(1, "right", 0))
    assert set(c) == {Edge(1, "left", 0), Edge(0, "right", 1), Edge(1, "standing on", 0), Edge(1, "none", 0)}
    assert Edge(0, "left", 1) not in c  # "plate left of cup" says the same as "cup right of plate"
    c2 = conflicting_edges(g, Edge(1, "lying in", 0))
    assert set(c2) == {
        Edge(1, "left", 0),
        Edge(0, "right", 1),
        Edge(0, "left", 1),
        Edge(1, "standing on", 0),
        Edge(1, "none", 0),
    }


def test_set_existing_edge_is_kept(goal):
    res = apply_edits(goal, [EditOp("set", phrase="fork left of plate")])
    assert res.graph == goal and "already present" in res.log[0]


def test_add_remove_nodes_and_edges(goal):
    res = apply_edits(
        goal,
        [
            EditOp("add", phrase="teaspoon close by cup#2"),
            EditOp("remove", phrase="cup#2 any cup#1"),
            EditOp("remove", phrase="cup#1"),
            add_node_op("box=9"),
            EditOp("set", phrase="box on top of plate"),
            EditOp("set_class", node="teaspoon", cls="tablespoon"),
        ],
    )
    g = res.graph
    assert 4 not in g and g.node(9).cls == "box" and g.node(3).cls == "tablespoon"
    assert Edge(9, "standing on", 0) in g.edges and Edge(3, "close by", 5) in g.edges
    assert any(
        "removed node cup#1(id 4) and its edges: 'cup#1(id 4) behind plate(id 0)'" in line for line in res.log
    )


def test_failing_op_names_its_index_and_changes_nothing(goal):
    with pytest.raises(ValueError, match=r"edit #2 \(add 'fork left of plate'\)"):
        apply_edits(
            goal, [EditOp("set", phrase="knife left of plate"), EditOp("add", phrase="fork left of plate")]
        )
    with pytest.raises(ValueError, match="edit #1.*not in the graph"):
        apply_edits(goal, [EditOp("remove", phrase="fork right of plate")])
    with pytest.raises(ValueError, match="unknown edit kind"):
        EditOp("explode")


def test_patch_fixture():
    g = load_graph(DATA / "goal_plate.json")
    ops = load_patch(DATA / "patch_fixture.json")
    assert [o.kind for o in ops] == ["set", "remove", "add_node", "add", "set_class"]
    res = apply_edits(g, ops)
    h = res.graph
    assert Edge(1, "right", 0) in h.edges and Edge(2, "right", 0) not in h.edges
    assert h.node(7).cls == "bowl" and Edge(7, "behind", 0) in h.edges and h.node(3).cls == "tablespoon"
    assert validate(h).ok


@pytest.mark.parametrize(
    "patch, match",
    [
        ({"nope": []}, "ops"),
        ([{"edge": "x"}], "'op' key"),
        ([{"op": "fly"}], "unknown operation"),
        ([{"op": "set", "edge": 5}], "edge"),
        ([{"op": "set", "edge": "a b c", "extra": 1}], "unknown keys"),
        ([{"op": "add_node", "class": "cup", "id": "x"}], "id"),
        ([{"op": "add", "edge": [1, 0, 1, "right"]}], "disagrees"),
    ],
)
def test_bad_patches(patch, match):
    with pytest.raises(ValueError, match=match):
        parse_patch(patch)


def test_patch_authors_row_form(goal):
    ops = parse_patch(
        {"ops": [{"op": "remove", "edge": [1, 0, 1, "left"]}, {"op": "remove", "node": "knife"}]}
    )
    g = apply_edits(goal, ops).graph
    assert Edge(1, "left", 0) not in g.edges and 2 not in g


def test_start_from_the_observed_graph():
    boxes = {0: [0.26, 0.26, 0.02, 0, 0, 0.01], 1: [0.03, 0.19, 0.015, 0.2, 0, 0.0075]}
    observed = label_graph(boxes, {0: "plate", 1: "fork"})
    assert Edge(1, "right", 0) in observed.edges
    g = apply_edits(observed, [EditOp("set", phrase="fork left of plate")]).graph
    assert Edge(1, "left", 0) in g.edges and validate(g).ok
