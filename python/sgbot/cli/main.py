"""The ``sgbot`` command line (also ``python -m sgbot``): the frame that every command plugs into.

Each command is one module of ``sgbot.cli`` (table :data:`COMMANDS`) with a docstring (its
``--help`` text), a ``register(parser)`` function that adds its arguments (and sub-commands) to
the parser the frame made for it and sets ``func``, and optionally ``ERRORS``: its own exception
types that mean bad input (classes, or ``"module:Class"`` when that module is heavy).  The frame
imports only the module of the command being run, so ``sgbot --help`` and every command start
without loading the others' dependencies (torch, PyBullet, matplotlib).  Shared flags and the error wrapper are :mod:`sgbot.cli.common`.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Iterable, Sequence

from sgbot.base.version import __version__
from sgbot.cli.common import Parser, finish, run

__all__ = ["COMMANDS", "build_parser", "main"]

#: command -> (module under ``sgbot.cli``, one-line help), in the order of ``sgbot --help``.
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("demo", "rearrange one cluttered table end to end and write a report folder"),
    "rearrange": ("rearrange", "rearrange one dataset scene (commonsense or a given goal graph)"),
    "observe": ("observe", "observe a table from saved RGB-D frames: objects, classes, overlay, goal graph"),
    "plan": ("plan", "plan the moves for a real arm: grasps and places in the table frame (plan.json, PNG)"),
    "core-demo": ("core_demo", "exercise the native core on generated data and print a report"),
    "graph": ("graph", "scene graphs: commonsense goals, checks, edits, drawings"),
    "dataset": ("dataset", "tabletop datasets: generate, show, info"),
    "train": ("train", "train the imagination models (AtlasNet A, B, Graph-to-3D)"),
    "imagine": ("imagine", "imagine the goal scene of a dataset scene (JSON, NPZ, PNGs)"),
    "evaluate": (
        "evaluate",
        "run methods on a dataset split: one JSON result per (method, scene), resumable",
    ),
    "ambiguity": (
        "ambiguity",
        "how far apart the goal layouts a goal graph admits are: the floor under t_e / t_f",
    ),
    "segment": ("segment", "instance segmentation: measure a segmenter on a dataset split (UOIS P/R/F)"),
    "report": ("report", "Markdown results table (like the paper's Table I) and plots from per-scene JSON"),
    "baseline-train": ("baseline", "train the learned baselines of the evaluation (structformer)"),
    "gui": ("gui", "edit the goal graph in a local web page: observed table, imagined goal, rearrangement"),
}


def build_parser(commands: Iterable[str] | None = None) -> argparse.ArgumentParser:
    """The ``sgbot`` parser.  Every command is listed; those in ``commands`` (default: all of
    them) get their arguments, which imports their modules."""
    parser = Parser(
        prog="sgbot",
        description="SG-Bot object rearrangement with a fast native geometry core.",
        epilog="`sgbot COMMAND -h` lists the options of a command.",
    )
    parser.add_argument("--version", action="version", version=f"sgbot {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    wanted = set(COMMANDS) if commands is None else set(commands)
    for name, (module_name, help) in COMMANDS.items():
        if name not in wanted:
            sub.add_parser(name, help=help)  # listed in the help; its arguments load when it runs
            continue
        module = importlib.import_module(f"sgbot.cli.{module_name}")
        p = sub.add_parser(
            name, help=help, description=module.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
        )
        module.register(p)
        finish(p, getattr(module, "ERRORS", ()))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``sgbot ARGV`` (default: ``sys.argv[1:]``) and return its exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), None)  # sgbot's own options take no value
    args = build_parser([command] if command in COMMANDS else []).parse_args(argv)
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
