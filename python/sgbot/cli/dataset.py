"""Tabletop datasets (initial/goal scenes, RGB-D, scene graphs): generate, show, info.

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
from typing import Any

from sgbot.cli.common import (
    add_out,
    add_progress,
    add_ray,
    add_seed,
    add_workers,
    default_of,
    progress,
    ray_of,
)
from sgbot.data import GenerationConfig, generate_dataset, load_dataset, scene_name
from sgbot.data.goal_state import GOAL_POLICIES
from sgbot.data.show import scene_sheet
from sgbot.sim.objects import COLOUR_MODES

__all__ = ["register"]

_EPILOG_GENERATE = """\
A killed run resumes where it stopped: run the same command again (finished scenes are kept,
the result is byte-identical to an uninterrupted run).  The same seed gives the same bytes,
whatever --workers or --ray.
"""

#: ``dataset generate`` options that set the GenerationConfig field of the same name: name -> (type, help).
_CONFIG_FLAGS: dict[str, tuple[type, str]] = {
    "scenes": (int, "number of scenes"),
    "test": (int, "how many of them are test scenes"),
    "width": (int, "image width in pixels"),
    "height": (int, "image height in pixels"),
    "views": (int, "camera views per state"),
    "min_objects": (int, "objects per scene, at least"),
    "max_objects": (int, "objects per scene, at most"),
    "instances": (int, "procedural instances per class"),
    "library_seed": (int, "seed of the object shapes"),
    "commonsense_fraction": (float, "share of scenes whose goal graph is the commonsense one"),
    "points": (int, "points of each instance's dense cloud"),
    "settle_steps": (int, "bound on settling steps per state"),
}


def cmd_generate(args: argparse.Namespace) -> int:
    """Generate (or resume) a dataset."""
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
        goal_policy=args.goal_policy,
        colours=args.colours,
    )
    use_ray, address = ray_of(args)
    summary = generate_dataset(
        args.out,
        config,
        workers=args.workers,
        progress=progress(args),
        use_ray=use_ray,
        ray_address=address,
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


def cmd_show(args: argparse.Namespace) -> int:
    """Write a PNG sheet of one scene."""
    ds = load_dataset(args.dir, allow_incomplete=True)
    rec = ds.scene(_scene_id(ds, args.scene))
    out = scene_sheet(rec, args.out, view=args.view - 1)
    print(f"wrote {out}", file=sys.stderr)
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    """Print a dataset's manifest summary (and check its files with --verify)."""
    ds = load_dataset(args.dir, allow_incomplete=True)
    m = ds.manifest
    info = {
        "root": str(ds.root),
        "format": m.get("format"),
        "version": m.get("version"),
        "seed": m.get("seed"),
        # format 1 predates the field: its goals are layout-solver draws
        "goal_policy": dict(m.get("config", {})).get("goal_policy", "solver"),
        # datasets made before the option drew every colour from its class's palette
        "colours": dict(m.get("config", {})).get("colours", "class"),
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


def _config_default(name: str) -> Any:
    return default_of(GenerationConfig, name)


def _config_flags(p: argparse.ArgumentParser, *names: str) -> None:
    for name in names:
        kind, help = _CONFIG_FLAGS[name]
        default = _config_default(name)
        p.add_argument(
            f"--{name.replace('_', '-')}", type=kind, default=default, help=f"{help} (default {default})"
        )


def _add_object_flags(p: argparse.ArgumentParser) -> None:
    """The generate options of what the objects are and where their goals come from."""
    p.add_argument(
        "--objects",
        metavar="MANIFEST",
        default=_config_default("objects"),
        help="external meshes (JSON manifest: class, mesh file, scale, colour) offered besides the "
        "procedural objects",
    )
    p.add_argument(
        "--prefer-external", action="store_true", help="classes the manifest covers use only its meshes"
    )
    vhacd = _config_default("vhacd_resolution")
    p.add_argument(
        "--vhacd-resolution",
        type=int,
        default=vhacd,
        help=f"V-HACD voxels for concave external meshes (10000-1000000, default {vhacd})",
    )
    policy = _config_default("goal_policy")
    p.add_argument(
        "--goal-policy",
        choices=GOAL_POLICIES,
        default=policy,
        help="what makes the goal layouts: 'tidy' the placement policy (the layout the graph describes, "
        f"the layout solver where it cannot), 'solver' a draw of the layout solver (default {policy})",
    )
    colours = _config_default("colours")
    p.add_argument(
        "--colours",
        choices=COLOUR_MODES,
        default=colours,
        help="the objects' colours: 'class' each class its own palette, 'shared' one palette for every "
        f"class (colour says nothing of the class) (default {colours})",
    )


def _add_generate(sub: Any) -> None:
    p = sub.add_parser(
        "generate",
        help="generate (or resume) a dataset",
        epilog=_EPILOG_GENERATE,
        description="Generate initial/goal tabletop scenes with renders and scene-graph labels.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_out(p, "dataset folder (new, empty, or a run to resume)", required=True, metavar="DIR")
    _config_flags(p, "scenes", "test")
    add_seed(p, _config_default("seed"), "dataset seed")
    add_workers(p, default_of(generate_dataset, "workers"))
    add_ray(
        p,
        "run one Ray task per scene (optional extra: pip install ray); without ADDRESS a local Ray instance",
    )
    _config_flags(p, "width", "height", "views")
    fov = _config_default("fov_y")
    p.add_argument(
        "--fov", type=float, default=fov, help=f"vertical field of view, degrees (default {fov:g})"
    )
    p.add_argument(
        "--no-noise",
        action="store_true",
        help="no sensor noise (default: depth {:g} mm, RGB {:g} levels)".format(
            _config_default("depth_sigma") * 1e3, _config_default("rgb_sigma")
        ),
    )
    p.add_argument("--no-shadow", action="store_true", help="render without shadows")
    _config_flags(
        p,
        "min_objects",
        "max_objects",
        "instances",
        "library_seed",
        "commonsense_fraction",
        "points",
        "settle_steps",
    )
    _add_object_flags(p)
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
    add_progress(p)
    p.set_defaults(func=cmd_generate)


def register(parser: argparse.ArgumentParser) -> None:
    """Add the sub-commands of ``sgbot dataset``."""
    sub = parser.add_subparsers(dest="dataset_command", metavar="COMMAND", required=True)
    _add_generate(sub)

    p = sub.add_parser(
        "show",
        help="draw a PNG sheet of one scene",
        description="Both states' RGB, depth and segmentation and both scene graphs in one PNG.",
    )
    p.add_argument("dir", metavar="DIR", help="dataset folder")
    p.add_argument("scene", metavar="SCENE", help="scene id (scene_00042) or index (42)")
    add_out(p, "PNG to write", required=True, metavar="PNG")
    view = default_of(scene_sheet, "view") + 1
    p.add_argument("--view", type=int, default=view, help=f"which view to show (1-based, default {view})")
    p.set_defaults(func=cmd_show)

    p = sub.add_parser("info", help="summarise a dataset", description="Print a dataset's counts as JSON.")
    p.add_argument("dir", metavar="DIR", help="dataset folder")
    p.add_argument("--verify", action="store_true", help="check every file against the manifest's checksums")
    p.set_defaults(func=cmd_info)
