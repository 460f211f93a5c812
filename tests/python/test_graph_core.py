"""SceneGraph type, JSON round trips, model tensors."""

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sgbot.base import vocab
from sgbot.graph import (
    Edge,
    GraphError,
    GraphTensors,
    Node,
    SceneGraph,
    dumps,
    graph_from_dict,
    load_graph,
    load_graphs,
    loads,
    save_graph,
    save_graphs,
)

DATA = Path(__file__).resolve().parents[1] / "data" / "graph"


def small() -> SceneGraph:
    return SceneGraph(
        [Node(0, "plate"), Node(1, "fork", {"name": "fork_1"}), Node(5, "knife")],
        [(1, "left", 0), Edge(5, "right", 0), (1, "close by", 0)],
        scene_id="s1",
        meta={"source": "test"},
    )


def test_edges_normalise_relation_names():
    assert Edge(1, "left", 2) == Edge(1, 1, 2) == Edge(1, "left of", 2)
    assert Edge(1, "close_by", 2).name == "close by"


def test_construction_collects_every_structural_problem():
    with pytest.raises(GraphError) as exc:
        SceneGraph(
            [(0, "plate"), (0, "fork"), (1, "spork"), (2, "_scene_"), (3, "knife")],
            [(3, "left", 0), (3, "left", 0), (3, "left", 9), (3, "right", 3), (3, "flying", 0)],
        )
    kinds = sorted(i.kind for i in exc.value.issues)
    assert kinds == sorted(
        [
            "duplicate_node",
            "unknown_class",
            "bad_node",
            "duplicate_edge",
            "dangling",
            "self_edge",
            "unknown_relation",
        ]
    )
    dangling = [i for i in exc.value.issues if i.kind == "dangling"][0]
    assert dangling.edges == (Edge(3, "left", 9),) and dangling.nodes == (9,)
    assert "flying" in str(exc.value) and "spork" in str(exc.value)


def test_edit_methods_and_queries():
    g = small()
    assert g.classes == {0: "plate", 1: "fork", 5: "knife"}
    assert g.next_id() == 6
    nid = g.add_node("cup")
    assert nid == 6 and g.node(6).cls == "cup"
    g.add_edge(6, "behind", 0)
    with pytest.raises(GraphError, match="appears twice"):
        g.add_edge(6, "behind", 0)
    with pytest.raises(GraphError, match="itself"):
        g.add_edge(6, "left", 6)
    with pytest.raises(ValueError, match="not in the graph"):
        g.remove_edge(6, "front", 0)
    assert g.edges_between(0, 1) == [Edge(1, "left", 0), Edge(1, "close by", 0)]
    removed = g.remove_node(1)
    assert removed == [Edge(1, "left", 0), Edge(1, "close by", 0)]
    assert 1 not in g and all(1 not in (e.subject, e.object) for e in g.edges)
    assert g.set_class(6, "teapot") == "cup"
    with pytest.raises(ValueError, match="no node 42"):
        g.node(42)
    with pytest.raises(ValueError, match="already exists"):
        g.add_node("cup", 0)
    assert g.nodes_of_class("knife") == [5]


def test_labels_number_repeated_classes():
    g = SceneGraph({3: "fork", 1: "fork", 2: "plate"})
    assert g.label(1) == "fork#1(id 1)" and g.label(3) == "fork#2(id 3)" and g.label(2) == "plate(id 2)"


def test_copy_is_independent():
    g = small()
    h = g.copy()
    h.add_edge(0, "front", 5)
    h.meta["x"] = 1
    assert g != h and len(g.edges) == 3 and "x" not in g.meta


def test_json_round_trip_is_lossless(tmp_path):
    g = small()
    g.extra["custom_key"] = {"kept": [1, 2]}
    text = dumps(g)
    assert loads(text) == g
    p = save_graph(g, tmp_path / "g.json")
    assert load_graph(p) == g
    d = json.loads(text)
    assert d["objects"] == {"0": "plate", "1": "fork", "5": "knife"}
    assert d["relationships"][0] == [1, 0, 1, "left"]
    assert d["attributes"] == {"1": {"name": "fork_1"}}
    assert d["custom_key"] == {"kept": [1, 2]}


def test_authors_relationship_file_loads_and_round_trips(tmp_path):
    graphs = load_graphs(DATA / "relationships_fixture.json")
    assert [g.scene_id for g in graphs] == [
        "table1_0001_5_scene-X-plate-X_type-left-right_goal",
        "table1_0002_3_scene-bowl-X-X_mid",
    ]
    assert graphs[0].classes[12] == "fork"
    assert Edge(14, "close by", 11) in graphs[0].edges
    out = save_graphs(graphs, tmp_path / "rel.json")
    assert load_graphs(out) == graphs
    raw = json.loads((DATA / "relationships_fixture.json").read_text())
    again = json.loads(out.read_text())
    for a, b in zip(raw["scans"], again["scans"]):
        assert a["objects"] == b["objects"] and a["relationships"] == b["relationships"]


def test_fixture_with_attributes_round_trips():
    g = load_graph(DATA / "goal_plate.json")
    assert g.node(1).attributes == {"name": "fork_1", "instance": "fork_007"}
    assert g.node(1).name == "fork_1" and g.node(0).name == "plate_0"
    assert loads(dumps(g)) == g


