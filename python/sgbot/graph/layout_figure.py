"""A solved layout drawn top-down: the table, each footprint in its class colour, unsatisfied edges in red.

World frame (z-up, +x right, +y away from the viewer), metres; drawn as seen from above.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.graph.core import SceneGraph
from sgbot.graph.figure import pyplot, save_figure, text_colour

__all__ = ["draw_layout"]


def draw_layout(
    layout: Any,
    graph: SceneGraph | None = None,
    path: str | os.PathLike[str] | None = None,
    *,
    title: str | None = None,
    dpi: int = 120,
):
    """Top-down drawing of a :class:`~sgbot.graph.solver.result.Layout` (table, footprints, and the
    graph's unsatisfied edges in red when ``graph`` is given).  Returns the Figure."""
    plt = pyplot()
    from matplotlib.patches import Polygon, Rectangle  # deferred: loads matplotlib

    t = layout.table
    fig, ax = plt.subplots(figsize=(8, 8 * (t.width + 0.2) / (t.length + 0.6)), dpi=dpi)
    ax.add_patch(Rectangle((t.xmin, t.ymin), t.length, t.width, fc="#efe2c8", ec="#8b6d3f", lw=1.5))
    classes = graph.classes if graph is not None else {}
    order = sorted(layout.boxes, key=lambda i: layout.boxes[i][5])
    for i in order:
        b = layout.boxes[i]
        cls = classes.get(i, "obstacle")
        if cls == vocab.SUPPORT_CLASS:
            continue
        c, s = math.cos(b[6]), math.sin(b[6])
        corners = np.array(
            [[-b[0] / 2, -b[1] / 2], [b[0] / 2, -b[1] / 2], [b[0] / 2, b[1] / 2], [-b[0] / 2, b[1] / 2]]
        )
        world = corners @ np.array([[c, s], [-s, c]]) + b[3:5]
        colour = vocab.CLASS_COLOURS.get(cls, "#4d4d4d")
        ax.add_patch(Polygon(world, closed=True, fc=colour, ec="#333333", lw=1, alpha=0.9))
        label = graph.label(i) if graph is not None and i in graph else f"id {i}"
        ax.text(
            b[3],
            b[4],
            label.replace("(id ", "\n("),
            ha="center",
            va="center",
            fontsize=7,
            color=text_colour(colour),
        )
    if graph is not None:
        for u in layout.unsatisfied:
            e = u.edge
            if e.subject in layout.boxes and e.object in layout.boxes:
                a, bb = layout.boxes[e.subject][3:5], layout.boxes[e.object][3:5]
                ax.annotate("", xy=bb, xytext=a, arrowprops=dict(arrowstyle="->", color="red", lw=1.5))
    ax.set_aspect("equal")
    allb = np.array([b[3:5] for b in layout.boxes.values()]) if layout.boxes else np.zeros((1, 2))
    ax.set_xlim(min(t.xmin, allb[:, 0].min() - 0.15) - 0.05, max(t.xmax, allb[:, 0].max() + 0.15) + 0.05)
    ax.set_ylim(min(t.ymin, allb[:, 1].min() - 0.15) - 0.05, max(t.ymax, allb[:, 1].max() + 0.15) + 0.05)
    ax.set_xlabel("x (m), right")
    ax.set_ylabel("y (m), away from the viewer")
    status = "all edges hold" if not layout.unsatisfied else f"{len(layout.unsatisfied)} unsatisfied edge(s)"
    ax.set_title(f"{title or 'layout'}: {status}", fontsize=11)
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig
