"""Phantom and duplicated objects of a segmenter's observations, against the simulator's masks.

    python benchmarks/measure_fragments.py --data /work/data/sgbot --split test --scenes 30 --segmenter geometric

For every state (initial and goal) of the first ``--scenes`` scenes, the stored frames are observed twice:
with the simulator's masks (the truth) and with ``--segmenter`` (views joined in 3-D, then
``merge_fragments``). Each observed object is matched to the true object whose surface it overlaps most
(``surface_overlap``, 6 mm): ``real`` (overlap >= 0.5, the first for its true object), ``duplicate`` (a second
object on a true object already claimed), ``phantom`` (overlapping none); true objects left unclaimed are
``missed`` (off-table objects in goal states count here too). Prints the counts and every non-real object.
"""

from __future__ import annotations

import argparse
import collections
import json

from sgbot.data.loaders import load_records
from sgbot.observe import observe
from sgbot.observe.association import surface_overlap
from sgbot.observe.registry import make_segmenter
from sgbot.sim.camera import Frame


def _rows(record, segmenter, state_name):
    state = record.state(state_name)
    truth = observe(
        [Frame(v.rgb, v.depth, v.seg, v.camera) for v in state.views],
        make_segmenter("ground-truth", classes=record.classes),
    )
    seen = observe([Frame(v.rgb, v.depth, None, v.camera) for v in state.views], segmenter)
    owner, rows = {}, []
    for node, o in seen.objects.items():
        best, best_node = 0.0, None
        for g, go in truth.objects.items():
            share = surface_overlap(o.points[::3], go.points[::3], 0.006)
            if share > best:
                best, best_node = share, g
        kind = "real" if best >= 0.5 else "phantom"
        if kind == "real" and best_node in owner:
            kind = "duplicate"
        if kind == "real":
            owner[best_node] = node
        rows.append(
            {
                "scene": record.scene_id,
                "state": state_name,
                "node": node,
                "cls": o.cls,
                "points": len(o.points),
                "pixels": list(o.pixels),
                "kind": kind,
                "overlap": round(best, 3),
            }
        )
    for g, go in truth.objects.items():
        if g not in owner:
            rows.append(
                {
                    "scene": record.scene_id,
                    "state": state_name,
                    "node": g,
                    "cls": go.cls,
                    "points": len(go.points),
                    "kind": "missed",
                    "on_table": bool(go.on_table),
                }
            )
    return rows


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True)
    p.add_argument("--split", default="test")
    p.add_argument("--scenes", type=int, default=30)
    p.add_argument("--segmenter", default="geometric", choices=("geometric", "learned"))
    p.add_argument("--json", default=None, help="write every row here")
    args = p.parse_args()
    segmenter = make_segmenter(args.segmenter)
    rows = []
    for record in load_records(args.data, args.split)[0][: args.scenes]:
        for state_name in ("initial", "goal"):
            rows.extend(_rows(record, segmenter, state_name))
    counts = collections.Counter(r["kind"] for r in rows)
    missed_on_table = sum(1 for r in rows if r["kind"] == "missed" and r["on_table"])
    print(
        f"{args.segmenter}, {args.scenes} scenes x 2 states: {dict(counts)}; missed on the table: {missed_on_table}"
    )
    for r in rows:
        if r["kind"] not in ("real",) and not (r["kind"] == "missed" and not r["on_table"]):
            print("  ", r)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
