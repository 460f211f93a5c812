"""``sgbot dataset ...`` commands.  :func:`register` adds them to the main CLI; ``python -m
sgbot.data`` runs them on their own.

    sgbot dataset generate --out DIR --scenes 1042 --test 90 --seed 0 --workers 2
    sgbot dataset show DIR SCENE --out sheet.png
    sgbot dataset info DIR [--verify]

Exit codes: 0 success; 1 the dataset is incomplete (``--stop-after``) or fails ``--verify``;
2 bad input (bad numbers, an unusable folder, an unknown scene ...).  Errors go to standard error.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["register", "build_parser", "main"]

_EPILOG_GENERATE = """\
A killed run resumes where it stopped: run the same command again (finished scenes are kept,
the result is byte-identical to an uninterrupted run).  The same seed gives the same bytes,
whatever --workers or --ray.
"""


def _err(msg: str) -> None:
    print(f"error: {msg}", file=sys.stderr)


def _guard(fn: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        try:
            return fn(args)
        except (ValueError, OSError) as exc:
            _err(str(exc))
            return 2

    run.__name__ = fn.__name__
    run.__doc__ = fn.__doc__
    return run


@_guard
def cmd_generate(args: argparse.Namespace) -> int:
    """Generate (or resume) a dataset."""
    from sgbot.data.build import generate_dataset
    from sgbot.data.generate import GenerationConfig

    config = GenerationConfig(
        seed=args.seed,
        scenes=args.scenes,
        test=args.test,
        width=args.width,
        height=args.height,
        views=args.views,
        fov_y=args.fov,
        noise=not args.no_noise,
        shadow=not args.no_shadow,
        min_objects=args.min_objects,
        max_objects=args.max_objects,
        instances=args.instances,
        library_seed=args.library_seed,
        commonsense_fraction=args.commonsense_fraction,
        points=args.points,
        settle_steps=args.settle_steps,
        objects=args.objects,
        prefer_external=args.prefer_external,
        vhacd_resolution=args.vhacd_resolution,
    )
    use_ray = args.ray is not None
    summary = generate_dataset(
        args.out,
        config,
        workers=args.workers,
        progress=not args.quiet,
        use_ray=use_ray,
        ray_address=args.ray or None,
        stop_after=args.stop_after,
        verify=args.verify,
    )
    rate = f", {summary.rate:.2f} scenes/s" if summary.generated else ""
    state = "complete" if summary.complete else "incomplete (run the same command again to resume)"
    print(
        f"{summary.root}: {summary.generated} scene(s) generated, {summary.skipped} already there, "
        f"{summary.total} in all, {state}; {summary.seconds:.1f} s{rate}",
        file=sys.stderr,
    )
    return 0 if summary.complete else 1


def _scene_id(ds: Any, scene: str) -> str:
    if scene in ds:
        return scene
    if scene.isdigit():
        from sgbot.data.generate import scene_name

        sid = scene_name(int(scene))
        if sid in ds:
            return sid
        ids = ds.scene_ids()
        if int(scene) < len(ids):
            return ids[int(scene)]
    raise ValueError(
        f"SCENE: no scene {scene!r} in {str(ds.root)!r} (e.g. {', '.join(ds.scene_ids()[:3])}; "
        "an index works too)"
    )


@_guard
def cmd_show(args: argparse.Namespace) -> int:
    """Write a PNG sheet of one scene."""
    from sgbot.data.dataset import load_dataset
    from sgbot.data.show import scene_sheet

    ds = load_dataset(args.dir, allow_incomplete=True)
    rec = ds.scene(_scene_id(ds, args.scene))
    out = scene_sheet(rec, args.out, view=args.view - 1)
    print(f"wrote {out}", file=sys.stderr)
    return 0


@_guard
def cmd_info(args: argparse.Namespace) -> int:
    """Print a dataset's manifest summary (and check its files with --verify)."""
    from sgbot.data.dataset import load_dataset

    ds = load_dataset(args.dir, allow_incomplete=True)
    m = ds.manifest
    info = {
        "root": str(ds.root),
        "format": m.get("format"),
        "version": m.get("version"),
        "seed": m.get("seed"),
        "complete": bool(m.get("complete")),
        "counts": m.get("counts", {s: len(ds.scene_ids(s)) for s in ("train", "test")}),
    }
    code = 0
    if args.verify:
        problems = ds.verify()
        info["problems"] = problems
        code = 1 if problems else 0
    print(json.dumps(info, indent=2))
    return code


