"""``sgbot imagine``: imagine the goal scene of a dataset scene and write it to a folder.

    sgbot imagine --data DATASET --scene scene_00042 --out DIR [--graph goal.json] [--dummy]
    sgbot imagine --scene DATASET/scenes/scene_00042 --out DIR

The scene's initial state is observed (its views through ``sgbot.observe.observe`` with the
ground-truth masks), the goal graph is the given one or the commonsense graph of the observed
classes, and :class:`sgbot.imagine.imaginer.Imaginer` imagines the goal.  Written to ``DIR``:

* ``goal.json``: per object the class, box ``[l, w, h, cx, cy, cz, yaw]`` (metres, radians,
  world), yaw and point count; the removed nodes, the goal graph, and the imaginer's meta;
* ``points.npz``: ``node_<id>`` -> ``(N, 3)`` float64 world points of each imagined object;
* ``topdown.png`` and ``perspective.png``: drawings of the imagined scene on the table.

Exit codes: 0 success, 2 bad input (no such scene, bad graph file, missing weights ...).
"""

# The imaginer (torch) loads inside the handler and matplotlib inside the drawing, so that `sgbot imagine
# --help` loads neither; the help's defaults come from sgbot.imagine.imaginer_config.

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.threads import torch_threads
from sgbot.cli.common import add_data, add_out, add_seed, add_threads, add_weights, default_of
from sgbot.data import load_dataset
from sgbot.data.loaders import manifest_table
from sgbot.evaluation import EvaluationSettings
from sgbot.graph import graph_to_dict, load_graph
from sgbot.imagine.imaginer_config import IMAGINER_SEED, POINTS_PER_OBJECT
from sgbot.scene.boxes import box_footprint
from sgbot.scene.table import DEFAULT_TABLE

__all__ = ["register", "write_goal_scene", "draw_goal_scene"]


def _record(data: str | None, scene: str) -> tuple[Any, Any]:
    p = Path(scene)
    if data is None:
        if not (p / "scene.json").is_file():
            raise ValueError(
                f"scene: {scene!r} is not a scene folder (no scene.json); or pass --data DATASET "
                "--scene SCENE_ID"
            )
        root, sid = p.parent.parent, p.name
    else:
        root, sid = Path(data), scene
    ds = load_dataset(root, allow_incomplete=True)
    return ds.scene(sid), manifest_table(ds.manifest)


