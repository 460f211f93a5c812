"""Drawings are written, sized and readable (looked at by eye when made; checked for content here)."""

import matplotlib

matplotlib.use("Agg")

import pytest

from sgbot.graph import SceneGraph, TableSpec, commonsense_graph, draw_graph, draw_layout, solve_layout
from sgbot.graph.draw import spatial_positions

TEN = [
    "plate",
    "fork",
    "knife",
    "tablespoon",
    "teaspoon",
    "bowl",
    "cup",
    "teapot",
    "can",
    "support_table",
    "obstacle",
]


def _png_size(path):
    import struct

    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_ten_node_graph_png(tmp_path):
    g = commonsense_graph(TEN, scene_id="ten")
    assert len(g) == 10
    p = tmp_path / "ten.png"
    fig = draw_graph(g, p)
    w, h = _png_size(p)
    assert w >= 1000 and h >= 800
    texts = [t.get_text() for t in fig.axes[0].texts]
    for nd in g.nodes:  # every node is labelled
        if nd.cls != "support_table":
            assert any(t.startswith(nd.cls) and f"id {nd.id}" in t for t in texts), nd
    arrows = [e for e in g.edges if g.node(e.object).cls != "support_table"]
    assert sum(t in ("left", "right", "front", "behind", "close by") for t in texts) == len(arrows)
    assert sum("support table" in t for t in texts) == 1 + sum(1 for e in g.edges if e.object == 9)


def test_spatial_positions_follow_relations():
    g = commonsense_graph(["plate", "fork", "knife", "teaspoon", "cup"])
    pos = spatial_positions(g)
    assert pos[1][0] < pos[0][0] < pos[2][0]  # fork left, knife right
    assert pos[3][1] < pos[0][1] < pos[4][1]  # teaspoon front (down), cup behind (up)


def test_circle_layout_and_empty_graph(tmp_path):
    draw_graph(SceneGraph(), tmp_path / "empty.png")
    draw_graph(commonsense_graph(["cup", "teaspoon"]), tmp_path / "c.png", layout="circle")
    assert _png_size(tmp_path / "c.png")[0] > 0
    with pytest.raises(ValueError, match="layout"):
        draw_graph(SceneGraph(), layout="grid")


def test_layout_drawing(tmp_path):
    g = commonsense_graph(["plate", "fork", "knife", "obstacle"])
    lay = solve_layout(
        g,
        {0: (0.26, 0.26, 0.02), 1: (0.03, 0.19, 0.015), 2: (0.025, 0.21, 0.012), 3: (0.1, 0.1, 0.1)},
        TableSpec(),
        0,
    )
    draw_layout(lay, g, tmp_path / "lay.png", title="t")
    assert _png_size(tmp_path / "lay.png")[0] > 0
