"""Validation: every contradiction kind is rejected and names the right edges."""

from pathlib import Path

import pytest

from sgbot.graph import Edge, SceneGraph, validate, validate_document

DATA = Path(__file__).resolve().parents[1] / "data" / "graph"
NODES = {0: "plate", 1: "fork", 2: "knife", 3: "cup", 4: "bowl", 5: "support_table"}


def errors(edges, kind=None):
    g = SceneGraph(NODES, edges)
    rep = validate(g)
    errs = rep.errors if kind is None else [i for i in rep.errors if i.kind == kind]
    return rep, errs


def test_valid_graph_is_ok():
    rep, errs = errors(
        [
            (1, "left", 0),
            (2, "right", 0),
            (0, "right", 1),
            (3, "behind", 0),
            (1, "close by", 0),
            (0, "lying on", 5),
            (4, "standing on", 0),
        ]
    )
    assert rep.ok and not rep.issues, str(rep)
    assert "ok" in str(rep)


@pytest.mark.parametrize(
    "edges, kind, named",
    [
        ([(1, "left", 0), (1, "right", 0)], "opposite", [(1, "left", 0), (1, "right", 0)]),
        ([(1, "front", 0), (1, "behind", 0)], "opposite", [(1, "front", 0), (1, "behind", 0)]),
        ([(1, "left", 0), (0, "left", 1)], "mutual", [(1, "left", 0), (0, "left", 1)]),
        ([(3, "behind", 4), (4, "behind", 3)], "mutual", [(3, "behind", 4), (4, "behind", 3)]),
        (
            [(1, "left", 0), (0, "left", 2), (2, "left", 1)],
            "cycle",
            [(1, "left", 0), (0, "left", 2), (2, "left", 1)],
        ),
        # a cycle mixing left and right: 1<0 (1 left 0), 0<2 (2 right 0), 2<1 (1 right 2)
        (
            [(1, "left", 0), (2, "right", 0), (1, "right", 2)],
            "cycle",
            [(1, "left", 0), (2, "right", 0), (1, "right", 2)],
        ),
        (
            [(1, "front", 0), (0, "front", 3), (3, "front", 4), (4, "front", 1)],
            "cycle",
            [(1, "front", 0), (0, "front", 3), (3, "front", 4), (4, "front", 1)],
        ),
        (
            [(3, "standing on", 0), (0, "standing on", 3)],
            "support_cycle",
            [(3, "standing on", 0), (0, "standing on", 3)],
        ),
        (
            [(3, "standing on", 0), (0, "lying in", 4), (4, "standing on", 3)],
            "support_cycle",
            [(3, "standing on", 0), (0, "lying in", 4), (4, "standing on", 3)],
        ),
        (
            [(3, "standing on", 0), (3, "lying in", 0)],
            "support_kind",
            [(3, "standing on", 0), (3, "lying in", 0)],
        ),
        ([(3, "standing on", 0), (3, "left", 0)], "support_spatial", [(3, "standing on", 0), (3, "left", 0)]),
        (
            [(3, "standing on", 0), (0, "front", 3)],
            "support_spatial",
            [(3, "standing on", 0), (0, "front", 3)],
        ),
        ([(5, "standing on", 0)], "table_relation", [(5, "standing on", 0)]),
        ([(1, "left", 5)], "table_relation", [(1, "left", 5)]),
    ],
)
def test_contradiction_kinds(edges, kind, named):
    rep, errs = errors(edges, kind)
    assert not rep.ok
    assert len(errs) == 1, str(rep)
    assert set(errs[0].edges) == {Edge(*e) for e in named}
    for e in named:  # the message names each edge too
        s, r, o = e
        assert f" {Edge(s, r, o).name} " in errs[0].message


def test_several_independent_cycles_are_all_reported():
    g = SceneGraph(
        {i: "can" for i in range(6)},
        [(0, "left", 1), (1, "left", 2), (2, "left", 0), (3, "front", 4), (4, "front", 5), (5, "front", 3)],
    )
    rep = validate(g)
    cycles = [i for i in rep.errors if i.kind == "cycle"]
    assert len(cycles) == 2
    assert {len(c.edges) for c in cycles} == {3}


def test_overlapping_cycles_cover_every_edge():
    # two cycles sharing the arc 0 -> 1
    edges = [(0, "left", 1), (1, "left", 2), (2, "left", 0), (1, "left", 3), (3, "left", 0)]
    g = SceneGraph({i: "can" for i in range(4)}, edges)
    cycles = [i for i in validate(g).errors if i.kind == "cycle"]
    covered = {e for c in cycles for e in c.edges}
    assert covered == {Edge(*e) for e in edges}


def test_redundant_inverse_is_not_a_contradiction():
    rep, _ = errors([(1, "left", 0), (0, "right", 1), (0, "left", 2), (2, "right", 0)])
    assert rep.ok


def test_none_edges_are_warnings():
    rep, _ = errors([(1, "none", 0)])
    assert rep.ok and [i.kind for i in rep.warnings] == ["none_edge"]
    with pytest.raises(ValueError):
        rep.raise_if_invalid(strict=True)
    rep.raise_if_invalid()


def test_fixture_with_contradictions():
    rep = validate_document((DATA / "contradictions.json").read_text())
    assert sorted(i.kind for i in rep.errors) == ["mutual", "opposite"]
    opp = [i for i in rep.errors if i.kind == "opposite"][0]
    assert set(opp.edges) == {Edge(1, "left", 0), Edge(1, "right", 0)}
    d = rep.to_dict()
    assert d["ok"] is False and d["issues"][0]["edges"]


def test_structural_problems_of_documents():
    rep = validate_document((DATA / "broken.json").read_text())
    assert rep.graph is None and not rep.ok
    assert sorted(rep.kinds()) == ["relation_mismatch", "unknown_class", "unknown_relation"]
    rep = validate_document(
        {
            "objects": {"0": "fork", "1": "plate"},
            "relationships": [[0, 7, 1, "left"], [0, 0, 1, "left"], [0, 1, 1, "left"], [0, 1, 1, "left"]],
        }
    )
    assert sorted(rep.kinds()) == ["dangling", "duplicate_edge", "self_edge"]
    dangling = [i for i in rep.issues if i.kind == "dangling"][0]
    assert dangling.edges == (Edge(0, "left", 7),)
    assert validate_document("{bad json").kinds() == ["bad_json"]