def draw_goal_scene(
    goal: Any, table: Any, path_topdown: Path, path_perspective: Path, *, title: str = ""
) -> None:
    """Top-down (footprints and points) and perspective (points) PNGs of a GoalScene."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # deferred: loads matplotlib
    from matplotlib.figure import Figure  # deferred: loads matplotlib
    from matplotlib.patches import Polygon, Rectangle  # deferred: loads matplotlib

    fig = Figure(figsize=(7, 7 * (table.width + 0.2) / (table.length + 0.2)), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.add_patch(
        Rectangle((table.xmin, table.ymin), table.length, table.width, fc="#efe2c8", ec="#8b6d3f", lw=1.5)
    )
    for n, o in sorted(goal.objects.items(), key=lambda kv: kv[1].box[5]):
        b = o.box
        colour = vocab.CLASS_COLOURS.get(o.cls, "#4d4d4d")
        ax.add_patch(Polygon(box_footprint(b), closed=True, fc="none", ec=colour, lw=1.5))
        pts = o.points[:: max(1, len(o.points) // 800)]
        ax.scatter(pts[:, 0], pts[:, 1], s=0.5, c=colour)
        ax.text(b[3], b[4], f"{o.cls}\n({n})", ha="center", va="center", fontsize=7)
    ax.set_xlim(table.xmin - 0.1, table.xmax + 0.1)
    ax.set_ylim(table.ymin - 0.1, table.ymax + 0.1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or "imagined goal scene (top-down)")
    fig.savefig(path_topdown)

    fig = Figure(figsize=(7, 5.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    gx, gy = np.meshgrid([table.xmin, table.xmax], [table.ymin, table.ymax])
    ax.plot_surface(gx, gy, np.full_like(gx, table.height), color="#efe2c8", alpha=0.5)
    for o in goal.objects.values():
        pts = o.points[:: max(1, len(o.points) // 1500)]
        ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=0.6, c=vocab.CLASS_COLOURS.get(o.cls, "#4d4d4d"))
    ax.set_xlim(table.xmin, table.xmax)
    ax.set_ylim(table.ymin, table.ymax)
    ax.set_zlim(table.height, table.height + 0.4)
    ax.set_box_aspect((table.length, table.width, 0.4))
    ax.view_init(elev=35, azim=-70)
    ax.set_title(title or "imagined goal scene")
    fig.savefig(path_perspective)


def write_goal_scene(goal: Any, table: Any, out: str | Path, *, title: str = "") -> list[Path]:
    """Write ``goal.json``, ``points.npz`` and the two PNGs of a GoalScene into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {
        "source": goal.source,
        "objects": {
            str(n): {
                "class": o.cls,
                "box": [float(x) for x in o.box],
                "yaw": float(o.box[6]),
                "points": int(len(o.points)),
            }
            for n, o in sorted(goal.objects.items())
        },
        "removed": [int(n) for n in goal.removed],
        "graph": graph_to_dict(goal.graph) if goal.graph is not None else None,
        "table": table.to_dict(),
        "meta": {k: v for k, v in dict(goal.meta).items() if k != "alpha"},
    }
    paths = [out / "goal.json", out / "points.npz", out / "topdown.png", out / "perspective.png"]
    paths[0].write_text(json.dumps(doc, indent=2, default=str), encoding="utf-8")
    np.savez_compressed(paths[1], **{f"node_{n}": o.points for n, o in goal.objects.items()})
    draw_goal_scene(goal, table, paths[2], paths[3], title=title)
    return paths


def _run(args: argparse.Namespace) -> int:
    from sgbot.imagine.imaginer import Imaginer  # deferred: loads torch
    from sgbot.imagine.train.measure import observation_of  # deferred: loads torch

    with torch_threads(args.threads, name="--threads"):
        record, table = _record(args.data, args.scene)
        if table is None:
            table = DEFAULT_TABLE
        graph = load_graph(args.graph) if args.graph else None
        obs = observation_of(record, table)
        im = Imaginer(args.weights, dummy=args.dummy, seed=args.seed, points_per_object=args.points)
        goal = im.imagine(obs, graph)
        paths = write_goal_scene(goal, table, args.out, title=f"{record.scene_id} ({goal.source})")
    print(
        f"{record.scene_id}: {len(goal.objects)} objects imagined, removed {list(goal.removed)}, "
        f"{goal.meta['ms']['total']:.1f} ms"
    )
    for n, o in sorted(goal.objects.items()):
        b = o.box
        print(
            f"  {n:3d} {o.cls:<12} box l,w,h {b[0]:.3f} {b[1]:.3f} {b[2]:.3f}  centre {b[3]:+.3f} {b[4]:+.3f} "
            f"{b[5]:+.3f}  yaw {b[6]:+.2f}"
        )
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def register(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``sgbot imagine``."""
    p.add_argument("--scene", required=True, help="scene id (with --data) or a scene folder")
    add_data(p, required=False)
    p.add_argument("--graph", help="goal graph JSON (default: the commonsense graph of the observed classes)")
    p.add_argument("--dummy", action="store_true", help="Graph-to-3D without shape priors (SG-Bot-dummy)")
    add_weights(p)
    add_seed(p, IMAGINER_SEED, "sampling seed")
    points = POINTS_PER_OBJECT
    p.add_argument(
        "--points", type=int, default=points, help=f"points per imagined object (default {points})"
    )
    # the torch threads of one goal prediction, as in the evaluation
    add_threads(p, default_of(EvaluationSettings, "threads"), "torch threads")
    add_out(p, "output folder", required=True, metavar="DIR")
    p.set_defaults(func=_run)
