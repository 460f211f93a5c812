"""``sgbot report ...``: tables and plots from per-scene result files.

:func:`register` adds the command to the main CLI (``sgbot report``); ``python -m
sgbot.evaluation report ...`` runs it on its own.  (``sgbot evaluate`` joins once the execution
stage exists: it is not here.)

Exit codes: 0 success; 2 bad input (no results, a file that breaks the schema, a missing folder).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any, Sequence

__all__ = ["register", "build_parser", "main"]


def _report(args: argparse.Namespace) -> int:
    from .report import write_report

    try:
        res = write_report(args.results_dir, args.out, by=args.by, plots=not args.no_plots)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if res.markdown is None:
        sys.stdout.write(res.text)
    else:
        n = sum(s.scenes for s in res.summaries)
        print(f"wrote {res.markdown} ({len(res.summaries)} method(s), {n} scene record(s))"
              + "".join(f"\nwrote {p}" for p in res.plots))
    return 0


def register(subparsers: Any) -> None:
    """Add the ``report`` command to an argparse sub-parsers object."""
    p = subparsers.add_parser(
        "report", help="Markdown results table (like the paper's Table I) and plots from per-scene JSON",
        description="Read every per-scene result file under RESULTS_DIR (recursively) and write a Markdown "
                    "table like the paper's Table I, a per-class table, and plots (error distributions, "
                    "success against the IoU threshold) beside it.")
    p.add_argument("results_dir", metavar="RESULTS_DIR", help="folder of per-scene result JSON files")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="Markdown file to write (default RESULTS_DIR/report.md; '-' prints it, no plots)")
    p.add_argument("--by", choices=("scene", "object"), default="scene",
                   help="aggregation: mean over each scene's objects then over scenes (default), or all objects pooled")
    p.add_argument("--no-plots", action="store_true", help="write no PNG plots")
    p.set_defaults(func=_report)


def build_parser(prog: str = "python -m sgbot.evaluation") -> argparse.ArgumentParser:
    """A stand-alone parser with the evaluation commands."""
    parser = argparse.ArgumentParser(prog=prog, description="sgbot evaluation tools")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run an evaluation command, e.g. ``main(["report", "RESULTS/"])``."""
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    return int(args.func(args))
