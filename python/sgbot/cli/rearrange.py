"""``sgbot rearrange``: rearrange one dataset scene, towards its commonsense graph or a user's graph.

    sgbot rearrange --data DATASET --scene scene_00042 [--graph goal.json] [--executor pick_place] [--oracle]

The scene's initial state is rebuilt in PyBullet exactly as recorded
(:func:`sgbot.evaluation.record_world`), observed with the simulator's masks, the goal graph is
the given JSON (``sgbot graph edit`` writes one) or the commonsense graph of the observed classes,
the shipped imagination (or ``--oracle``: the scene's true goal, which ignores ``--graph``) makes
the goal scene, and the loop moves objects until the table matches it. Prints the action log and a
one-line summary; ``--out`` also writes the log and the final top-down render.

Exit codes: 0 every object placed, 1 not every object placed, 2 bad input (an unknown scene, a
graph that does not validate or names objects the scene lacks, missing weights ...).

matplotlib loads inside the command, only when ``--out`` asks for the render; the pipeline and the
simulated world (the compiled core) load inside it too, so that ``--help`` loads neither.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.cli.common import add_data, add_executor, add_out, add_seed, add_segmenter, add_weights, default_of
from sgbot.data import load_dataset
from sgbot.execute import DEFAULT_EXECUTOR, EXECUTORS
from sgbot.graph import load_graph, validate

__all__ = ["RearrangeResult", "rearrange_scene", "register"]

#: Bad input of ``sgbot rearrange`` besides ValueError and OSError: the weights cannot be used.
ERRORS = ("sgbot.pipeline:ImaginationUnavailable",)


@dataclass
class RearrangeResult:
    """``run``: the :class:`~sgbot.pipeline.RunResult`; ``final_frame``: the first camera's render of
    the final table (a :class:`~sgbot.sim.camera.Frame`); ``final_boxes``: ``{node: box}`` of every
    object of the scene on the final table (``[l, w, h, cx, cy, cz, yaw]``, from the simulator);
    ``table``: the table (a :class:`~sgbot.scene.table.TableSpec`)."""

    run: Any
    final_frame: Any
    final_boxes: dict[int, np.ndarray] = field(default_factory=dict)
    table: Any = None


def rearrange_scene(
    data: str,
    scene: str,
    *,
    graph: str | None = None,
    executor: str = DEFAULT_EXECUTOR,
    oracle: bool = False,
    seed: int = 0,
    weights: str | None = None,
    segmenter: str = "ground-truth",
) -> RearrangeResult:
    """Rearrange dataset scene ``scene`` of ``data`` (module docstring).

    Raises:
        ValueError: an unknown scene, an unreadable graph, or a graph naming objects the scene lacks.
    """
    from sgbot.evaluation import record_observation, record_world  # deferred: loads the compiled core
    from sgbot.observe.registry import make_segmenter  # deferred: loads the compiled core
    from sgbot.pipeline import OracleGoalSource, RunResult, SGBot  # deferred: loads the compiled core

    ds = load_dataset(data)
    ids = ds.scene_ids()
    if scene not in ids:
        raise ValueError(f"scene: {scene!r} is not a scene of {data} (e.g. {', '.join(ids[:3])})")
    record = ds.scene(scene)
    goal_graph = None if graph is None else _goal_graph(graph, record, scene)
    bot = SGBot(
        goal_source=OracleGoalSource(record) if oracle else None,
        executor=executor,
        seed=seed,
        weights=weights,
    )
    with record_world(record, manifest=ds.manifest, root=ds.root, seed=seed) as world:
        if segmenter != "ground-truth":
            world.use_segmenter(make_segmenter(segmenter))
        observation = record_observation(record, world)
        goal = bot.imagine(observation, goal_graph)
        execution = bot.execute(world, goal, observation=observation)
        final = world.scene.render(world.cameras[0])
        boxes = {n: world.scene.box(n) for n in record.objects}
        table = world.table
    return RearrangeResult(RunResult(observation, goal_graph, goal, execution), final, boxes, table)


def _goal_graph(path: str, record: Any, scene: str) -> Any:
    """The goal graph file ``path``, checked: valid, and naming only objects of the scene."""
    goal_graph = load_graph(path)
    report = validate(goal_graph)
    if not report.ok:
        raise ValueError(f"graph: {path} is not a valid goal graph:\n{report}")
    unknown = [
        n
        for n in goal_graph.node_ids
        if n not in record.objects and goal_graph.node(n).cls != "support_table"
    ]
    if unknown:
        raise ValueError(
            f"graph: nodes {unknown} of {path} are not objects of {scene} (objects: {sorted(record.objects)})"
        )
    return goal_graph


def register(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``sgbot rearrange``."""
    add_data(p)
    p.add_argument("--scene", required=True, help="scene id, e.g. scene_00042")
    p.add_argument(
        "--graph", default=None, help="goal graph JSON (default: the commonsense graph of what is seen)"
    )
    add_executor(p, EXECUTORS, default_of(rearrange_scene, "executor"), "how moves are carried out")
    add_segmenter(p)
    p.add_argument(
        "--oracle", action="store_true", help="the scene's true goal instead of imagination (ignores --graph)"
    )
    add_weights(p)
    add_seed(p, default_of(rearrange_scene, "seed"), "seed of the imagination and the sensor noise")
    add_out(p, "also write the action log and the final render here", metavar="DIR")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    result = rearrange_scene(
        args.data,
        args.scene,
        graph=args.graph,
        executor=args.executor,
        oracle=args.oracle,
        seed=args.seed,
        weights=args.weights,
        segmenter=args.segmenter,
    )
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
