"""A PNG sheet of one scene for a person to check at a glance (``sgbot dataset show``):
per state (rows: initial, goal) the RGB image, the depth, the segmentation (class colours)
of one view, and the scene graph drawn."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.checks import as_int
from sgbot.base.files import atomic_savefig
from sgbot.data.records import SceneRecord
from sgbot.graph import SceneGraph
from sgbot.graph.draw import draw_graph
from sgbot.graph.figure import pyplot as _pyplot

__all__ = ["scene_sheet", "seg_colours", "neighbour_graph"]

_TABLE_RGB = (0.72, 0.56, 0.38)


def seg_colours(seg: np.ndarray, classes: dict[int, str]) -> np.ndarray:
    """(H, W, 3) float image of a segmentation (0 black, the table brown, objects in their
    class colour)."""
    out = np.zeros(seg.shape + (3,), dtype=np.float64)
    out[seg == 1] = _TABLE_RGB
    for node, cls in classes.items():
        out[seg == node + 1] = vocab.class_colour(cls)
    return out


def neighbour_graph(graph: Any) -> Any:
    """A readable part of a labelled graph: the support edges and the relations between pairs
    that are ``close by`` (either way); ``symmetrical to`` is left out."""
    close = {frozenset((e.subject, e.object)) for e in graph.edges if e.name == "close by"}
    keep = [
        e
        for e in graph.edges
        if e.name in vocab.SUPPORT_RELATIONS
        or (e.name != "symmetrical to" and frozenset((e.subject, e.object)) in close)
    ]
    return SceneGraph(list(graph.nodes), keep, scene_id=graph.scene_id, meta=dict(graph.meta))


def _graph_image(graph: Any, title: str) -> np.ndarray:
    plt = _pyplot()
    fig = draw_graph(graph, title=title, dpi=80, figsize=(6.4, 4.8))
    try:
        fig.canvas.draw()
        img = np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy()
    finally:
        plt.close(fig)
    return img


def scene_sheet(record: SceneRecord, path: str | os.PathLike[str], *, view: int = 0, dpi: int = 100) -> Path:
    """Write the sheet of ``record`` to ``path`` (PNG) and return the path.

    Raises:
        ValueError: for a view the scene does not have or a folder that does not exist.
    """
    n_views = min(len(record.initial.views), len(record.goal.views))
    as_int(view, "view", minimum=0, maximum=n_views - 1)
    p = Path(path)
    if not (p.parent if str(p.parent) else Path(".")).is_dir():
        raise ValueError(f"path: folder {str(p.parent)!r} does not exist")
    plt = _pyplot()
    classes = record.classes
    fig, axes = plt.subplots(2, 4, figsize=(20, 8.4), dpi=dpi, gridspec_kw={"width_ratios": [1, 1, 1, 1.15]})
    try:
        for row, st in enumerate((record.initial, record.goal)):
            v = st.views[view]
            depth = np.ma.masked_equal(v.depth, 0.0)
            near = v.depth[(v.seg > 0) & (v.depth > 0)]  # the colour range of the table and objects
            lo, hi = (
                (float(np.percentile(near, 1)), float(np.percentile(near, 99))) if near.size else (None, None)
            )
            axes[row, 0].imshow(v.rgb)
            axes[row, 0].set_title(f"{st.name}: RGB (view {view + 1})")
            im = axes[row, 1].imshow(depth, cmap="viridis", vmin=lo, vmax=hi)
            axes[row, 1].set_title(f"{st.name}: depth (m, table range)")
            fig.colorbar(im, ax=axes[row, 1], fraction=0.035, pad=0.02)
            axes[row, 2].imshow(seg_colours(v.seg, classes))
            on = [n for n, ok in st.on_table.items() if ok]
            axes[row, 2].set_title(f"{st.name}: segmentation ({len(on)} on the table)")
            if st.name == "goal":
                g = record.goal_spec
                title = f"goal graph ({record.goal_source}): {len(g.edges)} edges"
                axes[row, 3].set_title("goal: the graph the goal layout realises")
            else:
                g = neighbour_graph(st.graph)
                title = f"labelled: {len(g.edges)} of {len(st.graph.edges)} edges shown"
                axes[row, 3].set_title("initial: labelled graph (close-by pairs and supports)")
            axes[row, 3].imshow(_graph_image(g, title))
            for ax in axes[row]:
                ax.axis("off")
        objs = ", ".join(f"{n}:{o.cls}" for n, o in sorted(record.objects.items()))
        fig.suptitle(
            f"{record.scene_id} ({record.split}, {record.tag}, goal {record.goal_source}) - {objs}",
            fontsize=12,
        )
        fig.tight_layout()
        atomic_savefig(fig, p)
    finally:
        plt.close(fig)
    return p