def test_bad_document_lists_every_problem():
    with pytest.raises(GraphError) as exc:
        load_graph(DATA / "broken.json")
    kinds = sorted(i.kind for i in exc.value.issues)
    assert kinds == ["relation_mismatch", "unknown_class", "unknown_relation"]
    # once the row-level problems are fixed, the graph-level ones are reported
    d = json.loads((DATA / "broken.json").read_text())
    d["objects"]["1"] = "fork"
    d["relationships"] = [r for r in d["relationships"] if r[2] < 10 and vocab.RELATIONS[r[2]] == r[3]]
    with pytest.raises(GraphError) as exc2:
        graph_from_dict(d)
    assert sorted(i.kind for i in exc2.value.issues) == ["dangling", "self_edge"]


@pytest.mark.parametrize(
    "doc, kind",
    [
        ({"relationships": []}, "bad_document"),
        ({"objects": [1, 2]}, "bad_document"),
        ({"objects": {"x": "fork"}}, "bad_node"),
        ({"objects": {"0": "_scene_"}}, "scene_node"),
        ({"objects": {"0": "fork", "1": "plate"}, "relationships": [[0, 1, 1]]}, None),
        ({"objects": {"0": "fork"}, "relationships": [[0, 1]]}, "bad_edge"),
        ({"objects": {"0": "fork"}, "attributes": {"3": {}}}, "dangling"),
    ],
)
def test_document_problems(doc, kind):
    if kind is None:
        assert graph_from_dict(doc).edges == (Edge(0, "left", 1),)
        return
    with pytest.raises(GraphError) as exc:
        graph_from_dict(doc)
    assert kind in [i.kind for i in exc.value.issues]


def test_loads_rejects_bad_json_and_many_scans():
    with pytest.raises(GraphError, match="not valid JSON"):
        loads("{nope")
    two = json.dumps({"scans": [{"objects": {}}, {"objects": {}}]})
    with pytest.raises(GraphError, match="load_graphs"):
        loads(two)
    with pytest.raises(ValueError, match="cannot read"):
        load_graph("/nonexistent/g.json")


def test_tensors_layout_and_round_trip():
    g = small()
    t = g.to_tensors()
    assert t.node_ids.tolist() == [0, 1, 5, -1]
    assert t.classes.tolist() == [5, 1, 2, 0]
    assert t.root == 3
    assert t.triples.tolist() == [[1, 1, 0], [2, 2, 0], [1, 5, 0], [0, 0, 3], [1, 0, 3], [2, 0, 3]]
    assert t.edge_index.shape == (2, 6) and t.relations.tolist() == [1, 2, 5, 0, 0, 0]
    back = t.to_graph()
    assert back.same_structure(g)
    nr = g.to_tensors(add_root=False)
    assert nr.root == -1 and nr.triples.shape == (3, 3)
    assert SceneGraph.from_tensors(nr.classes, nr.triples, nr.node_ids).same_structure(g)


def test_from_tensors_default_ids_and_errors():
    g = SceneGraph.from_tensors(np.array([5, 1, 0]), np.array([[1, 1, 0], [0, 0, 2], [1, 0, 2]]))
    assert g.classes == {0: "plate", 1: "fork"} and g.edges == (Edge(1, "left", 0),)
    with pytest.raises(ValueError, match="classes"):
        GraphTensors.make(np.array([99]), np.zeros((0, 3), dtype=int))
    with pytest.raises(ValueError, match="rows \\[0\\]"):
        GraphTensors.make(np.array([1, 2]), np.array([[0, 1, 5]]))
    with pytest.raises(ValueError, match="relation ids"):
        GraphTensors.make(np.array([1, 2]), np.array([[0, 12, 1]]))
    with pytest.raises(ValueError, match="touches the '_scene_' root"):
        GraphTensors.make(np.array([1, 0]), np.array([[1, 2, 0]])).to_graph()


@st.composite
def graphs(draw):
    n = draw(st.integers(0, 7))
    ids = draw(st.lists(st.integers(0, 50), min_size=n, max_size=n, unique=True))
    cls = [draw(st.sampled_from(vocab.OBJECT_CLASSES)) for _ in ids]
    edges = set()
    if len(ids) >= 2:
        for _ in range(draw(st.integers(0, 12))):
            a, b = draw(st.sampled_from(ids)), draw(st.sampled_from(ids))
            if a != b:
                edges.add((a, draw(st.integers(0, 9)), b))
    attrs = {}
    if ids:
        attrs = draw(
            st.dictionaries(
                st.sampled_from(ids), st.fixed_dictionaries({"name": st.text(max_size=5)}), max_size=3
            )
        )
    nodes = [Node(i, c, attrs.get(i, {})) for i, c in zip(ids, cls)]
    return SceneGraph(nodes, sorted(edges), scene_id=draw(st.none() | st.text(max_size=8)))


@settings(max_examples=60, deadline=None)
@given(graphs())
def test_random_graphs_round_trip(g):
    assert loads(dumps(g)) == g
    assert loads(dumps(g, indent=None)) == g
    assert g.to_tensors().to_graph().same_structure(g)
