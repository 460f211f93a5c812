"""Drawings of scene graphs (PNG through matplotlib's Agg backend, no screen).

:func:`draw_graph` draws nodes coloured by class (:data:`sgbot.base.vocab.CLASS_COLOURS`) and
labelled edges coloured by relation.  With ``layout="spatial"`` (default) node positions come from
the layout solver run on the graph's order and proximity relations, so "left of" is drawn to the
left and "behind" up (the viewer sits below the picture); ``"circle"`` places nodes on a circle.
:func:`~sgbot.graph.layout_figure.draw_layout` draws a solved layout top-down.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.graph.core import SceneGraph
from sgbot.graph.figure import pyplot, save_figure, text_colour
from sgbot.graph.solver import solve_layout
from sgbot.scene.table import TableSpec

__all__ = ["draw_graph", "spatial_positions", "RELATION_COLOURS"]

#: Display colour per relation (hex sRGB).
RELATION_COLOURS: Mapping[str, str] = {
    "none": "#9e9e9e",
    "left": "#1f77b4",
    "right": "#d62728",
    "front": "#2ca02c",
    "behind": "#ff7f0e",
    "close by": "#9467bd",
    "standing on": "#8c564b",
    "lying on": "#e377c2",
    "lying in": "#17becf",
    "symmetrical to": "#7f7f7f",
}


def spatial_positions(graph: SceneGraph) -> dict[int, np.ndarray]:
    """Node positions (n, 2) from the layout solver run on the graph's order and proximity relations
    (same-size boxes, no anchor, seed 0): "left of" left, "behind" up."""
    objs = [n.id for n in graph.nodes if n.cls != vocab.SUPPORT_CLASS]
    keep = {"left", "right", "front", "behind", "close by"}
    sub = SceneGraph(
        [(i, graph.node(i).cls) for i in objs],
        [e for e in graph.edges if e.name in keep and e.subject in objs and e.object in objs],
    )
    side = max(1.0, 0.45 * math.sqrt(max(len(objs), 1)))
    table = TableSpec(length=side * 1.4, width=side, margin=0.01)
    sizes = {i: (0.2, 0.12, 0.05) for i in objs}
    lay = solve_layout(
        sub,
        sizes,
        table,
        0,
        anchor=None,
        gap=(0.2, 0.2),
        yaw_jitter=0.0,
        align_jitter=0.0,
        restarts=2,
        max_iter=150,
    )
    return {i: np.array([lay.poses[i].x, lay.poses[i].y]) for i in objs}


def _circle_positions(graph: SceneGraph) -> dict[int, np.ndarray]:
    objs = [n.id for n in graph.nodes if n.cls != vocab.SUPPORT_CLASS]
    k = max(len(objs), 1)
    return {
        i: np.array(
            [math.cos(math.pi / 2 - 2 * math.pi * j / k), math.sin(math.pi / 2 - 2 * math.pi * j / k)]
        )
        for j, i in enumerate(objs)
    }


def draw_graph(
    graph: SceneGraph,
    path: str | os.PathLike[str] | None = None,
    *,
    title: str | None = None,
    layout: str = "spatial",
    dpi: int = 120,
    figsize: tuple[float, float] = (11.0, 8.5),
):
    """Draw ``graph``; write a PNG to ``path`` when given.  Returns the matplotlib Figure.

    Nodes are rounded labels in their class colour; each edge is an arrow from subject to object
    labelled with its relation.  Edges to a ``support_table`` node are shown as a caption under
    the subject (``lying on table``) rather than as arrows, and the table as a bar at the bottom.
    ``layout``: ``"spatial"`` (positions from the relations) or ``"circle"``.
    """
    if layout not in ("spatial", "circle"):
        raise ValueError(f"layout: expected 'spatial' or 'circle', got {layout!r}")
    plt = pyplot()
    pos = spatial_positions(graph) if layout == "spatial" else _circle_positions(graph)
    fig, ax = plt.subplots(figsize=figsize, dpi=dpi)
    ax.axis("off")
    _fit_positions(pos)
    tables = [n.id for n in graph.nodes if n.cls == vocab.SUPPORT_CLASS]
    allp = np.array(list(pos.values())) if pos else np.zeros((1, 2))
    x0, x1 = float(allp[:, 0].min()) - 0.45, float(allp[:, 0].max()) + 0.45
    y0, y1 = float(allp[:, 1].min()) - 0.35, float(allp[:, 1].max()) + 0.3
    used: set[str] = set()
    # Nodes first: their label patches clip the arrows.
    patches = _draw_nodes(ax, graph, pos, tables, used)
    fig.canvas.draw()  # size the label patches so that arrows clip at their borders
    _draw_edges(ax, graph, pos, tables, patches, used)
    _draw_tables(ax, graph, tables, x0, x1, y0)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0 - 0.2 - 0.14 * max(len(tables) - 1, 0) if tables else y0, y1)
    ax.set_aspect("equal")
    _legend(ax, used)
    head = title or graph.scene_id or "scene graph"
    ax.set_title(f"{head}  ({len(graph)} nodes, {len(graph.edges)} edges)", fontsize=12)
    if layout == "spatial":
        fig.text(
            0.5,
            0.015,
            "seen from the viewer: left is left, behind is up, front is down",
            ha="center",
            fontsize=8,
            color="#555555",
        )
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig


def _fit_positions(pos: dict[int, np.ndarray]) -> None:
    """In place: centre the node positions on 0 and scale their larger span to 2 drawing units."""
    objs = list(pos)
    if objs:
        P = np.array([pos[i] for i in objs])
        c = (P.max(0) + P.min(0)) / 2
        span = float(max(np.ptp(P[:, 0]), np.ptp(P[:, 1]), 1e-6))
        for i in objs:
            pos[i] = (pos[i] - c) / span * 2.0 if len(objs) > 1 else np.zeros(2)


def _draw_nodes(
    ax: Any, graph: SceneGraph, pos: Mapping[int, np.ndarray], tables: list[int], used: set[str]
) -> dict[int, Any]:
    """Node labels (class colour) with their table captions; ``{node: label patch}``; adds the
    caption relations to ``used``."""
    patches: dict[int, Any] = {}
    captions: dict[int, list[tuple[str, str]]] = {}
    for e in graph.edges:
        if e.object in tables:
            captions.setdefault(e.subject, []).append(
                (
                    f"{e.name} {graph.node(e.object).cls.replace('_', ' ')}"
                    + (f" (id {e.object})" if len(tables) > 1 else ""),
                    RELATION_COLOURS[e.name],
                )
            )
            used.add(e.name)
    for nd in graph.nodes:
        if nd.id in tables:
            continue
        p = pos[nd.id]
        colour = vocab.CLASS_COLOURS[nd.cls]
        same = graph.nodes_of_class(nd.cls)
        name = nd.cls if len(same) == 1 else f"{nd.cls}#{same.index(nd.id) + 1}"
        t = ax.text(
            p[0],
            p[1],
            f"{name}\nid {nd.id}",
            ha="center",
            va="center",
            fontsize=10,
            color=text_colour(colour),
            fontweight="bold",
            zorder=4,
            bbox=dict(boxstyle="round,pad=0.45", fc=colour, ec="#333333", lw=1.2),
        )
        patches[nd.id] = t.get_bbox_patch()
        for j, (cap, col) in enumerate(captions.get(nd.id, [])):
            ax.text(
                p[0],
                p[1] - 0.115 - 0.05 * j,
                cap,
                ha="center",
                va="top",
                fontsize=7.5,
                color=col,
                zorder=4,
                style="italic",
            )
    return patches


def _draw_edges(
    ax: Any,
    graph: SceneGraph,
    pos: Mapping[int, np.ndarray],
    tables: list[int],
    patches: Mapping[int, Any],
    used: set[str],
) -> None:
    """Arrows between objects (curved apart when a pair has several), their relation labels slid
    clear of each other (:func:`_spread_labels`), and a red note for an edge from a table."""
    from matplotlib.patches import FancyArrowPatch  # deferred: loads matplotlib

    pair_count: dict[frozenset[int], int] = {}
    labels: list[list[Any]] = []
    for e in graph.edges:
        if e.object in tables or e.subject in tables:
            if e.subject in tables:  # invalid, but drawn: nothing is hidden
                used.add(e.name)
                ax.text(
                    pos[e.object][0],
                    pos[e.object][1] + 0.12,
                    f"invalid: table {e.name} this",
                    fontsize=7,
                    color="red",
                    ha="center",
                )
            continue
        key = frozenset((e.subject, e.object))
        k = pair_count.get(key, 0)
        pair_count[key] = k + 1
        a, b = pos[e.subject], pos[e.object]
        rad = 0.15 + 0.2 * k
        colour = RELATION_COLOURS[e.name]
        used.add(e.name)
        ax.add_patch(
            FancyArrowPatch(
                tuple(a),
                tuple(b),
                connectionstyle=f"arc3,rad={rad}",
                arrowstyle="-|>",
                mutation_scale=15,
                patchA=patches.get(e.subject),
                patchB=patches.get(e.object),
                shrinkA=2,
                shrinkB=2,
                color=colour,
                lw=1.5,
                zorder=1,
                linestyle="--" if e.relation == vocab.NONE_RELATION else "-",
            )
        )
        d = b - a
        # a point on the curve (quadratic Bezier with control point mid + rad * normal)
        t = 0.5
        ctrl = (a + b) / 2 + np.array([d[1], -d[0]]) * rad
        lab = (1 - t) ** 2 * a + 2 * (1 - t) * t * ctrl + t**2 * b
        labels.append([lab, e.name, colour, a, ctrl, b])
    _spread_labels(labels, [pos[i] for i in patches])
    for lab, text, colour, *_ in labels:
        ax.text(
            lab[0],
            lab[1],
            text,
            fontsize=8,
            color=colour,
            ha="center",
            va="center",
            zorder=3,
            bbox=dict(boxstyle="round,pad=0.15", fc="white", ec=colour, lw=0.6, alpha=0.92),
        )


def _draw_tables(ax: Any, graph: SceneGraph, tables: list[int], x0: float, x1: float, y0: float) -> None:
    """One bar per ``support_table`` node under the drawing, saying how many objects rest on it."""
    from matplotlib.patches import FancyBboxPatch  # deferred: loads matplotlib

    for j, tid in enumerate(tables):
        yb = y0 - 0.12 - 0.14 * j
        n_on = sum(1 for e in graph.edges if e.object == tid)
        ax.add_patch(
            FancyBboxPatch(
                (x0 + 0.1, yb - 0.04),
                x1 - x0 - 0.2,
                0.08,
                boxstyle="round,pad=0.01",
                fc=vocab.CLASS_COLOURS[vocab.SUPPORT_CLASS],
                ec="#333333",
                lw=1.0,
                zorder=2,
            )
        )
        ax.text(
            (x0 + x1) / 2,
            yb,
            f"support table (id {tid}): {n_on} object(s) rest on it",
            ha="center",
            va="center",
            fontsize=9,
            zorder=3,
        )


def _legend(ax: Any, used: set[str]) -> None:
    """The legend of the relations drawn, in vocabulary order."""
    from matplotlib.lines import Line2D  # deferred: loads matplotlib

    handles = [
        Line2D([0], [0], color=RELATION_COLOURS[r_], lw=2, label=r_) for r_ in vocab.RELATIONS if r_ in used
    ]
    if handles:
        ax.legend(
            handles=handles,
            loc="upper left",
            bbox_to_anchor=(1.0, 1.0),
            fontsize=9,
            title="relation",
            frameon=False,
        )


def _spread_labels(labels: list[list[Any]], nodes: list[np.ndarray], rounds: int = 60) -> None:
    """Slide edge labels along their curves so that they neither overlap each other nor sit on a
    node (bounded: ``rounds`` sweeps over 15 candidate points per curve)."""
    if not labels:
        return
    ts = np.linspace(0.2, 0.8, 15)
    cands = []
    for _, _, _, a, c, b in labels:
        cands.append(np.array([(1 - t) ** 2 * a + 2 * (1 - t) * t * c + t**2 * b for t in ts]))
    choice = [7] * len(labels)
    half = np.array([0.13, 0.045])  # label half-size in drawing units
    node_half = np.array([0.16, 0.1])

    def clash(k: int, p: np.ndarray) -> float:
        cost = 0.0
        for j, _other in enumerate(labels):
            if j != k:
                q = cands[j][choice[j]]
                ov = np.clip(2 * half - np.abs(p - q), 0, None)
                cost += float(ov[0] * ov[1])
        for q in nodes:
            ov = np.clip(half + node_half - np.abs(p - q), 0, None)
            cost += 2 * float(ov[0] * ov[1])
        return cost + 1e-4 * abs(float(np.linalg.norm(p - cands[k][7])))

    for _ in range(rounds):
        moved = False
        for k in range(len(labels)):
            costs = [clash(k, cands[k][m]) for m in range(len(ts))]
            best = int(np.argmin(costs))
            if best != choice[k] and costs[best] < costs[choice[k]] - 1e-12:
                choice[k] = best
                moved = True
        if not moved:
            break
    for k in range(len(labels)):
        labels[k][0] = cands[k][choice[k]]
