"""Time the imagination stage on the test scenes of a dataset: the whole ``Imaginer.imagine`` call and the
share of its ``satisfy_graph`` repair, per scene size.

    PYTHONPATH=python .venv/bin/python benchmarks/bench_imagine.py --data /work/data/sgbot [--objects 8]

Prints the median over ``--passes`` passes (after one warm-up pass) of every scene with at least
``--objects`` observed objects, and what the repair changed (edges broken / overlaps, before -> after).
Run it on a quiet machine; compare only numbers of one run (this VM varies by up to +-50 % between runs).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

import sgbot.imagine.assembly as assembly
from sgbot.base import vocab
from sgbot.data.loaders import load_records, manifest_table, table_of
from sgbot.imagine.imaginer import Imaginer
from sgbot.imagine.train.measure import observation_of


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="dataset folder (sgbot dataset generate)")
    ap.add_argument("--split", default="test")
    ap.add_argument(
        "--objects", type=int, default=8, help="time scenes with at least this many observed objects"
    )
    ap.add_argument("--passes", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="torch threads")
    ap.add_argument(
        "--weights",
        action="append",
        default=None,
        metavar="DIR",
        help="imagination weights folder (default: the shipped ones); repeat to time several in turn",
    )
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    records, manifest = load_records(args.data, args.split)
    default_table = manifest_table(manifest)
    items = []
    for r in records:
        obs = observation_of(r, table_of(r, default_table))
        if len(obs.objects) < args.objects:
            continue
        g = r.goal_spec
        g = g.subgraph([n for n in g.node_ids if g.node(n).cls == vocab.SUPPORT_CLASS or n in obs.objects])
        items.append((r.scene_id, obs, g))
    if not items:
        raise SystemExit(f"no {args.split} scene has >= {args.objects} observed objects")

    repair_s = [0.0]
    original = assembly.satisfy_graph  # the fix-up step calls it through this name

    def timed_repair(*a, **k):
        t = time.perf_counter()
        out = original(*a, **k)
        repair_s[0] += time.perf_counter() - t
        return out

    assembly.satisfy_graph = timed_repair
    folders = args.weights or [None]
    for folder in folders:
        if len(folders) > 1:
            print(f"weights: {folder}")
        _time(Imaginer(folder, seed=0), items, args, repair_s)


def _time(im, items, args, repair_s: list) -> None:
    """Time every item with imaginer im; repair_s[0] collects the satisfy_graph seconds of one call."""
    for _, obs, g in items:  # warm-up
        im.imagine(obs, g)
    total, repair = [], []
    for p in range(args.passes):
        for scene, obs, g in items:
            repair_s[0] = 0.0
            t = time.perf_counter()
            gs = im.imagine(obs, g)
            total.append((time.perf_counter() - t) * 1e3)
            repair.append(repair_s[0] * 1e3)
            if p == 0:
                r = gs.meta["fixups"]["satisfy_graph"]
                print(
                    f"{scene}: edges broken {r['broken_before']} -> {r['broken_after']}, overlaps "
                    f"{r['overlaps_before']} -> {r['overlaps_after']}, {total[-1]:.1f} ms (repair {repair[-1]:.1f})"
                )
    print(
        f"{len(items)} scenes with >= {args.objects} objects, {args.passes} passes, {args.threads} torch thread(s): "
        f"imagine median {np.median(total):.1f} ms, satisfy_graph median {np.median(repair):.1f} ms, "
        f"the rest {np.median(np.array(total) - np.array(repair)):.1f} ms"
    )


if __name__ == "__main__":
    main()