def _add_commands(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="dataset_command", metavar="COMMAND")
    sub.required = True
    p = sub.add_parser(
        "generate",
        help="generate (or resume) a dataset",
        epilog=_EPILOG_GENERATE,
        description="Generate initial/goal tabletop scenes with renders and scene-graph labels.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--out", required=True, metavar="DIR", help="dataset folder (new, empty, or a run to resume)"
    )
    p.add_argument("--scenes", type=int, default=1042, help="number of scenes (default 1042)")
    p.add_argument("--test", type=int, default=90, help="how many of them are test scenes (default 90)")
    p.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    p.add_argument("--workers", type=int, default=1, help="local worker processes (default 1)")
    p.add_argument(
        "--ray",
        nargs="?",
        const="",
        default=None,
        metavar="ADDRESS",
        help="run one Ray task per scene (optional extra: pip install ray); without ADDRESS a "
        "local Ray instance",
    )
    p.add_argument("--width", type=int, default=640, help="image width in pixels (default 640)")
    p.add_argument("--height", type=int, default=480, help="image height in pixels (default 480)")
    p.add_argument("--views", type=int, default=2, help="camera views per state (default 2)")
    p.add_argument("--fov", type=float, default=50.0, help="vertical field of view, degrees (default 50)")
    p.add_argument(
        "--no-noise", action="store_true", help="no sensor noise (default: depth 3 mm, RGB 3 levels)"
    )
    p.add_argument("--no-shadow", action="store_true", help="render without shadows")
    p.add_argument("--min-objects", type=int, default=3, help="objects per scene, at least (default 3)")
    p.add_argument("--max-objects", type=int, default=8, help="objects per scene, at most (default 8)")
    p.add_argument("--instances", type=int, default=32, help="procedural instances per class (default 32)")
    p.add_argument("--library-seed", type=int, default=0, help="seed of the object shapes (default 0)")
    p.add_argument(
        "--commonsense-fraction",
        type=float,
        default=0.7,
        help="share of scenes whose goal graph is the commonsense one (default 0.7)",
    )
    p.add_argument(
        "--points", type=int, default=5625, help="points of each instance's dense cloud (default 5625)"
    )
    p.add_argument(
        "--settle-steps", type=int, default=1200, help="bound on settling steps per state (default 1200)"
    )
    p.add_argument(
        "--objects",
        metavar="MANIFEST",
        default=None,
        help="external meshes (JSON manifest: class, mesh file, scale, colour) offered besides the "
        "procedural objects",
    )
    p.add_argument(
        "--prefer-external", action="store_true", help="classes the manifest covers use only its meshes"
    )
    p.add_argument(
        "--vhacd-resolution",
        type=int,
        default=50_000,
        help="V-HACD voxels for concave external meshes (10000-1000000, default 50000)",
    )
    p.add_argument(
        "--stop-after",
        type=int,
        default=None,
        metavar="K",
        help="stop after K new scenes (a staged run; resume later)",
    )
    p.add_argument(
        "--verify", action="store_true", help="check the checksums of finished scenes before skipping"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_generate)

    p = sub.add_parser(
        "show",
        help="draw a PNG sheet of one scene",
        description="Both states' RGB, depth and segmentation and both scene graphs in one PNG.",
    )
    p.add_argument("dir", metavar="DIR", help="dataset folder")
    p.add_argument("scene", metavar="SCENE", help="scene id (scene_00042) or index (42)")
    p.add_argument("--out", required=True, metavar="PNG", help="PNG to write")
    p.add_argument("--view", type=int, default=1, help="which view to show (1-based, default 1)")
    p.set_defaults(func=cmd_show)

    p = sub.add_parser("info", help="summarise a dataset", description="Print a dataset's counts as JSON.")
    p.add_argument("dir", metavar="DIR", help="dataset folder")
    p.add_argument("--verify", action="store_true", help="check every file against the manifest's checksums")
    p.set_defaults(func=cmd_info)


def register(subparsers: Any) -> None:
    """Add the ``dataset`` command (with its sub-commands) to an argparse sub-parsers object."""
    p = subparsers.add_parser(
        "dataset",
        help="tabletop datasets: generate, show, info",
        description="Tabletop datasets (initial/goal scenes, RGB-D, scene graphs).",
    )
    _add_commands(p)


def build_parser(prog: str = "python -m sgbot.data") -> argparse.ArgumentParser:
    """A stand-alone parser whose only command is ``dataset``."""
    parser = argparse.ArgumentParser(prog=prog, description="sgbot dataset tools")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``dataset`` commands; the leading word ``dataset`` may be left out."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list and args_list[0] not in ("dataset", "-h", "--help"):
        args_list = ["dataset", *args_list]
    args = build_parser().parse_args(args_list)
    return int(args.func(args))
