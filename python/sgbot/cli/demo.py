"""``sgbot demo``: the whole loop on one cluttered table, with a report folder.

:func:`run_demo` builds a seeded cluttered scene (:func:`sgbot.data.generate.generate_scene`),
observes it with the simulator's masks, makes the commonsense goal graph of the observed classes,
imagines the goal scene (the shipped imagination weights; ``goal_source="oracle"`` uses the
scene's true goal instead, and ``"auto"`` falls back to it when no weights are found), matches
every object to its goal and rearranges the table with the oracle executor (or ``pick_place``).
It writes to ``out_dir``:

``before.png``, ``after.png``
    top-down renders of the table before and after.
``imagined.png``
    a top-down plot of the imagined goal: boxes and points per object, over the observed clouds.
``goal_graph.png``
    the goal graph (:func:`sgbot.graph.draw_graph`).
``steps.png``
    a strip of the table after every move, captioned with the action.
``action_log.txt``
    the action log, one sentence per line.
``metrics.json``
    per-object final errors against the scene's true goal, goal-graph accuracy on the final
    boxes, move counts, per-stage timings, and the settings.

and prints a short summary table.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sgbot.cli.common import (
    add_executor,
    add_lift,
    add_max_moves,
    add_out,
    add_quiet,
    add_seed,
    add_segmenter,
    add_weights,
    default_of,
)
from sgbot.cli.demo_report import json_default, object_errors, summary, write_report
from sgbot.data import GenerationConfig, generate_scene
from sgbot.execute import DEFAULT_EXECUTOR, EXECUTORS, ExecutionConfig, OracleExecutor, make_executor
from sgbot.graph import commonsense_graph, satisfied

if TYPE_CHECKING:
    from sgbot.pipeline import SGBot

__all__ = ["run_demo", "DemoResult", "GOAL_SOURCES", "register"]

#: Where the demo's goal scene comes from (``run_demo(goal_source=...)``, ``--goal-source``).
GOAL_SOURCES = ("auto", "imagination", "oracle")
#: Bad input of ``sgbot demo`` besides ValueError and OSError: the weights cannot be used.
ERRORS = ("sgbot.pipeline:ImaginationUnavailable",)


@dataclass
class DemoResult:
    """What :func:`run_demo` made: the report folder, the files in it and the metrics."""

    out_dir: Path
    files: dict[str, Path]
    metrics: dict[str, Any]
    summary: str
    run: Any = field(default=None, repr=False)


@dataclass
class _Run:
    """What one rearrangement of the demo's table gave (:func:`_rearrange`)."""

    observation: Any
    graph: Any
    goal: Any
    result: Any
    before: np.ndarray
    after: np.ndarray
    step_camera: Any
    errors: dict[int, dict[str, Any]]
    accuracy: float


#: The default scene: the first seed whose table is the paper's Fig. 1 case, a place setting (plate,
#: fork, knife, a cup with its teaspoon) and one obstacle; ``--seed`` picks others.
DEMO_SEED = 47


