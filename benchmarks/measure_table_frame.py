"""How well the table frame is found from depth alone, on a dataset's stored frames with the pose withheld.

    .venv/bin/python benchmarks/measure_table_frame.py --data /work/data/sgbot --split test

For every view of every state: the angle between each recovered axis and the world's (degrees), the
camera's height error (mm), and for each table edge the frame says it saw, how far the recovered edge
lies from the true one (mm). The origin of a frame whose view cuts the table is the visible part's
centre, so only the edges seen are compared.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from sgbot.data import load_dataset
from sgbot.data.loaders import manifest_table
from sgbot.observe.files import CameraFrame
from sgbot.observe.table_frame import find_table_frame


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(float(np.clip(np.dot(a, b), -1.0, 1.0))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True)
    ap.add_argument("--split", default="test")
    ap.add_argument("--limit", type=int, default=None, help="first N scenes")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    ds = load_dataset(args.data)
    table = manifest_table(ds.manifest)
    ids = ds.scene_ids(args.split)[: args.limit]
    axes, heights, edges, times, failures = [], [], [], [], []
    sides_seen: dict[str, int] = {}
    for sid in ids:
        record = ds.scene(sid)
        for state in ("initial", "goal"):
            for v, view in enumerate(record.state(state).views):
                f = view.frame()
                t0 = time.perf_counter()
                try:
                    tf = find_table_frame(CameraFrame(f.rgb, f.depth, f.K, None))
                except ValueError as e:
                    failures.append(f"{sid} {state} {v}: {e}")
                    continue
                times.append(1000 * (time.perf_counter() - t0))
                T_true, T = f.T_world_camera, tf.T_table_camera
                axes.append([_angle(T[:3, k], T_true[:3, k]) for k in range(3)])
                heights.append(1000 * abs((T[2, 3] + table.height) - T_true[2, 3]))
                origin = (T_true @ np.linalg.inv(T))[:3, 3]
                true_edge = {"left": table.xmin, "right": table.xmax, "front": table.ymin, "back": table.ymax}
                found = {
                    "left": origin[0] - tf.table.length / 2,
                    "right": origin[0] + tf.table.length / 2,
                    "front": origin[1] - tf.table.width / 2,
                    "back": origin[1] + tf.table.width / 2,
                }
                for side in tf.sides_seen:
                    sides_seen[side] = sides_seen.get(side, 0) + 1
                    edges.append(1000 * abs(found[side] - true_edge[side]))
    A = np.array(axes)
    out = {
        "frames": len(axes),
        "failures": failures,
        "axis_error_deg": {
            "mean": float(A.mean()),
            "p95": float(np.percentile(A, 95)),
            "max": float(A.max()),
        },
        "share_within_1deg": float(np.mean(A.max(axis=1) < 1.0)),
        "camera_height_error_mm": {"mean": float(np.mean(heights)), "max": float(np.max(heights))},
        "edge_error_mm": {
            "mean": float(np.mean(edges)),
            "p95": float(np.percentile(edges, 95)),
            "max": float(np.max(edges)),
        },
        "sides_seen": sides_seen,
        "ms_per_frame": float(np.mean(times)),
    }
    print(json.dumps(out, indent=2))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
