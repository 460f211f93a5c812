"""Side-by-side kernel timings: sgbot against NumPy, SciPy, Open3D and python-fcl, in one run.

    python benchmarks/bench_kernels.py [--open3d-python PATH] [--rounds 3]

Each tool's time is the median of many calls; the whole set is measured ``--rounds`` times in turn (Open3D
in its own process each round), and the table shows each tool's fastest round, so that a slow spell of the
machine does not land on one tool only. Prints the ratios to sgbot. Tools that are not installed are skipped.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time

import numpy as np

import sgbot


def timeit(fn, repeat=20):
    fn()
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return float(np.median(samples))


def numpy_pinhole(depth, K, mask):
    """The points of the pixels in ``mask`` (row-major order) and their (row, column) indices."""
    v, u = np.nonzero(mask)
    z = depth[v, u].astype(np.float64)
    return np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], axis=1), v, u


def numpy_backproject_all(depth, K):
    return numpy_pinhole(depth, K, (depth >= 0.2) & (depth <= 1.8))[0]


def numpy_backproject(depth, labels, K):
    points, v, u = numpy_pinhole(depth, K, (depth >= 0.2) & (depth <= 1.8) & (labels >= 0))
    lab = labels[v, u]
    order = np.argsort(lab, kind="stable")
    keys, starts = np.unique(lab[order], return_index=True)
    return dict(zip(keys.tolist(), np.split(points[order], starts[1:])))


def numpy_voxel(points, size):
    keys = np.floor(points / size).astype(np.int64)
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((inverse.max() + 1, 3))
    np.add.at(sums, inverse, points)
    return sums / np.bincount(inverse)[:, None]


OPEN3D_SNIPPET = r"""
import json, sys, time, numpy as np, open3d as o3d
data = np.load(sys.argv[1]); out = {}
def timeit(fn, repeat=20):
    fn(); s = []
    for _ in range(repeat):
        t0 = time.perf_counter(); fn(); s.append(time.perf_counter() - t0)
    return float(np.median(s))
pts = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(data["points"]))
out["voxel"] = timeit(lambda: pts.voxel_down_sample(0.01))
depth = o3d.geometry.Image(data["depth"]); K = data["K"]
intr = o3d.camera.PinholeCameraIntrinsic(640, 480, K[0, 0], K[1, 1], K[0, 2], K[1, 2])
out["backproject"] = timeit(lambda: o3d.geometry.PointCloud.create_from_depth_image(depth, intr, depth_scale=1.0, depth_trunc=1.8))
# The split a user of Open3D adds: its points come in row-major order of the valid pixels.
raw, labels = data["depth"], data["labels"]
def split():
    pts = np.asarray(o3d.geometry.PointCloud.create_from_depth_image(depth, intr, depth_scale=1.0, depth_trunc=1.8).points)
    lab = labels[(raw > 0) & (raw <= 1.8)]
    keep = lab >= 0
    pts, lab = pts[keep], lab[keep]
    order = np.argsort(lab, kind="stable")
    keys, starts = np.unique(lab[order], return_index=True)
    return dict(zip(keys.tolist(), np.split(pts[order], starts[1:])))