def run_demo(
    out_dir: str | os.PathLike[str],
    seed: int = DEMO_SEED,
    *,
    goal_source: str = "auto",
    executor: str = DEFAULT_EXECUTOR,
    width: int = 320,
    height: int = 240,
    min_objects: int = 6,
    max_objects: int = 8,
    lift: float = default_of(OracleExecutor, "lift"),
    weights: str | None = None,
    max_moves: int = default_of(ExecutionConfig, "max_moves"),
    noise: bool = True,
    verbose: bool = True,
    segmenter: str = "ground-truth",
) -> DemoResult:
    """Run the demo (module docstring) and write its report folder.

    Args:
        out_dir: the report folder (created; existing files with the same names are replaced).
        seed: the scene seed (also the imagination's and the sensor noise's); default
            :data:`DEMO_SEED`, a place setting.
        goal_source: ``"auto"`` (imagination when its weights exist, else the true goal),
            ``"imagination"`` (fail with the command that trains the weights when they are
            missing) or ``"oracle"`` (the scene's true goal).
        executor: a name of :data:`sgbot.execute.executors.EXECUTORS`.
        width, height: render size of the observation cameras, pixels.
        min_objects, max_objects: the scene's object count range.
        lift: the oracle executor's drop height, metres (the authors: 0.05).
        weights: the imagination weights folder (default: the shipped ones).
        max_moves: bound on the moves.
        noise: sensor noise on the renders.
        segmenter: how objects are found (``ground-truth``, ``geometric``, ``learned``).
        verbose: print progress and the summary table.

    Returns:
        A :class:`DemoResult`.
    """
    if goal_source not in GOAL_SOURCES:
        raise ValueError(f"goal_source: expected {_one_of(GOAL_SOURCES)}, got {goal_source!r}")
    if executor not in EXECUTORS:
        raise ValueError(f"executor: expected {_one_of(EXECUTORS)}, got {executor!r}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir: {str(out)!r} exists and is not a folder")
    from sgbot.pipeline import OracleGoalSource, RunResult, SGBot  # deferred: loads the compiled core

    say = print if verbose else (lambda *a, **k: None)
    t_start = time.perf_counter()
    seconds: dict[str, float] = {}

    ex = OracleExecutor(lift=lift) if executor == OracleExecutor.name else make_executor(executor)
    exec_config = ExecutionConfig(record_images=True, max_moves=int(max_moves))
    bot = SGBot(
        executor=ex,
        seed=seed,
        weights=weights,
        config=exec_config,
        segmenter=None if segmenter == "ground-truth" else segmenter,
    )
    t0 = time.perf_counter()
    source_used, note = _load_goal_source(bot, goal_source, say)
    seconds["load"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    generated = _scene(seed, width, height, min_objects, max_objects, noise)
    seconds["scene"] = time.perf_counter() - t0
    say(
        f"sgbot demo: scene seed {seed}, {len(generated.objects)} objects "
        f"({', '.join(m.cls for m in generated.objects.values())}), report in {out}"
    )
    if source_used == "oracle":
        bot.goal_source = OracleGoalSource(generated)
    run = _rearrange(bot, generated, source_used, noise=noise, seed=seed, seconds=seconds)
    metrics = _metrics(run, generated, seed, source_used, note, ex, exec_config, seconds)
    metrics["settings"] = {
        "width": width,
        "height": height,
        "lift": lift,
        "noise": noise,
        "sigma": exec_config.sigma,
        "seeds": exec_config.seeds,
        "max_moves": max_moves,
    }
    metrics["execution"] = run.result.to_dict()
    files = write_report(out, run, source_used)  # at the end, so that a failure leaves no half report
    seconds["total"] = time.perf_counter() - t_start
    metrics["seconds"]["total"] = round(seconds["total"], 3)
    files["metrics"].write_text(json.dumps(metrics, indent=2, default=json_default))
    text = summary(metrics, out)
    say(text)
    return DemoResult(
        out, files, metrics, text, RunResult(run.observation, run.graph, run.goal, run.result, dict(seconds))
    )


def _one_of(names: Any) -> str:
    quoted = [repr(n) for n in names]
    return quoted[0] if len(quoted) == 1 else f"{', '.join(quoted[:-1])} or {quoted[-1]}"


def _load_goal_source(bot: SGBot, goal_source: str, say: Any) -> tuple[str, str]:
    """Load the imagination weights first (fail before anything is made): ``(source used, note)``."""
    from sgbot.pipeline import ImaginationUnavailable  # deferred: loads the compiled core

    if goal_source == "oracle":
        return goal_source, ""
    try:
        bot.load_imaginer()
        return "imagination", ""
    except ImaginationUnavailable as exc:
        if goal_source == "imagination":
            raise
        note = str(exc)
        say(
            f"sgbot demo: imagination unavailable: {note}\n  using the scene's true goal (as --goal-source oracle)"
        )
        return "oracle", note


def _scene(seed: int, width: int, height: int, min_objects: int, max_objects: int, noise: bool) -> Any:
    """The demo's cluttered table: the first scene of a one-scene dataset, commonsense goal."""
    config = GenerationConfig(
        seed=int(seed),
        scenes=1,
        test=0,
        width=int(width),
        height=int(height),
        min_objects=int(min_objects),
        max_objects=int(max_objects),
        noise=bool(noise),
        commonsense_fraction=1.0,
        points=2048,
    )
    return generate_scene(config, 0)


def _rearrange(
    bot: SGBot, generated: Any, source_used: str, *, noise: bool, seed: int, seconds: dict[str, float]
) -> _Run:
    """Observe the generated scene's table, imagine its goal, rearrange it and measure the result."""
    from sgbot.execute import SimWorld, top_camera  # deferred: loads the compiled core

    world = SimWorld.from_generated(generated, noise=noise, seed=seed)
    try:
        if isinstance(bot.segmenter, str):
            world.use_segmenter(bot.named_segmenter(bot.segmenter))
        top = top_camera(world.table, width=480, height=360, x_offset=0.15)
        step_cam = top_camera(world.table, width=240, height=180, x_offset=0.15)
        t0 = time.perf_counter()
        before = world.image(top)
        seconds["render"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        observation = world.observe()
        seconds["observe"] = time.perf_counter() - t0
        graph = commonsense_graph(
            {0: "support_table", **observation.classes}, scene_id=f"{generated.scene_id}_goal"
        )
        t0 = time.perf_counter()
        goal = bot.imagine(observation, graph)
        seconds["imagine"] = time.perf_counter() - t0
        if source_used == "oracle":
            graph = generated.goal_spec  # the graph the true goal realises
        t0 = time.perf_counter()
        result = bot.execute(world, goal, observation=observation, image_camera=step_cam)
        seconds["execute"] = time.perf_counter() - t0
        after = world.image(top)

        errors = object_errors(world, generated)
        boxes_now = {n: world.scene.box(n) for n in generated.objects if n in generated.goal_spec}
        try:
            accuracy = float(satisfied(generated.goal_spec, boxes_now, table=world.table).accuracy)
        except ValueError:
            accuracy = float("nan")
    finally:
        world.close()
    return _Run(observation, graph, goal, result, before, after, step_cam, errors, accuracy)


def _metrics(
    run: _Run,
    generated: Any,
    seed: int,
    source_used: str,
    note: str,
    ex: Any,
    exec_config: ExecutionConfig,
    seconds: dict[str, float],
) -> dict[str, Any]:
    """``metrics.json`` but its ``settings`` and ``execution``."""
    result = run.result
    goal_errs = [e["position_error_m"] for e in run.errors.values() if "position_error_m" in e]
    plan = [s.seconds["match"] + s.seconds["decide"] for s in result.steps]
    return {
        "scene": {
            "seed": int(seed),
            "scene_id": generated.scene_id,
            "objects": len(generated.objects),
            "classes": {str(n): m.cls for n, m in generated.objects.items()},
            "tag": generated.tag,
        },
        "goal_source": source_used,
        "goal_source_note": note,
        "executor": ex.name,
        "complete": result.complete,
        "reason": result.reason,
        "moves": result.moves,
        "placed": len(result.placed),
        "parked": len(result.parked),
        "failed": len(result.failed),
        "within_2cm": int(sum(e < 0.02 for e in goal_errs)),
        "with_goal_on_table": len(goal_errs),
        "mean_position_error_m": round(float(np.mean(goal_errs)), 5) if goal_errs else None,
        "goal_graph_accuracy": run.accuracy,
        "objects": {str(k): v for k, v in run.errors.items()},
        "seconds": {
            **{k: round(v, 4) for k, v in seconds.items()},
            **{f"loop_{k}": round(v, 4) for k, v in result.seconds.items()},
        },
        "planning_ms_per_step": {
            "mean": round(1e3 * float(np.mean(plan)), 2) if plan else None,
            "max": round(1e3 * float(np.max(plan)), 2) if plan else None,
        },
    }


# ----------------------------------------------------------------------------- command line


def register(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``sgbot demo``."""
    add_out(p, "report folder", default="sgbot-demo", metavar="DIR")
    add_seed(p, default_of(run_demo, "seed"), "scene seed")
    p.add_argument(
        "--goal-source",
        choices=GOAL_SOURCES,
        default=default_of(run_demo, "goal_source"),
        help="imagination (shipped weights), oracle (the scene's true goal), or auto: imagination "
        "when its weights exist, else oracle (default)",
    )
    add_executor(
        p,
        EXECUTORS,
        default_of(run_demo, "executor"),
        "oracle: teleport + settle, as the paper; pick_place: the Franka Panda",
    )
    add_weights(p)
    lift = default_of(run_demo, "lift")
    add_lift(p, lift, lift, "oracle executor drop height, metres (the authors' by default)")
    size = default_of(run_demo, "width"), default_of(run_demo, "height")
    p.add_argument(
        "--size",
        nargs=2,
        type=int,
        default=size,
        metavar=("W", "H"),
        help="camera image size in pixels (default {} {})".format(*size),
    )
    objects = default_of(run_demo, "min_objects"), default_of(run_demo, "max_objects")
    p.add_argument(
        "--objects",
        nargs=2,
        type=int,
        default=objects,
        metavar=("MIN", "MAX"),
        help="object count range of the scene (default {} {})".format(*objects),
    )
    add_max_moves(p, default_of(run_demo, "max_moves"))
    add_segmenter(p)
    p.add_argument("--no-noise", action="store_true", help="render without sensor noise")
    add_quiet(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    result = run_demo(
        args.out,
        args.seed,
        goal_source=args.goal_source,
        executor=args.executor,
        width=args.size[0],
        height=args.size[1],
        min_objects=args.objects[0],
        max_objects=args.objects[1],
        lift=args.lift,
        weights=args.weights,
        max_moves=args.max_moves,
        noise=not args.no_noise,
        segmenter=args.segmenter,
        verbose=not args.quiet,
    )
    return 0 if result.metrics["complete"] else 1
