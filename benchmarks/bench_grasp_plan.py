"""Grasp planning time per object on one core, on the ground-truth-mask clouds of test scenes.

    PYTHONPATH=python .venv/bin/python benchmarks/bench_grasp_plan.py --data /work/data/sgbot --scenes 90
    PYTHONPATH=python .venv/bin/python benchmarks/bench_grasp_plan.py --scenes 20 --compare

``--compare`` also times the collision check of the same candidates three ways: the cell grid of
``sgbot.native.grasp`` (what planning uses), the same check with one cell (brute force over every
point), and FCL (the hand's boxes as convex hulls against every other object's convex hull,
``sgbot.native.collision``; coarser: a hull fills a bowl's inside).
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np

from sgbot.data import load_records
from sgbot.data.loaders import table_of
from sgbot.execute.grasp import plan_grasps
from sgbot.execute.grasp.gripper import PANDA_HAND
from sgbot.execute.grasp.plan import CLASS_KINDS, _candidates
from sgbot.native.collision import ConvexHull
from sgbot.native.grasp import GraspScene, estimate_normals
from sgbot.observe import observe
from sgbot.observe.segmenters import GroundTruthSegmenter


def _box_hull(box: np.ndarray) -> ConvexHull:
    lo, hi = box[:3], box[3:]
    corners = np.array(
        [[(hi if i & 1 else lo)[0], (hi if i & 2 else lo)[1], (hi if i & 4 else lo)[2]] for i in range(8)]
    )
    return ConvexHull(corners)


def compare_checks(
    points: np.ndarray, cls: str, table, others: list[np.ndarray]
) -> tuple[float, float, float, int]:
    """Seconds per candidate of the grid, brute-force and FCL checks, and the candidate count."""
    normals = estimate_normals(points, k=16)
    boxes, fingers = PANDA_HAND.boxes()
    obstacles = np.vstack(others) if others else np.zeros((0, 3))
    kw = dict(
        boxes=boxes,
        fingers=fingers,
        opening=PANDA_HAND.opening,
        pad_half_width=PANDA_HAND.pad_half_width,
        pad_z=PANDA_HAND.pad_z,
    )
    poses = np.concatenate(
        [_candidates(k, points, normals, table.height, PANDA_HAND, 0, 1).poses for k in CLASS_KINDS[cls]]
    )
    if not len(poses):
        return 0.0, 0.0, 0.0, 0
    out = []
    for cell in (0.015, 100.0):
        scene = GraspScene(points, normals, obstacles, cell_size=cell, **kw)
        t0 = time.perf_counter()
        scene.evaluate(poses, table_height=table.height)
        out.append((time.perf_counter() - t0) / len(poses))
    hand = [_box_hull(b) for b in boxes]
    hulls = [ConvexHull(o) for o in others if len(o) >= 4]
    eye = np.repeat(np.eye(4)[None], len(hulls), axis=0)
    t0 = time.perf_counter()
    for T in poses:
        for h in hand:
            if h.collide_many(T, hulls, eye).any():
                break
    out.append((time.perf_counter() - t0) / len(poses))
    return out[0], out[1], out[2], len(poses)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="/work/data/sgbot")
    parser.add_argument("--scenes", type=int, default=90)
    parser.add_argument("--compare", action="store_true", help="also time grid / brute force / FCL checks")
    args = parser.parse_args()
    records, _ = load_records(args.data, split="test")
    times: dict[str, list[float]] = collections.defaultdict(list)
    empty: collections.Counter = collections.Counter()
    checks: list[tuple[float, float, float, int]] = []
    for i in range(min(args.scenes, len(records))):
        r = records[i]
        obs = observe(
            [v.frame() for v in r.initial.views], GroundTruthSegmenter(r.classes), table=table_of(r, None)
        )
        for node, o in obs.objects.items():
            others = [x.points for m, x in obs.objects.items() if m != node]
            t0 = time.perf_counter()
            grasps = plan_grasps(o.points, o.cls, obs.table, obstacles=others, num_threads=1)
            times[o.cls].append(1000 * (time.perf_counter() - t0))
            empty[o.cls] += not grasps
            if args.compare:
                checks.append(compare_checks(o.points, o.cls, obs.table, others))
    print(f"{'class':12s} {'n':>4s} {'median ms':>10s} {'max ms':>8s} {'no grasp':>9s}")
    for cls in sorted(times):
        v = times[cls]
        print(f"{cls:12s} {len(v):4d} {np.median(v):10.1f} {np.max(v):8.1f} {empty[cls]:9d}")
    every = [t for v in times.values() for t in v]
    print(
        f"{'all':12s} {len(every):4d} {np.median(every):10.1f} {np.max(every):8.1f} {sum(empty.values()):9d}"
    )
    if checks:
        c = np.array(checks)
        w = c[:, 3] / c[:, 3].sum()
        print(
            f"check per candidate (us, candidate-weighted over {int(c[:, 3].sum())}): grid {1e6 * (w @ c[:, 0]):.1f}, "
            f"brute force {1e6 * (w @ c[:, 1]):.1f}, FCL hulls {1e6 * (w @ c[:, 2]):.1f}"
        )


if __name__ == "__main__":
    main()