out["backproject_split"] = timeit(split)
json.dump(out, sys.stdout)
"""


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--open3d-python", default=None)
    parser.add_argument("--rounds", type=int, default=3, help="times the whole set is measured (default 3)")
    args = parser.parse_args()
    best = {}  # (kernel, tool) -> fastest round; tool None is sgbot
    for _ in range(args.rounds):
        for name, ours, reference in measure_round(args):
            best[(name, None)] = min(ours, best.get((name, None), np.inf))
            for tool, t in reference.items():
                best[(name, tool)] = min(t, best.get((name, tool), np.inf))
    print("| kernel | sgbot | reference | reference / sgbot |")
    print("|---|---|---|---|")
    names = list(dict.fromkeys(name for name, _ in best))
    for name in names:
        ours = best[(name, None)]
        tools = [tool for (n, tool) in best if n == name and tool is not None]
        if not tools:
            print(f"| {name} | {ours * 1e6:.1f} us | - | - |")
        for tool in tools:
            t = best[(name, tool)]
            print(f"| {name} | {ours * 1e6:.1f} us | {tool}: {t * 1e6:.1f} us | {t / ours:.1f}x |")
    return 0


def measure_round(args) -> list:
    rng = np.random.default_rng(0)
    rows = []

    # Back-projection + per-instance split of a 640x480 frame (32 instances and background).
    depth = rng.uniform(0.3, 1.5, (480, 640)).astype(np.float32)
    labels = (np.arange(640)[None, :] // 80 + 8 * (np.arange(480)[:, None] // 120)).astype(np.int32)
    labels[:40] = -1
    K = np.array([[415.69, 0.0, 319.5], [0.0, 415.69, 239.5], [0.0, 0.0, 1.0]])
    ours = timeit(lambda: sgbot.backproject(depth, K))
    rows.append(("backproject 640x480", ours, {"numpy": timeit(lambda: numpy_backproject_all(depth, K))}))
    ours = timeit(lambda: sgbot.backproject(depth, K, labels=labels))
    rows.append(
        ("backproject 640x480 + split", ours, {"numpy": timeit(lambda: numpy_backproject(depth, labels, K))})
    )
    rows.append(
        (
            "backproject 640x480 + split + erode 1 px",
            timeit(lambda: sgbot.backproject(depth, K, labels=labels, erode_pixels=1)),
            {},
        )
    )

    points = rng.uniform(0, 1, (300_000, 3))
    ours = timeit(lambda: sgbot.voxel_downsample(points, 0.01), repeat=5)
    rows.append(
        (
            "voxel_downsample 300k points, 1 cm",
            ours,
            {"numpy": timeit(lambda: numpy_voxel(points, 0.01), repeat=3)},
        )
    )

    # Occupancy for one step: 2,048 goal points against 8 objects' clouds, sigma = 1 cm, projected.
    others = [
        rng.normal(scale=0.03, size=(1000, 3)) + [0.15 * (j % 4) - 0.2, 0.2 * (j // 4), 0.0] for j in range(8)
    ]
    goal = rng.normal(scale=0.04, size=(2048, 3)) + [0.05, 0.1, 0.0]
    ours = timeit(lambda: sgbot.check_occupancy(goal, others, sigma=0.01), repeat=200)
    reference = {}
    try:
        from scipy.spatial import cKDTree

        def scipy_step(box_test):
            blocked = []
            g2 = goal[:, :2]
            lo, hi = g2.min(axis=0), g2.max(axis=0)
            for other in others:
                o2 = other[:, :2]
                if box_test and (np.any(o2.min(axis=0) > hi + 0.01) or np.any(o2.max(axis=0) < lo - 0.01)):
                    blocked.append(False)
                    continue
                d, _ = cKDTree(o2).query(g2, k=1, distance_upper_bound=0.01)
                blocked.append(bool(np.isfinite(d).any()))
            return blocked

        reference["scipy cKDTree"] = timeit(lambda: scipy_step(False), repeat=50)
        reference["scipy cKDTree + box test"] = timeit(lambda: scipy_step(True), repeat=50)
    except ImportError:
        pass
    rows.append(("occupancy step (2,048 vs 8 x 1,000, sigma 1 cm)", ours, reference))

    # Convex-hull collision check.
    cloud = rng.normal(size=(500, 3))
    cloud = 0.05 * cloud / np.linalg.norm(cloud, axis=1, keepdims=True)
    hull = sgbot.ConvexHull(cloud)
    T = np.eye(4)
    T[0, 3] = 0.08
    I = np.eye(4)
    ours = timeit(lambda: hull.collide(I, hull, T), repeat=2000)
    reference = {}
    try:
        import fcl

        verts = hull.vertices
        faces = np.hstack([np.full((len(hull.triangles), 1), 3), hull.triangles]).reshape(-1)
        shape = fcl.Convex(verts, len(hull.triangles), faces)
        a = fcl.CollisionObject(shape, fcl.Transform())
        b = fcl.CollisionObject(shape, fcl.Transform(np.eye(3), [0.08, 0, 0]))
        request = fcl.CollisionRequest()
        reference["python-fcl"] = timeit(
            lambda: fcl.collide(a, b, request, fcl.CollisionResult()), repeat=2000
        )
    except ImportError:
        pass
    rows.append(("convex hull collide (overlapping)", ours, reference))

    if args.open3d_python:
        with tempfile.TemporaryDirectory() as tmp:
            path = f"{tmp}/data.npz"
            np.savez(path, points=points, depth=depth, K=K, labels=labels)
            proc = subprocess.run(
                [args.open3d_python, "-c", OPEN3D_SNIPPET, path], capture_output=True, text=True
            )
        if proc.returncode == 0:
            o3d_times = json.loads(proc.stdout)
            by_name = {name: reference for name, _, reference in rows}
            by_name["backproject 640x480"]["Open3D"] = o3d_times["backproject"]
            by_name["backproject 640x480 + split"]["Open3D + NumPy split"] = o3d_times["backproject_split"]
            by_name["voxel_downsample 300k points, 1 cm"]["Open3D"] = o3d_times["voxel"]
        else:
            print("Open3D failed:", proc.stderr.strip().splitlines()[-1])
    return rows


if __name__ == "__main__":
    sys.exit(main())
