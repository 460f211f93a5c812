"""Plan the moves that take a table to its goal, for a real arm: grasps and places in the table frame.

    sgbot plan --data DIR --scene ID --out OUT                  a dataset scene (its stored frames)
    sgbot plan --rgb rgb.png --depth depth.png --intrinsics K.json --out OUT        saved RGB-D frames
    sgbot plan --data DIR --scene ID --graph goal.json --out OUT                      an edited goal

The table is observed (``--segmenter``; dataset scenes default to the simulator's masks, files to
``geometric``), the goal scene imagined from the goal graph (``--graph``, default the commonsense
graph of what was seen), and the closed loop dry-run on the observed clouds: every move the loop
would command gets a grasp planned on the object's cloud, the other objects as obstacles
(:mod:`sgbot.execute.plan`). Writes ``OUT/plan.json`` (``{"frame": "table", "units": "m",
"moves": [{"node", "cls", "grasp", "pre_grasp", "width", "place", ...}]}``, poses as 4 x 4
``T_table_gripper``, in execution order) and ``OUT/plan.png``. A robot adapter runs the moves in
order and re-plans after each (docs/executors.md). Exit codes: 0 every object planned, 1 a plan with
objects left (no grasp fits, no free goal: the reasons are in ``unplanned`` and ``log``), 2 bad input.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sgbot.base.files import atomic_write_text
from sgbot.base.threads import torch_threads
from sgbot.cli.common import add_out, add_seed, add_threads, add_weights
from sgbot.cli.tables import add_table_source, table_of
from sgbot.graph import load_graph
from sgbot.imagine.imaginer_config import IMAGINER_SEED

__all__ = ["register"]


def register(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``sgbot plan``."""
    add_table_source(p)
    p.add_argument(
        "--graph", default=None, metavar="FILE", help="goal graph (default: the commonsense graph)"
    )
    add_weights(p)
    add_seed(p, IMAGINER_SEED, "seed of the imagination and the grasp sampling")
    add_threads(p, 1, "threads of the segmenter, the imagination and the grasp planner")
    add_out(p, "folder for plan.json and plan.png", required=True, metavar="DIR")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from sgbot.execute.plan import plan_moves  # deferred: loads the compiled core
    from sgbot.execute.plan_figure import draw_plan  # deferred: as above
    from sgbot.pipeline import SGBot  # deferred: torch loads when the imagination does

    with torch_threads(args.threads, name="--threads"):
        table = table_of(args)
        graph = load_graph(args.graph) if args.graph else None
        observation = table.observation
        if not observation.objects:
            raise ValueError("no objects were found on the table: nothing to plan")
        goal = SGBot(weights=args.weights, seed=args.seed).imagine(observation, graph)
        plan = plan_moves(observation, goal, seed=args.seed, num_threads=args.threads)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "plan.json", json.dumps(plan.to_json(), indent=1) + "\n")
    draw_plan(plan, observation, goal, out / "plan.png", title=f"{table.name}: {len(plan.moves)} moves")
    for i, m in enumerate(plan.moves, start=1):
        x, y, z = m.grasp[:3, 3]
        px, py, pz = m.place[:3, 3]
        print(
            f"{i:>2}. {m.cls} #{m.node}: {m.grasp_kind} grasp at ({x:+.3f}, {y:+.3f}, {z:.3f}) m, "
            f"{100 * m.width:.1f} cm wide -> ({px:+.3f}, {py:+.3f}, {pz:.3f})"
        )
    for u in plan.unplanned:
        print(f"    {u['cls']} #{u['node']}: {u['reason']}")
    print(f"{plan.reason}; wrote {out / 'plan.json'} and {out / 'plan.png'}")
    return 0 if plan.complete else 1
