"""The picture of a move plan: the table from above, each move a numbered arrow from grasp to place.

:func:`draw_plan` writes a PNG in the table frame (x to the right, y up the page): the observed
clouds in grey, the goal boxes as dashed outlines, and per move the gripper's two finger pads (a bar
across the closing direction, ``width`` apart) at the grasp and at the place, joined by an arrow
and numbered in execution order; objects no grasp fits are circled in red.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base.files import atomic_savefig
from sgbot.execute.plan import MovePlan, table_from_world
from sgbot.observe.observation import Observation
from sgbot.scene.goal import GoalScene

__all__ = ["draw_plan"]


def _fingers(ax: Any, pose: np.ndarray, width: float, colour: str) -> None:
    """The two finger pads of a gripper pose seen from above (a 2 cm pad on each side)."""
    c, y = pose[:2, 3], pose[:2, 1]
    n = np.linalg.norm(y)
    y = y / n if n > 1e-6 else np.array([1.0, 0.0])
    x = np.array([-y[1], y[0]])
    for side in (-1.0, 1.0):
        mid = c + side * (width / 2 + 0.004) * y
        a, b = mid - 0.01 * x, mid + 0.01 * x
        ax.plot([a[0], b[0]], [a[1], b[1]], color=colour, lw=2.5, solid_capstyle="butt")


def _box_outline(box: np.ndarray, to_table: np.ndarray) -> np.ndarray:
    l, w, _, cx, cy, cz, yaw = (float(v) for v in box[:7])
    c, s = np.cos(yaw), np.sin(yaw)
    corners = np.array([[l, w], [-l, w], [-l, -w], [l, -w], [l, w]]) / 2
    xy = corners @ np.array([[c, s], [-s, c]]) + [cx, cy]
    pts = np.c_[xy, np.full(len(xy), cz), np.ones(len(xy))] @ to_table.T
    return pts[:, :2]


def draw_plan(
    plan: MovePlan,
    observation: Observation,
    goal: GoalScene | None,
    path: str | os.PathLike[str],
    *,
    title: str = "",
) -> Path:
    """Write the plan's picture to ``path`` (PNG); returns the path."""
    import matplotlib  # deferred: matplotlib loads when a picture is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred: as above

    table = observation.table
    to_table = table_from_world(table)
    fig, ax = plt.subplots(figsize=(7.5, 6.2), dpi=110)
    ax.add_patch(
        plt.Rectangle(
            (-table.length / 2, -table.width / 2), table.length, table.width, fc="#f3ead9", ec="#8a7a5c"
        )
    )
    for node, o in observation.objects.items():
        P = np.c_[o.points, np.ones(len(o.points))] @ to_table.T
        ax.scatter(P[::3, 0], P[::3, 1], s=0.6, c="#9a9a9a", lw=0)
        ax.annotate(f"{o.cls} #{node}", P[:, :2].mean(axis=0), fontsize=7, color="#555555", ha="center")
    if goal is not None:
        for g in goal.objects.values():
            xy = _box_outline(np.asarray(g.box), to_table)
            ax.plot(xy[:, 0], xy[:, 1], ls="--", lw=0.8, color="#3a7bd5")
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, max(1, len(plan.moves))))
    for i, (m, colour) in enumerate(zip(plan.moves, colours), start=1):
        hex_colour = matplotlib.colors.to_hex(colour)
        _fingers(ax, m.grasp, m.width, hex_colour)
        _fingers(ax, m.place, m.width, hex_colour)
        a, b = m.grasp[:2, 3], m.place[:2, 3]
        ax.annotate("", b, a, arrowprops={"arrowstyle": "->", "color": hex_colour, "lw": 1.4})
        ax.text(a[0], a[1] + 0.015, str(i), fontsize=9, weight="bold", color=hex_colour, ha="center")
    for u in plan.unplanned:
        o = observation.objects.get(int(u["node"]))
        if o is not None:
            c = (to_table @ np.r_[o.points.mean(axis=0), 1.0])[:2]
            ax.add_patch(plt.Circle(c, 0.06, fill=False, ec="#d0342c", lw=1.5))
            ax.text(c[0], c[1] - 0.075, u["reason"], fontsize=7, color="#d0342c", ha="center")
    # the table and every grasp and place (parked objects leave the table)
    ends = [m.grasp[:2, 3] for m in plan.moves] + [m.place[:2, 3] for m in plan.moves]
    lo = np.min([[-table.length / 2, -table.width / 2], *ends], axis=0) - 0.12
    hi = np.max([[table.length / 2, table.width / 2], *ends], axis=0) + 0.12
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, table frame)")
    ax.set_ylabel("y (m)")
    done = "complete" if plan.complete else plan.reason
    ax.set_title(title or f"move plan: {len(plan.moves)} moves ({done})", fontsize=10)
    fig.tight_layout()
    out = atomic_savefig(fig, path)
    plt.close(fig)
    return out
