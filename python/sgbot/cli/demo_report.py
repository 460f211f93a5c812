"""The report folder of ``sgbot demo``: the pictures, the per-object errors and the summary table.

matplotlib and PIL load inside the drawing functions, so that importing this module (``sgbot demo
--help``) loads neither.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.transforms import wrap_angle, yaw_of
from sgbot.graph import draw_graph
from sgbot.scene.boxes import box_footprint

__all__ = [
    "REPORT_FILES",
    "save_png",
    "resized",
    "plot_goal",
    "strip",
    "object_errors",
    "json_default",
    "summary",
    "write_report",
]

#: The report folder's files: key -> file name.
REPORT_FILES = {
    "before": "before.png",
    "imagined": "imagined.png",
    "goal_graph": "goal_graph.png",
    "steps": "steps.png",
    "after": "after.png",
    "action_log": "action_log.txt",
    "metrics": "metrics.json",
}


def save_png(rgb: np.ndarray, path: Path) -> None:
    """Write an (H, W, 3) image as a PNG."""
    from PIL import Image

    Image.fromarray(np.asarray(rgb, dtype=np.uint8)).save(path)


def resized(before: np.ndarray, camera: Any) -> np.ndarray:
    """An image resized to a camera's size."""
    from PIL import Image

    return np.asarray(Image.fromarray(before).resize((camera.width, camera.height)))


