"""Edit the goal graph of a table in a local web page, imagine its goal and rearrange it.

    sgbot gui --data DATASET --scene scene_00004            (a dataset scene: simulated, rearrangeable)
    sgbot gui --scene DATASET/scenes/scene_00004
    sgbot gui --rgb rgb.png --depth depth.png --intrinsics K.json [--extrinsics T.json]

Serves one page on http://127.0.0.1:PORT/ (only this machine reaches it; ``--host`` another address,
with a warning) and opens the browser unless ``--no-browser``.  The page shows the observed table
(each object outlined with its id and class), the goal graph as a diagram seen from the viewer,
starting from the commonsense graph (or ``--graph``), which the mouse edits (every edit checked by the
validator), "Imagine" (the imagined goal scene from above and the edges it satisfies) and
"Rearrange" (the simulator's closed loop on a dataset scene: progress, the step strip, the final
pictures, the action log).  For a table from files, Rearrange is the move plan of issue 17 (``sgbot
plan``), not built yet: the page says so.  Goal graphs are saved to and loaded from ``--out``
(JSON in the project's format and the drawing as PNG), and nothing else on disk is reachable from
the page.  Ctrl-C stops the server.  Exit codes: 0 stopped, 2 bad input.
"""

# The server (Starlette, uvicorn), the observation (the compiled core) and the imagination (torch)
# load inside the handler, so that `sgbot gui --help` loads none of them.

from __future__ import annotations

import argparse

from sgbot.base.threads import torch_threads
from sgbot.cli.common import (
    add_executor,
    add_out,
    add_seed,
    add_threads,
    add_weights,
)
from sgbot.cli.tables import add_table_source, table_of
from sgbot.execute import DEFAULT_EXECUTOR, EXECUTORS
from sgbot.graph import load_graph
from sgbot.imagine.imaginer_config import IMAGINER_SEED

__all__ = ["register"]


def register(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``sgbot gui``."""
    add_table_source(p)
    p.add_argument(
        "--graph", default=None, metavar="FILE", help="starting goal graph (default: the commonsense graph)"
    )
    add_weights(p)
    add_executor(p, EXECUTORS, DEFAULT_EXECUTOR, "how the simulator's moves are carried out")
    add_seed(p, IMAGINER_SEED, "seed of the imagination and the sensor noise")
    add_threads(p, 1, "threads of the segmenter and the imagination")
    add_out(
        p, "working folder: goal graphs are saved here and loaded from here", default="out/gui", metavar="DIR"
    )
    p.add_argument(
        "--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1: this machine only)"
    )
    p.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    p.add_argument("--no-browser", action="store_true", help="do not open a browser")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from sgbot.gui.api import create_app  # deferred: loads Starlette
    from sgbot.gui.server import allowed_hosts, serve  # deferred: uvicorn loads when serving
    from sgbot.gui.session import Session  # deferred: loads the compiled core

    if not 0 < args.port < 65536:
        raise ValueError(f"--port: expected 1..65535, got {args.port}")
    with torch_threads(args.threads, name="--threads"):
        scene = table_of(args)
        graph = load_graph(args.graph) if args.graph else None
        session = Session(
            scene, args.out, graph=graph, weights=args.weights, seed=args.seed, executor=args.executor
        )
        print(
            f"sgbot gui: {scene.name}: {len(scene.classes)} objects observed; working folder {session.workdir}"
        )
        app = create_app(session, allowed_hosts=allowed_hosts(args.host))
        try:
            serve(app, host=args.host, port=args.port, open_browser=not args.no_browser)
        except KeyboardInterrupt:
            pass
    return 0
