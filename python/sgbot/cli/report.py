"""``sgbot report RESULTS_DIR``: a Markdown results table (like the paper's Table I) and plots.

Read every per-scene result file under RESULTS_DIR (recursively, as ``sgbot evaluate`` writes
them) and write a Markdown table like the paper's Table I, a per-class table, and plots (error
distributions, success against the IoU threshold) beside it.

Exit codes: 0 success, 2 bad input (no results, a file that breaks the schema).
"""

from __future__ import annotations

import argparse
import sys

from sgbot.cli.common import add_out, default_of
from sgbot.evaluation import write_report
from sgbot.evaluation.summary import AGGREGATIONS

__all__ = ["register"]


def _run(args: argparse.Namespace) -> int:
    res = write_report(
        args.results_dir, args.out, by=args.by, plots=not args.no_plots, ambiguity=args.ambiguity
    )
    if res.markdown is None:
        sys.stdout.write(res.text)
    else:
        n = sum(s.scenes for s in res.summaries)
        print(
            f"wrote {res.markdown} ({len(res.summaries)} method(s), {n} scene record(s))"
            + "".join(f"\nwrote {p}" for p in res.plots)
        )
    return 0


def register(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``sgbot report``."""
    p.add_argument("results_dir", metavar="RESULTS_DIR", help="folder of per-scene result JSON files")
    add_out(
        p, "Markdown file to write (default RESULTS_DIR/report.md; '-' prints it, no plots)", metavar="FILE"
    )
    p.add_argument(
        "--by",
        choices=AGGREGATIONS,
        default=default_of(write_report, "by"),
        help="aggregation: mean over each scene's objects then over scenes (default), or all objects pooled",
    )
    p.add_argument("--no-plots", action="store_true", help="write no PNG plots")
    p.add_argument(
        "--ambiguity",
        metavar="FILE",
        default=None,
        help="a `sgbot ambiguity` JSON file: its table goes under the results (the floor under t_e / t_f)",
    )
    p.set_defaults(func=_run)
