"""Commonsense mode: every rule on every class combination the dataset can produce."""

import itertools
import json

import pytest

from sgbot.base import vocab
from sgbot.graph import CommonsenseRules, Edge, GraphError, commonsense_graph, default_rules, validate

ANCHORS = {"plate": ["fork", "knife"], "bowl": ["tablespoon"], "cup": ["teaspoon"]}
OTHERS = ["teapot", "pitcher", "can", "box", "obstacle"]


def dataset_class_sets(max_objects: int = 8):
    """Every multiset of classes the generator (issue 4) can draw: a plate brings a fork and a
    knife, a bowl a tablespoon, a cup a teaspoon, plus others and obstacles; 3..8 objects."""
    for mask in itertools.product([0, 1], repeat=3):
        base = []
        for use, (a, extra) in zip(mask, ANCHORS.items()):
            if use:
                base += [a, *extra]
        room = max_objects - len(base)
        for k in range(0, room + 1):
            if len(base) + k < 3:
                continue
            for others in itertools.combinations_with_replacement(OTHERS, k):
                yield base + list(others)


ALL_SETS = list(dataset_class_sets())


def test_enumeration_is_large():
    assert len(ALL_SETS) > 1500


def first(g, cls):
    ids = g.nodes_of_class(cls)
    return ids[0] if ids else None


def check_paper_rules(classes):
    g = commonsense_graph(classes)
    rep = validate(g)
    assert rep.ok, (classes, str(rep))
    # obstacles leave; every other object stays with its id
    assert set(g.classes) == {i for i, c in enumerate(classes) if c != "obstacle"}
    assert all(g.classes[i] == c for i, c in enumerate(classes) if c != "obstacle")
    assert g.meta["removed"] == {str(i): c for i, c in enumerate(classes) if c == "obstacle"}
    plate, bowl, cup = first(g, "plate"), first(g, "bowl"), first(g, "cup")
    E = set(g.edges)
    for i, c in g.classes.items():
        if c == "fork" and plate is not None:
            assert Edge(i, "left", plate) in E
        if c == "knife" and plate is not None:
            assert Edge(i, "right", plate) in E
        if c in vocab.SPOONS:
            if plate is not None:
                assert Edge(i, "front", plate) in E
            elif c == "tablespoon":
                target = bowl if bowl is not None else cup
                if target is not None:
                    assert Edge(i, "close by", target) in E
            else:
                target = cup if cup is not None else bowl
                if target is not None:
                    assert Edge(i, "close by", target) in E
        if c in ("teapot", "pitcher", "can", "box"):
            for anchor in (plate, bowl, cup):
                if anchor is not None:
                    assert Edge(i, "front", anchor) in E
    # every node is connected to something once two objects remain
    if len(g) >= 2:
        touched = {e.subject for e in g.edges} | {e.object for e in g.edges}
        assert touched == set(g.classes), (classes, g.describe())
    return g


def test_every_dataset_class_combination():
    for classes in ALL_SETS:
        check_paper_rules(classes)


def test_shuffled_inputs_give_the_same_edges_per_class():
    # ids follow the input order; the structure by class is the same
    g1 = commonsense_graph(["plate", "fork", "knife", "cup", "teaspoon"])
    g2 = commonsense_graph(["teaspoon", "cup", "knife", "fork", "plate"])
    key = lambda g: sorted((g.classes[e.subject], e.name, g.classes[e.object]) for e in g.edges)  # noqa: E731
    assert key(g1) == key(g2)


def test_every_class_alone_and_in_pairs_has_a_valid_rule():
    objs = [c for c in vocab.OBJECT_CLASSES]
    for a, b in itertools.product(objs, repeat=2):
        g = commonsense_graph([a, b])
        assert validate(g).ok
        if a != "obstacle" and b != "obstacle" and vocab.SUPPORT_CLASS not in (a, b):
            assert g.edges, (a, b)
    for c in objs:
        g = commonsense_graph([c])
        assert validate(g).ok and len(g) == (0 if c == "obstacle" else 1)


