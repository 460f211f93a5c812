"""Rearrange one simulated table end to end, with a user-edited goal graph.

    python examples/rearrange.py --seed 7 --set "teaspoon left of cup" --out out/rearrange

1. a cluttered table from a seed (the dataset generator's initial state, rendered by two cameras);
2. observation with the simulator's instance masks (back-projection, filtering, voxels: C++);
3. the commonsense goal graph of the observed classes, edited by the user's phrases;
4. imagination with the shipped weights (Graph-to-3D + AtlasNet), or ``--oracle`` for the true goal;
5. matching and occupancy-ordered moves with the oracle executor; the action log and a summary;
6. each edited edge judged on the final table (the simulator's boxes, ``sgbot.graph.satisfied``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sgbot.data.generate import GenerationConfig, generate_scene
from sgbot.execute.world import SimWorld
from sgbot.graph import apply_edits, commonsense_graph, draw_graph, satisfied, validate
from sgbot.graph.edit import EditOp
from sgbot.pipeline import OracleGoalSource, SGBot


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seed", type=int, default=7, help="scene seed (default 7)")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="PHRASE",
        help='a goal-graph edit such as "fork right of plate" (repeatable)',
    )
    parser.add_argument(
        "--oracle",
        action="store_true",
        help="use the scene's true goal instead of imagination (it ignores graph edits)",
    )
    parser.add_argument("--out", type=Path, default=Path("out/rearrange"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)

    config = GenerationConfig(
        scenes=1, test=0, seed=args.seed, width=320, height=240, min_objects=4, max_objects=6
    )
    scene = generate_scene(config, 0)
    world = SimWorld.from_generated(scene)
    bot = SGBot(goal_source=OracleGoalSource(scene) if args.oracle else None, seed=args.seed)

    observation = bot.observe(world.frames(), segmenter=world.segmenter)
    classes = {node: obj.cls for node, obj in observation.objects.items()}
    print("observed:", ", ".join(f"{cls} #{node}" for node, cls in sorted(classes.items())))
    graph = commonsense_graph({0: "support_table", **classes})
    changed = []
    if args.set:
        try:
            edited = apply_edits(graph, [EditOp("set", phrase=phrase) for phrase in args.set])
        except ValueError as exc:  # a phrase naming a class that is not on this table, or a typo
            print(f"rearrange.py: error: {exc}", file=sys.stderr)
            return 2
        print("\n".join(edited.log))
        changed = [e for e in edited.graph.edges if e not in graph.edges]
        graph = edited.graph
        report = validate(graph)
        if not report.ok:
            raise SystemExit(f"the edited goal graph is inconsistent:\n{report}")
    draw_graph(graph, args.out / "goal_graph.png")

    goal = bot.imagine(observation, graph)
    result = bot.execute(world, goal, observation=observation)
    print(result.action_log())
    final = satisfied(graph, {node: world.scene.box(node) for node in classes}, table=world.table)
    for check in final.checks:
        if check.edge in changed:
            verdict = "holds" if check.holds else "does NOT hold"
            print(f"edited edge '{graph.describe_edge(check.edge)}': {verdict} on the final table")
    world.close()
    print(f"complete: {result.complete}; goal graph drawn in {args.out / 'goal_graph.png'}")
    return 0 if result.complete and all(c.holds for c in final.checks if c.edge in changed) else 1


if __name__ == "__main__":
    raise SystemExit(main())
