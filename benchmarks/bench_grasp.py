"""Panda pick-and-place benchmark: random objects of the test scenes moved to a random nearby free pose
by the ``pick_place`` executor, per class.

For each class, up to ``--tries`` (scene, object) pairs are drawn from the test split; the scene's
initial state is rebuilt in PyBullet, observed by its cameras, and the object gets a target: its
pose turned by up to ±90° about world z and shifted 5-15 cm, its footprint on the table and at
least 1.5 cm from every other object's footprint (up to 50 draws, else the pair is skipped). A try
succeeds when the object ends within 2 cm and 15° of the target (the yaw ignored for the classes
symmetric about z: plate, bowl, can) and no other object moved by more than 1 cm. Printed: per-class
success, grasp-planning and motion-planning seconds per move, and the failure reasons. The executor
sees only the observed clouds; with ``--shape true`` it is also given the object's true shape where it
stands (2048 points of its mesh), as the loop gives it the goal shape brought back (with the
``oracle-goal`` method, the true one): the handles no view shows.

    PYTHONPATH=python nice .venv/bin/python benchmarks/bench_grasp.py --data /work/data/sgbot [--tries 10]
"""

from __future__ import annotations

import argparse
import collections
import math
import re
import time

import numpy as np

from sgbot.base import vocab
from sgbot.base.transforms import pose_matrix, rotation_angle
from sgbot.data import load_dataset
from sgbot.evaluation.replay import record_world
from sgbot.execute.executors.pick_place import PickPlaceExecutor

SYMMETRIC = {"plate", "bowl", "can"}
# the tableware classes (obstacles and the table are not what the benchmark moves)
CLASSES = tuple(c for c in vocab.OBJECT_CLASSES if c not in ("obstacle", vocab.SUPPORT_CLASS))


def corners(box: np.ndarray, pad: float = 0.0) -> np.ndarray:
    """(4, 2) footprint corners of a ``[l, w, h, cx, cy, cz, yaw]`` box grown by ``pad`` metres."""
    l, w, _, cx, cy, _, yaw = box
    c, s = math.cos(yaw), math.sin(yaw)
    half = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * (np.array([l, w]) / 2 + pad)
    return half @ np.array([[c, s], [-s, c]]) + (cx, cy)


def overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two convex quadrilaterals (4, 2) overlap (separating axes)."""
    for poly in (a, b):
        for k in range(4):
            edge = poly[(k + 1) % 4] - poly[k]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = a @ axis, b @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def target_motion(world, node: int, rng: np.random.Generator) -> np.ndarray | None:
    """A world-frame ``T_delta`` to a nearby free pose on the table, or ``None`` after 50 draws."""
    table, start = world.table, world.pose(node)
    box = world.scene.box(node)
    others = [corners(world.scene.box(n), 0.015) for n in world.scene.objects if n != node]
    for _ in range(50):
        turn = rng.uniform(-math.pi / 2, math.pi / 2)
        r, heading = rng.uniform(0.05, 0.15), rng.uniform(-math.pi, math.pi)
        T = pose_matrix(0.0, 0.0, 0.0, turn)
        centre = start[:3, 3] + (r * math.cos(heading), r * math.sin(heading), 0.0)
        T[:3, 3] = centre - T[:3, :3] @ start[:3, 3]
        moved = box.copy()
        moved[3:5] = T[:2, :2] @ box[3:5] + T[:2, 3]
        moved[6] = box[6] + turn
        foot = corners(moved)
        on_table = (
            foot[:, 0].min() > table.xmin + table.margin
            and foot[:, 0].max() < table.xmax - table.margin
            and foot[:, 1].min() > table.ymin + table.margin
            and foot[:, 1].max() < table.ymax - table.margin
        )
        if on_table and not any(overlap(foot, o) for o in others):
            return T
    return None


def failure(out, pe: float, rot: float, moved: float) -> str:
    """A short reason for a failed try (the stages that failed, for a move that was not planned)."""
    if moved >= 0.01:
        return "disturbed another object"
    if out.success or not out.message:
        return f"off by > 2 cm / 15 deg ({pe * 100:.1f} cm, {math.degrees(rot):.0f} deg)"
    if out.message.startswith("no grasp could be planned"):
        stages = sorted({m.strip()[:40] for m in re.findall(r"\): ([^:;(]+)", out.message)})
        return "not planned: " + ", ".join(stages[:3])
    return re.sub(r"\d+(\.\d+)?", "#", out.message.split(" (before it")[0])[:80]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="/work/data/sgbot")
    ap.add_argument("--tries", type=int, default=10, help="tries per class")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--classes", default=",".join(CLASSES))
    ap.add_argument("--grasps", default="auto", choices=("auto", "top"))
    ap.add_argument(
        "--pad-torque", type=float, default=0.01, help="the finger pads' spinning/rolling friction"
    )
    ap.add_argument("--verbose", action="store_true", help="print every failed try's message")
    ap.add_argument(
        "--shape", default="none", choices=("none", "true"), help="give the executor the true shape"
    )
    args = ap.parse_args()
    ds = load_dataset(args.data)
    rng = np.random.default_rng(args.seed)
    ids = ds.scene_ids(split="test")
    pairs: dict[str, list[tuple[str, int]]] = collections.defaultdict(list)
    for sid in ids:
        rec = ds.scene(sid)
        for n, o in rec.objects.items():
            pairs[o.cls].append((sid, int(n)))
    executor = PickPlaceExecutor(grasps=args.grasps, pad_torque=args.pad_torque)
    rows, reasons = {}, collections.defaultdict(collections.Counter)
    t_all = time.perf_counter()
    for cls in args.classes.split(","):
        order = rng.permutation(len(pairs[cls]))
        done, ok, t_grasp, t_motion, t_move = 0, 0, [], [], []
        for k in order:
            if done >= args.tries:
                break
            sid, node = pairs[cls][k]
            world = record_world(ds.scene(sid), manifest=ds.manifest, root=ds.root, seed=args.seed)
            try:
                obs = world.observe()
                T = target_motion(world, node, rng)
                if node not in obs.objects or T is None:
                    continue
                before = {n: world.pose(n) for n in world.scene.objects if n != node}
                target = T @ world.pose(node)
                t0 = time.perf_counter()
                shape = None
                if args.shape == "true":
                    pose = world.pose(node)
                    S = world.scene.objects[node].model.sample_surface(2048, node)
                    shape = S @ pose[:3, :3].T + pose[:3, 3]
                out = executor.move(
                    world,
                    node,
                    T,
                    observation=obs.objects[node],
                    points=obs.objects[node].points,
                    shape=shape,
                )
                t_move.append(time.perf_counter() - t0)
                final = world.pose(node)
                pe = float(np.linalg.norm(final[:3, 3] - target[:3, 3]))
                if cls in SYMMETRIC:  # turned about its axis it is the same: only the axis counts
                    rot = math.acos(float(np.clip(final[:3, 2] @ target[:3, 2], -1.0, 1.0)))
                else:
                    rot = rotation_angle(final[:3, :3] @ target[:3, :3].T)
                moved = max(
                    (float(np.linalg.norm(world.pose(n)[:3, 3] - T0[:3, 3])) for n, T0 in before.items()),
                    default=0.0,
                )
                good = pe < 0.02 and rot < math.radians(15.0) and moved < 0.01
                done += 1
                ok += int(good)
                t_grasp.append(executor.last_timing.get("grasps", 0.0))
                t_motion.append(executor.last_timing.get("motion", 0.0))
                if not good:
                    reasons[cls][failure(out, pe, rot, moved)] += 1
                    if args.verbose:
                        print(f"  {sid} node {node}: {out.message}", flush=True)
            finally:
                world.close()
        rows[cls] = (done, ok, t_grasp, t_motion, t_move)
        print(
            f"{cls:11s} {ok:3d}/{done:<3d} grasp {np.mean(t_grasp or [0]) * 1e3:6.0f} ms  "
            f"motion {np.mean(t_motion or [0]):5.2f} s  move {np.mean(t_move or [0]):5.2f} s  "
            f"{dict(reasons[cls])}",
            flush=True,
        )
    total = sum(r[0] for r in rows.values())
    good = sum(r[1] for r in rows.values())
    motions = [t for r in rows.values() for t in r[3]]
    print(
        f"all         {good:3d}/{total:<3d} ({100 * good / max(total, 1):.0f} %), motion planning "
        f"{np.mean(motions or [0]):.2f} s/move (median {np.median(motions or [0]):.2f}), "
        f"{time.perf_counter() - t_all:.0f} s in all"
    )


if __name__ == "__main__":
    main()