def plot_goal(goal: Any, observation: Any, path: Path, title: str) -> None:
    """Top-down plot of a goal scene's boxes and points over the observed clouds (grey)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon, Rectangle

    t = observation.table
    fig, ax = plt.subplots(figsize=(8, 6.4), dpi=110)
    ax.add_patch(Rectangle((t.xmin, t.ymin), t.length, t.width, fc="#efe2c8", ec="#8b6d3f", lw=1.5))
    for _node, o in sorted(observation.objects.items()):
        ax.scatter(o.points[:, 0], o.points[:, 1], s=1, c="#9a9a9a", alpha=0.35, linewidths=0)
    for n, g in sorted(goal.objects.items()):
        colour = vocab.CLASS_COLOURS.get(g.cls, "#4d4d4d")
        ax.scatter(g.points[:, 0], g.points[:, 1], s=1.5, c=colour, alpha=0.8, linewidths=0)
        ax.add_patch(Polygon(box_footprint(g.box), closed=True, fill=False, ec=colour, lw=1.5))
        ax.text(g.box[3], g.box[4], f"{g.cls}\n{n}", ha="center", va="center", fontsize=7)
    ax.set_aspect("equal")
    ax.set_xlim(t.xmin - 0.05, t.xmax + 0.05)
    ax.set_ylim(t.ymin - 0.05, t.ymax + 0.05)
    ax.set_xlabel("x (m), right")
    ax.set_ylabel("y (m), away from the viewer")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _wrapped(caption: str, width: int = 38) -> list[str]:
    words, line, lines = caption.split(), "", []
    for w in words:
        if len(line) + len(w) + 1 > width:
            lines.append(line)
            line = w
        else:
            line = (line + " " + w).strip()
    lines.append(line)
    return lines


def strip(steps: Sequence[Any], before: np.ndarray | None, path: Path, columns: int = 4) -> None:
    """A strip of the table after every move (``steps``' images), captioned with the action."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    panels = ([("start", before)] if before is not None else []) + [
        (f"{s.index + 1}. {s.sentence}", s.image) for s in steps if s.image is not None
    ]
    if not panels:
        panels = [("no moves", before if before is not None else np.zeros((8, 8, 3), np.uint8))]
    rows = int(math.ceil(len(panels) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 2.9 * rows), dpi=100, squeeze=False)
    for k, ax in enumerate(axes.ravel()):
        ax.axis("off")
        if k < len(panels):
            caption, img = panels[k]
            ax.imshow(img)
            ax.set_title("\n".join(_wrapped(caption)[:3]), fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def object_errors(world: Any, generated: Any) -> dict[int, dict[str, Any]]:
    """Per object of a generated scene: its final error against the scene's true goal (position,
    yaw), or for an object whose goal is off the table whether it left the table."""
    out: dict[int, dict[str, Any]] = {}
    for n in sorted(generated.objects):
        T = world.pose(n)
        G = generated.goal.poses[n]
        on_goal_table = bool(generated.goal.on_table.get(n, True))
        rec: dict[str, Any] = {"cls": generated.objects[n].cls, "goal_on_table": on_goal_table}
        if on_goal_table:
            rec["position_error_m"] = round(float(np.linalg.norm(T[:3, 3] - G[:3, 3])), 5)
            rec["yaw_error_rad"] = round(abs(wrap_angle(yaw_of(T[:3, :3]) - yaw_of(G[:3, :3]))), 4)
        else:
            t = world.table
            rec["off_table"] = not (t.xmin <= T[0, 3] <= t.xmax and t.ymin <= T[1, 3] <= t.ymax)
        out[n] = rec
    return out


def json_default(value: Any) -> Any:
    """``json.dumps(default=...)`` for numpy scalars and arrays."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def summary(m: dict[str, Any], out: Path) -> str:
    """The summary table of a demo's metrics."""
    lines = [f"  {'object':<16} {'goal':<10} {'state':<8} {'error':>9}"]
    status = m["execution"]["status"]
    for n, rec in m["objects"].items():
        st = status.get(n, {}).get("state", "-")
        if "position_error_m" in rec:
            err = f"{rec['position_error_m'] * 100:6.1f} cm"
            where = "table"
        else:
            err = "off table" if rec.get("off_table") else "ON TABLE"
            where = "removed"
        lines.append(f"  {rec['cls'] + ' #' + n:<16} {where:<10} {st:<8} {err:>9}")
    s = m["seconds"]
    lines.append(
        f"  {m['moves']} moves, {m['placed']} placed, {m['parked']} parked, {m['failed']} failed; "
        f"{m['within_2cm']}/{m['with_goal_on_table']} within 2 cm of the true goal; goal-graph accuracy "
        f"{m['goal_graph_accuracy']:.2f}"
    )
    lines.append(
        f"  goal: {m['goal_source']}; executor: {m['executor']}; "
        f"{'complete' if m['complete'] else 'INCOMPLETE'}: {m['reason']}"
    )
    lines.append(
        f"  time: scene {s.get('scene', 0):.1f} s, observe {s.get('observe', 0):.2f} s, imagine "
        f"{s.get('imagine', 0):.2f} s, execute {s.get('execute', 0):.1f} s (planning "
        f"{m['planning_ms_per_step']['mean']} ms/step), total {s.get('total', 0):.1f} s"
    )
    lines.append(
        f"  report: {out}/ (before.png imagined.png goal_graph.png steps.png after.png action_log.txt "
        f"metrics.json)"
    )
    return "\n".join(lines)


def write_report(out: Path, run: Any, source_used: str) -> dict[str, Path]:
    """Write the pictures and the action log of a demo run (``metrics.json`` is the caller's, last)."""
    out.mkdir(parents=True, exist_ok=True)
    files = {k: out / f for k, f in REPORT_FILES.items()}
    save_png(run.before, files["before"])
    save_png(run.after, files["after"])
    plot_goal(
        run.goal,
        run.observation,
        files["imagined"],
        f"goal scene ({run.goal.source or source_used}) over the observed clouds (grey)",
    )
    draw_graph(
        run.graph,
        files["goal_graph"],
        title=f"goal graph ({'scene goal' if source_used == 'oracle' else 'commonsense'})",
    )
    strip(run.result.steps, resized(run.before, run.step_camera), files["steps"])
    files["action_log"].write_text(run.result.action_log())
    return files
