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
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["run_demo", "DemoResult", "register", "main"]


@dataclass
class DemoResult:
    """What :func:`run_demo` made: the report folder, the files in it and the metrics."""

    out_dir: Path
    files: dict[str, Path]
    metrics: dict[str, Any]
    summary: str
    run: Any = field(default=None, repr=False)


def _save_png(rgb: np.ndarray, path: Path) -> None:
    from PIL import Image

    Image.fromarray(np.asarray(rgb, dtype=np.uint8)).save(path)


def _box_corners(b: np.ndarray) -> np.ndarray:
    c, s = math.cos(b[6]), math.sin(b[6])
    corners = np.array(
        [[-b[0] / 2, -b[1] / 2], [b[0] / 2, -b[1] / 2], [b[0] / 2, b[1] / 2], [-b[0] / 2, b[1] / 2]]
    )
    return corners @ np.array([[c, s], [-s, c]]) + b[3:5]


def _plot_goal(goal: Any, observation: Any, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon, Rectangle

    from sgbot.base import vocab

    t = observation.table
    fig, ax = plt.subplots(figsize=(8, 6.4), dpi=110)
    ax.add_patch(Rectangle((t.xmin, t.ymin), t.length, t.width, fc="#efe2c8", ec="#8b6d3f", lw=1.5))
    for _node, o in sorted(observation.objects.items()):
        ax.scatter(o.points[:, 0], o.points[:, 1], s=1, c="#9a9a9a", alpha=0.35, linewidths=0)
    for n, g in sorted(goal.objects.items()):
        colour = vocab.CLASS_COLOURS.get(g.cls, "#4d4d4d")
        ax.scatter(g.points[:, 0], g.points[:, 1], s=1.5, c=colour, alpha=0.8, linewidths=0)
        ax.add_patch(Polygon(_box_corners(g.box), closed=True, fill=False, ec=colour, lw=1.5))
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


def _strip(steps: Sequence[Any], before: np.ndarray | None, path: Path, columns: int = 4) -> None:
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
            words, line, lines = caption.split(), "", []
            for w in words:  # wrap at ~38 characters
                if len(line) + len(w) + 1 > 38:
                    lines.append(line)
                    line = w
                else:
                    line = (line + " " + w).strip()
            lines.append(line)
            ax.set_title("\n".join(lines[:3]), fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _errors(world: Any, generated: Any) -> dict[int, dict[str, Any]]:
    from sgbot.base.transforms import yaw_of

    out: dict[int, dict[str, Any]] = {}
    for n in sorted(generated.objects):
        T = world.pose(n)
        G = generated.goal.poses[n]
        on_goal_table = bool(generated.goal.on_table.get(n, True))
        rec: dict[str, Any] = {"cls": generated.objects[n].cls, "goal_on_table": on_goal_table}
        if on_goal_table:
            rec["position_error_m"] = round(float(np.linalg.norm(T[:3, 3] - G[:3, 3])), 5)
            d = yaw_of(T[:3, :3]) - yaw_of(G[:3, :3])
            rec["yaw_error_rad"] = round(abs((d + math.pi) % (2 * math.pi) - math.pi), 4)
        else:
            t = world.table
            rec["off_table"] = not (t.xmin <= T[0, 3] <= t.xmax and t.ymin <= T[1, 3] <= t.ymax)
        out[n] = rec
    return out


def run_demo(
    out_dir: str | os.PathLike[str],
    seed: int = 0,
    *,
    goal_source: str = "auto",
    executor: str = "oracle",
    width: int = 320,
    height: int = 240,
    min_objects: int = 6,
    max_objects: int = 8,
    lift: float = 0.05,
    weights: str | None = None,
    max_moves: int = 40,
    noise: bool = True,
    verbose: bool = True,
) -> DemoResult:
    """Run the demo (module docstring) and write its report folder.

    Args:
        out_dir: the report folder (created; existing files with the same names are replaced).
        seed: the scene seed (also the imagination's and the sensor noise's).
        goal_source: ``"auto"`` (imagination when its weights exist, else the true goal),
            ``"imagination"`` (fail with the command that trains the weights when they are
            missing) or ``"oracle"`` (the scene's true goal).
        executor: ``"oracle"`` or ``"pick_place"``.
        width, height: render size of the observation cameras, pixels.
        min_objects, max_objects: the scene's object count range.
        lift: the oracle executor's drop height, metres (the authors: 0.05).
        weights: the imagination weights folder (default: the shipped ones).
        max_moves: bound on the moves.
        noise: sensor noise on the renders.
        verbose: print progress and the summary table.

    Returns:
        A :class:`DemoResult`.
    """
    from sgbot.data.generate import GenerationConfig, generate_scene
    from sgbot.execute.executors import OracleExecutor, make_executor
    from sgbot.execute.loop import ExecutionConfig, SimWorld, top_camera
    from sgbot.graph import commonsense_graph, draw_graph, satisfied
    from sgbot.pipeline import ImaginationUnavailable, OracleGoalSource, SGBot

    if goal_source not in ("auto", "imagination", "oracle"):
        raise ValueError(f"goal_source: expected 'auto', 'imagination' or 'oracle', got {goal_source!r}")
    if executor not in ("oracle", "pick_place"):
        raise ValueError(f"executor: expected 'oracle' or 'pick_place', got {executor!r}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir: {str(out)!r} exists and is not a folder")
    say = print if verbose else (lambda *a, **k: None)
    t_start = time.perf_counter()
    seconds: dict[str, float] = {}

    ex = OracleExecutor(lift=lift) if executor == "oracle" else make_executor(executor)
    exec_config = ExecutionConfig(record_images=True, max_moves=int(max_moves))
    bot = SGBot(executor=ex, seed=seed, weights=weights, config=exec_config)
    source_used, note = goal_source, ""
    t0 = time.perf_counter()
    if goal_source != "oracle":  # load the weights first: fail before anything is made
        try:
            bot.load_imaginer()
            source_used = "imagination"
        except ImaginationUnavailable as exc:
            if goal_source == "imagination":
                raise
            note = str(exc)
            source_used = "oracle"
            say(
                f"sgbot demo: imagination unavailable: {note}\n  using the scene's true goal "
                f"(as --goal-source oracle)"
            )
    seconds["load"] = time.perf_counter() - t0

    t0 = time.perf_counter()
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
    generated = generate_scene(config, 0)
    seconds["scene"] = time.perf_counter() - t0
    say(
        f"sgbot demo: scene seed {seed}, {len(generated.objects)} objects "
        f"({', '.join(m.cls for m in generated.objects.values())}), report in {out}"
    )
    if source_used == "oracle":
        bot.goal_source = OracleGoalSource(generated)
    world = SimWorld.from_generated(generated, noise=noise, seed=seed)
    try:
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

        errors = _errors(world, generated)
        boxes_now = {n: world.scene.box(n) for n in generated.objects if n in generated.goal_spec}
        try:
            accuracy = float(satisfied(generated.goal_spec, boxes_now, table=world.table).accuracy)
        except ValueError:
            accuracy = float("nan")
    finally:
        world.close()
    goal_errs = [e["position_error_m"] for e in errors.values() if "position_error_m" in e]
    plan = [s.seconds["match"] + s.seconds["decide"] for s in result.steps]
    metrics = {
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
        "goal_graph_accuracy": accuracy,
        "objects": {str(k): v for k, v in errors.items()},
        "seconds": {
            **{k: round(v, 4) for k, v in seconds.items()},
            **{f"loop_{k}": round(v, 4) for k, v in result.seconds.items()},
        },
        "planning_ms_per_step": {
            "mean": round(1e3 * float(np.mean(plan)), 2) if plan else None,
            "max": round(1e3 * float(np.max(plan)), 2) if plan else None,
        },
        "settings": {
            "width": width,
            "height": height,
            "lift": lift,
            "noise": noise,
            "sigma": exec_config.sigma,
            "seeds": exec_config.seeds,
            "max_moves": max_moves,
        },
        "execution": result.to_dict(),
    }
    # -- the report (written at the end, so that a failure leaves no half report)
    out.mkdir(parents=True, exist_ok=True)
    files = {
        k: out / f
        for k, f in (
            ("before", "before.png"),
            ("imagined", "imagined.png"),
            ("goal_graph", "goal_graph.png"),
            ("steps", "steps.png"),
            ("after", "after.png"),
            ("action_log", "action_log.txt"),
            ("metrics", "metrics.json"),
        )
    }
    _save_png(before, files["before"])
    _save_png(after, files["after"])
    _plot_goal(
        goal,
        observation,
        files["imagined"],
        f"goal scene ({goal.source or source_used}) over the observed clouds (grey)",
    )
    draw_graph(
        graph,
        files["goal_graph"],
        title=f"goal graph ({'scene goal' if source_used == 'oracle' else 'commonsense'})",
    )
    _strip(result.steps, _resized(before, step_cam), files["steps"])
    files["action_log"].write_text(result.action_log())
    seconds["total"] = time.perf_counter() - t_start
    metrics["seconds"]["total"] = round(seconds["total"], 3)
    files["metrics"].write_text(json.dumps(metrics, indent=2, default=_json_default))
    summary = _summary(metrics, out)
    say(summary)
    from sgbot.pipeline import RunResult

    return DemoResult(
        out, files, metrics, summary, RunResult(observation, graph, goal, result, dict(seconds))
    )


def _resized(before: np.ndarray, camera: Any) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.fromarray(before).resize((camera.width, camera.height)))


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _summary(m: dict[str, Any], out: Path) -> str:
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


# ----------------------------------------------------------------------------- command line


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="sgbot-demo", help="report folder (default ./sgbot-demo)")
    p.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    p.add_argument(
        "--goal-source",
        choices=("auto", "imagination", "oracle"),
        default="auto",
        help="imagination (shipped weights), oracle (the scene's true goal), or auto: imagination "
        "when its weights exist, else oracle (default)",
    )
    p.add_argument(
        "--executor",
        choices=("oracle", "pick_place"),
        default="oracle",
        help="oracle: teleport + settle, as the paper (default); pick_place: the Franka Panda",
    )
    p.add_argument("--weights", default=None, help="imagination weights folder (default: the shipped ones)")
    p.add_argument(
        "--lift", type=float, default=0.05, help="oracle drop height in metres (default 0.05, the authors')"
    )
    p.add_argument(
        "--size",
        nargs=2,
        type=int,
        default=(320, 240),
        metavar=("W", "H"),
        help="camera image size in pixels (default 320 240)",
    )
    p.add_argument(
        "--objects",
        nargs=2,
        type=int,
        default=(6, 8),
        metavar=("MIN", "MAX"),
        help="object count range of the scene (default 6 8)",
    )
    p.add_argument("--max-moves", type=int, default=40, help="bound on the moves (default 40)")
    p.add_argument("--no-noise", action="store_true", help="render without sensor noise")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")


def _run(args: argparse.Namespace) -> int:
    from sgbot.pipeline import ImaginationUnavailable

    try:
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
            verbose=not args.quiet,
        )
    except (ImaginationUnavailable, ValueError) as exc:
        print(f"sgbot demo: error: {exc}", file=sys.stderr)
        return 2
    return 0 if result.metrics["complete"] else 1


def register(subparsers: Any) -> None:
    """Add the ``demo`` command to an argparse sub-parsers object."""
    p = subparsers.add_parser(
        "demo",
        help="rearrange one cluttered table end to end and write a report folder",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_arguments(p)
    p.set_defaults(func=_run)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sgbot.cli.demo [options]`` (the same options as ``sgbot demo``)."""
    parser = argparse.ArgumentParser(
        prog="python -m sgbot.cli.demo",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_arguments(parser)
    return _run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
