"""Table-top segmentation benchmark: sgbot's segment_tabletop against Open3D's segment_plane +
cluster_dbscan on the same frames, in the same run.

Frames come from a dataset split (``--data``, the first ``--frames`` views in scene order: both states,
both views) or, without one, are rendered with sgbot.sim (noise as in the dataset: 3 mm depth, 3 levels
RGB). Times are per 640x480 frame from the depth image to the clusters, back-projection included, on
``--threads`` threads (1 by default; Open3D's OpenMP gets the same through OMP_NUM_THREADS). sgbot's
rows are the mean of ``--rounds`` passes over the frames, Open3D's one pass.

Where the frames have ground-truth segmentation, each method's clusters are scored class-agnostically
against the objects on the table (objects parked on the floor are not table-top objects): overlap
precision / recall / F after Hungarian matching on the F-measure (the UOIS protocol, per frame, then
averaged), and the share of objects that got a cluster with IoU >= 0.5 (cutlery separately).

    python benchmarks/bench_segment.py --data /work/data/sgbot --open3d-python /work/venv-o3d/bin/python
    python benchmarks/bench_segment.py --frames 8                  # rendered frames, no Open3D
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.optimize import linear_sum_assignment

from sgbot.native.segment import segment_tabletop

CUTLERY = ("fork", "knife", "tablespoon", "teaspoon")
# The reference pipeline's settings: ours where they mean the same, DBSCAN's eps as our neighbour
# distance, its min_points as a typical value.
OPEN3D = dict(
    depth_min=0.2,
    depth_max=1.8,
    plane_distance=0.01,
    plane_iterations=200,
    max_height=0.5,
    eps=0.02,
    dbscan_min_points=10,
    min_pixels=50,
)


def dataset_frames(root, split, count):
    """[(depth, rgb, K, seg, {node: cls} of the objects on the table)] from a dataset split."""
    from sgbot.data import load_dataset  # deferred: only with --data

    ds = load_dataset(root)
    frames = []
    for scene_id in ds.scene_ids(split):
        record = ds.scene(scene_id)
        for state in (record.initial, record.goal):
            on_table = {n: c for n, c in record.classes.items() if n > 0 and state.on_table.get(n, False)}
            for view in state.views:
                frames.append((view.depth, view.rgb, view.K, view.seg, on_table))
                if len(frames) == count:
                    return frames
    return frames


def rendered_frames(count, seed):
    """The same from scenes generated with sgbot.sim (no dataset needed)."""
    from sgbot.data.generate import GenerationConfig, generate_scene  # deferred: PyBullet

    config = GenerationConfig(seed=seed, scenes=max(1, (count + 3) // 4), test=0)
    frames = []
    for index in range(config.scenes):
        scene = generate_scene(config, index)
        for state in (scene.initial, scene.goal):
            on_table = {n: c for n, c in scene.classes.items() if n > 0 and state.on_table.get(n, False)}
            for frame in state.frames:
                frames.append((frame.depth, frame.rgb, frame.K, frame.seg, on_table))
    return frames[:count]


def score(labels, seg, objects):
    """Overlap (tp, predicted, true pixel counts after Hungarian matching on F) and per object
    {node: IoU of its best cluster}, objects only (seg = node + 1)."""
    nodes = [n for n in objects if (seg == n + 1).any()]
    clusters = int(labels.max()) + 1 if labels.size else 0
    truth = np.full(seg.shape, -1)
    for a, n in enumerate(nodes):
        truth[seg == n + 1] = a
    both = (truth >= 0) & (labels >= 0)
    inter = np.zeros((len(nodes), clusters))
    np.add.at(inter, (truth[both], labels[both]), 1)
    true_size = np.array([(truth == a).sum() for a in range(len(nodes))], dtype=float)
    pred_size = np.bincount(labels[labels >= 0], minlength=clusters).astype(float)
    tp = 0.0
    if len(nodes) and clusters:
        precision, recall = inter / pred_size[None, :], inter / true_size[:, None]
        f = np.where(inter > 0, 2 * precision * recall / np.maximum(precision + recall, 1e-12), 0.0)
        rows, cols = linear_sum_assignment(-f)
        tp = float(inter[rows, cols].sum())
    union = true_size[:, None] + pred_size[None, :] - inter
    best = (inter / np.maximum(union, 1)).max(axis=1) if clusters else np.zeros(len(nodes))
    return (tp, pred_size.sum(), true_size.sum()), {n: float(best[a]) for a, n in enumerate(nodes)}


def quality(label_images, frames):
    """Overlap P / R / F (per frame, averaged), objects found (IoU >= 0.5) overall and cutlery."""
    per_frame, found, cutlery = [], [], []
    for labels, (_, _, _, seg, objects) in zip(label_images, frames):
        (tp, predicted, true), ious = score(labels, seg, objects)
        if predicted == 0 and true == 0:  # an empty table left empty
            per_frame.append((1.0, 1.0, 1.0))
            continue
        p, r = tp / max(predicted, 1.0), tp / max(true, 1.0)
        per_frame.append((p, r, 2 * p * r / max(p + r, 1e-12)))
        for node, iou in ious.items():
            found.append(iou >= 0.5)
            if objects[node] in CUTLERY:
                cutlery.append(iou >= 0.5)
    p, r, f = np.mean(per_frame, axis=0)
    return dict(
        precision=p,
        recall=r,
        overlap_f=f,
        found=float(np.mean(found)),
        cutlery_found=float(np.mean(cutlery)) if cutlery else float("nan"),
        objects=len(found),
        cutlery=len(cutlery),
    )


def run_ours(frames, rounds, threads, use_rgb):
    native, wall, labels = np.zeros(len(frames)), np.zeros(len(frames)), []
    for round_ in range(rounds):
        for k, (depth, rgb, K, _, _) in enumerate(frames):
            start = time.perf_counter()
            result = segment_tabletop(depth, K, rgb=rgb if use_rgb else None, num_threads=threads)
            wall[k] += (time.perf_counter() - start) / rounds
            native[k] += result.seconds / rounds
            if round_ == 0:
                labels.append(result.labels)
    return native, wall, labels


def run_open3d(python, frames, threads):
    with tempfile.TemporaryDirectory() as tmp:
        path, out = os.path.join(tmp, "frames.npz"), os.path.join(tmp, "labels.npz")
        arrays = {"count": np.array(len(frames)), "params": json.dumps(OPEN3D)}
        for k, (depth, _, K, _, _) in enumerate(frames):
            arrays[f"depth{k}"], arrays[f"K{k}"] = depth, K
        np.savez(path, **arrays)
        worker = os.path.join(os.path.dirname(os.path.abspath(__file__)), "open3d_segment_worker.py")
        env = dict(os.environ, OMP_NUM_THREADS=str(threads))
        proc = subprocess.run([python, worker, path, out], capture_output=True, text=True, env=env)
        if proc.returncode != 0:
            raise RuntimeError(
                proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "worker failed"
            )
        data = np.load(out)
        return data["seconds"], [data[f"labels{k}"] for k in range(len(frames))], str(data["version"])


def compare(frames, args):
    """The three rows, timed chunk by chunk in turn (sgbot with rgb, without, Open3D on the same chunk),
    so that a slow spell of this shared machine hits every method alike."""
    methods = ["sgbot segment_tabletop (rgb + depth)", "sgbot segment_tabletop (depth only)"]
    native = {m: [] for m in methods}
    wall = {m: [] for m in methods}
    labels = {m: [] for m in methods}
    open3d_name, open3d_error = None, None
    for first in range(0, len(frames), args.chunk):
        chunk = frames[first : first + args.chunk]
        for method, use_rgb in zip(methods, (True, False)):
            n, w, lab = run_ours(chunk, args.rounds, args.threads, use_rgb)
            native[method].extend(n)
            wall[method].extend(w)
            labels[method].extend(lab)
        if args.skip_open3d or open3d_error:
            continue
        try:
            seconds, lab, version = run_open3d(args.open3d_python or sys.executable, chunk, args.threads)
        except (RuntimeError, OSError) as exc:
            open3d_error = exc
            print(f"Open3D skipped: {exc}")
            continue
        if open3d_name is None:
            open3d_name = f"Open3D {version} segment_plane + cluster_dbscan"
            methods.append(open3d_name)
            native[open3d_name], wall[open3d_name], labels[open3d_name] = [], [], []
        native[open3d_name].extend(seconds)
        wall[open3d_name].extend(seconds)
        labels[open3d_name].extend(lab)
    return [
        dict(
            method=m,
            ms=1e3 * float(np.mean(native[m])),
            wall_ms=1e3 * float(np.mean(wall[m])),
            **quality(labels[m], frames),
        )
        for m in methods
    ]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--data", default=None, help="a dataset folder (default: render frames with sgbot.sim)"
    )
    parser.add_argument("--split", default="test")
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--rounds", type=int, default=3, help="passes of sgbot over the frames")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--chunk", type=int, default=5, help="frames per turn of the methods")
    parser.add_argument("--seed", type=int, default=0, help="scene seed of rendered frames")
    parser.add_argument(
        "--open3d-python", default=None, help="a Python that can import open3d (default: this one)"
    )
    parser.add_argument("--skip-open3d", action="store_true")
    parser.add_argument("--json", default=None, help="write the rows to this file")
    args = parser.parse_args(argv)

    frames = (
        dataset_frames(args.data, args.split, args.frames)
        if args.data
        else rendered_frames(args.frames, args.seed)
    )
    if not frames:
        raise SystemExit(f"no frames in {args.data!r} split {args.split!r}")
    H, W = frames[0][0].shape
    source = f"{args.data} ({args.split})" if args.data else f"rendered with sgbot.sim (seed {args.seed})"
    print(f"{len(frames)} frames {W}x{H} from {source}; {args.threads} thread(s)")
    rows = compare(frames, args)
    base = rows[0]["ms"]
    print(
        f"{'method':<48} {'ms/frame':>9} {'(call)':>8} {'vs sgbot':>9} {'P':>6} {'R':>6} {'F':>6} {'found':>6} {'cutlery':>8}"
    )
    for row in rows:
        row["ratio"] = row["ms"] / base
        print(
            f"{row['method']:<48} {row['ms']:9.2f} {row['wall_ms']:8.2f} {row['ratio']:8.1f}x {row['precision']:6.3f} "
            f"{row['recall']:6.3f} {row['overlap_f']:6.3f} {row['found']:6.3f} {row['cutlery_found']:8.3f}"
        )
    print(f"objects on the table: {rows[0]['objects']} ({rows[0]['cutlery']} cutlery)")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