def test_several_objects_of_one_class():
    g = commonsense_graph(["plate", "fork", "fork", "knife", "knife", "plate", "teapot", "teapot"])
    E = set(g.edges)
    assert {Edge(1, "left", 0), Edge(2, "left", 0), Edge(2, "left", 1)} <= E
    assert {Edge(3, "right", 0), Edge(4, "right", 0), Edge(4, "right", 3)} <= E
    assert Edge(5, "right", 0) in E  # second plate beside the first
    assert {Edge(6, "front", 0), Edge(7, "front", 0), Edge(7, "right", 6)} <= E
    assert validate(g).ok


def test_no_anchor_objects_form_a_row():
    g = commonsense_graph(["box", "teapot", "can", "fork"])
    # row in class-id order: fork(1) < teapot(8) < can(10) < box(11), each right of the previous
    assert list(g.edges) == [Edge(1, "right", 3), Edge(2, "right", 1), Edge(0, "right", 2)]


def test_support_table_relations():
    g = commonsense_graph(["plate", "cup", "support_table", "fork", "obstacle"])
    E = set(g.edges)
    assert Edge(0, "lying on", 2) in E and Edge(3, "lying on", 2) in E and Edge(1, "standing on", 2) in E
    assert not [e for e in g.edges if e.subject == 2]
    assert validate(g).ok


def test_deterministic_and_mapping_ids_kept():
    a = commonsense_graph({7: "cup", 3: "teaspoon", 9: "obstacle"}, scene_id="s")
    b = commonsense_graph({7: "cup", 3: "teaspoon", 9: "obstacle"}, scene_id="s")
    assert a == b and a.node_ids == [7, 3] and list(a.edges) == [Edge(3, "close by", 7)]
    assert a.meta["removed"] == {"9": "obstacle"}


def test_empty_and_all_obstacles():
    assert len(commonsense_graph([])) == 0
    g = commonsense_graph(["obstacle", "obstacle"])
    assert len(g) == 0 and len(g.meta["removed"]) == 2


@pytest.mark.parametrize("bad", [["plate", "spork"], ["_scene_"], "plate"])
def test_bad_classes(bad):
    with pytest.raises(ValueError, match="classes"):
        commonsense_graph(bad)


def test_default_table_round_trips_and_covers_every_class():
    r = default_rules()
    assert CommonsenseRules.from_dict(r.to_dict()) == r
    assert set(r.classes) | r.remove == set(vocab.OBJECT_CLASSES)


def test_extend_the_default_table(tmp_path):
    ext = {
        "extends": "default",
        "name": "mine",
        "classes": {
            "fork": {
                "repeat": "left",
                "otherwise": "row",
                "cases": [{"if": ["plate"], "edges": [["right", "plate"]]}],
            }
        },
        "remove": ["obstacle", "box"],
    }
    p = tmp_path / "rules.json"
    p.write_text(json.dumps(ext))
    g = commonsense_graph(["plate", "fork", "knife", "box"], rules=p)
    assert Edge(1, "right", 0) in g.edges and Edge(1, "left", 0) not in g.edges
    assert 3 not in g and g.meta["rules"] == "mine"
    assert Edge(2, "right", 0) in g.edges  # knife rule inherited


def test_replace_the_table():
    table = {c: {"cases": []} for c in vocab.OBJECT_CLASSES if c != "box"}
    table["cup"] = {"cases": [{"if": ["plate"], "edges": [["standing on", "plate"]]}]}
    r = CommonsenseRules.from_dict({"name": "tiny", "remove": ["box"], "classes": table})
    g = r.apply(["plate", "cup", "box"])
    assert list(g.edges) == [Edge(1, "standing on", 0)] and 2 not in g


def test_bad_tables_name_every_problem():
    bad = {
        "name": "bad",
        "bogus": 1,
        "row": "flying",
        "classes": {
            "fork": {"cases": [{"if": ["plate"], "edges": [["left", "bowl"]]}]},
            "knife": {"cases": [{"if": [], "edges": [["right", "knife"]]}], "otherwise": "maybe"},
            "spork": {"cases": []},
        },
    }
    with pytest.raises(GraphError) as exc:
        CommonsenseRules.from_dict(bad)
    text = str(exc.value)
    for needle in [
        "bogus",
        "flying",
        "must be listed in the case's 'if'",
        "own class",
        "otherwise",
        "spork",
        "missing: tablespoon",
    ]:
        assert needle in text, needle
    with pytest.raises(ValueError, match="extends"):
        CommonsenseRules.from_dict({"extends": "other"})
