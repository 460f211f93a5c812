"""``sgbot rearrange``: rearrange one dataset scene, towards its commonsense graph or a user's graph.

    sgbot rearrange --data DATASET --scene scene_00042 [--graph goal.json] [--executor pick_place] [--oracle]

The scene's initial state is rebuilt in PyBullet exactly as recorded
(:func:`sgbot.evaluation.replay.record_world`), observed with the simulator's masks, the goal graph is
the given JSON (``sgbot graph edit`` writes one) or the commonsense graph of the observed classes,
the shipped imagination (or ``--oracle``: the scene's true goal) makes the goal scene, and the loop
moves objects until the table matches it. Prints the action log and a one-line summary; ``--out``
also writes the log and the final top-down render.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["RearrangeResult", "rearrange_scene", "register", "main"]


@dataclass
class RearrangeResult:
    """``run``: the :class:`~sgbot.pipeline.RunResult`; ``final_frame``: the first camera's render of
    the final table (a :class:`~sgbot.sim.camera.Frame`)."""

    run: Any
    final_frame: Any


def rearrange_scene(
    data: str,
    scene: str,
    *,
    graph: str | None = None,
    executor: str = "oracle",
    oracle: bool = False,
    seed: int = 0,
    weights: str | None = None,
) -> RearrangeResult:
    """Rearrange dataset scene ``scene`` of ``data`` (module docstring).

    Raises:
        ValueError: an unknown scene, an unreadable graph, or a graph naming objects the scene lacks.
    """
    from sgbot.data import load_dataset
    from sgbot.evaluation.replay import record_observation, record_world
    from sgbot.graph import load_graph, validate
    from sgbot.pipeline import OracleGoalSource, RunResult, SGBot

    ds = load_dataset(data)
    ids = ds.scene_ids()
    if scene not in ids:
        raise ValueError(f"scene: {scene!r} is not a scene of {data} (e.g. {', '.join(ids[:3])})")
    record = ds.scene(scene)
    goal_graph = None
    if graph is not None:
        goal_graph = load_graph(graph)
        report = validate(goal_graph)
        if not report.ok:
            raise ValueError(f"graph: {graph} is not a valid goal graph:\n{report}")
        unknown = [
            n
            for n in goal_graph.node_ids
            if n not in record.objects and goal_graph.node(n).cls != "support_table"
        ]
        if unknown:
            raise ValueError(
                f"graph: nodes {unknown} of {graph} are not objects of {scene} "
                f"(objects: {sorted(record.objects)})"
            )
    bot = SGBot(
        goal_source=OracleGoalSource(record) if oracle else None,
        executor=executor,
        seed=seed,
        weights=weights,
    )
    with record_world(record, manifest=ds.manifest, root=ds.root, seed=seed) as world:
        observation = record_observation(record, world)
        goal = bot.imagine(observation, goal_graph)
        execution = bot.execute(world, goal, observation=observation)
        final = world.scene.render(world.cameras[0])
    return RearrangeResult(RunResult(observation, goal_graph, goal, execution), final)


def _run(args: argparse.Namespace) -> int:
    try:
        result = rearrange_scene(
            args.data,
            args.scene,
            graph=args.graph,
            executor=args.executor,
            oracle=args.oracle,
            seed=args.seed,
            weights=args.weights,
        )
    except (ValueError, FileNotFoundError) as exc:
        print(f"sgbot rearrange: {exc}", file=sys.stderr)
        return 2
    ex = result.run.execution
    log = ex.action_log()
    print(log)
    print(
        f"{args.scene}: {len(ex.placed)} placed, {len(ex.parked)} parked, {len(ex.failed)} failed; "
        f"complete: {ex.complete}"
    )
    if args.out is not None:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "action_log.txt").write_text(log + "\n")
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        plt.imsave(out / "after.png", result.final_frame.rgb)
        print(f"wrote {out}/")
    return 0 if ex.complete else 1


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``rearrange`` to an argparse sub-parsers object."""
    p = subparsers.add_parser(
        "rearrange",
        help="rearrange one dataset scene (commonsense or a given goal graph)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--data", required=True, help="dataset folder (sgbot dataset generate)")
    p.add_argument("--scene", required=True, help="scene id, e.g. scene_00042")
    p.add_argument(
        "--graph", default=None, help="goal graph JSON (default: the commonsense graph of what is seen)"
    )
    p.add_argument("--executor", choices=("oracle", "pick_place"), default="oracle")
    p.add_argument("--oracle", action="store_true", help="the scene's true goal instead of imagination")
    p.add_argument("--weights", default=None, help="imagination weights folder (default: the shipped ones)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="also write the action log and the final render here")
    p.set_defaults(func=_run)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="sgbot")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    register(sub)
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
